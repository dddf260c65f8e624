// ProblemConfig::IsValid and the IsValid of each part (core/src/config.cc): the message
// names the config-file key, its value and the violated constraint.

#include <gtest/gtest.h>

#include <limits>
#include <string>
#include <vector>

#include "powerflex/core/config.h"

namespace powerflex {
namespace {

// The IsValid message of `config`, or "<valid>".
std::string Error(const ProblemConfig& config) {
  std::string error;
  return config.IsValid(&error) ? "<valid>" : error;
}

TEST(ConfigValidationTest, DefaultsAreValidAndLeaveErrorUntouched) {
  std::string error = "untouched";
  EXPECT_TRUE(ProblemConfig{}.IsValid(&error));
  EXPECT_EQ(error, "untouched");
  EXPECT_TRUE(VehicleParams{}.IsValid(&error));
  EXPECT_TRUE(ProblemBounds{}.IsValid(&error));
  EXPECT_TRUE(InputGridOptions{}.IsValid(&error));
  EXPECT_TRUE(EngineOptions{}.IsValid(&error));
  EXPECT_TRUE(ReachOptions{}.IsValid(&error));
  EXPECT_TRUE(DpOptions{}.IsValid(&error));
  EXPECT_TRUE(AdpOptions{}.IsValid(&error));
  EXPECT_TRUE(FuelCompOptions{}.IsValid(&error));
  EXPECT_EQ(error, "untouched");
}

TEST(ConfigValidationTest, NullErrorPointerIsAllowed) {
  ProblemConfig c;
  c.vehicle.mass_kg = -1.0;
  EXPECT_FALSE(c.IsValid(nullptr));
}

TEST(ConfigValidationTest, PositiveField) {
  ProblemConfig c;
  c.vehicle.mass_kg = -1.0;
  EXPECT_EQ(Error(c), "vehicle.mass_kg = -1: must be > 0");
  c.vehicle.mass_kg = 0.0;
  EXPECT_EQ(Error(c), "vehicle.mass_kg = 0: must be > 0");
  c.vehicle.mass_kg = std::numeric_limits<double>::infinity();
  EXPECT_EQ(Error(c), "vehicle.mass_kg = inf: must be finite");
  c.vehicle.mass_kg = 1350.0;
  c.vehicle.battery_resistance_ohm = -0.45;
  EXPECT_EQ(Error(c), "vehicle.battery_resistance_ohm = -0.45: must be > 0");
}

TEST(ConfigValidationTest, NaNIsRejected) {
  ProblemConfig c;
  c.vehicle.gravity_m_s2 = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(Error(c), "vehicle.gravity_m_s2 = nan: must be finite");
}

TEST(ConfigValidationTest, NonNegativeField) {
  ProblemConfig c;
  c.vehicle.drag_coeff = 0.0;  // [0, inf): 0 is allowed
  EXPECT_EQ(Error(c), "<valid>");
  c.vehicle.air_density_kg_m3 = -0.5;
  EXPECT_EQ(Error(c), "vehicle.air_density_kg_m3 = -0.5: must be >= 0");
}

TEST(ConfigValidationTest, HalfOpenRanges) {
  ProblemConfig c;
  c.vehicle.rolling_coeff = 0.0;  // [0, 1)
  EXPECT_EQ(Error(c), "<valid>");
  c.vehicle.rolling_coeff = 1.0;
  EXPECT_EQ(Error(c), "vehicle.rolling_coeff = 1: must be in [0, 1)");
  c.vehicle.rolling_coeff = 0.007;
  c.vehicle.generator_eff = 1.0;  // (0, 1]
  EXPECT_EQ(Error(c), "<valid>");
  c.vehicle.generator_eff = 0.0;
  EXPECT_EQ(Error(c), "vehicle.generator_eff = 0: must be in (0, 1]");
  c.vehicle.generator_eff = 0.9;
  c.vehicle.motor_eff = 1.2;
  EXPECT_EQ(Error(c), "vehicle.motor_eff = 1.2: must be in (0, 1]");
}

TEST(ConfigValidationTest, TimeStep) {
  ProblemConfig c;
  c.time_step_s = 10.0;
  EXPECT_EQ(Error(c), "<valid>");
  c.time_step_s = 0.0;
  EXPECT_EQ(Error(c), "time_step_s = 0: must be in (0, 10]");
  c.time_step_s = 10.5;
  EXPECT_EQ(Error(c), "time_step_s = 10.5: must be in (0, 10]");
}

TEST(ConfigValidationTest, IntervalOrderAndFiniteness) {
  ProblemConfig c;
  c.bounds.dv_mps = {1.0, -1.0};
  EXPECT_EQ(Error(c), "bounds.dv_mps = [1, -1]: must have lo < hi");
  c.bounds.dv_mps = {1.0, 1.0};
  EXPECT_EQ(Error(c), "bounds.dv_mps = [1, 1]: must have lo < hi");
  c.bounds.dv_mps = {-std::numeric_limits<double>::infinity(), 2.5};
  EXPECT_EQ(Error(c), "bounds.dv_mps = [-inf, 2.5]: both ends must be finite");
}

TEST(ConfigValidationTest, SocBoxInsideUnitInterval) {
  ProblemConfig c;
  c.bounds.soc = {0.5, 1.2};
  EXPECT_EQ(Error(c), "bounds.soc = [0.5, 1.2]: must lie inside [0, 1]");
}

TEST(ConfigValidationTest, EngineSpeedBoxStartsAtEngineOff) {
  ProblemConfig c;
  c.bounds.w_e_rad_s = {10.0, 450.0};
  EXPECT_EQ(Error(c), "bounds.w_e_rad_s = [10, 450]: lo must be 0 (engine off)");
}

TEST(ConfigValidationTest, TorqueBoxContainsZero) {
  ProblemConfig c;
  c.bounds.dT_Nm = {10.0, 150.0};
  EXPECT_EQ(Error(c), "bounds.dT_Nm = [10, 150]: must contain 0 (no deviation)");
}

TEST(ConfigValidationTest, TerminalSetInsideStateBox) {
  ProblemConfig c;
  c.bounds.terminal_soc = {0.4, 0.67};
  EXPECT_EQ(Error(c), "bounds.terminal_soc = [0.4, 0.67]: must lie inside bounds.soc [0.5, 0.7]");
  c.bounds.terminal_soc = {0.53, 0.67};
  c.bounds.terminal_dx_m = {-2.0, 3.6};
  EXPECT_EQ(Error(c), "bounds.terminal_dx_m = [-2, 3.6]: must lie inside bounds.dx_m [-3.5, 3.5]");
  c.bounds.terminal_dx_m = c.bounds.dx_m;  // equal to the box: allowed
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, ZeroCostBoxInsideTerminalSet) {
  ProblemConfig c;
  c.bounds.zero_cost_dv_mps = {-0.5, 1.6};
  EXPECT_EQ(Error(c),
            "bounds.zero_cost_dv_mps = [-0.5, 1.6]: must lie inside bounds.terminal_dv_mps "
            "[-1.5, 1.5]");
  c.bounds.zero_cost_dv_mps = {-0.5, 0.5};
  c.bounds.zero_cost_soc = {0.52, 0.63};
  EXPECT_EQ(Error(c),
            "bounds.zero_cost_soc = [0.52, 0.63]: must lie inside bounds.terminal_soc "
            "[0.53, 0.67]");
}

TEST(ConfigValidationTest, PenaltyCeiling) {
  ProblemConfig c;
  c.bounds.penalty_ceiling_g = 0.0;
  EXPECT_EQ(Error(c), "bounds.penalty_ceiling_g = 0: must be > 0");
}

TEST(ConfigValidationTest, InputGridSteps) {
  ProblemConfig c;
  c.input_grid.dT_step_Nm = 0.0;
  EXPECT_EQ(Error(c), "input_grid.dT_step_Nm = 0: must be > 0");
  c.input_grid.dT_step_Nm = 300.0;  // the dT box width: allowed
  EXPECT_EQ(Error(c), "<valid>");
  c.input_grid.dT_step_Nm = 301.0;
  EXPECT_EQ(Error(c),
            "input_grid.dT_step_Nm = 301: must be <= the width of bounds.dT_Nm [-150, 150]");
  c.input_grid.dT_step_Nm = 10.0;
  c.input_grid.w_e_step_rad_s = 500.0;
  EXPECT_EQ(Error(c),
            "input_grid.w_e_step_rad_s = 500: must be <= the width of bounds.w_e_rad_s "
            "[0, 450]");
}

TEST(ConfigValidationTest, TorqueScaleZeroOrRange) {
  ProblemConfig c;
  for (double ok : {0.0, 0.5, 1.1, 3.0}) {
    c.engine.torque_scale = ok;
    EXPECT_EQ(Error(c), "<valid>") << ok;
  }
  c.engine.torque_scale = 0.3;
  EXPECT_EQ(Error(c), "engine.torque_scale = 0.3: must be 0 (automatic) or in [0.5, 3]");
  c.engine.torque_scale = -1.0;
  EXPECT_EQ(Error(c), "engine.torque_scale = -1: must be 0 (automatic) or in [0.5, 3]");
}

TEST(ConfigValidationTest, ReachAndDpSteps) {
  ProblemConfig c;
  c.reach.cell_dv_mps = 1.5;
  EXPECT_EQ(Error(c), "reach.cell_dv_mps = 1.5: must be in (0, 1]");
  c.reach.cell_dv_mps = 0.05;
  c.dp.soc_step = 0.1;
  EXPECT_EQ(Error(c), "dp.soc_step = 0.1: must be in (0, 0.05]");
  c.dp.soc_step = 0.05;
  EXPECT_EQ(Error(c), "<valid>");
  c.dp.dx_step_m = -0.25;
  EXPECT_EQ(Error(c), "dp.dx_step_m = -0.25: must be in (0, 2]");
}

TEST(ConfigValidationTest, AdpIntegers) {
  ProblemConfig c;
  c.adp.samples_per_step = 5;
  EXPECT_EQ(Error(c), "adp.samples_per_step = 5: must be in [10, 1000000]");
  c.adp.samples_per_step = 10;
  EXPECT_EQ(Error(c), "<valid>");
  c.adp.max_iterations = 0;
  EXPECT_EQ(Error(c), "adp.max_iterations = 0: must be in [1, 100000]");
}

TEST(ConfigValidationTest, AdpHiddenLayers) {
  ProblemConfig c;
  c.adp.hidden_layers = {};
  EXPECT_EQ(Error(c), "adp.hidden_layers = []: must have 1 to 4 layers");
  c.adp.hidden_layers = {4, 4, 4, 4, 4};
  EXPECT_EQ(Error(c), "adp.hidden_layers = [4, 4, 4, 4, 4]: must have 1 to 4 layers");
  c.adp.hidden_layers = {8, 0};
  EXPECT_EQ(Error(c), "adp.hidden_layers = [8, 0]: each width must be in [1, 256]");
  c.adp.hidden_layers = {257};
  EXPECT_EQ(Error(c), "adp.hidden_layers = [257]: each width must be in [1, 256]");
  c.adp.hidden_layers = {1, 256, 3, 4};
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, AdpFractions) {
  ProblemConfig c;
  c.adp.param_change_tol = 1.0;
  EXPECT_EQ(Error(c), "adp.param_change_tol = 1: must be in (0, 1)");
  c.adp.param_change_tol = 1e-6;
  c.adp.stall_rmse_tol_g = -1e-3;
  EXPECT_EQ(Error(c), "adp.stall_rmse_tol_g = -0.001: must be in [0, 1000]");
  c.adp.stall_rmse_tol_g = 2000.0;
  EXPECT_EQ(Error(c), "adp.stall_rmse_tol_g = 2000: must be in [0, 1000]");
  c.adp.stall_rmse_tol_g = 1e-3;
  c.adp.stall_window = 0;
  EXPECT_EQ(Error(c), "adp.stall_window = 0: must be in [1, 100000]");
  c.adp.stall_window = 10;
  c.adp.holdout_fraction = 0.6;
  EXPECT_EQ(Error(c), "adp.holdout_fraction = 0.6: must be in [0, 0.5]");
  c.adp.holdout_fraction = 0.0;
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, AdpFocus) {
  ProblemConfig c;
  c.adp.focus_passes = 9;
  EXPECT_EQ(Error(c), "adp.focus_passes = 9: must be in [0, 8]");
  c.adp.focus_passes = -1;
  EXPECT_EQ(Error(c), "adp.focus_passes = -1: must be in [0, 8]");
  c.adp.focus_passes = 2;
  c.adp.focus_fraction = 1.5;
  EXPECT_EQ(Error(c), "adp.focus_fraction = 1.5: must be in [0, 1]");
  c.adp.focus_fraction = 1.0;
  c.adp.focus_half_width_soc = 0.0;
  EXPECT_EQ(Error(c), "adp.focus_half_width_soc = 0: must be > 0");
  c.adp.focus_half_width_soc = 0.01;
  c.adp.focus_half_width_dv_mps = -0.5;
  EXPECT_EQ(Error(c), "adp.focus_half_width_dv_mps = -0.5: must be > 0");
  c.adp.focus_half_width_dv_mps = 0.5;
  c.adp.focus_half_width_dx_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(Error(c).find("adp.focus_half_width_dx_m"), std::string::npos) << Error(c);
  c.adp.focus_half_width_dx_m = 1.0;
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, AdpExactTail) {
  ProblemConfig c;
  c.adp.exact_tail_steps = -1;
  EXPECT_EQ(Error(c), "adp.exact_tail_steps = -1: must be in [0, 100000]");
  c.adp.exact_tail_steps = 100001;
  EXPECT_EQ(Error(c), "adp.exact_tail_steps = 100001: must be in [0, 100000]");
  c.adp.exact_tail_steps = 100000;  // longer than any horizon: every step exact
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, AdpEnsemble) {
  ProblemConfig c;
  c.adp.ensemble_size = 0;
  EXPECT_EQ(Error(c), "adp.ensemble_size = 0: must be in [1, 16]");
  c.adp.ensemble_size = 17;
  EXPECT_EQ(Error(c), "adp.ensemble_size = 17: must be in [1, 16]");
  c.adp.ensemble_size = 16;
  c.adp.hidden_layers = {8, 17};
  EXPECT_EQ(Error(c),
            "adp.ensemble_size = 16: times each width of adp.hidden_layers = [8, 17] must be at "
            "most 256");
  c.adp.hidden_layers = {8, 16};
  EXPECT_EQ(Error(c), "<valid>");
  EXPECT_EQ(EnsembleHiddenLayers(c.adp), (std::vector<int>{128, 256}));
}

TEST(ConfigValidationTest, Kappa) {
  ProblemConfig c;
  c.fuel_comp.kappa_g_per_unit_soc = 250.0;
  EXPECT_EQ(Error(c), "<valid>");
  c.fuel_comp.kappa_g_per_unit_soc = -1.0;
  EXPECT_EQ(Error(c), "fuel_comp.kappa_g_per_unit_soc = -1: must be >= 0");
}

TEST(ConfigValidationTest, InitialStateInsideStateBox) {
  ProblemConfig c;
  c.initial_state = {0.0, 0.0, 0.8};
  EXPECT_EQ(Error(c), "initial_state = [0, 0, 0.8]: soc 0.8 must lie inside bounds.soc [0.5, 0.7]");
  c.initial_state = {-4.0, 0.0, 0.6};
  EXPECT_EQ(Error(c),
            "initial_state = [-4, 0, 0.6]: dx -4 must lie inside bounds.dx_m [-3.5, 3.5]");
  c.initial_state = {0.0, 2.5, 0.6};  // on the boundary: inside
  EXPECT_EQ(Error(c), "<valid>");
}

TEST(ConfigValidationTest, PartsReportTheirOwnKeys) {
  AdpOptions adp;
  adp.samples_per_step = 2000000;
  std::string error;
  EXPECT_FALSE(adp.IsValid(&error));
  EXPECT_EQ(error, "adp.samples_per_step = 2000000: must be in [10, 1000000]");
  ReachOptions reach;
  reach.cell_dx_m = 0.0;
  EXPECT_FALSE(reach.IsValid(&error));
  EXPECT_EQ(error, "reach.cell_dx_m = 0: must be in (0, 1]");
}

}  // namespace
}  // namespace powerflex
