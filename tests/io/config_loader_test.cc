// ParseConfigToml / LoadConfigToml strictness, defaults, the shipped configs, and the TOML and
// JSON writers.

#include "powerflex/io/config_loader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <string>

#include "io_test_helpers.h"
#include "powerflex/io/errors.h"
#include "test_util.h"

namespace powerflex::io {
namespace {

using ::powerflex::test::ExpectSameConfig;
using ::powerflex::test::LoadErrorMessage;
using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr char kSource[] = "test.toml";

std::string ParseError(const std::string& text) {
  return LoadErrorMessage([&] { ParseConfigToml(text, kSource); });
}

std::string ConfigPath(const std::string& name) {
  return std::string(POWERFLEX_SOURCE_DIR) + "/configs/" + name;
}

TEST(ConfigLoaderTest, EmptyTextGivesDefaults) {
  ExpectSameConfig(ParseConfigToml("", kSource), ProblemConfig{});
}

TEST(ConfigLoaderTest, MissingKeysKeepDefaults) {
  const ProblemConfig c = ParseConfigToml(
      "time_step_s = 0.5\n[vehicle]\nmass_kg = 1400.5\n[adp]\nhidden_layers = [12]\n", kSource);
  ProblemConfig expected;
  expected.time_step_s = 0.5;
  expected.vehicle.mass_kg = 1400.5;
  expected.adp.hidden_layers = {12};
  ExpectSameConfig(c, expected);
}

TEST(ConfigLoaderTest, EveryKindOfValue) {
  const ProblemConfig c = ParseConfigToml(
      "initial_state = [0.5, -1, 0.61]\n"
      "[bounds]\nsoc = [0.45, 0.75]\nforbid_reverse = false\n"
      "[adp]\nsamples_per_step = 123\nseed = 42\nwarm_start = false\n"
      "[fuel_comp]\nkappa_g_per_unit_soc = 310.5\n",
      kSource);
  EXPECT_EQ(c.initial_state[0], 0.5);
  EXPECT_EQ(c.initial_state[1], -1.0);
  EXPECT_EQ(c.initial_state[2], 0.61);
  EXPECT_EQ(c.bounds.soc.lo, 0.45);
  EXPECT_EQ(c.bounds.soc.hi, 0.75);
  EXPECT_FALSE(c.bounds.forbid_reverse);
  EXPECT_EQ(c.adp.samples_per_step, 123);
  EXPECT_EQ(c.adp.seed, 42u);
  EXPECT_FALSE(c.adp.warm_start);
  ASSERT_TRUE(c.fuel_comp.kappa_g_per_unit_soc.has_value());
  EXPECT_EQ(*c.fuel_comp.kappa_g_per_unit_soc, 310.5);
}

TEST(ConfigLoaderTest, IntegersAcceptedForDoubles) {
  const ProblemConfig c = ParseConfigToml(
      "time_step_s = 2\n[vehicle]\nmass_kg = 1400\n[bounds]\ndT_Nm = [-100, 100]\n", kSource);
  EXPECT_EQ(c.time_step_s, 2.0);
  EXPECT_EQ(c.vehicle.mass_kg, 1400.0);
  EXPECT_EQ(c.bounds.dT_Nm.lo, -100.0);
}

TEST(ConfigLoaderTest, UnknownKey) {
  const std::string msg = ParseError("[vehicle]\nmass_kg = 1400\nmas_kg = 1400\n");
  EXPECT_THAT(msg, StartsWith("test.toml:3:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'vehicle.mas_kg'"));
  EXPECT_THAT(msg, HasSubstr("mass_kg"));  // lists the known keys
}

TEST(ConfigLoaderTest, UnknownTopLevelKey) {
  const std::string msg = ParseError("\ntime_step = 1.0\n");
  EXPECT_THAT(msg, StartsWith("test.toml:2:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'time_step'"));
}

TEST(ConfigLoaderTest, UnknownSection) {
  const std::string msg = ParseError("time_step_s = 1.0\n\n[vehicel]\nmass_kg = 1400\n");
  EXPECT_THAT(msg, StartsWith("test.toml:3:"));
  EXPECT_THAT(msg, HasSubstr("unknown section [vehicel]"));
  EXPECT_THAT(msg, HasSubstr("vehicle"));  // lists the known sections
}

TEST(ConfigLoaderTest, UnknownSubsection) {
  const std::string msg = ParseError("[vehicle]\nmass_kg = 1400\n[vehicle.extra]\nx = 1\n");
  EXPECT_THAT(msg, StartsWith("test.toml:3:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'vehicle.extra'"));
}

TEST(ConfigLoaderTest, WrongTypeNumber) {
  EXPECT_EQ(ParseError("[vehicle]\nmass_kg = \"heavy\"\n"),
            "test.toml:2:11: vehicle.mass_kg: expected a number (floating-point or integer), got "
            "a string");
}

TEST(ConfigLoaderTest, WrongTypeInteger) {
  const std::string msg = ParseError("[adp]\nsamples_per_step = 10.5\n");
  EXPECT_THAT(msg, StartsWith("test.toml:2:"));
  EXPECT_THAT(msg, HasSubstr("adp.samples_per_step: expected an integer, got a floating-point"));
}

TEST(ConfigLoaderTest, WrongTypeBoolean) {
  const std::string msg = ParseError("[adp]\n\nwarm_start = 1\n");
  EXPECT_THAT(msg, StartsWith("test.toml:3:"));
  EXPECT_THAT(msg, HasSubstr("adp.warm_start: expected a boolean, got an integer"));
}

TEST(ConfigLoaderTest, WrongTypeInterval) {
  std::string msg = ParseError("[bounds]\ndx_m = [1.0, 2.0, 3.0]\n");
  EXPECT_THAT(msg, StartsWith("test.toml:2:"));
  EXPECT_THAT(msg, HasSubstr("bounds.dx_m: expected an array of 2 numbers [lo, hi], got an "
                             "array of 3"));
  msg = ParseError("[bounds]\nsoc = [0.5, \"x\"]\n");
  EXPECT_THAT(msg, StartsWith("test.toml:2:"));
  EXPECT_THAT(msg, HasSubstr("bounds.soc[1]: expected a number"));
  msg = ParseError("[bounds]\nsoc = 0.5\n");
  EXPECT_THAT(msg, HasSubstr("bounds.soc: expected an array of 2 numbers [lo, hi], got a "
                             "floating-point number"));
}

TEST(ConfigLoaderTest, WrongTypeArrays) {
  EXPECT_THAT(ParseError("initial_state = [0, 0]\n"),
              HasSubstr("initial_state: expected an array of 3 numbers [dx, dv, soc], got an "
                        "array of 2"));
  EXPECT_THAT(ParseError("[adp]\nhidden_layers = [8, 8.5]\n"),
              HasSubstr("adp.hidden_layers[1]: expected an integer, got a floating-point"));
}

TEST(ConfigLoaderTest, SectionGivenAsValue) {
  const std::string msg = ParseError("vehicle = 3\n");
  EXPECT_THAT(msg, StartsWith("test.toml:1:"));
  EXPECT_THAT(msg, HasSubstr("vehicle: expected a table (section [vehicle]), got an integer"));
}

TEST(ConfigLoaderTest, IntegerOutOfRange) {
  EXPECT_THAT(ParseError("[adp]\nmax_iterations = 5000000000\n"),
              HasSubstr("test.toml:2:18: adp.max_iterations = 5000000000: out of the range"));
}

TEST(ConfigLoaderTest, Seed) {
  EXPECT_EQ(ParseConfigToml("[adp]\nseed = \"18446744073709551615\"\n", kSource).adp.seed,
            UINT64_MAX);
  EXPECT_THAT(ParseError("[adp]\nseed = -3\n"), HasSubstr("adp.seed = -3: must be >= 0"));
  EXPECT_THAT(ParseError("[adp]\nseed = \"12a\"\n"),
              HasSubstr("adp.seed = \"12a\": expected an integer >= 0"));
  EXPECT_THAT(ParseError("[adp]\nseed = 1.5\n"), HasSubstr("adp.seed: expected an integer"));
}

TEST(ConfigLoaderTest, SyntaxError) {
  const std::string msg = ParseError("[vehicle]\nmass_kg = = 3\n");
  EXPECT_THAT(msg, StartsWith("test.toml:2:"));
  EXPECT_THAT(msg, HasSubstr("TOML syntax error"));
  EXPECT_THAT(ParseError("[vehicle]\nmass_kg = 1\nmass_kg = 2\n"), StartsWith("test.toml:3:"));
}

TEST(ConfigLoaderTest, OutOfRangeValueMessage) {
  EXPECT_EQ(ParseError("[vehicle]\nmass_kg = -1\n"),
            "test.toml: vehicle.mass_kg = -1: must be > 0");
  EXPECT_EQ(ParseError("[bounds]\nterminal_soc = [0.4, 0.67]\n"),
            "test.toml: bounds.terminal_soc = [0.4, 0.67]: must lie inside bounds.soc [0.5, 0.7]");
  EXPECT_EQ(ParseError("[bounds]\nsoc = [nan, 0.7]\n"),
            "test.toml: bounds.soc = [nan, 0.7]: both ends must be finite");
}

TEST(ConfigLoaderTest, MissingFile) {
  const std::string dir = test::MakeTempDir("powerflex-config");
  const std::string path = dir + "/none.toml";
  EXPECT_EQ(LoadErrorMessage([&] { LoadConfigToml(path); }), path + ": cannot open file");
  std::filesystem::remove_all(dir);
}

TEST(ConfigLoaderTest, LoadFileUsesPathInMessages) {
  const std::string dir = test::MakeTempDir("powerflex-config");
  const std::string path = test::WriteFile(dir, "bad.toml", "[dp]\nsoc_step = 0.5\n");
  EXPECT_EQ(LoadErrorMessage([&] { LoadConfigToml(path); }),
            path + ": dp.soc_step = 0.5: must be in (0, 0.05]");
  const std::string path2 = test::WriteFile(dir, "bad2.toml", "[dp]\nsoc_stp = 0.5\n");
  EXPECT_THAT(LoadErrorMessage([&] { LoadConfigToml(path2); }), StartsWith(path2 + ":2:"));
  std::filesystem::remove_all(dir);
}

TEST(ConfigLoaderTest, PaperTomlEqualsDefaults) {
  ExpectSameConfig(LoadConfigToml(ConfigPath("paper.toml")), ProblemConfig{});
}

// The recommended config is the paper's problem with the rollout decision, the objective, the
// safeguard, the exact tail, the early stop, the ensemble and the DP's rollout, nothing else.
TEST(ConfigLoaderTest, PowerflexTomlIsPaperWithTheSafeguards) {
  ProblemConfig expected;
  expected.adp.ensemble_size = 5;
  expected.adp.rollout_candidates = 8;
  expected.adp.exact_tail_steps = 30;
  expected.adp.stall_rmse_tol_g = 0.01;
  expected.dp.rollout_candidates = 8;
  expected.fuel_comp.in_objective = true;
  expected.adp.fortify_with_fixed_demand = true;
  ExpectSameConfig(LoadConfigToml(ConfigPath("powerflex.toml")), expected);
}

// The online controller's config: powerflex.toml without the two things the service does not
// train (the exact tail, the fixed-demand safeguard).
TEST(ConfigLoaderTest, OnlineTomlIsPowerflexForTheService) {
  ProblemConfig expected;
  expected.adp.ensemble_size = 5;
  expected.adp.rollout_candidates = 8;
  expected.adp.stall_rmse_tol_g = 0.01;
  expected.dp.rollout_candidates = 8;
  expected.fuel_comp.in_objective = true;
  ExpectSameConfig(LoadConfigToml(ConfigPath("online.toml")), expected);
}

TEST(ConfigLoaderTest, TestSmallToml) {
  ProblemConfig expected;
  expected.adp.samples_per_step = 60;
  expected.adp.hidden_layers = {6};
  expected.adp.max_iterations = 50;
  expected.reach.cell_dx_m = 0.1;
  expected.reach.cell_dv_mps = 0.1;
  expected.dp.dx_step_m = 0.5;
  expected.dp.dv_step_mps = 0.5;
  expected.dp.soc_step = 0.002;
  expected.dp.fixed_soc_step = 0.002;
  ExpectSameConfig(LoadConfigToml(ConfigPath("test_small.toml")), expected);
}

// A valid config with every field away from its default, with doubles that have no short
// decimal form.
ProblemConfig Unusual() {
  ProblemConfig c;
  c.time_step_s = 0.1 + 0.2;
  c.initial_state = {1.0 / 3.0, -0.7, 0.6000000000000001};
  c.vehicle.mass_kg = 1234.5678901234567;
  c.vehicle.wheel_radius_m = 0.29;
  c.vehicle.ring_radius_m = 0.079;
  c.vehicle.sun_radius_m = 0.031;
  c.vehicle.rolling_coeff = 0.0071;
  c.vehicle.air_density_kg_m3 = 1.2;
  c.vehicle.drag_coeff = 0.31;
  c.vehicle.frontal_area_m2 = 2.3;
  c.vehicle.final_drive_ratio = 3.93;
  c.vehicle.generator_eff = 0.91;
  c.vehicle.motor_eff = 0.92;
  c.vehicle.battery_voltage_V = 201.6;
  c.vehicle.battery_capacity_As = 21600.0;
  c.vehicle.battery_resistance_ohm = 0.753;
  c.vehicle.gravity_m_s2 = 9.80665;
  c.bounds.dx_m = {-3.25, 3.75};
  c.bounds.dv_mps = {-2.25, 2.75};
  c.bounds.soc = {0.45, 0.75};
  c.bounds.dT_Nm = {-140.0, 160.0};
  c.bounds.w_e_rad_s = {0.0, 420.0};
  c.bounds.terminal_dx_m = {-1.9, 2.1};
  c.bounds.terminal_dv_mps = {-1.4, 1.6};
  c.bounds.terminal_soc = {0.52, 0.68};
  c.bounds.zero_cost_dx_m = {-0.4, 0.6};
  c.bounds.zero_cost_dv_mps = {-0.3, 0.7};
  c.bounds.zero_cost_soc = {0.58, 0.64};
  c.bounds.penalty_ceiling_g = 1e3 / 7.0;
  c.bounds.forbid_reverse = false;
  c.input_grid.w_e_step_rad_s = 7.5;
  c.input_grid.dT_step_Nm = 12.5;
  c.engine.torque_scale = 1.1000000000000001;
  c.reach.cell_dx_m = 0.07;
  c.reach.cell_dv_mps = 0.03;
  c.dp.soc_step = 1e-4;
  c.dp.fixed_soc_step = 3e-5;
  c.dp.dx_step_m = 0.3;
  c.dp.dv_step_mps = 0.2;
  c.adp.samples_per_step = 777;
  c.adp.hidden_layers = {16, 4, 2};
  c.adp.max_iterations = 321;
  c.adp.param_change_tol = 3.3e-7;
  c.adp.stall_rmse_tol_g = 2.5e-4;
  c.adp.stall_window = 7;
  c.adp.warm_start = false;
  c.adp.holdout_fraction = 0.25;
  c.adp.refine_w_e = true;
  c.adp.fortify_with_fixed_demand = true;
  c.adp.focus_passes = 3;
  c.adp.focus_fraction = 0.625;
  c.adp.focus_half_width_dx_m = 0.75;
  c.adp.focus_half_width_dv_mps = 0.375;
  c.adp.focus_half_width_soc = 0.0125;
  c.adp.ensemble_size = 4;
  c.adp.exact_tail_steps = 7;
  c.adp.fit_kernel = false;
  c.adp.seed = 0xFEDCBA9876543210ULL;  // above 2^63 - 1: written as a string
  c.fuel_comp.kappa_g_per_unit_soc = 312.34567890123;
  c.fuel_comp.in_objective = true;
  return c;
}

TEST(ConfigLoaderTest, TomlRoundTripDefaults) {
  const ProblemConfig c;
  ExpectSameConfig(ParseConfigToml(ConfigToToml(c), "round-trip"), c);
}

TEST(ConfigLoaderTest, TomlRoundTripEveryField) {
  const ProblemConfig c = Unusual();
  std::string error;
  ASSERT_TRUE(c.IsValid(&error)) << error;
  const std::string text = ConfigToToml(c);
  ExpectSameConfig(ParseConfigToml(text, "round-trip"), c);
  // And a second pass gives the same text.
  EXPECT_EQ(ConfigToToml(ParseConfigToml(text, "round-trip")), text);
}

TEST(ConfigLoaderTest, TomlRoundTripSmallSeed) {
  ProblemConfig c;
  c.adp.seed = 9007199254740993ULL;  // 2^53 + 1: not representable as a double
  ExpectSameConfig(ParseConfigToml(ConfigToToml(c), "round-trip"), c);
}

TEST(ConfigLoaderTest, JsonLayout) {
  const ProblemConfig c;
  const nlohmann::json j = ConfigToJson(c);
  EXPECT_EQ(j.at("time_step_s"), 1.0);
  EXPECT_EQ(j.at("initial_state"), nlohmann::json::array({0.0, 0.0, 0.6}));
  EXPECT_EQ(j.at("vehicle").at("mass_kg"), 1350.0);
  EXPECT_EQ(j.at("vehicle").size(), 15u);
  EXPECT_EQ(j.at("bounds").at("terminal_soc"), nlohmann::json::array({0.53, 0.67}));
  EXPECT_EQ(j.at("bounds").at("forbid_reverse"), true);
  EXPECT_EQ(j.at("bounds").size(), 13u);
  EXPECT_EQ(j.at("input_grid").size(), 2u);
  EXPECT_EQ(j.at("engine").at("torque_scale"), 0.0);
  EXPECT_EQ(j.at("reach").size(), 2u);
  EXPECT_EQ(j.at("dp").at("soc_step"), 0.0005);
  EXPECT_EQ(j.at("adp").at("hidden_layers"), nlohmann::json::array({8, 8}));
  EXPECT_EQ(j.at("adp").at("seed"), 1u);
  EXPECT_EQ(j.at("adp").size(), 22u);
  EXPECT_EQ(j.at("adp").at("fit_kernel"), true);
  EXPECT_EQ(j.at("adp").at("focus_passes"), 0);
  EXPECT_EQ(j.at("adp").at("stall_rmse_tol_g"), 0.0);
  EXPECT_EQ(j.at("adp").at("stall_window"), 10);
  EXPECT_TRUE(j.at("fuel_comp").at("kappa_g_per_unit_soc").is_null());
  EXPECT_EQ(j.at("fuel_comp").at("in_objective"), false);
  EXPECT_EQ(j.at("fuel_comp").size(), 2u);
  EXPECT_EQ(j.size(), 10u);  // 2 top-level keys + 8 sections
  ProblemConfig k;
  k.fuel_comp.kappa_g_per_unit_soc = 250.0;
  EXPECT_EQ(ConfigToJson(k).at("fuel_comp").at("kappa_g_per_unit_soc"), 250.0);
}

}  // namespace
}  // namespace powerflex::io
