// `powerflex solve` with the settings of configs/powerflex.toml (fuel_comp.in_objective,
// adp.fortify_with_fixed_demand): the flexible-demand solve's base is the fixed-demand solve of
// the same config and seed, bit for bit, and the flexible run is never worse than it in J; kappa
// is fitted first when the config has none.

#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "powerflex/app/solve.h"
#include "powerflex/io/config_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

app::SolveInputs AdpInputs(const ProblemConfig& config, Mode mode) {
  app::SolveInputs in;
  in.config = config;
  in.cycle = test::UddsWindow(190, 206);
  in.engine = test::PriusEngine();
  in.mode = mode;
  in.method = app::Method::kAdp;
  in.threads = 2;
  return in;
}

app::SolveOutput SolveAdp(const ProblemConfig& config, Mode mode) {
  return app::Solve(AdpInputs(config, mode));
}

// J = fuel + psi; with in_objective psi holds kappa (0.67 - SoC_N), so J = Fuel_comp + the
// paper's psi + a constant.
double J(const nlohmann::json& s) {
  return s.at("fuel_g").get<double>() + s.at("terminal_penalty_g").get<double>();
}

TEST(SolveFortifyTest, FlexibleNeverScoresWorseThanTheFixedSolve) {
  ProblemConfig cfg =
      io::LoadConfigToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/test_small.toml");
  cfg.adp.rollout_candidates = 4;
  cfg.fuel_comp.in_objective = true;
  cfg.adp.fortify_with_fixed_demand = true;
  cfg.fuel_comp.kappa_g_per_unit_soc = 250.0;  // no fit: the test is about the controller
  for (std::uint64_t seed : {1u, 2u}) {
    cfg.adp.seed = seed;
    const app::SolveOutput fixed = SolveAdp(cfg, Mode::kFixed);
    // The closed loops report their progress: the base's and the rollout's, every step.
    std::map<std::string, std::vector<int>> loops;
    const app::SolveOutput flexible =
        app::Solve(AdpInputs(cfg, Mode::kFlexible), [&](const runtime::ProgressEvent& e) {
          if (e.phase == "rollout" || e.phase == "fixed_base_rollout") {
            EXPECT_EQ(e.total, 16) << e.phase;
            loops[e.phase].push_back(e.done);
          }
        });
    for (const char* phase : {"fixed_base_rollout", "rollout"}) {
      ASSERT_EQ(loops[phase].size(), 16u) << phase;
      EXPECT_EQ(loops[phase].front(), 1) << phase;
      EXPECT_EQ(loops[phase].back(), 16) << phase;
    }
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
    EXPECT_LE(J(flexible.summary), J(fixed.summary) + 1e-9) << "seed " << seed;
    // psi holds the final SoC's value: kappa (0.67 - SoC_N) when in the zero-cost band.
    const double soc = fixed.summary.at("terminal_soc").get<double>();
    if (soc >= 0.59 && soc <= 0.63) {
      EXPECT_NEAR(fixed.summary.at("terminal_penalty_g").get<double>(), 250.0 * (0.67 - soc),
                  1e-9);
    }
  }
}

// Without a kappa in the config, the solve fits it first and solves with it: the same run as
// with that kappa written into the config.
TEST(SolveFortifyTest, InObjectiveFitsKappaFirst) {
  ProblemConfig cfg =
      io::LoadConfigToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/test_small.toml");
  cfg.fuel_comp.in_objective = true;
  const app::SolveOutput fitted = SolveAdp(cfg, Mode::kFixed);
  EXPECT_EQ(fitted.summary.at("kappa_source"), "fitted");
  const double kappa = fitted.summary.at("kappa_g_per_unit_soc").get<double>();
  EXPECT_GT(kappa, 100.0);
  cfg.fuel_comp.kappa_g_per_unit_soc = kappa;
  const app::SolveOutput given = SolveAdp(cfg, Mode::kFixed);
  EXPECT_EQ(given.summary.at("kappa_source"), "config");
  EXPECT_EQ(given.summary.at("model_digest"), fitted.summary.at("model_digest"));
  EXPECT_EQ(given.summary.at("config_digest"), fitted.summary.at("config_digest"));
  EXPECT_EQ(given.summary.at("fuel_g").get<double>(), fitted.summary.at("fuel_g").get<double>());
}

// Runs of two seeds sharing an ExactTailCache give the same bits as runs that solve their own
// tails: the flexible run and its fixed-demand base each take the tail of their mode, solved
// once by the first seed; a run of another problem (another kappa) does not take it.
TEST(SolveFortifyTest, SharedExactTailsGiveTheSameRuns) {
  ProblemConfig cfg =
      io::LoadConfigToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/test_small.toml");
  cfg.adp.rollout_candidates = 2;
  cfg.adp.exact_tail_steps = 6;
  cfg.fuel_comp.in_objective = true;
  cfg.adp.fortify_with_fixed_demand = true;
  cfg.fuel_comp.kappa_g_per_unit_soc = 250.0;
  const auto tails = std::make_shared<app::ExactTailCache>();
  for (std::uint64_t seed : {1u, 2u}) {
    cfg.adp.seed = seed;
    app::SolveInputs in = AdpInputs(cfg, Mode::kFlexible);
    const app::SolveOutput own = app::Solve(in);
    in.exact_tails = tails;
    int shared_events = 0;  // the progress says a shared tail was taken, once
    const app::SolveOutput shared = app::Solve(in, [&](const runtime::ProgressEvent& e) {
      if (e.phase == "exact_tail" && e.message == "shared with an earlier run") {
        ++shared_events;
        EXPECT_EQ(e.done, e.total);
        EXPECT_EQ(e.total, cfg.adp.exact_tail_steps);
      }
    });
    EXPECT_EQ(shared_events, seed != 1u ? 1 : 0) << seed;
    EXPECT_FALSE(own.summary.contains("exact_tail_shared"));
    EXPECT_EQ(shared.summary.at("exact_tail_shared").get<bool>(), seed != 1u) << seed;
    EXPECT_EQ(shared.summary.at("fortify").at("base_exact_tail_shared").get<bool>(), seed != 1u);
    EXPECT_EQ(tails->size(), 2u) << "one tail per mode";
    EXPECT_EQ(shared.summary.at("model_digest"), own.summary.at("model_digest")) << seed;
    EXPECT_EQ(shared.summary.at("fortify").at("base_model_digest"),
              own.summary.at("fortify").at("base_model_digest"));
    EXPECT_EQ(shared.summary.at("fuel_g").get<double>(), own.summary.at("fuel_g").get<double>());
    EXPECT_EQ(shared.summary.at("terminal_soc").get<double>(),
              own.summary.at("terminal_soc").get<double>());
  }
  cfg.fuel_comp.kappa_g_per_unit_soc = 260.0;  // another problem: its own tails
  app::SolveInputs other = AdpInputs(cfg, Mode::kFlexible);
  other.exact_tails = tails;
  const app::SolveOutput o = app::Solve(other);
  EXPECT_FALSE(o.summary.at("exact_tail_shared").get<bool>());
  EXPECT_EQ(tails->size(), 4u);
}

}  // namespace
}  // namespace powerflex
