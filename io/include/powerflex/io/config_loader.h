#pragma once
// The problem configuration as a TOML file (configs/paper.toml is the reference) and as JSON.
//
// Layout (every key optional; a missing key keeps the default of core/config.h):
//   time_step_s = 1.0                 initial_state = [dx, dv, soc]
//   [vehicle]     every VehicleParams field by its C++ name (mass_kg, wheel_radius_m, ...)
//   [bounds]      every ProblemBounds field by its C++ name; intervals as [lo, hi]
//   [input_grid]  w_e_step_rad_s, dT_step_Nm
//   [engine]      torque_scale
//   [reach]       cell_dx_m, cell_dv_mps
//   [dp]          soc_step, fixed_soc_step, rollout_candidates, dx_step_m, dv_step_mps
//   [adp]         samples_per_step, hidden_layers (array of integers), max_iterations,
//                 param_change_tol, stall_rmse_tol_g, stall_window, warm_start,
//                 holdout_fraction, refine_w_e, clamp_nonnegative, target_log_scale_g, seed,
//                 rollout_candidates, fortify_with_fixed_demand, focus_passes,
//                 focus_fraction, focus_half_width_dx_m, focus_half_width_dv_mps,
//                 focus_half_width_soc, ensemble_size, exact_tail_steps, fit_kernel
//   [fuel_comp]   kappa_g_per_unit_soc (omit it to have kappa fitted), in_objective
// Integers are accepted where a floating-point value is expected. adp.seed is an integer
// >= 0, or a string of decimal digits for seeds above 2^63 - 1 (TOML integers are signed
// 64-bit).

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "powerflex/core/config.h"

namespace powerflex::io {

/// Reads and parses the TOML file at `path` (see ParseConfigToml). Throws LoadError, also
/// when the file cannot be read.
ProblemConfig LoadConfigToml(const std::string& path);

/// Parses TOML text strictly. `source_name` (usually the path) starts every message. Throws
/// LoadError on a syntax error, an unknown section or key, a wrong type ("<source>:<line>:<col>:
/// <section>.<key>: expected <type>, got <type>") and, after parsing, when
/// ProblemConfig::IsValid fails ("<source>: <IsValid message>").
ProblemConfig ParseConfigToml(std::string_view text, const std::string& source_name);

/// TOML text that ParseConfigToml reads back to exactly `config`, field by field (every
/// double is written with the shortest decimal text that rounds back to it). Every key is
/// written; an unset fuel_comp.kappa_g_per_unit_soc is left out.
std::string ConfigToToml(const ProblemConfig& config);

/// The same keys as JSON, nested by section: {"time_step_s": 1, "initial_state": [...],
/// "vehicle": {...}, ..., "fuel_comp": {"kappa_g_per_unit_soc": null}}. Intervals are
/// 2-element arrays; adp.seed is an unsigned integer.
nlohmann::json ConfigToJson(const ProblemConfig& config);

}  // namespace powerflex::io
