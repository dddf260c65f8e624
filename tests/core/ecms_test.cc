// ECMS with fixed demand: the decision against a brute-force argmin computed here from the
// plant model, the lambda = 0 limit, monotonicity of the final SoC in lambda, the rollout
// against the plant, the relation to RunClosedLoop, and the bisection on real and synthetic
// responses.

#include "powerflex/core/ecms.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "powerflex/core/controller.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A UDDS window with the default (paper) config, fixed demand.
struct UddsCase {
  UddsCase(double from_s, double to_s)
      : model(cfg, PriusEngine(), UddsWindow(from_s, to_s)),
        reach(ReachableSets::Compute(model, Mode::kFixed, 1)),
        x0(InitialState(cfg, Mode::kFixed)) {}
  ProblemConfig cfg;
  VehicleModel model;
  ReachableSets reach;
  State x0;
};
// UDDS 190-250 s (the experiment's window) and 180-240 s, built once.
const UddsCase& Window() {
  static const UddsCase* w = new UddsCase(190, 250);
  return *w;
}
const UddsCase& Window180() {
  static const UddsCase* w = new UddsCase(180, 240);
  return *w;
}

// The ECMS choice computed directly from the plant: every w_e of the grid with dT_d = 0 whose
// SocDeltaAndFuel is feasible and whose next SoC lies in R(k+1), cost fuel - lambda * dSoC,
// the first minimum in grid order. Also the second-best cost (to tell near-ties).
struct Brute {
  bool found = false;
  double w_e = 0.0;
  double cost = kInf;
  double second = kInf;
  double fuel = 0.0;
  double min_fuel = kInf;  // the least fuel of any admissible input
};
Brute BruteForce(const VehicleModel& model, const ReachableSets& reach, int k, const State& x,
                 double lambda) {
  Brute b;
  for (double w : model.engine_speed_grid()) {
    double dsoc = 0.0;
    double fuel = 0.0;
    if (model.SocDeltaAndFuel(k, 0.0, Input{w, 0.0}, &dsoc, &fuel) != Infeasibility::kNone) {
      continue;
    }
    if (!reach.Contains(k + 1, State{0.0, 0.0, x.soc + dsoc})) continue;
    const double cost = fuel - lambda * dsoc;
    b.min_fuel = std::min(b.min_fuel, fuel);
    if (cost < b.cost) {
      b.second = b.cost;
      b.found = true;
      b.w_e = w;
      b.cost = cost;
      b.fuel = fuel;
    } else {
      b.second = std::min(b.second, cost);
    }
  }
  return b;
}

// Re-steps a trajectory's inputs through the plant from its first state.
::testing::AssertionResult MatchesPlant(const VehicleModel& model, const ReachableSets& reach,
                                        const RolloutResult& run) {
  const int n = model.steps();
  if (static_cast<int>(run.trajectory.size()) != n + 1) {
    return ::testing::AssertionFailure() << "trajectory has " << run.trajectory.size()
                                         << " rows, expected " << n + 1;
  }
  State x = run.trajectory[0].x;
  double fuel = 0.0;
  for (int k = 0; k < n; ++k) {
    const TrajectoryPoint& p = run.trajectory[static_cast<std::size_t>(k)];
    if (p.x.soc != x.soc || p.fuel_cum_g != fuel) {
      return ::testing::AssertionFailure() << "row " << k << " differs from the plant";
    }
    if (!reach.Contains(k, x)) return ::testing::AssertionFailure() << "x_" << k << " not in R";
    if (p.u.dT_Nm != 0.0) return ::testing::AssertionFailure() << "dT_d != 0 at " << k;
    const StepResult s = model.Step(k, x, p.u);
    if (!s.feasible()) return ::testing::AssertionFailure() << "infeasible step " << k;
    if (p.P_batt_W != s.pt.P_batt_W || p.T_e_Nm != s.pt.T_e_Nm) {
      return ::testing::AssertionFailure() << "row " << k << " powertrain differs";
    }
    fuel += s.fuel_g;
    x = s.next;
  }
  if (x.soc != run.terminal.soc || run.trajectory.back().x.soc != x.soc) {
    return ::testing::AssertionFailure() << "terminal SoC differs";
  }
  if (std::abs(fuel - run.fuel_g) > 1e-12 * (1.0 + fuel)) {
    return ::testing::AssertionFailure() << "fuel " << run.fuel_g << " vs plant sum " << fuel;
  }
  return ::testing::AssertionSuccess();
}

TEST(EcmsTest, OptionsValidation) {
  std::string error;
  EXPECT_TRUE(EcmsOptions{}.IsValid(&error)) << error;
  auto bad = [](EcmsOptions o, const std::string& field) {
    std::string e;
    EXPECT_FALSE(o.IsValid(&e)) << field;
    EXPECT_NE(e.find("EcmsOptions." + field + " = "), std::string::npos) << e;
  };
  EcmsOptions o;
  o.lambda_min_g_per_unit_soc = -1.0;
  bad(o, "lambda_min_g_per_unit_soc");
  o = {};
  o.lambda_max_g_per_unit_soc = 0.0;  // not above lambda_min
  bad(o, "lambda_max_g_per_unit_soc");
  o = {};
  o.lambda_max_g_per_unit_soc = kInf;
  bad(o, "lambda_max_g_per_unit_soc");
  o = {};
  o.soc_tolerance = 0.0;
  bad(o, "soc_tolerance");
  o = {};
  o.max_iterations = 0;
  bad(o, "max_iterations");
  o = {};
  o.target_soc = 1.2;
  bad(o, "target_soc");
  o = {};
  o.soc_tolerance = std::numeric_limits<double>::quiet_NaN();
  const UddsCase& w = Window();
  EXPECT_THROW(SolveEcms(w.model, w.reach, w.x0, o), std::invalid_argument);
}

// At several steps, states across R(k) and lambdas from 0 to past the charge-everything end,
// DecideEcms picks the brute-force argmin of fuel - lambda * dSoC (the last step included).
TEST(EcmsTest, DecisionEqualsBruteForceArgmin) {
  const UddsCase& w = Window();
  const int n = w.model.steps();
  CandidateSet scratch;
  int compared = 0;
  int engine_on = 0;
  int engine_off = 0;
  for (int k : {0, 7, 19, 33, 48, n - 2, n - 1}) {
    const ReachReport rk = w.reach.Report(k);
    for (int i = 0; i <= 10; ++i) {
      const State x{0.0, 0.0, rk.soc_min + (rk.soc_max - rk.soc_min) * i / 10.0};
      if (!w.reach.Contains(k, x)) continue;
      for (double lambda : {0.0, 100.0, 250.0, 400.0, 700.0, 1500.0, 5000.0}) {
        const Brute b = BruteForce(w.model, w.reach, k, x, lambda);
        const Decision d = DecideEcms(w.model, w.reach, k, x, EcmsCostToGo(lambda, 0.6), &scratch);
        ASSERT_EQ(d.found, b.found) << "k " << k << " soc " << x.soc;
        if (!b.found) continue;
        ++compared;
        (d.u.w_e_rad_s > 0.0 ? engine_on : engine_off) += 1;
        EXPECT_EQ(d.u.dT_Nm, 0.0);
        // The same input unless the best two costs are a rounding apart (the decision adds
        // the constant lambda * (SoC - SoC_ref), which can reorder exact near-ties).
        const double scale = 1e-12 * (1.0 + std::abs(b.cost) + lambda);
        if (b.second - b.cost > scale) {
          EXPECT_EQ(d.u.w_e_rad_s, b.w_e) << "k " << k << " soc " << x.soc << " lambda " << lambda;
        }
        double dsoc = 0.0;
        double fuel = 0.0;
        ASSERT_EQ(w.model.SocDeltaAndFuel(k, 0.0, d.u, &dsoc, &fuel), Infeasibility::kNone);
        EXPECT_NEAR(fuel - lambda * dsoc, b.cost, scale);
        EXPECT_EQ(d.fuel_g, fuel);
        EXPECT_EQ(d.next.soc, x.soc + dsoc);
      }
    }
  }
  EXPECT_GT(compared, 300);
  // Both kinds of decision occur, so the comparison covers the trade-off.
  EXPECT_GT(engine_on, 30);
  EXPECT_GT(engine_off, 30);
}

// lambda = 0: battery energy is free, so every step burns the least fuel of any admissible
// input (the brute-force minimum), and the run ends in the terminal set all the same.
TEST(EcmsTest, ZeroLambdaBurnsTheMinimumAdmissibleFuel) {
  const UddsCase& w = Window();
  const RolloutResult run = RunEcms(w.model, w.reach, w.x0, 0.0, 0.6);
  ASSERT_TRUE(run.feasible) << run.reason;
  ASSERT_TRUE(MatchesPlant(w.model, w.reach, run));
  for (int k = 0; k < w.model.steps(); ++k) {
    const TrajectoryPoint& p = run.trajectory[static_cast<std::size_t>(k)];
    const Brute b = BruteForce(w.model, w.reach, k, p.x, 0.0);
    ASSERT_TRUE(b.found);
    const StepResult s = w.model.Step(k, p.x, p.u);
    EXPECT_LE(s.fuel_g, b.min_fuel) << "k " << k;
  }
  // Greedy on fuel drains the battery: it ends below the initial SoC.
  EXPECT_LT(run.terminal.soc, w.x0.soc - 0.002);
}

// True if no step of the run had a plant-feasible grid input that R(k+1) excluded: then the
// candidate sets do not depend on the SoC path.
bool Unconstrained(const VehicleModel& model, const ReachableSets& reach,
                   const RolloutResult& run) {
  for (int k = 0; k < model.steps(); ++k) {
    const State& x = run.trajectory[static_cast<std::size_t>(k)].x;
    for (double w : model.engine_speed_grid()) {
      double dsoc = 0.0;
      double fuel = 0.0;
      if (model.SocDeltaAndFuel(k, 0.0, Input{w, 0.0}, &dsoc, &fuel) != Infeasibility::kNone) {
        continue;
      }
      if (!reach.Contains(k + 1, State{0.0, 0.0, x.soc + dsoc})) return false;
    }
  }
  return true;
}

// The final SoC is non-decreasing in lambda (a higher lambda values charge more) between runs
// whose candidate sets R(k+1) did not cut: each step then picks from the same candidates and
// the argmin's dSoC cannot fall as lambda rises, so neither can their sum. The sweep covers
// the target from below and above with such runs; runs that touch R(k)'s bounds may break
// monotonicity (file comment of ecms.h) and are only counted.
TEST(EcmsTest, FinalSocNonDecreasingInLambda) {
  for (const UddsCase* w : {&Window(), &Window180()}) {
    double prev = -kInf;
    bool prev_free = false;
    int pairs = 0;
    double lo = kInf;
    double hi = -kInf;
    for (int i = 0; i <= 1200; ++i) {
      const double lambda = 0.5 * i;
      const RolloutResult run = RunEcms(w->model, w->reach, w->x0, lambda, 0.6);
      ASSERT_TRUE(run.feasible) << "lambda " << lambda << ": " << run.reason;
      const bool free = Unconstrained(w->model, w->reach, run);
      if (free && prev_free) {
        EXPECT_GE(run.terminal.soc, prev) << "lambda " << lambda;
        ++pairs;
      }
      if (free) {
        lo = std::min(lo, run.terminal.soc);
        hi = std::max(hi, run.terminal.soc);
      }
      prev = run.terminal.soc;
      prev_free = free;
    }
    EXPECT_GT(pairs, 50);
    EXPECT_LT(lo, 0.598);
    EXPECT_GT(hi, 0.602);
  }
}

// Charge-sustaining ECMS on a real window (UDDS 180-240 s): the bisection ends within the
// tolerance of the initial SoC; the reported lambda, run again, gives the same run; the run is
// the plant's and ends in the terminal set.
TEST(EcmsTest, BisectionMeetsTheInitialSocOnUdds180To240) {
  const UddsCase& w = Window180();
  ASSERT_EQ(w.x0.soc, 0.6);
  std::vector<EcmsIteration> seen;
  const EcmsOptions options;
  const EcmsResult res = SolveEcms(w.model, w.reach, w.x0, options,
                                   [&](const EcmsIteration& it) { seen.push_back(it); });
  ASSERT_TRUE(res.rollout.feasible) << res.rollout.reason;
  EXPECT_TRUE(res.target_met) << res.BriefReport();
  EXPECT_EQ(res.target_soc, 0.6);
  EXPECT_LE(std::abs(res.rollout.terminal.soc - 0.6), options.soc_tolerance);
  EXPECT_EQ(res.final_soc, res.rollout.terminal.soc);
  EXPECT_GT(res.lambda_g_per_unit_soc, 0.0);
  EXPECT_LT(res.lambda_g_per_unit_soc, options.lambda_max_g_per_unit_soc);
  EXPECT_TRUE(res.note.empty());
  EXPECT_LE(res.iterations, options.max_iterations);
  EXPECT_EQ(res.rollouts, res.iterations + 2);
  EXPECT_EQ(static_cast<int>(seen.size()), res.rollouts);
  EXPECT_EQ(seen.back().lambda_g_per_unit_soc, res.lambda_g_per_unit_soc);

  const RolloutResult again = RunEcms(w.model, w.reach, w.x0, res.lambda_g_per_unit_soc, 0.6);
  EXPECT_EQ(again.terminal.soc, res.rollout.terminal.soc);
  EXPECT_EQ(again.fuel_g, res.rollout.fuel_g);

  ASSERT_TRUE(MatchesPlant(w.model, w.reach, res.rollout));
  const State& xn = res.rollout.terminal;
  EXPECT_TRUE(std::isfinite(TerminalPenalty(xn, w.cfg.bounds, Mode::kFixed)));
  EXPECT_GE(xn.soc, w.cfg.bounds.terminal_soc.lo);
  EXPECT_LE(xn.soc, w.cfg.bounds.terminal_soc.hi);
  // In the zero-cost band, so no terminal penalty: the fuel is the whole cost.
  EXPECT_EQ(res.rollout.terminal_penalty_g, 0.0);
  EXPECT_GT(res.rollout.fuel_g, 1.0);  // the engine has to run on this window
}

// UDDS 190-250 s: no constant lambda ends within 0.002 of 0.60. Steps 52-56 cruise at one
// constant speed, so their ECMS thresholds coincide and they switch the engine on together:
// SoC_N jumps over the band. The bisection closes on the jump, says so and returns the closer
// side; both sides are checked here by running them again.
TEST(EcmsTest, BisectionReportsTheJumpOnUdds190To250) {
  const UddsCase& w = Window();
  std::vector<EcmsIteration> seen;
  const EcmsOptions options;
  const EcmsResult res = SolveEcms(w.model, w.reach, w.x0, options,
                                   [&](const EcmsIteration& it) { seen.push_back(it); });
  ASSERT_TRUE(res.rollout.feasible) << res.rollout.reason;
  EXPECT_FALSE(res.target_met) << res.BriefReport();
  EXPECT_EQ(res.iterations, options.max_iterations);
  EXPECT_NE(res.note.find("jumps"), std::string::npos) << res.note;
  const double lo = seen.back().bracket_lo;
  const double hi = seen.back().bracket_hi;
  EXPECT_LT(hi - lo, 1e-6);
  const RolloutResult below = RunEcms(w.model, w.reach, w.x0, lo, 0.6);
  const RolloutResult above = RunEcms(w.model, w.reach, w.x0, hi, 0.6);
  EXPECT_LT(below.terminal.soc, 0.6 - options.soc_tolerance);
  EXPECT_GT(above.terminal.soc, 0.6 + options.soc_tolerance);
  // The engine switches on at several steps at once (more than one step's worth of SoC).
  int switched = 0;
  for (int k = 0; k < w.model.steps(); ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    if (below.trajectory[i].u.w_e_rad_s == 0.0 && above.trajectory[i].u.w_e_rad_s > 0.0) {
      ++switched;
    }
  }
  EXPECT_GE(switched, 3);
  // The reported run is the closer of the two sides, and it is the plant's.
  const RolloutResult& closer =
      std::abs(below.terminal.soc - 0.6) < std::abs(above.terminal.soc - 0.6) ? below : above;
  EXPECT_EQ(res.final_soc, closer.terminal.soc);
  EXPECT_EQ(res.rollout.fuel_g, closer.fuel_g);
  EXPECT_TRUE(MatchesPlant(w.model, w.reach, res.rollout));
  EXPECT_TRUE(std::isfinite(TerminalPenalty(res.rollout.terminal, w.cfg.bounds, Mode::kFixed)));
}

// RunClosedLoop with an EcmsCostToGo makes the same decisions for k = 0 .. N-2 (it shares
// the candidates and the argmin) but scores the last step with psi; RunEcms applies the lambda
// rule there too. Checked against the brute-force argmin of each rule at the last step.
TEST(EcmsTest, LastStepUsesLambdaWhereRunControllerUsesPsi) {
  const UddsCase& w = Window();
  const int n = w.model.steps();
  int last_steps_differ = 0;
  for (int i = 0; i <= 100; ++i) {
    const double lambda = 10.0 * i;
    const EcmsCostToGo phi(lambda, 0.6);
    const RolloutResult mine = RunEcms(w.model, w.reach, w.x0, lambda, 0.6);
    const RolloutResult theirs = RunClosedLoop(w.model, w.reach, Mode::kFixed, w.x0, phi);
    ASSERT_TRUE(mine.feasible && theirs.feasible);
    for (int k = 0; k < n; ++k) {  // rows 0 .. N-1 hold the states x_0 .. x_{N-1}
      const TrajectoryPoint& a = mine.trajectory[static_cast<std::size_t>(k)];
      const TrajectoryPoint& b = theirs.trajectory[static_cast<std::size_t>(k)];
      ASSERT_EQ(a.x.soc, b.x.soc) << "lambda " << lambda << " k " << k;
      ASSERT_EQ(a.fuel_cum_g, b.fuel_cum_g);
      if (k < n - 1) {
        ASSERT_EQ(a.u.w_e_rad_s, b.u.w_e_rad_s) << "lambda " << lambda << " k " << k;
      }
    }
    const State x = mine.trajectory[static_cast<std::size_t>(n - 1)].x;
    const Brute b = BruteForce(w.model, w.reach, n - 1, x, lambda);
    EXPECT_EQ(mine.trajectory[static_cast<std::size_t>(n - 1)].u.w_e_rad_s, b.w_e);
    // psi's argmin, by brute force: fuel + psi(X').
    double best = kInf;
    double w_psi = -1.0;
    for (double we : w.model.engine_speed_grid()) {
      const StepResult s = w.model.Step(n - 1, x, Input{we, 0.0});
      if (!s.feasible() || !w.reach.Contains(n, s.next)) continue;
      const double c = s.fuel_g + TerminalPenalty(s.next, w.cfg.bounds, Mode::kFixed);
      if (c < best) {
        best = c;
        w_psi = we;
      }
    }
    EXPECT_EQ(theirs.trajectory[static_cast<std::size_t>(n - 1)].u.w_e_rad_s, w_psi);
    if (w_psi != b.w_e) ++last_steps_differ;
  }
  // The two rules do differ at the last step for some lambda, so the check above has teeth.
  EXPECT_GT(last_steps_differ, 0);
}

// An initial state outside R(0) is reported as RunClosedLoop reports it.
TEST(EcmsTest, InitialStateOutsideR0IsInfeasible) {
  const UddsCase& w = Window();
  const State x{0.0, 0.0, 0.45};  // below the state box
  ASSERT_FALSE(w.reach.Contains(0, x));
  const RolloutResult run = RunEcms(w.model, w.reach, x, 300.0, 0.6);
  EXPECT_FALSE(run.feasible);
  EXPECT_NE(run.reason.find("not in R(0)"), std::string::npos) << run.reason;
  const EcmsResult res = SolveEcms(w.model, w.reach, x, EcmsOptions{});
  EXPECT_FALSE(res.target_met);
  EXPECT_EQ(res.rollouts, 1);
  EXPECT_NE(res.note.find("infeasible"), std::string::npos) << res.note;
}

// --- the bisection on synthetic responses ---

RolloutResult FakeRun(double final_soc, double fuel_g = 1.0) {
  RolloutResult r;
  r.feasible = true;
  r.terminal.soc = final_soc;
  r.fuel_g = fuel_g;
  return r;
}

TEST(EcmsBisectionTest, LinearResponseMeetsTheTarget) {
  EcmsOptions o;
  int calls = 0;
  const EcmsResult res = internal::BisectLambda(
      [&](double l) {
        ++calls;
        return FakeRun(0.55 + 1e-4 * l);
      },
      0.6, o, {});
  EXPECT_TRUE(res.target_met);
  EXPECT_NEAR(res.lambda_g_per_unit_soc, 500.0, 20.0 + 1e-9);  // |1e-4 (l - 500)| <= 0.002
  EXPECT_EQ(res.final_soc, 0.55 + 1e-4 * res.lambda_g_per_unit_soc);
  EXPECT_EQ(res.rollouts, calls);
  EXPECT_EQ(res.non_monotone, 0);
  // 2000 -> 1000 -> 500: met at the second mid-point.
  EXPECT_EQ(res.iterations, 2);
}

// SoC_N(lambda) is piecewise constant: a jump over the whole band cannot be met. The bracket
// closes on the jump, the closest run is returned and the note says so.
TEST(EcmsBisectionTest, JumpOverTheBandIsReportedNotMet) {
  EcmsOptions o;
  o.max_iterations = 30;
  const double jump = 333.3;
  std::vector<EcmsIteration> seen;
  const EcmsResult res = internal::BisectLambda(
      [&](double l) { return FakeRun(l < jump ? 0.596 : 0.605); }, 0.6, o,
      [&](const EcmsIteration& it) { seen.push_back(it); });
  EXPECT_FALSE(res.target_met);
  EXPECT_EQ(res.iterations, 30);
  EXPECT_EQ(res.final_soc, 0.596);  // |0.596 - 0.6| < |0.605 - 0.6|: the latest such run
  EXPECT_LT(res.lambda_g_per_unit_soc, jump);
  EXPECT_GT(res.lambda_g_per_unit_soc, jump - 1e-5);
  EXPECT_NE(res.note.find("jumps"), std::string::npos) << res.note;
  EXPECT_LT(seen.back().bracket_hi - seen.back().bracket_lo, 1e-5);
  // Stopped early by max_iterations, the bracket is still wide: not called a jump.
  o.max_iterations = 3;
  const EcmsResult early = internal::BisectLambda(
      [&](double l) { return FakeRun(l < jump ? 0.596 : 0.605); }, 0.6, o, {});
  EXPECT_FALSE(early.target_met);
  EXPECT_EQ(early.iterations, 3);
  EXPECT_NE(early.note.find("not met after 3 iterations"), std::string::npos) << early.note;
}

// A non-monotone response: the bracket stays a below/above pair at every step, the
// contradicting mid-points are counted, and the search ends with the closest run.
TEST(EcmsBisectionTest, NonMonotoneResponseKeepsABracketingPair) {
  EcmsOptions o;
  o.max_iterations = 40;
  auto soc = [](double l) { return l >= 950.0 && l < 1050.0 ? 0.52 : 0.55 + 1e-4 * l; };
  std::vector<EcmsIteration> seen;
  double best = kInf;
  const EcmsResult res = internal::BisectLambda(
      [&](double l) {
        best = std::min(best, std::abs(soc(l) - 0.6));
        return FakeRun(soc(l));
      },
      0.6, o, [&](const EcmsIteration& it) { seen.push_back(it); });
  // The first mid-point (1000) falls in the dip: below the lower end's SoC.
  EXPECT_GE(res.non_monotone, 1);
  for (const EcmsIteration& it : seen) {
    EXPECT_LT(soc(it.bracket_lo), 0.6 - o.soc_tolerance);
    EXPECT_GT(soc(it.bracket_hi), 0.6 + o.soc_tolerance);
  }
  // It closes on the crossing at the dip's right edge (0.52 -> 0.655): not met.
  EXPECT_FALSE(res.target_met);
  EXPECT_NEAR(seen.back().bracket_hi, 1050.0, 1e-6);
  EXPECT_EQ(std::abs(res.final_soc - 0.6), best);
}

TEST(EcmsBisectionTest, TargetOutsideTheBracket) {
  EcmsOptions o;
  // Even lambda_max does not charge enough: lambda_max is reported, after two runs.
  EcmsResult res = internal::BisectLambda([](double l) { return FakeRun(0.55 + 1e-6 * l); }, 0.6,
                                          o, {});
  EXPECT_FALSE(res.target_met);
  EXPECT_EQ(res.lambda_g_per_unit_soc, o.lambda_max_g_per_unit_soc);
  EXPECT_EQ(res.rollouts, 2);
  EXPECT_EQ(res.iterations, 0);
  EXPECT_NE(res.note.find("lambda_max"), std::string::npos) << res.note;
  // Above the target already at lambda_min: one run.
  res = internal::BisectLambda([](double) { return FakeRun(0.65); }, 0.6, o, {});
  EXPECT_FALSE(res.target_met);
  EXPECT_EQ(res.lambda_g_per_unit_soc, o.lambda_min_g_per_unit_soc);
  EXPECT_EQ(res.rollouts, 1);
  EXPECT_NE(res.note.find("lambda_min"), std::string::npos) << res.note;
  // Met at an end: no bisection.
  res = internal::BisectLambda([](double l) { return FakeRun(0.599 + 1e-9 * l); }, 0.6, o, {});
  EXPECT_TRUE(res.target_met);
  EXPECT_EQ(res.lambda_g_per_unit_soc, o.lambda_min_g_per_unit_soc);
}

TEST(EcmsBisectionTest, InfeasibleRunEndsTheSearch) {
  EcmsOptions o;
  const EcmsResult res = internal::BisectLambda(
      [](double l) {
        RolloutResult r = FakeRun(0.55 + 1e-4 * l);
        if (l == 1000.0) {
          r.feasible = false;
          r.reason = "synthetic";
        }
        return r;
      },
      0.6, o, {});
  EXPECT_FALSE(res.target_met);
  EXPECT_FALSE(res.rollout.feasible);
  EXPECT_EQ(res.lambda_g_per_unit_soc, 1000.0);
  EXPECT_NE(res.note.find("synthetic"), std::string::npos) << res.note;
}

}  // namespace
}  // namespace powerflex
