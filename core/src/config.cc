#include "powerflex/core/config.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <string>

namespace powerflex {
namespace internal {
namespace {

// Shortest decimal text that reads back as the same double ("-1", "0.67", "1e-06").
std::string FormatValue(double x) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), x);
  return std::string(buf, result.ptr);
}

std::string FormatInterval(const Interval& in) {
  return "[" + FormatValue(in.lo) + ", " + FormatValue(in.hi) + "]";
}

// Writes "<key> = <value>: <constraint>" to *error (when non-null) and returns false.
bool Fail(std::string* error, const std::string& key, const std::string& value,
          const std::string& constraint) {
  if (error != nullptr) *error = key + " = " + value + ": " + constraint;
  return false;
}

// x in (0, inf).
bool CheckPositive(double x, const std::string& key, std::string* error) {
  if (!std::isfinite(x)) return Fail(error, key, FormatValue(x), "must be finite");
  if (!(x > 0.0)) return Fail(error, key, FormatValue(x), "must be > 0");
  return true;
}

// x in [0, inf).
bool CheckNonNegative(double x, const std::string& key, std::string* error) {
  if (!std::isfinite(x)) return Fail(error, key, FormatValue(x), "must be finite");
  if (!(x >= 0.0)) return Fail(error, key, FormatValue(x), "must be >= 0");
  return true;
}

// x in the range [lo, hi] with either end open; the message spells the range.
bool CheckRange(double x, double lo, bool lo_open, double hi, bool hi_open, const std::string& key,
                std::string* error) {
  const bool above = lo_open ? x > lo : x >= lo;
  const bool below = hi_open ? x < hi : x <= hi;
  if (std::isfinite(x) && above && below) return true;
  return Fail(error, key, FormatValue(x),
              std::string("must be in ") + (lo_open ? "(" : "[") + FormatValue(lo) + ", " +
                  FormatValue(hi) + (hi_open ? ")" : "]"));
}

bool CheckIntRange(long long x, long long lo, long long hi, const std::string& key,
                   std::string* error) {
  if (x >= lo && x <= hi) return true;
  return Fail(error, key, std::to_string(x),
              "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
}

// Both ends finite and lo < hi.
bool CheckInterval(const Interval& in, const std::string& key, std::string* error) {
  if (!std::isfinite(in.lo) || !std::isfinite(in.hi)) {
    return Fail(error, key, FormatInterval(in), "both ends must be finite");
  }
  if (!(in.lo < in.hi)) return Fail(error, key, FormatInterval(in), "must have lo < hi");
  return true;
}

// inner is a subset of outer (closed intervals).
bool CheckInside(const Interval& inner, const std::string& inner_key, const Interval& outer,
                 const std::string& outer_key, std::string* error) {
  if (inner.lo >= outer.lo && inner.hi <= outer.hi) return true;
  return Fail(error, inner_key, FormatInterval(inner),
              "must lie inside " + outer_key + " " + FormatInterval(outer));
}

}  // namespace
}  // namespace internal

bool VehicleParams::IsValid(std::string* error) const {
  using internal::CheckNonNegative;
  using internal::CheckPositive;
  using internal::CheckRange;
  return CheckPositive(mass_kg, "vehicle.mass_kg", error) &&
         CheckPositive(wheel_radius_m, "vehicle.wheel_radius_m", error) &&
         CheckPositive(ring_radius_m, "vehicle.ring_radius_m", error) &&
         CheckPositive(sun_radius_m, "vehicle.sun_radius_m", error) &&
         CheckRange(rolling_coeff, 0.0, false, 1.0, true, "vehicle.rolling_coeff", error) &&
         CheckNonNegative(air_density_kg_m3, "vehicle.air_density_kg_m3", error) &&
         CheckNonNegative(drag_coeff, "vehicle.drag_coeff", error) &&
         CheckNonNegative(frontal_area_m2, "vehicle.frontal_area_m2", error) &&
         CheckPositive(final_drive_ratio, "vehicle.final_drive_ratio", error) &&
         CheckRange(generator_eff, 0.0, true, 1.0, false, "vehicle.generator_eff", error) &&
         CheckRange(motor_eff, 0.0, true, 1.0, false, "vehicle.motor_eff", error) &&
         CheckPositive(battery_voltage_V, "vehicle.battery_voltage_V", error) &&
         CheckPositive(battery_capacity_As, "vehicle.battery_capacity_As", error) &&
         CheckPositive(battery_resistance_ohm, "vehicle.battery_resistance_ohm", error) &&
         CheckPositive(gravity_m_s2, "vehicle.gravity_m_s2", error);
}

bool ProblemBounds::IsValid(std::string* error) const {
  using internal::CheckInside;
  using internal::CheckInterval;
  using internal::Fail;
  using internal::FormatInterval;
  // Every interval well formed first, so the nesting checks below compare real intervals.
  if (!CheckInterval(dx_m, "bounds.dx_m", error) ||
      !CheckInterval(dv_mps, "bounds.dv_mps", error) || !CheckInterval(soc, "bounds.soc", error) ||
      !CheckInterval(dT_Nm, "bounds.dT_Nm", error) ||
      !CheckInterval(w_e_rad_s, "bounds.w_e_rad_s", error) ||
      !CheckInterval(terminal_dx_m, "bounds.terminal_dx_m", error) ||
      !CheckInterval(terminal_dv_mps, "bounds.terminal_dv_mps", error) ||
      !CheckInterval(terminal_soc, "bounds.terminal_soc", error) ||
      !CheckInterval(zero_cost_dx_m, "bounds.zero_cost_dx_m", error) ||
      !CheckInterval(zero_cost_dv_mps, "bounds.zero_cost_dv_mps", error) ||
      !CheckInterval(zero_cost_soc, "bounds.zero_cost_soc", error)) {
    return false;
  }
  if (soc.lo < 0.0 || soc.hi > 1.0) {
    return Fail(error, "bounds.soc", FormatInterval(soc), "must lie inside [0, 1]");
  }
  if (w_e_rad_s.lo != 0.0) {
    return Fail(error, "bounds.w_e_rad_s", FormatInterval(w_e_rad_s), "lo must be 0 (engine off)");
  }
  // dT_d = 0 is the planned torque (and the whole input of the fixed-demand baseline).
  if (!dT_Nm.Contains(0.0)) {
    return Fail(error, "bounds.dT_Nm", FormatInterval(dT_Nm), "must contain 0 (no deviation)");
  }
  return CheckInside(terminal_dx_m, "bounds.terminal_dx_m", dx_m, "bounds.dx_m", error) &&
         CheckInside(terminal_dv_mps, "bounds.terminal_dv_mps", dv_mps, "bounds.dv_mps", error) &&
         CheckInside(terminal_soc, "bounds.terminal_soc", soc, "bounds.soc", error) &&
         CheckInside(zero_cost_dx_m, "bounds.zero_cost_dx_m", terminal_dx_m, "bounds.terminal_dx_m",
                     error) &&
         CheckInside(zero_cost_dv_mps, "bounds.zero_cost_dv_mps", terminal_dv_mps,
                     "bounds.terminal_dv_mps", error) &&
         CheckInside(zero_cost_soc, "bounds.zero_cost_soc", terminal_soc, "bounds.terminal_soc",
                     error) &&
         internal::CheckPositive(penalty_ceiling_g, "bounds.penalty_ceiling_g", error);
}

bool InputGridOptions::IsValid(std::string* error) const {
  // The upper limits (the input box widths) are checked by ProblemConfig::IsValid.
  return internal::CheckPositive(w_e_step_rad_s, "input_grid.w_e_step_rad_s", error) &&
         internal::CheckPositive(dT_step_Nm, "input_grid.dT_step_Nm", error);
}

bool EngineOptions::IsValid(std::string* error) const {
  if (torque_scale == 0.0) return true;
  if (std::isfinite(torque_scale) && torque_scale >= 0.5 && torque_scale <= 3.0) return true;
  return internal::Fail(error, "engine.torque_scale", internal::FormatValue(torque_scale),
                        "must be 0 (automatic) or in [0.5, 3]");
}

bool ReachOptions::IsValid(std::string* error) const {
  using internal::CheckRange;
  return CheckRange(cell_dx_m, 0.0, true, 1.0, false, "reach.cell_dx_m", error) &&
         CheckRange(cell_dv_mps, 0.0, true, 1.0, false, "reach.cell_dv_mps", error);
}

bool DpOptions::IsValid(std::string* error) const {
  using internal::CheckRange;
  return CheckRange(soc_step, 0.0, true, 0.05, false, "dp.soc_step", error) &&
         CheckRange(fixed_soc_step, 0.0, true, 0.05, false, "dp.fixed_soc_step", error) &&
         internal::CheckIntRange(rollout_candidates, 0, 4096, "dp.rollout_candidates", error) &&
         CheckRange(dx_step_m, 0.0, true, 2.0, false, "dp.dx_step_m", error) &&
         CheckRange(dv_step_mps, 0.0, true, 2.0, false, "dp.dv_step_mps", error);
}

namespace {
// The stored network of an ensemble has K times each width: it must fit the width limit.
bool CheckEnsembleWidth(const AdpOptions& adp, const std::string& layers, std::string* error) {
  for (const int width : adp.hidden_layers) {
    if (static_cast<long long>(width) * adp.ensemble_size > 256) {
      return internal::Fail(error, "adp.ensemble_size", std::to_string(adp.ensemble_size),
                            "times each width of adp.hidden_layers = " + layers +
                                " must be at most 256");
    }
  }
  return true;
}
}  // namespace

bool AdpOptions::IsValid(std::string* error) const {
  using internal::CheckIntRange;
  using internal::CheckPositive;
  using internal::CheckRange;
  if (!CheckIntRange(samples_per_step, 10, 1000000, "adp.samples_per_step", error)) return false;
  std::string layers = "[";
  for (std::size_t i = 0; i < hidden_layers.size(); ++i) {
    layers += (i == 0 ? "" : ", ") + std::to_string(hidden_layers[i]);
  }
  layers += "]";
  if (hidden_layers.empty() || hidden_layers.size() > 4) {
    return internal::Fail(error, "adp.hidden_layers", layers, "must have 1 to 4 layers");
  }
  for (const int width : hidden_layers) {
    if (width < 1 || width > 256) {
      return internal::Fail(error, "adp.hidden_layers", layers, "each width must be in [1, 256]");
    }
  }
  return CheckIntRange(max_iterations, 1, 100000, "adp.max_iterations", error) &&
         CheckRange(param_change_tol, 0.0, true, 1.0, true, "adp.param_change_tol", error) &&
         CheckRange(stall_rmse_tol_g, 0.0, false, 1000.0, false, "adp.stall_rmse_tol_g", error) &&
         CheckIntRange(stall_window, 1, 100000, "adp.stall_window", error) &&
         CheckRange(holdout_fraction, 0.0, false, 0.5, false, "adp.holdout_fraction", error) &&
         CheckRange(target_log_scale_g, 0.0, false, 1000.0, false, "adp.target_log_scale_g",
                    error) &&
         CheckIntRange(rollout_candidates, 0, 4096, "adp.rollout_candidates", error) &&
         CheckIntRange(focus_passes, 0, 8, "adp.focus_passes", error) &&
         CheckRange(focus_fraction, 0.0, false, 1.0, false, "adp.focus_fraction", error) &&
         CheckPositive(focus_half_width_dx_m, "adp.focus_half_width_dx_m", error) &&
         CheckPositive(focus_half_width_dv_mps, "adp.focus_half_width_dv_mps", error) &&
         CheckPositive(focus_half_width_soc, "adp.focus_half_width_soc", error) &&
         CheckIntRange(ensemble_size, 1, 16, "adp.ensemble_size", error) &&
         CheckIntRange(exact_tail_steps, 0, 100000, "adp.exact_tail_steps", error) &&
         CheckEnsembleWidth(*this, layers, error);
}

std::vector<int> EnsembleHiddenLayers(const AdpOptions& adp) {
  std::vector<int> widths = adp.hidden_layers;
  for (int& w : widths) w *= adp.ensemble_size;
  return widths;
}

bool FuelCompOptions::IsValid(std::string* error) const {
  if (!kappa_g_per_unit_soc.has_value()) return true;
  // Stored charge is worth fuel: a negative kappa would reward draining the battery.
  return internal::CheckNonNegative(*kappa_g_per_unit_soc, "fuel_comp.kappa_g_per_unit_soc", error);
}

bool ProblemConfig::IsValid(std::string* error) const {
  using internal::Fail;
  using internal::FormatInterval;
  using internal::FormatValue;
  if (!internal::CheckRange(time_step_s, 0.0, true, 10.0, false, "time_step_s", error) ||
      !vehicle.IsValid(error) || !bounds.IsValid(error) || !input_grid.IsValid(error) ||
      !engine.IsValid(error) || !reach.IsValid(error) || !dp.IsValid(error) ||
      !adp.IsValid(error) || !fuel_comp.IsValid(error)) {
    return false;
  }
  if (input_grid.w_e_step_rad_s > bounds.w_e_rad_s.Width()) {
    return Fail(error, "input_grid.w_e_step_rad_s", FormatValue(input_grid.w_e_step_rad_s),
                "must be <= the width of bounds.w_e_rad_s " + FormatInterval(bounds.w_e_rad_s));
  }
  if (input_grid.dT_step_Nm > bounds.dT_Nm.Width()) {
    return Fail(error, "input_grid.dT_step_Nm", FormatValue(input_grid.dT_step_Nm),
                "must be <= the width of bounds.dT_Nm " + FormatInterval(bounds.dT_Nm));
  }
  const std::string state = "[" + FormatValue(initial_state[0]) + ", " +
                            FormatValue(initial_state[1]) + ", " + FormatValue(initial_state[2]) +
                            "]";
  const char* const names[3] = {"dx", "dv", "soc"};
  const char* const boxes[3] = {"bounds.dx_m", "bounds.dv_mps", "bounds.soc"};
  const Interval* const box[3] = {&bounds.dx_m, &bounds.dv_mps, &bounds.soc};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(initial_state[i]) || !box[i]->Contains(initial_state[i])) {
      return Fail(error, "initial_state", state,
                  std::string(names[i]) + " " + FormatValue(initial_state[i]) +
                      " must lie inside " + boxes[i] + " " + FormatInterval(*box[i]));
    }
  }
  return true;
}

}  // namespace powerflex
