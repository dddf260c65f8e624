// Reachable sets: soundness by rolling sampled states forward under admissible controls,
// rejection of states that cannot reach, the terminal layer, the sampler.

#include "powerflex/core/reachable_set.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "powerflex/core/controller.h"
#include "powerflex/core/rng.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

// From x in R(k), follow randomly chosen admissible candidates to the end with the plant
// model; every step must be feasible and the end state inside the terminal set.
::testing::AssertionResult RollsIntoTerminalSet(const VehicleModel& model,
                                                const ReachableSets& reach, Mode mode, int k,
                                                State x, std::uint64_t seed) {
  CandidateSet cand;
  CounterRng rng(seed, 99, static_cast<std::uint64_t>(k));
  for (int j = k; j < model.steps(); ++j) {
    GenerateCandidates(model, reach, mode, j, x, &cand);
    if (cand.size() == 0) {
      return ::testing::AssertionFailure()
             << "no admissible input at step " << j << " from [" << x.dx_m << ", " << x.dv_mps
             << ", " << x.soc << "] (started at step " << k << ")";
    }
    const int pick = std::min(cand.size() - 1, static_cast<int>(rng.Uniform() * cand.size()));
    const Input u = cand.inputs[static_cast<std::size_t>(pick)];
    const StepResult r = model.Step(j, x, u);
    if (!r.feasible()) {
      return ::testing::AssertionFailure() << "plant step infeasible at " << j << ": "
                                           << ToString(r.infeasibility);
    }
    if (r.next.dx_m != cand.next(0, pick) || r.next.dv_mps != cand.next(1, pick) ||
        r.next.soc != cand.next(2, pick)) {
      return ::testing::AssertionFailure() << "candidate next state differs from the plant";
    }
    x = r.next;
  }
  if (!std::isfinite(TerminalPenalty(x, model.bounds(), mode))) {
    return ::testing::AssertionFailure() << "ended outside the terminal set at [" << x.dx_m
                                         << ", " << x.dv_mps << ", " << x.soc << "]";
  }
  return ::testing::AssertionSuccess();
}

class ReachSoundnessTest : public ::testing::TestWithParam<Mode> {};

TEST_P(ReachSoundnessTest, SampledStatesReachTheTerminalSet) {
  const Mode mode = GetParam();
  // UDDS 20-45 s: launch from standstill and acceleration (the engine has to run).
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(20, 45));
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  ASSERT_EQ(reach.steps(), model.steps());
  int rolled = 0;
  for (int k = 0; k < model.steps(); k += 3) {
    ASSERT_FALSE(reach.Empty(k)) << "step " << k;
    const ReachSampler sampler(reach, k);
    for (std::uint64_t i = 0; i < 60; ++i) {
      const State x = sampler.Draw(7, i);
      ASSERT_TRUE(reach.Contains(k, x));
      ASSERT_TRUE(model.InStateBox(k, x));
      EXPECT_TRUE(RollsIntoTerminalSet(model, reach, mode, k, x, i)) << "k " << k << " i " << i;
      ++rolled;
    }
  }
  EXPECT_GT(rolled, 400);
  // The paper's initial state is reachable.
  EXPECT_TRUE(reach.Contains(0, InitialState(model.config(), mode)));
}

INSTANTIATE_TEST_SUITE_P(BothModes, ReachSoundnessTest,
                         ::testing::Values(Mode::kFixed, Mode::kFlexible),
                         [](const ::testing::TestParamInfo<Mode>& p) {
                           return std::string(ToString(p.param));
                         });

// Independent of the set's own representation: at k = N-1, a state in R(N-1) has a grid
// input whose exact plant step ends inside the terminal box; a state from which no grid input
// gets there is not in R(N-1). Also measures how tight the inner approximation is.
TEST(ReachTest, LastStepAgainstBruteForce) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(30, 32));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const int k = model.steps() - 1;
  const ProblemBounds& b = model.bounds();
  CounterRng rng(3, 4, 5);
  int in_set = 0;
  int reachable = 0;
  for (int i = 0; i < 3000; ++i) {
    const State x{rng.Uniform(b.dx_m.lo, b.dx_m.hi), rng.Uniform(b.dv_mps.lo, b.dv_mps.hi),
                  rng.Uniform(b.soc.lo, b.soc.hi)};
    bool brute = false;
    for (double dT : model.torque_deviation_grid()) {
      for (double w : model.engine_speed_grid()) {
        const StepResult r = model.Step(k, x, Input{w, dT});
        if (r.feasible() && std::isfinite(TerminalPenalty(r.next, b, Mode::kFlexible))) {
          brute = true;
        }
      }
    }
    const bool claimed = reach.Contains(k, x);
    if (claimed) {
      EXPECT_TRUE(brute) << "R(N-1) claims [" << x.dx_m << ", " << x.dv_mps << ", " << x.soc
                         << "] which cannot reach the terminal set";
    }
    in_set += claimed;
    reachable += brute;
  }
  ASSERT_GT(reachable, 100);
  // Tightness: the inner approximation loses about one cell at the boundary; it must still
  // hold most of the truly reachable states (measured 0.9 here).
  EXPECT_GT(static_cast<double>(in_set) / reachable, 0.8);
}

TEST(ReachTest, TerminalLayerIsTheTerminalSet) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(30, 33));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 1);
  const int n = model.steps();
  // Cells of 0.05 align with the terminal box [-2, 2] x [-1.5, 1.5].
  EXPECT_TRUE(reach.Contains(n, State{0.0, 0.0, 0.6}));
  EXPECT_TRUE(reach.Contains(n, State{-2.0, -1.5, 0.53 + 1e-6}));
  EXPECT_TRUE(reach.Contains(n, State{1.99, 1.49, 0.67 - 1e-6}));
  EXPECT_FALSE(reach.Contains(n, State{2.01, 0.0, 0.6}));
  EXPECT_FALSE(reach.Contains(n, State{0.0, -1.51, 0.6}));
  EXPECT_FALSE(reach.Contains(n, State{0.0, 0.0, 0.529}));
  EXPECT_FALSE(reach.Contains(n, State{0.0, 0.0, 0.671}));
  const ReachReport r = reach.Report(n);
  EXPECT_EQ(r.cells, 80 * 60);  // 4 m / 0.05 by 3 m/s / 0.05
  EXPECT_NEAR(r.area_m_mps, 12.0, 1e-9);
  EXPECT_NEAR(r.mean_soc_width, 0.14, 1e-6);
}

// Fixed demand: R(N-1) is exactly the union over w_e of the shifted terminal interval.
TEST(ReachTest, FixedModeIntervalAgainstUnion) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(200, 202));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  const int k = model.steps() - 1;
  for (double s = 0.5; s <= 0.7; s += 0.0001) {
    bool brute = false;
    double margin = 1.0;  // distance to the nearest decision boundary
    for (double w : model.engine_speed_grid()) {
      const StepResult r = model.Step(k, State{0, 0, s}, Input{w, 0.0});
      if (!r.feasible() && r.infeasibility != Infeasibility::kStateBox) continue;
      const double s1 = r.next.soc;
      brute = brute || (s1 >= 0.53 && s1 <= 0.67 && r.feasible());
      margin = std::min({margin, std::abs(s1 - 0.53), std::abs(s1 - 0.67)});
    }
    if (margin < 1e-6) continue;  // float rounding at the boundary is allowed either way
    EXPECT_EQ(reach.Contains(k, State{0, 0, s}), brute) << "soc " << s;
  }
}

TEST(ReachSamplerTest, DeterministicAndInside) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(30, 40));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const ReachSampler a(reach, 3);
  const ReachSampler b(reach, 3);
  ASSERT_FALSE(a.empty());
  double mean_dx = 0.0;
  for (std::uint64_t i = 0; i < 500; ++i) {
    const State x = a.Draw(11, i);
    const State y = b.Draw(11, i);
    EXPECT_EQ(x.dx_m, y.dx_m);
    EXPECT_EQ(x.dv_mps, y.dv_mps);
    EXPECT_EQ(x.soc, y.soc);
    EXPECT_TRUE(reach.Contains(3, x));
    mean_dx += x.dx_m / 500.0;
  }
  const State p = a.Draw(11, 0);
  const State q = a.Draw(12, 0);
  EXPECT_NE(p.soc, q.soc);
  EXPECT_LT(std::abs(mean_dx), 1.0);  // R(k) is roughly symmetric in dx
}

// The windowed sampler draws uniformly in R(k) and the window: against an independent
// computation of that distribution, the uniform sampler's draws filtered to the window
// (rejection sampling), over eight bins of a window whose edges cut through cells.
TEST(ReachSamplerTest, WindowIsUniformInTheIntersection) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(30, 40));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const int k = 3;
  const StateBox window{{-0.33, 0.71}, {-0.27, 0.44}, {0.58, 0.615}};
  const ReachSampler all(reach, k);
  const ReachSampler windowed(reach, k, window);
  ASSERT_FALSE(windowed.empty());
  const auto bin = [&](const State& x) {
    return (x.dx_m < 0.19 ? 0 : 1) + (x.dv_mps < 0.085 ? 0 : 2) + (x.soc < 0.5975 ? 0 : 4);
  };
  const auto inside = [&](const State& x) {
    return window.dx_m.Contains(x.dx_m) && window.dv_mps.Contains(x.dv_mps) &&
           window.soc.Contains(x.soc);
  };
  std::array<double, 8> ref{};
  int kept = 0;
  for (std::uint64_t i = 0; kept < 40000; ++i) {
    const State x = all.Draw(5, i);
    if (!inside(x)) continue;
    ref[static_cast<std::size_t>(bin(x))] += 1.0;
    ++kept;
  }
  std::array<double, 8> got{};
  const int n = 40000;
  for (std::uint64_t i = 0; i < static_cast<std::uint64_t>(n); ++i) {
    const State x = windowed.Draw(6, i);
    ASSERT_TRUE(inside(x)) << x.dx_m << " " << x.dv_mps << " " << x.soc;
    ASSERT_TRUE(reach.Contains(k, x));
    got[static_cast<std::size_t>(bin(x))] += 1.0;
  }
  for (std::size_t b = 0; b < 8; ++b) {
    const double p = ref[b] / kept;
    const double q = got[b] / n;
    // Two independent estimates of one probability: 5 standard errors of their difference.
    const double tol = 5.0 * std::sqrt(p * (1.0 - p) * 2.0 / n) + 1e-3;
    EXPECT_NEAR(q, p, tol) << "bin " << b;
    EXPECT_GT(p, 0.01) << "bin " << b << " is nearly empty: the check says little";
  }
}

TEST(ReachSamplerTest, WindowOutsideTheSetIsEmpty) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(30, 40));
  const ReachableSets flexible = ReachableSets::Compute(model, Mode::kFlexible, 2);
  // The state box is dx in [-3.5, 3.5]: a window beyond it meets no cell.
  EXPECT_TRUE(ReachSampler(flexible, 3, StateBox{{4.0, 5.0}, {-1, 1}, {0.5, 0.7}}).empty());
  // SoC above the box's 0.70.
  EXPECT_TRUE(ReachSampler(flexible, 3, StateBox{{-1, 1}, {-1, 1}, {0.71, 0.8}}).empty());
  // Fixed demand: R(k) is one SoC interval; the window clips it, dx and dv are ignored.
  const ReachableSets fixed = ReachableSets::Compute(model, Mode::kFixed, 2);
  double lo = 0.0;
  double hi = 0.0;
  ASSERT_TRUE(fixed.SocInterval(3, 0.0, 0.0, &lo, &hi));
  ASSERT_LT(lo, 0.59);
  ASSERT_GT(hi, 0.61);
  const ReachSampler clipped(fixed, 3, StateBox{{9, 10}, {9, 10}, {0.59, 0.61}});
  ASSERT_FALSE(clipped.empty());
  double min_soc = 1.0;
  double max_soc = 0.0;
  for (std::uint64_t i = 0; i < 2000; ++i) {
    const State x = clipped.Draw(3, i);
    EXPECT_EQ(x.dx_m, 0.0);
    EXPECT_EQ(x.dv_mps, 0.0);
    min_soc = std::min(min_soc, x.soc);
    max_soc = std::max(max_soc, x.soc);
  }
  EXPECT_GE(min_soc, 0.59);
  EXPECT_LE(max_soc, 0.61);
  EXPECT_LT(min_soc, 0.5901);  // 2000 uniform draws on a width of 0.02 come within 1e-4
  EXPECT_GT(max_soc, 0.6099);
}

TEST(ReachTest, ThreadCountDoesNotChangeTheSets) {
  const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(40, 50));
  const ReachableSets one = ReachableSets::Compute(model, Mode::kFlexible, 1);
  const ReachableSets two = ReachableSets::Compute(model, Mode::kFlexible, 2);
  for (int k = 0; k <= model.steps(); ++k) {
    EXPECT_EQ(one.layer(k).soc_lo, two.layer(k).soc_lo);
    EXPECT_EQ(one.layer(k).soc_hi, two.layer(k).soc_hi);
  }
}

// Reusing a cell's left neighbour's merge when their next-cell intervals are equal changes no
// bit: against recomputing every merge, on a high-power and a stop-and-go window, with 1 and
// 3 threads (chunks start mid-row, so a thread's first cell of a row has no neighbour cached).
TEST(ReachTest, ReusedMergesGiveTheSameSets) {
  for (const auto& [from, to] : {std::pair{190.0, 205.0}, std::pair{40.0, 52.0}}) {
    const VehicleModel model(ProblemConfig{}, PriusEngine(), UddsWindow(from, to));
    const ReachableSets ref = ReachableSets::Compute(model, Mode::kFlexible, 1, {}, false);
    int nonempty = 0;
    for (int threads : {1, 3}) {
      const ReachableSets fast = ReachableSets::Compute(model, Mode::kFlexible, threads);
      for (int k = 0; k <= model.steps(); ++k) {
        EXPECT_EQ(fast.layer(k).soc_lo, ref.layer(k).soc_lo) << "UDDS " << from << " k " << k;
        EXPECT_EQ(fast.layer(k).soc_hi, ref.layer(k).soc_hi) << "UDDS " << from << " k " << k;
      }
    }
    for (int k = 0; k <= model.steps(); ++k) nonempty += ref.Report(k).cells;
    EXPECT_GT(nonempty, 1000 * model.steps());  // the sets are not trivially empty
  }
}

}  // namespace
}  // namespace powerflex
