// `powerflex solve` with the safeguards of configs/powerflex.toml (adp.rollout_fuel_comp,
// adp.fortify_with_fixed_demand): the flexible-demand solve's base is the fixed-demand solve of
// the same config and seed, bit for bit, and the flexible run never scores worse than it.

#include <gtest/gtest.h>

#include <string>

#include "powerflex/app/solve.h"
#include "powerflex/io/config_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

app::SolveOutput SolveAdp(const ProblemConfig& config, Mode mode) {
  app::SolveInputs in;
  in.config = config;
  in.cycle = test::UddsWindow(190, 206);
  in.engine = test::PriusEngine();
  in.mode = mode;
  in.method = app::Method::kAdp;
  in.threads = 2;
  return app::Solve(in);
}

// Fuel_comp + psi, the score the runs are compared by.
double Score(const nlohmann::json& s) {
  return s.at("fuel_comp_g").get<double>() + s.at("terminal_penalty_g").get<double>();
}

TEST(SolveFortifyTest, FlexibleNeverScoresWorseThanTheFixedSolve) {
  ProblemConfig cfg =
      io::LoadConfigToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/test_small.toml");
  cfg.adp.rollout_candidates = 4;
  cfg.adp.rollout_fuel_comp = true;
  cfg.adp.fortify_with_fixed_demand = true;
  cfg.fuel_comp.kappa_g_per_unit_soc = 250.0;  // no fit: the test is about the controller
  for (std::uint64_t seed : {1u, 2u}) {
    cfg.adp.seed = seed;
    const app::SolveOutput fixed = SolveAdp(cfg, Mode::kFixed);
    const app::SolveOutput flexible = SolveAdp(cfg, Mode::kFlexible);
    ASSERT_TRUE(fixed.summary.at("feasible").get<bool>());
    ASSERT_TRUE(flexible.summary.at("feasible").get<bool>());
    EXPECT_FALSE(fixed.summary.contains("fortify")) << "fixed demand has no fixed-demand base";
    const nlohmann::json& f = flexible.summary.at("fortify");
    // The base is the fixed-demand solve itself: same models, same run.
    EXPECT_EQ(f.at("base_model_digest"), fixed.summary.at("model_digest")) << seed;
    EXPECT_EQ(f.at("base_fuel_g").get<double>(), fixed.summary.at("fuel_g").get<double>());
    EXPECT_EQ(f.at("base_terminal_soc").get<double>(),
              fixed.summary.at("terminal_soc").get<double>());
    EXPECT_TRUE(f.at("base_feasible").get<bool>()) << f.dump();
    EXPECT_LE(Score(flexible.summary), Score(fixed.summary) + 1e-9) << "seed " << seed;
  }
}

}  // namespace
}  // namespace powerflex
