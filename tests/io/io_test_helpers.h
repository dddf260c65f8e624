#pragma once
// Helpers shared by the tests of powerflex::io: writing scratch files and comparing configs
// field by field (independently of the io code under test).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <string>

#include "powerflex/core/config.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::test {

/// Writes `content` byte for byte to `dir`/`name` and returns the path.
inline std::string WriteFile(const std::string& dir, const std::string& name,
                             const std::string& content) {
  const std::string path = dir + "/" + name;
  std::ofstream out(path, std::ios::binary);
  out << content;
  out.close();
  EXPECT_TRUE(out.good()) << "cannot write " << path;
  return path;
}

/// Runs `load`, expects a powerflex::io::LoadError and returns its message ("" if none).
inline std::string LoadErrorMessage(const std::function<void()>& load) {
  try {
    load();
  } catch (const io::LoadError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected LoadError, got another exception: " << e.what();
    return "";
  }
  ADD_FAILURE() << "expected LoadError, nothing was thrown";
  return "";
}

inline void ExpectSameInterval(const Interval& a, const Interval& b, const char* name) {
  EXPECT_EQ(a.lo, b.lo) << name << ".lo";
  EXPECT_EQ(a.hi, b.hi) << name << ".hi";
}

/// Every field of ProblemConfig compared exactly (doubles with ==).
inline void ExpectSameConfig(const ProblemConfig& a, const ProblemConfig& b) {
#define PF_EXPECT_FIELD(f) EXPECT_EQ(a.f, b.f) << #f
#define PF_EXPECT_INTERVAL(f) ExpectSameInterval(a.f, b.f, #f)
  PF_EXPECT_FIELD(time_step_s);
  PF_EXPECT_FIELD(initial_state[0]);
  PF_EXPECT_FIELD(initial_state[1]);
  PF_EXPECT_FIELD(initial_state[2]);
  PF_EXPECT_FIELD(vehicle.mass_kg);
  PF_EXPECT_FIELD(vehicle.wheel_radius_m);
  PF_EXPECT_FIELD(vehicle.ring_radius_m);
  PF_EXPECT_FIELD(vehicle.sun_radius_m);
  PF_EXPECT_FIELD(vehicle.rolling_coeff);
  PF_EXPECT_FIELD(vehicle.air_density_kg_m3);
  PF_EXPECT_FIELD(vehicle.drag_coeff);
  PF_EXPECT_FIELD(vehicle.frontal_area_m2);
  PF_EXPECT_FIELD(vehicle.final_drive_ratio);
  PF_EXPECT_FIELD(vehicle.generator_eff);
  PF_EXPECT_FIELD(vehicle.motor_eff);
  PF_EXPECT_FIELD(vehicle.battery_voltage_V);
  PF_EXPECT_FIELD(vehicle.battery_capacity_As);
  PF_EXPECT_FIELD(vehicle.battery_resistance_ohm);
  PF_EXPECT_FIELD(vehicle.gravity_m_s2);
  PF_EXPECT_INTERVAL(bounds.dx_m);
  PF_EXPECT_INTERVAL(bounds.dv_mps);
  PF_EXPECT_INTERVAL(bounds.soc);
  PF_EXPECT_INTERVAL(bounds.dT_Nm);
  PF_EXPECT_INTERVAL(bounds.w_e_rad_s);
  PF_EXPECT_INTERVAL(bounds.terminal_dx_m);
  PF_EXPECT_INTERVAL(bounds.terminal_dv_mps);
  PF_EXPECT_INTERVAL(bounds.terminal_soc);
  PF_EXPECT_INTERVAL(bounds.zero_cost_dx_m);
  PF_EXPECT_INTERVAL(bounds.zero_cost_dv_mps);
  PF_EXPECT_INTERVAL(bounds.zero_cost_soc);
  PF_EXPECT_FIELD(bounds.penalty_ceiling_g);
  PF_EXPECT_FIELD(bounds.forbid_reverse);
  PF_EXPECT_FIELD(input_grid.w_e_step_rad_s);
  PF_EXPECT_FIELD(input_grid.dT_step_Nm);
  PF_EXPECT_FIELD(engine.torque_scale);
  PF_EXPECT_FIELD(reach.cell_dx_m);
  PF_EXPECT_FIELD(reach.cell_dv_mps);
  PF_EXPECT_FIELD(dp.soc_step);
  PF_EXPECT_FIELD(dp.fixed_soc_step);
  PF_EXPECT_FIELD(dp.rollout_candidates);
  PF_EXPECT_FIELD(dp.dx_step_m);
  PF_EXPECT_FIELD(dp.dv_step_mps);
  PF_EXPECT_FIELD(adp.samples_per_step);
  PF_EXPECT_FIELD(adp.hidden_layers);
  PF_EXPECT_FIELD(adp.max_iterations);
  PF_EXPECT_FIELD(adp.param_change_tol);
  PF_EXPECT_FIELD(adp.stall_rmse_tol_g);
  PF_EXPECT_FIELD(adp.stall_window);
  PF_EXPECT_FIELD(adp.warm_start);
  PF_EXPECT_FIELD(adp.holdout_fraction);
  PF_EXPECT_FIELD(adp.refine_w_e);
  PF_EXPECT_FIELD(adp.clamp_nonnegative);
  PF_EXPECT_FIELD(adp.target_log_scale_g);
  PF_EXPECT_FIELD(adp.seed);
  PF_EXPECT_FIELD(adp.rollout_candidates);
  PF_EXPECT_FIELD(adp.fortify_with_fixed_demand);
  PF_EXPECT_FIELD(adp.focus_passes);
  PF_EXPECT_FIELD(adp.focus_fraction);
  PF_EXPECT_FIELD(adp.focus_half_width_dx_m);
  PF_EXPECT_FIELD(adp.focus_half_width_dv_mps);
  PF_EXPECT_FIELD(adp.focus_half_width_soc);
  PF_EXPECT_FIELD(adp.ensemble_size);
  PF_EXPECT_FIELD(adp.exact_tail_steps);
  PF_EXPECT_FIELD(adp.fit_kernel);
  PF_EXPECT_FIELD(fuel_comp.kappa_g_per_unit_soc);
  PF_EXPECT_FIELD(fuel_comp.in_objective);
#undef PF_EXPECT_FIELD
#undef PF_EXPECT_INTERVAL
}

}  // namespace powerflex::test
