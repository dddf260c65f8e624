// Algorithm 2 by rollout (ClosedLoopOptions::rollout_candidates): the cost improvement
// property against the greedy run and the first decision against an independent brute force
// over the input grid.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "powerflex/core/controller.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

constexpr double kInf = std::numeric_limits<double>::infinity();

// phi_k(X) = a * (s_ref - SoC) + b * (dx^2 + dv^2): a deliberately poor cost-to-go (it prices
// SoC wrongly and knows nothing of the terminal set), so the greedy run is far from optimal.
class CrudeCost final : public CostToGo {
 public:
  CrudeCost(double a, double b) : a_(a), b_(b) {}
  void Evaluate(int, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override {
    for (Eigen::Index i = 0; i < X.cols(); ++i) {
      out(i) = a_ * (0.6 - X(2, i)) + b_ * (X(0, i) * X(0, i) + X(1, i) * X(1, i));
    }
  }

 private:
  double a_;
  double b_;
};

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
    const RolloutResult greedy = RunController(model, reach, mode, x0, phi);
    ASSERT_TRUE(greedy.feasible) << greedy.reason;
    // The crude greedy run pays the terminal penalty: there is room to improve.
    ASSERT_GT(greedy.terminal_penalty_g, 1.0) << ToString(mode);
    double previous = J(greedy);
    for (int candidates : {2, 8, 64}) {
      ClosedLoopOptions o;
      o.rollout_candidates = candidates;
      const RolloutResult r = RunController(model, reach, mode, x0, phi, o);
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
  const RolloutResult r = RunController(model, reach, Mode::kFixed, x0, phi, o);
  ASSERT_TRUE(r.feasible) << r.reason;
  // The brute force's greedy run from x0 is the controller's greedy run: same cost.
  EXPECT_NEAR(J(RunController(model, reach, Mode::kFixed, x0, phi)), greedy_cost(0, x0), 1e-9);
  // The rollout's own greedy choice may tie the brute force's argmin only if it costs the same.
  const StepResult first = model.Step(0, x0, r.trajectory[0].u);
  EXPECT_NEAR(first.fuel_g + greedy_cost(1, first.next), best, 1e-9);
  EXPECT_EQ(r.trajectory[0].u.w_e_rad_s, best_w);
}

TEST(RolloutTest, InvalidCandidateCountIsRejected) {
  ProblemConfig cfg;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 192));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  const CrudeCost phi(0.0, 0.0);
  ClosedLoopOptions o;
  o.rollout_candidates = -1;
  try {
    RunController(model, reach, Mode::kFixed, InitialState(cfg, Mode::kFixed), phi, o);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "rollout_candidates = -1: must be in [0, 4096]");
  }
  cfg.adp.rollout_candidates = 5000;
  std::string error;
  EXPECT_FALSE(cfg.adp.IsValid(&error));
  EXPECT_NE(error.find("adp.rollout_candidates"), std::string::npos) << error;
}

}  // namespace
}  // namespace powerflex
