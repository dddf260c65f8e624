// Algorithm 2 by rollout (ClosedLoopOptions::rollout_candidates): the cost improvement
// property against the greedy run and the first decision against an independent brute force
// over the input grid; the fortified rollout (ClosedLoopOptions::base_inputs) against its base
// trajectory, and the fixed-demand run as a run of the flexible problem.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "powerflex/core/controller.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A deliberately poor cost-to-go (it prices SoC wrongly and knows nothing of the terminal
// set), so the greedy run is far from optimal.
using CrudeCost = test::QuadraticCost;

double J(const RolloutResult& r) { return r.feasible ? r.fuel_g + r.terminal_penalty_g : kInf; }

// Rollout's cost never exceeds the greedy run's (the greedy choice is among the candidates and
// its greedy continuation is the greedy run), for several candidate counts, both modes; with a
// crude phi it is strictly better.
TEST(RolloutTest, NeverWorseThanGreedy) {
  ProblemConfig cfg;
  cfg.initial_state = {0.0, 0.0, 0.58};  // below the zero-cost band: the terminal cost matters
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 202));
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    const CrudeCost phi(0.0, 0.0);  // greedy = least fuel now
    const State x0 = InitialState(cfg, mode);
    const RolloutResult greedy = RunClosedLoop(model, reach, mode, x0, phi);
    ASSERT_TRUE(greedy.feasible) << greedy.reason;
    // The crude greedy run pays the terminal penalty: there is room to improve.
    ASSERT_GT(greedy.terminal_penalty_g, 1.0) << ToString(mode);
    double previous = J(greedy);
    for (int candidates : {2, 8, 64}) {
      ClosedLoopOptions o;
      o.rollout_candidates = candidates;
      const RolloutResult r = RunClosedLoop(model, reach, mode, x0, phi, o);
      ASSERT_TRUE(r.feasible) << r.reason;
      EXPECT_LE(J(r), J(greedy) + 1e-9) << ToString(mode) << " L=" << candidates;
      // The fuel of a run is the plant's: the sum over its steps of the fuel each input burns.
      double fuel = 0.0;
      for (std::size_t k = 0; k + 1 < r.trajectory.size(); ++k) {
        fuel += model.Step(static_cast<int>(k), r.trajectory[k].x, r.trajectory[k].u).fuel_g;
      }
      EXPECT_NEAR(fuel, r.fuel_g, 1e-9);
      previous = J(r);
    }
    EXPECT_LT(previous, J(greedy) - 1.0) << ToString(mode) << ": 64 candidates did not improve";
  }
}

// The first decision of a rollout over every candidate equals the argmin, computed here
// independently over the input grid, of fuel(u) + the cost of the greedy policy from the next
// state; the greedy policy itself is re-implemented by brute force (fixed demand, 4 steps).
TEST(RolloutTest, FirstDecisionMatchesBruteForce) {
  ProblemConfig cfg;
  cfg.initial_state = {0.0, 0.0, 0.575};
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(195, 199));
  ASSERT_EQ(model.steps(), 4);
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  const CrudeCost phi(150.0, 0.0);  // undervalues SoC: greedy charges too little
  const int n = model.steps();
  // Greedy by brute force: argmin over w_e of fuel + (phi_{k+1} or psi at N), X' in R(k+1).
  auto greedy_cost = [&](int k0, State x) {
    double fuel = 0.0;
    for (int k = k0; k < n; ++k) {
      double best = kInf;
      StepResult pick;
      for (double w : model.engine_speed_grid()) {
        const StepResult r = model.Step(k, x, Input{w, 0.0});
        if (!r.feasible() || !reach.Contains(k + 1, r.next)) continue;
        Eigen::Matrix3Xd one(3, 1);
        one << r.next.dx_m, r.next.dv_mps, r.next.soc;
        Eigen::VectorXd v(1);
        if (k + 1 == n) {
          v(0) = TerminalPenalty(r.next, cfg.bounds, Mode::kFixed);
        } else {
          phi.Evaluate(k + 1, one, v);
        }
        if (r.fuel_g + v(0) < best) {
          best = r.fuel_g + v(0);
          pick = r;
        }
      }
      if (!std::isfinite(best)) return kInf;
      fuel += pick.fuel_g;
      x = pick.next;
    }
    return fuel + TerminalPenalty(x, cfg.bounds, Mode::kFixed);
  };
  const State x0 = InitialState(cfg, Mode::kFixed);
  double best = kInf;
  double best_w = -1.0;
  for (double w : model.engine_speed_grid()) {
    const StepResult r = model.Step(0, x0, Input{w, 0.0});
    if (!r.feasible() || !reach.Contains(1, r.next)) continue;
    const double j = r.fuel_g + greedy_cost(1, r.next);
    if (j < best) {
      best = j;
      best_w = w;
    }
  }
  ASSERT_TRUE(std::isfinite(best));
  ClosedLoopOptions o;
  o.rollout_candidates = 4096;
  const RolloutResult r = RunClosedLoop(model, reach, Mode::kFixed, x0, phi, o);
  ASSERT_TRUE(r.feasible) << r.reason;
  // The brute force's greedy run from x0 is the controller's greedy run: same cost.
  EXPECT_NEAR(J(RunClosedLoop(model, reach, Mode::kFixed, x0, phi)), greedy_cost(0, x0), 1e-9);
  // The rollout's own greedy choice may tie the brute force's argmin only if it costs the same.
  const StepResult first = model.Step(0, x0, r.trajectory[0].u);
  EXPECT_NEAR(first.fuel_g + greedy_cost(1, first.next), best, 1e-9);
  EXPECT_EQ(r.trajectory[0].u.w_e_rad_s, best_w);
}

// The candidates' greedy runs side by side (ClosedLoopOptions::threads) give the same run bit
// for bit as in turn, including the fortified rollout's; progress reports every applied step.
TEST(RolloutTest, SameRunWithAnyThreadsAndProgressPerStep) {
  ProblemConfig cfg;
  cfg.initial_state = {0.0, 0.0, 0.58};
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 202));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  const CrudeCost phi(0.0, 0.0);
  const State x0 = InitialState(cfg, mode);
  const RolloutResult base = RunClosedLoop(model, reach, mode, x0, phi);
  ASSERT_TRUE(base.feasible) << base.reason;
  for (bool fortified : {false, true}) {
    ClosedLoopOptions o;
    o.rollout_candidates = 8;
    if (fortified) o.base_inputs = AppliedInputs(base, model.steps());
    std::vector<int> done;
    o.progress = [&](int d, int total) {
      EXPECT_EQ(total, model.steps());
      done.push_back(d);
    };
    const RolloutResult one = RunClosedLoop(model, reach, mode, x0, phi, o);
    ASSERT_TRUE(one.feasible) << one.reason;
    ASSERT_EQ(done.size(), static_cast<std::size_t>(model.steps()));
    for (std::size_t i = 0; i < done.size(); ++i) EXPECT_EQ(done[i], static_cast<int>(i) + 1);
    o.progress = {};
    for (int threads : {2, 3, 0}) {
      o.threads = threads;
      const RolloutResult r = RunClosedLoop(model, reach, mode, x0, phi, o);
      ASSERT_EQ(r.trajectory.size(), one.trajectory.size());
      for (std::size_t k = 0; k + 1 < r.trajectory.size(); ++k) {
        EXPECT_EQ(r.trajectory[k].u.w_e_rad_s, one.trajectory[k].u.w_e_rad_s) << k;
        EXPECT_EQ(r.trajectory[k].u.dT_Nm, one.trajectory[k].u.dT_Nm) << k;
      }
      EXPECT_EQ(r.fuel_g, one.fuel_g) << threads << " threads, fortified " << fortified;
      EXPECT_EQ(r.terminal.soc, one.terminal.soc);
      EXPECT_EQ(r.fortify.steps_kept, one.fortify.steps_kept);
    }
  }
  ClosedLoopOptions bad;
  bad.threads = -1;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_EQ(error, "threads = -1: must be in [0, 1024]");
}

TEST(RolloutTest, InvalidCandidateCountIsRejected) {
  ProblemConfig cfg;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 192));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  const CrudeCost phi(0.0, 0.0);
  ClosedLoopOptions o;
  o.rollout_candidates = -1;
  try {
    RunClosedLoop(model, reach, Mode::kFixed, InitialState(cfg, Mode::kFixed), phi, o);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "rollout_candidates = -1: must be in [0, 4096]");
  }
  cfg.adp.rollout_candidates = 5000;
  std::string error;
  EXPECT_FALSE(cfg.adp.IsValid(&error));
  EXPECT_NE(error.find("adp.rollout_candidates"), std::string::npos) << error;
}

// The fixed-demand run is a run of the flexible problem: its inputs (dT_d = 0) replayed on the
// flexible plant from the same x0 give the same states, the same fuel and the same psi, step
// by step, inside the flexible R(k).
TEST(FortifiedRolloutTest, FixedDemandRunIsAFlexibleRun) {
  ProblemConfig cfg;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 215));
  const ReachableSets fixed = ReachableSets::Compute(model, Mode::kFixed, 2);
  const ReachableSets flexible = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const CrudeCost phi(250.0, 0.0);
  const RolloutResult run =
      RunClosedLoop(model, fixed, Mode::kFixed, InitialState(cfg, Mode::kFixed), phi);
  ASSERT_TRUE(run.feasible) << run.reason;
  State x = InitialState(cfg, Mode::kFlexible);
  ASSERT_EQ(x.dx_m, 0.0);
  ASSERT_EQ(x.dv_mps, 0.0);
  for (int k = 0; k < model.steps(); ++k) {
    const StepResult s = model.Step(k, x, run.trajectory[static_cast<std::size_t>(k)].u);
    ASSERT_TRUE(s.feasible()) << k;
    EXPECT_EQ(s.next.dx_m, 0.0) << k;
    EXPECT_EQ(s.next.dv_mps, 0.0) << k;
    EXPECT_EQ(s.next.soc, run.trajectory[static_cast<std::size_t>(k) + 1].x.soc) << k;
    EXPECT_TRUE(flexible.Contains(k + 1, s.next)) << k;
    x = s.next;
  }
  EXPECT_EQ(TerminalPenalty(x, cfg.bounds, Mode::kFlexible), run.terminal_penalty_g);
  // So the fortified flexible run takes it as its base, with the same score.
  ClosedLoopOptions o;
  o.base_inputs = AppliedInputs(run, model.steps());
  const RolloutResult f = RunClosedLoop(model, flexible, Mode::kFlexible,
                                        InitialState(cfg, Mode::kFlexible), phi, o);
  EXPECT_TRUE(f.fortify.base_given);
  ASSERT_TRUE(f.fortify.base_feasible) << f.fortify.base_reason;
  EXPECT_NEAR(f.fortify.base_cost_g, J(run), 1e-9);
}

// UDDS 190-202 s from SoC 0.58, below the zero-cost band, with both modes' reachable sets;
// kappa > 0: fuel_comp.in_objective with that kappa.
struct BelowBand {
  explicit BelowBand(double kappa = 0.0) : cfg(Config(kappa)) {}
  static ProblemConfig Config(double kappa) {
    ProblemConfig c;
    c.initial_state = {0.0, 0.0, 0.58};
    if (kappa > 0.0) {
      c.fuel_comp.kappa_g_per_unit_soc = kappa;
      c.fuel_comp.in_objective = true;
    }
    return c;
  }
  ProblemConfig cfg;
  VehicleModel model{cfg, PriusEngine(), UddsWindow(190, 202)};
  ReachableSets fixed = ReachableSets::Compute(model, Mode::kFixed, 2);
  ReachableSets flexible = ReachableSets::Compute(model, Mode::kFlexible, 2);
  State x0 = InitialState(cfg, Mode::kFlexible);
};

// The fortified run is never worse than its base trajectory nor than the greedy run in J (both
// decisions: greedy, L = 0, and rollout, L = 8), with the paper's psi and with the final SoC
// valued at kappa (fuel_comp.in_objective). The base is a better controller's run (a phi that
// prices SoC) and the greedy policy a poor one (least fuel now), so the safeguard must act: it
// keeps the base on some steps and ends strictly below the greedy run.
TEST(FortifiedRolloutTest, NeverWorseThanItsBaseNorThanGreedy) {
  for (double kappa : {0.0, 180.0}) {
    const BelowBand w(kappa);
    const VehicleModel& model = w.model;
    const State x0 = w.x0;
    const CrudeCost poor(0.0, 0.0);
    const CrudeCost good(400.0, 0.0);
    const RolloutResult base = RunClosedLoop(model, w.fixed, Mode::kFixed, x0, good);
    ASSERT_TRUE(base.feasible) << base.reason;
    const RolloutResult greedy = RunClosedLoop(model, w.flexible, Mode::kFlexible, x0, poor);
    ASSERT_TRUE(greedy.feasible) << greedy.reason;
    ASSERT_LT(J(base), J(greedy) - 1.0) << "the base must be the better";
    for (int candidates : {0, 8}) {
      ClosedLoopOptions o;
      o.rollout_candidates = candidates;
      o.base_inputs = AppliedInputs(base, model.steps());
      const RolloutResult f = RunClosedLoop(model, w.flexible, Mode::kFlexible, x0, poor, o);
      const std::string what =
          "kappa " + std::to_string(kappa) + ", L = " + std::to_string(candidates);
      ASSERT_TRUE(f.feasible) << what << ": " << f.reason;
      ASSERT_TRUE(f.fortify.base_feasible) << f.fortify.base_reason;
      EXPECT_NEAR(f.fortify.base_cost_g, J(base), 1e-9) << what;
      EXPECT_LE(J(f), J(base) + 1e-9) << what;
      EXPECT_LT(J(f), J(greedy) - 1.0) << what;
      EXPECT_GT(f.fortify.steps_on_base, 0) << what;
      EXPECT_LE(f.fortify.steps_on_base, f.fortify.steps_kept) << what;
      // The rows are the plant's: each input applied burns the fuel the run reports.
      double fuel = 0.0;
      for (std::size_t k = 0; k + 1 < f.trajectory.size(); ++k) {
        fuel += model.Step(static_cast<int>(k), f.trajectory[k].x, f.trajectory[k].u).fuel_g;
      }
      EXPECT_NEAR(fuel, f.fuel_g, 1e-9) << what;
    }
  }
}

// With the greedy policy the better one, the base never takes over: the fortified greedy run is
// the greedy run, input for input.
TEST(FortifiedRolloutTest, AWorseBaseChangesNothing) {
  const BelowBand w;
  const VehicleModel& model = w.model;
  const ReachableSets& fixed = w.fixed;
  const ReachableSets& flexible = w.flexible;
  const State x0 = w.x0;
  const CrudeCost good(400.0, 100.0);  // prices SoC and steers the deviations to zero
  const RolloutResult base = RunClosedLoop(model, fixed, Mode::kFixed, x0, CrudeCost(0.0, 0.0));
  ASSERT_TRUE(base.feasible) << base.reason;
  const RolloutResult greedy = RunClosedLoop(model, flexible, Mode::kFlexible, x0, good);
  ASSERT_LT(J(greedy), J(base) - 1.0);
  ClosedLoopOptions o;
  o.base_inputs = AppliedInputs(base, model.steps());
  const RolloutResult f = RunClosedLoop(model, flexible, Mode::kFlexible, x0, good, o);
  ASSERT_EQ(f.trajectory.size(), greedy.trajectory.size());
  for (std::size_t k = 0; k + 1 < f.trajectory.size(); ++k) {
    EXPECT_EQ(f.trajectory[k].u.w_e_rad_s, greedy.trajectory[k].u.w_e_rad_s) << k;
    EXPECT_EQ(f.trajectory[k].u.dT_Nm, greedy.trajectory[k].u.dT_Nm) << k;
  }
  EXPECT_EQ(f.fuel_g, greedy.fuel_g);
  EXPECT_EQ(f.fortify.steps_kept, 0);
  EXPECT_EQ(f.fortify.steps_on_base, 0);
}

// A base that is not a run of this problem is reported, with what is wrong and where, and
// ignored: the run is the greedy run.
TEST(FortifiedRolloutTest, AnInfeasibleBaseIsReportedAndIgnored) {
  ProblemConfig cfg;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 200));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const State x0 = InitialState(cfg, Mode::kFlexible);
  const CrudeCost phi(250.0, 0.0);
  const RolloutResult greedy = RunClosedLoop(model, reach, Mode::kFlexible, x0, phi);
  ASSERT_TRUE(greedy.feasible) << greedy.reason;
  ClosedLoopOptions short_base;
  short_base.base_inputs = std::vector<Input>(3, Input{0.0, 0.0});
  const RolloutResult a = RunClosedLoop(model, reach, Mode::kFlexible, x0, phi, short_base);
  EXPECT_TRUE(a.fortify.base_given);
  EXPECT_FALSE(a.fortify.base_feasible);
  EXPECT_EQ(a.fortify.base_reason, "base_inputs has 3 inputs for 10 steps");
  EXPECT_EQ(a.fuel_g, greedy.fuel_g);
  // The largest torque deviation at every step drives dv out of R(k) within a few steps.
  const double dT = model.torque_deviation_grid().back();
  ClosedLoopOptions wild;
  wild.base_inputs = std::vector<Input>(static_cast<std::size_t>(model.steps()), Input{0.0, dT});
  const RolloutResult b = RunClosedLoop(model, reach, Mode::kFlexible, x0, phi, wild);
  EXPECT_FALSE(b.fortify.base_feasible);
  EXPECT_NE(b.fortify.base_reason.find("base input "), std::string::npos) << b.fortify.base_reason;
  EXPECT_EQ(b.fuel_g, greedy.fuel_g);
  EXPECT_EQ(b.terminal.soc, greedy.terminal.soc);
}

}  // namespace
}  // namespace powerflex
