// ADP: Bellman targets against brute force and against the DP backward pass, determinism,
// and Algorithm 1 + 2 end to end.

#include "powerflex/core/adp.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <optional>

#include "powerflex/core/dp.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/rng.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/model_set_io.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::ExactReading;
using test::UddsWindow;

ProblemConfig SmallConfig() {
  ProblemConfig cfg;
  cfg.adp.samples_per_step = 120;
  cfg.adp.hidden_layers = {6};
  cfg.adp.max_iterations = 60;
  cfg.reach.cell_dx_m = 0.1;
  cfg.reach.cell_dv_mps = 0.1;
  return cfg;
}

// Eq. (36) by brute force: every grid input, the plant step, membership of X' in R(k+1), and
// phi evaluated one state at a time; the kernel evaluates each sample's candidates as a batch.
// The kernel with the double network must agree to rounding (1e-9); the default
// single-precision kernel is checked against this brute force in bellman_kernel_test.cc.
TEST(BellmanTest, TargetsEqualBruteForce) {
  const ProblemConfig cfg = SmallConfig();
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 200));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  std::vector<AdpStepReport> reports;
  const AdpModelSet set = TrainAdp(model, reach, mode, 2, &reports);
  for (int k : {model.steps() - 1, 4, 0}) {
    const Eigen::Matrix3Xd X = DrawSamples(reach, k, 25, 1234);
    Eigen::VectorXd targets(X.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    const CostToGo* phi = k + 1 < model.steps() ? &set : nullptr;
    BellmanKernelOptions exact;
    exact.precision = KernelPrecision::kDouble;
    ComputeBellmanTargetsWith(exact, model, reach, mode, k, X, phi, 2, targets, &argmin, &status);
    for (Eigen::Index i = 0; i < X.cols(); ++i) {
      const State x{X(0, i), X(1, i), X(2, i)};
      double best = std::numeric_limits<double>::infinity();
      Input best_u;
      for (double dT : model.torque_deviation_grid()) {
        for (double w = 0.0; w <= 450.0; w += 10.0) {  // the whole box, gap included
          const StepResult r = model.Step(k, x, Input{w, dT});
          if (!r.feasible() || !reach.Contains(k + 1, r.next)) continue;
          double v;
          if (k + 1 == model.steps()) {
            v = TerminalPenalty(r.next, cfg.bounds, mode);
          } else {
            Eigen::Matrix3Xd one(3, 1);
            one << r.next.dx_m, r.next.dv_mps, r.next.soc;
            Eigen::VectorXd out(1);
            set.Evaluate(k + 1, one, out);
            v = out(0);
          }
          if (r.fuel_g + v < best) {
            best = r.fuel_g + v;
            best_u = Input{w, dT};
          }
        }
      }
      ASSERT_EQ(status[static_cast<std::size_t>(i)], TargetStatus::kOk);
      EXPECT_NEAR(targets(i), best, 1e-9 * (1.0 + best)) << "k " << k << " sample " << i;
      EXPECT_EQ(argmin[static_cast<std::size_t>(i)].w_e_rad_s, best_u.w_e_rad_s);
      EXPECT_EQ(argmin[static_cast<std::size_t>(i)].dT_Nm, best_u.dT_Nm);
    }
  }
}

// With phi replaced by the exact DP value function, the Bellman kernel at the DP nodes gives
// the DP's own backward-pass values (two implementations of Eq. (36): the DP's vectorised
// loops and the ADP's candidate search), and Algorithm 2 gives the DP trajectory. The kernel
// reads phi as the closed loop does (over the finite corners) and the backward pass prefers
// exact readings (dp.h), so they agree where the kernel's argmin reads V_{k+1} exactly and
// the kernel is at most the DP value elsewhere.
TEST(BellmanTest, WithDpValuesReproducesDp) {
  ProblemConfig cfg = SmallConfig();
  cfg.dp.dx_step_m = 0.5;
  cfg.dp.dv_step_mps = 0.5;
  cfg.dp.soc_step = 0.002;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  DpSolveReport report;
  const DpValueFunction dp = SolveDp(model, reach, mode, 2, &report);
  const DpGrid& g = dp.grid();
  int agree = 0;  // nodes where the kernel's argmin reads V_{k+1} exactly
  int below = 0;
  for (int k : {0, 3, model.steps() - 1}) {
    std::vector<State> nodes;
    std::vector<double> expected;
    for (std::size_t i = 0; i < g.dx_m.size(); ++i) {
      for (std::size_t j = 0; j < g.dv_mps.size(); ++j) {
        for (int s = 0; s < g.nsoc; s += 3) {
          const double v = dp.At(k, i, j, s);
          if (!std::isfinite(v)) continue;
          nodes.push_back(State{g.dx_m[i], g.dv_mps[j], g.soc_lo + s * g.soc_step});
          expected.push_back(v);
        }
      }
    }
    ASSERT_GT(nodes.size(), 100u);
    Eigen::Matrix3Xd X(3, static_cast<Eigen::Index>(nodes.size()));
    for (std::size_t n = 0; n < nodes.size(); ++n) {
      X.col(static_cast<Eigen::Index>(n)) << nodes[n].dx_m, nodes[n].dv_mps, nodes[n].soc;
    }
    Eigen::VectorXd targets(X.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    ComputeBellmanTargets(model, reach, mode, k, X, k + 1 < model.steps() ? &dp : nullptr, 2,
                          targets, &argmin, &status);
    for (std::size_t n = 0; n < nodes.size(); ++n) {
      const double got = targets(static_cast<Eigen::Index>(n));
      const bool exact =
          k + 1 == model.steps() ||
          ExactReading(dp, k + 1, model.Step(k, nodes[n], argmin[n]).next);
      if (exact) {
        EXPECT_NEAR(got, expected[n], 1e-9) << "k " << k;
        ++agree;
      } else {
        EXPECT_LE(got, expected[n] + 1e-9) << "k " << k;
        ++below;
      }
    }
  }
  EXPECT_GT(agree, 100);
  EXPECT_GT(below, 0);
  // Algorithm 2 with the DP values: the plant trajectory's cost is the DP optimum's value at
  // x0 within the interpolation error (both the trajectory and V_0 use the same tables).
  const RolloutResult run = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), dp);
  ASSERT_TRUE(run.feasible) << run.reason;
  EXPECT_NEAR(run.fuel_g + run.terminal_penalty_g, dp.Value(0, InitialState(cfg, mode)), 0.5);
}

// The golden-section refinement of w_e never makes a decision worse than the grid argmin,
// stays within one grid step, and its input is admissible (X' in R(k+1)).
TEST(BellmanTest, RefinementNeverWorseAndAdmissible) {
  ProblemConfig cfg = SmallConfig();
  const VehicleModel grid_model(cfg, PriusEngine(), UddsWindow(190, 200));
  cfg.adp.refine_w_e = true;
  const VehicleModel refine_model(cfg, PriusEngine(), UddsWindow(190, 200));
  const ReachableSets reach = ReachableSets::Compute(grid_model, Mode::kFlexible, 2);
  const AdpModelSet set = TrainAdp(grid_model, reach, Mode::kFlexible, 2, nullptr);
  CandidateSet scratch;
  int improved = 0;
  for (int k : {0, 5, grid_model.steps() - 1}) {
    const Eigen::Matrix3Xd X = DrawSamples(reach, k, 40, 77);
    const CostToGo* phi = k + 1 < grid_model.steps() ? &set : nullptr;
    for (Eigen::Index i = 0; i < X.cols(); ++i) {
      const State x{X(0, i), X(1, i), X(2, i)};
      const Decision g = Decide(grid_model, reach, Mode::kFlexible, k, x, phi, &scratch);
      const Decision r = Decide(refine_model, reach, Mode::kFlexible, k, x, phi, &scratch);
      ASSERT_TRUE(g.found && r.found);
      EXPECT_LE(r.cost, g.cost);
      EXPECT_EQ(r.u.dT_Nm, g.u.dT_Nm);
      EXPECT_LE(std::abs(r.u.w_e_rad_s - g.u.w_e_rad_s), cfg.input_grid.w_e_step_rad_s + 1e-9);
      const StepResult s = refine_model.Step(k, x, r.u);
      ASSERT_TRUE(s.feasible());
      EXPECT_TRUE(reach.Contains(k + 1, s.next));
      improved += r.cost < g.cost;
    }
  }
  EXPECT_GT(improved, 0);  // it does something
}

TEST(AdpTest, SameModelsWithOneAndTwoThreads) {
  const ProblemConfig cfg = SmallConfig();
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 1);
    const AdpModelSet one = TrainAdp(model, reach, mode, 1, nullptr);
    const AdpModelSet two = TrainAdp(model, reach, mode, 2, nullptr);
    EXPECT_EQ(io::ModelSetDigest(one), io::ModelSetDigest(two)) << ToString(mode);
    for (int k = 0; k < model.steps(); ++k) {
      ASSERT_EQ(one.net(k).params(), two.net(k).params()) << "k " << k;
    }
  }
}

// A focus keeps the first draws (the uniform ones, bit for bit) and puts the last
// round(fraction * h) inside R(k) and the step's window; a window that misses R(k) falls back
// to R(k).
TEST(AdpTest, FocusedDrawsKeepTheUniformOnesAndFillTheWindow) {
  const ProblemConfig cfg = SmallConfig();
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const int k = 2;
  SampleFocus focus;
  focus.fraction = 0.3;
  focus.windows.assign(static_cast<std::size_t>(model.steps()),
                       StateBox{{-0.4, 0.3}, {-0.2, 0.25}, {0.595, 0.605}});
  const Eigen::Matrix3Xd plain = DrawSamples(reach, k, 200, 9);
  const Eigen::Matrix3Xd focused = DrawSamples(reach, k, 200, 9, &focus);
  ASSERT_EQ(focused.cols(), 200);
  const StateBox& w = focus.windows[static_cast<std::size_t>(k)];
  for (Eigen::Index i = 0; i < 200; ++i) {
    const State x{focused(0, i), focused(1, i), focused(2, i)};
    EXPECT_TRUE(reach.Contains(k, x)) << i;
    const bool in_window =
        w.dx_m.Contains(x.dx_m) && w.dv_mps.Contains(x.dv_mps) && w.soc.Contains(x.soc);
    if (i < 140) {
      EXPECT_EQ(focused.col(i), plain.col(i)) << i;
    } else {
      EXPECT_TRUE(in_window) << i;
    }
  }
  // The uniform draws rarely fall in a window of this size: the focus does something.
  int plain_inside = 0;
  for (Eigen::Index i = 140; i < 200; ++i) {
    plain_inside += w.dx_m.Contains(plain(0, i)) && w.dv_mps.Contains(plain(1, i)) &&
                    w.soc.Contains(plain(2, i));
  }
  EXPECT_LT(plain_inside, 10);

  SampleFocus away = focus;
  away.windows.assign(static_cast<std::size_t>(model.steps()),
                      StateBox{{10.0, 11.0}, {0.0, 1.0}, {0.5, 0.7}});
  const Eigen::Matrix3Xd fallback = DrawSamples(reach, k, 200, 9, &away);
  for (Eigen::Index i = 0; i < 200; ++i) {
    EXPECT_TRUE(reach.Contains(k, State{fallback(0, i), fallback(1, i), fallback(2, i)}));
  }
  EXPECT_EQ(fallback.leftCols(140), plain.leftCols(140));
}

// Sampling along the controller's trajectory (adp.focus_passes): the second pass is trained
// on draws around the first pass's run, the models are the same bits with one or two threads,
// and they are not the uniform pass's models.
TEST(AdpTest, FocusPassesAreDeterministicAndTrainOnTheRun) {
  ProblemConfig cfg = SmallConfig();
  cfg.adp.focus_passes = 1;
  cfg.adp.focus_fraction = 0.5;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  ProblemConfig uniform_cfg = cfg;
  uniform_cfg.adp.focus_passes = 0;
  const VehicleModel uniform_model(uniform_cfg, PriusEngine(), UddsWindow(190, 198));
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 1);
    std::vector<AdpStepReport> reports;
    const AdpModelSet one = TrainAdp(model, reach, mode, 1, &reports);
    const AdpModelSet two = TrainAdp(model, reach, mode, 2, nullptr);
    const AdpModelSet uniform = TrainAdp(uniform_model, reach, mode, 2, nullptr);
    EXPECT_EQ(io::ModelSetDigest(one), io::ModelSetDigest(two)) << ToString(mode);
    EXPECT_NE(io::ModelSetDigest(one), io::ModelSetDigest(uniform)) << ToString(mode);
    const int n = model.steps();
    ASSERT_EQ(static_cast<int>(reports.size()), 2 * n);
    for (int i = 0; i < 2 * n; ++i) {
      EXPECT_EQ(reports[static_cast<std::size_t>(i)].pass, i < n ? 0 : 1);
      EXPECT_EQ(reports[static_cast<std::size_t>(i)].step, n - 1 - i % n);
    }
    // The second pass is the first pass's run, focused: rebuild it by hand.
    const RolloutResult run = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), uniform,
                                            ClosedLoopOptionsFrom(cfg));
    ASSERT_TRUE(run.feasible) << run.reason;
    const SampleFocus focus = FocusOn(run, n, cfg.adp);
    ASSERT_EQ(static_cast<int>(focus.windows.size()), n);
    EXPECT_DOUBLE_EQ(focus.windows[0].soc.lo, cfg.initial_state[2] - cfg.adp.focus_half_width_soc);
    const AdpModelSet by_hand = TrainAdpPass(model, reach, mode, 2, &focus, 1, nullptr);
    EXPECT_EQ(io::ModelSetDigest(by_hand), io::ModelSetDigest(one)) << ToString(mode);
  }
}

// SmallConfig with a coarse DP grid (the exact tail is a DP).
ProblemConfig SmallTailConfig(int tail_steps) {
  ProblemConfig cfg = SmallConfig();
  cfg.dp.dx_step_m = 0.5;
  cfg.dp.dv_step_mps = 0.25;
  cfg.dp.soc_step = 0.002;
  cfg.adp.exact_tail_steps = tail_steps;
  return cfg;
}

// adp.exact_tail_steps = M: phi_k for the last M steps is the DP's own V_k (the same bits as
// the whole DP pass). The first network, phi_{N-M-1}, is the fit of the targets computed
// through V_{N-M}, warm-started from the chain of networks fitted on the tail's steps (each to
// its targets through V_{k+1}, from the one after it), rebuilt here by hand. The models are
// the same bits with one or two threads.
TEST(ExactTailTest, TailIsTheDpAndTheFirstNetworkIsFittedThroughIt) {
  const ProblemConfig cfg = SmallTailConfig(3);
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  const int n = model.steps();
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    std::vector<AdpStepReport> reports;
    const AdpModelSet set = TrainAdp(model, reach, mode, 2, &reports);
    ASSERT_EQ(set.tail_start(), n - 3);
    EXPECT_TRUE(set.Complete());
    ASSERT_EQ(static_cast<int>(reports.size()), n - 3);
    EXPECT_EQ(reports.front().step, n - 4);
    for (int k = n - 3; k < n; ++k) EXPECT_FALSE(set.Has(k)) << k;
    for (int k = 0; k < n - 3; ++k) EXPECT_TRUE(set.Has(k)) << k;

    const DpValueFunction whole = SolveDp(model, reach, mode, 2, nullptr);
    for (int k = n - 3; k < n; ++k) {
      const Eigen::Matrix3Xd X = DrawSamples(reach, k, 200, 77);  // inside R(k): finite values
      Eigen::VectorXd got(X.cols());
      set.Evaluate(k, X, got);
      EXPECT_TRUE(got.allFinite()) << k;
      for (Eigen::Index i = 0; i < X.cols(); ++i) {
        const double want = whole.Value(k, State{X(0, i), X(1, i), X(2, i)});
        if (std::isinf(want)) {
          EXPECT_TRUE(std::isinf(got(i))) << k << " " << i;
        } else {
          EXPECT_EQ(got(i), want) << k << " " << i;  // bit for bit
        }
      }
    }

    std::optional<Mlp> chain;
    Mlp by_hand(AdpModelSet::Inputs(mode), cfg.adp.hidden_layers);
    FitSummary fit;
    for (int j = n - 1; j >= n - 4; --j) {
      const Eigen::Matrix3Xd S = DrawSamples(reach, j, cfg.adp.samples_per_step, cfg.adp.seed);
      Eigen::VectorXd targets(S.cols());
      std::vector<Input> argmin;
      std::vector<TargetStatus> status;
      ComputeBellmanTargets(model, reach, mode, j, S, j + 1 < n ? &whole : nullptr, 1, targets,
                            &argmin, &status);
      by_hand = FitStep(cfg, mode, j, S, targets, status, chain ? &*chain : nullptr, &fit);
      chain = by_hand;
    }
    const int k = n - 4;
    EXPECT_EQ(set.net(k).params(), by_hand.params()) << ToString(mode);
    EXPECT_EQ(set.fit(k).iterations, fit.iterations);

    const AdpModelSet one = TrainAdp(model, reach, mode, 1, nullptr);
    EXPECT_EQ(io::ModelSetDigest(one), io::ModelSetDigest(set)) << ToString(mode);
    const Eigen::Matrix3Xd X = DrawSamples(reach, n - 2, 50, 5);
    Eigen::VectorXd a(X.cols()), b(X.cols());
    one.Evaluate(n - 2, X, a);
    set.Evaluate(n - 2, X, b);
    EXPECT_EQ(a, b);

    // Without warm starts there is no chain: phi_{N-M-1} is the cold fit of the same targets.
    ProblemConfig cold_cfg = cfg;
    cold_cfg.adp.warm_start = false;
    const VehicleModel cold_model(cold_cfg, PriusEngine(), UddsWindow(190, 198));
    std::vector<AdpStepReport> cold_reports;
    int progress_calls = 0;
    const AdpModelSet cold =
        TrainAdp(cold_model, reach, mode, 2, &cold_reports,
                 [&](const AdpStepReport& r, int total) {
                   EXPECT_FALSE(r.warm_start_only);
                   EXPECT_EQ(total, n - 3);
                   ++progress_calls;
                 });
    EXPECT_EQ(progress_calls, n - 3);
    const Eigen::Matrix3Xd S = DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed);
    Eigen::VectorXd targets(S.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    ComputeBellmanTargets(cold_model, reach, mode, k, S, &whole, 1, targets, &argmin, &status);
    FitSummary cold_fit;
    EXPECT_EQ(cold.net(k).params(),
              FitStep(cold_cfg, mode, k, S, targets, status, nullptr, &cold_fit).params());
  }
}

// TrainAdpPass takes the config's tail and no other.
TEST(ExactTailTest, PassRefusesATailOtherThanTheConfigs) {
  const ProblemConfig cfg = SmallTailConfig(2);
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 196));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  EXPECT_THROW(TrainAdpPass(model, reach, Mode::kFixed, 1, nullptr, 0, nullptr),
               std::invalid_argument);
  const std::shared_ptr<const DpValueFunction> three = std::make_shared<const DpValueFunction>(
      SolveDp(model, reach, Mode::kFixed, 1, nullptr, {}, model.steps() - 3));
  EXPECT_THROW(TrainAdpPass(model, reach, Mode::kFixed, 1, nullptr, 0, nullptr, {}, three),
               std::invalid_argument);
}

// A tail as long as the horizon (or longer: it is clamped) leaves no network, and Algorithm 2
// on the set is the DP's own closed loop, input for input.
TEST(ExactTailTest, WholeHorizonTailIsTheDp) {
  const ProblemConfig cfg = SmallTailConfig(1000);
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  std::vector<AdpStepReport> reports;
  const AdpModelSet set = TrainAdp(model, reach, mode, 2, &reports);
  EXPECT_EQ(set.tail_start(), 0);
  EXPECT_TRUE(reports.empty());
  EXPECT_TRUE(set.Complete());
  const DpValueFunction dp = SolveDp(model, reach, mode, 2, nullptr);
  const State x0 = InitialState(cfg, mode);
  const RolloutResult a = RunClosedLoop(model, reach, mode, x0, set);
  const RolloutResult b = RunClosedLoop(model, reach, mode, x0, dp);
  ASSERT_TRUE(a.feasible) << a.reason;
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
    EXPECT_EQ(a.trajectory[i].u.w_e_rad_s, b.trajectory[i].u.w_e_rad_s) << i;
    EXPECT_EQ(a.trajectory[i].u.dT_Nm, b.trajectory[i].u.dT_Nm) << i;
  }
  EXPECT_EQ(a.fuel_g, b.fuel_g);
  EXPECT_EQ(set.MemoryBytes(), dp.MemoryBytes());
}

// The model file of a set with a tail holds its networks and says where the tail starts; read
// back, the tail is declared (the set incomplete) until its values are attached.
TEST(ExactTailTest, ModelFileHoldsTheNetworksAndDeclaresTheTail) {
  const ProblemConfig cfg = SmallTailConfig(2);
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 196));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  const AdpModelSet set = TrainAdp(model, reach, mode, 2, nullptr);
  const std::string path = test::MakeTempDir("pf-tail") + "/model_set.json";
  io::SaveModelSetJson(path, set, "c", "y");
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\"exact_tail_steps\":2"), std::string::npos);
  AdpModelSet back = io::LoadModelSetJson(path, "c", "y");
  EXPECT_EQ(back.tail_start(), model.steps() - 2);
  EXPECT_FALSE(back.Complete());
  back.SetExactTail(SolveExactTail(model, reach, mode, 1));
  EXPECT_TRUE(back.Complete());
  EXPECT_EQ(io::ModelSetDigest(back), io::ModelSetDigest(set));
  for (int k = 0; k < back.tail_start(); ++k) EXPECT_EQ(back.net(k).params(), set.net(k).params());

  // The digest covers where the tail starts: the same networks with the later steps missing
  // instead of exact is another set.
  AdpModelSet missing(mode, model.steps(), set.clamp_nonnegative(), set.log_scale_g());
  for (int k = 0; k < set.tail_start(); ++k) missing.Set(k, set.net(k), set.fit(k));
  EXPECT_NE(io::ModelSetDigest(missing), io::ModelSetDigest(set));

  // A file whose models do not fill the steps before its tail is refused, naming the count.
  std::string shorter = text;
  const std::string key = "\"exact_tail_steps\":2";
  shorter.replace(shorter.find(key), key.size(), "\"exact_tail_steps\":1");
  try {
    io::ParseModelSetJson(shorter, "f.json", "c", "y");
    FAIL() << "accepted";
  } catch (const io::LoadError& e) {
    EXPECT_THAT(std::string(e.what()),
                ::testing::HasSubstr("field 'models' must hold " +
                                     std::to_string(model.steps() - 1) + " entries"));
  }
}

// An ensemble stored as one block-diagonal network evaluates to the members' mean, and each
// member comes back out of it.
TEST(EnsembleTest, StoredNetworkIsTheMeanAndGivesBackItsMembers) {
  const std::vector<int> hidden{5, 4};
  MlpNormalization norm;
  norm.input_offset = Eigen::Vector3d(0.0, 0.0, 0.6);
  norm.input_scale = Eigen::Vector3d(3.5, 2.5, 0.1);
  norm.output_offset = 12.0;
  norm.output_scale = 7.5;
  std::vector<Mlp> members;
  for (std::uint64_t m = 0; m < 3; ++m) {
    Mlp net(3, hidden);
    net.InitializeNguyenWidrow(100 + m);
    net.mutable_b(2)(0) = 0.3 * static_cast<double>(m) - 0.2;  // distinct output biases
    net.set_normalization(norm);
    members.push_back(net);
  }
  const Mlp stored = internal::MergeEnsemble(members);
  EXPECT_EQ(stored.layer_sizes(), (std::vector<int>{3, 15, 12, 1}));
  Eigen::Matrix3Xd X(3, 50);
  CounterRng rng(4, 5, 6);
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    X.col(i) << 7.0 * rng.Uniform() - 3.5, 5.0 * rng.Uniform() - 2.5, 0.5 + 0.2 * rng.Uniform();
  }
  MlpWorkspace ws;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(X.cols());
  Eigen::VectorXd y(X.cols());
  for (const Mlp& m : members) {
    m.Evaluate(X, y, &ws);
    mean += y / 3.0;
  }
  MlpWorkspace ws_stored;
  stored.Evaluate(X, y, &ws_stored);
  for (Eigen::Index i = 0; i < X.cols(); ++i) EXPECT_NEAR(y(i), mean(i), 1e-12) << i;
  for (int m = 0; m < 3; ++m) {
    const Mlp back = internal::EnsembleMember(stored, hidden, 3, m);
    const Mlp& orig = members[static_cast<std::size_t>(m)];
    EXPECT_EQ(back.layer_sizes(), orig.layer_sizes());
    for (int l = 0; l < 2; ++l) {
      EXPECT_EQ(back.W(l), orig.W(l)) << "member " << m << " layer " << l;
      EXPECT_EQ(back.b(l), orig.b(l)) << "member " << m << " layer " << l;
    }
    EXPECT_LT((back.W(2) - orig.W(2)).cwiseAbs().maxCoeff(), 1e-15);
    // The output bias is the members' mean: (-0.2 + 0.1 + 0.4) / 3.
    EXPECT_NEAR(back.b(2)(0), 0.1, 1e-15);
    EXPECT_EQ(back.normalization().output_scale, 7.5);
  }
}

// adp.ensemble_size = K: member 0 is the fit of the single network (same initialisation,
// same targets), the others are fitted from their own initialisations, and the stored network
// is their mean; the models are the same bits with any threads (1: members in turn; 2 and 3:
// side by side, a thread each; 4, more threads than members: in turn, 4 threads each).
TEST(EnsembleTest, MembersAreIndependentFitsOfTheSameTargets) {
  ProblemConfig cfg = SmallConfig();
  cfg.adp.warm_start = false;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 198));
  const Mode mode = Mode::kFlexible;
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  const int k = model.steps() - 1;
  const Eigen::Matrix3Xd X = DrawSamples(reach, k, cfg.adp.samples_per_step, cfg.adp.seed);
  Eigen::VectorXd targets(X.cols());
  std::vector<Input> argmin;
  std::vector<TargetStatus> status;
  ComputeBellmanTargets(model, reach, mode, k, X, nullptr, 2, targets, &argmin, &status);
  FitSummary single_fit;
  const Mlp single = FitStep(cfg, mode, k, X, targets, status, nullptr, &single_fit);
  ProblemConfig ens = cfg;
  ens.adp.ensemble_size = 3;
  FitSummary ens_fit;
  const Mlp stored = FitStep(ens, mode, k, X, targets, status, nullptr, &ens_fit, {}, 1);
  const Mlp stored2 = FitStep(ens, mode, k, X, targets, status, nullptr, nullptr, {}, 2);
  EXPECT_EQ(stored.params(), stored2.params());
  for (int threads : {3, 4}) {
    FitSummary fit;
    const Mlp again = FitStep(ens, mode, k, X, targets, status, nullptr, &fit, {}, threads);
    EXPECT_EQ(again.params(), stored.params()) << threads << " threads";
    EXPECT_EQ(fit.iterations, ens_fit.iterations) << threads << " threads";
    EXPECT_EQ(fit.train_rmse, ens_fit.train_rmse) << threads << " threads";
  }
  EXPECT_EQ(stored.hidden(), (std::vector<int>{18}));
  const Mlp m0 = internal::EnsembleMember(stored, cfg.adp.hidden_layers, 3, 0);
  const Mlp m1 = internal::EnsembleMember(stored, cfg.adp.hidden_layers, 3, 1);
  EXPECT_EQ(m0.W(0), single.W(0));
  EXPECT_EQ(m0.b(0), single.b(0));
  EXPECT_NE(m1.W(0), single.W(0));
  EXPECT_GE(ens_fit.iterations, single_fit.iterations);
  EXPECT_TRUE(std::isfinite(ens_fit.train_rmse));
  // A ring of members in a TrainAdp run: every step's stored network has the ensemble's shape.
  const VehicleModel ens_model(ens, PriusEngine(), UddsWindow(190, 198));
  ProblemConfig warm = ens;
  warm.adp.warm_start = true;
  const VehicleModel warm_model(warm, PriusEngine(), UddsWindow(190, 198));
  const AdpModelSet one = TrainAdp(warm_model, reach, mode, 1, nullptr);
  const AdpModelSet two = TrainAdp(warm_model, reach, mode, 2, nullptr);
  EXPECT_EQ(io::ModelSetDigest(one), io::ModelSetDigest(two));
  for (int j = 0; j < one.steps(); ++j) EXPECT_EQ(one.net(j).hidden(), (std::vector<int>{18}));
}

TEST(AdpTest, ModelSetRoundTripsThroughJson) {
  const ProblemConfig cfg = SmallConfig();
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(190, 195));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const AdpModelSet set = TrainAdp(model, reach, Mode::kFlexible, 2, nullptr);
  const std::string dir = test::MakeTempDir("pf-models");
  const std::string path = dir + "/model_set.json";
  io::SaveModelSetJson(path, set, "cfg-digest", "cycle-digest");
  const AdpModelSet back = io::LoadModelSetJson(path, "cfg-digest", "cycle-digest");
  EXPECT_EQ(io::ModelSetDigest(back), io::ModelSetDigest(set));
  for (int k = 0; k < set.steps(); ++k) EXPECT_EQ(back.net(k).params(), set.net(k).params());
  try {
    io::LoadModelSetJson(path, "other-config", "cycle-digest");
    FAIL() << "loading for another config must fail";
  } catch (const io::LoadError& e) {
    EXPECT_NE(std::string(e.what()).find("trained for another config"), std::string::npos);
  }
}

// Algorithm 1 + 2 end to end on a 30 s window where the engine must run (UDDS 190-220 s),
// with the default config (h = 1000, 8-8 tanh networks). The controller's fuel and terminal
// state come from the plant; kappa is fitted once and used for every run.
//
// Tolerances, from measurements on this window: the fixed-demand ADP is a 1-D fit and lands
// within 0.2 % of DP. Flexible ADP fits a 3-D value function with walls up to gamma = 100 g
// from ~1000 samples; over seeds 1, 2, 3 its Fuel_comp was 26.33, 26.81 and 28.20 g against
// 26.56 g for the 3-D DP (itself on a 0.25 m x 0.25 m/s grid, so ADP can beat it) and 28.18 g
// for fixed ADP. Hence: within 8 % of DP, and not worse than fixed ADP by more than 0.5 %
// (seed 3 ties it); the default seed is 1.
TEST(AdpTest, EndToEndThirtySeconds) {
  ProblemConfig cfg;
  const DriveCycle cycle = UddsWindow(190, 220);
  const VehicleModel model(cfg, PriusEngine(), cycle);
  const KappaFit kappa = FitKappa(cfg, PriusEngine(), cycle, DefaultKappaTargets(cfg), 0.002, 2);
  ASSERT_TRUE(kappa.ok);
  double comp[2][2] = {{0, 0}, {0, 0}};  // [mode][method: 0 adp, 1 dp]
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    const AdpModelSet set = TrainAdp(model, reach, mode, 2, nullptr);
    const RolloutResult adp = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), set);
    ASSERT_TRUE(adp.feasible) << adp.reason;
    EXPECT_TRUE(std::isfinite(TerminalPenalty(adp.terminal, cfg.bounds, mode)));
    // Physically consistent step by step: re-stepping the plant reproduces every state.
    for (std::size_t k = 0; k + 1 < adp.trajectory.size(); ++k) {
      const StepResult r =
          model.Step(static_cast<int>(k), adp.trajectory[k].x, adp.trajectory[k].u);
      ASSERT_TRUE(r.feasible());
      EXPECT_EQ(r.next.soc, adp.trajectory[k + 1].x.soc);
      EXPECT_EQ(r.next.dx_m, adp.trajectory[k + 1].x.dx_m);
      EXPECT_NEAR(adp.trajectory[k + 1].fuel_cum_g, adp.trajectory[k].fuel_cum_g + r.fuel_g,
                  1e-12);
    }
    DpSolveReport report;
    const DpValueFunction values = SolveDp(model, reach, mode, 2, &report);
    const RolloutResult dp = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), values);
    ASSERT_TRUE(dp.feasible) << dp.reason;
    const int m = mode == Mode::kFlexible;
    comp[m][0] = CompensatedFuel_g(adp.fuel_g, kappa.kappa_g_per_unit_soc, adp.terminal.soc, 0.6);
    comp[m][1] = CompensatedFuel_g(dp.fuel_g, kappa.kappa_g_per_unit_soc, dp.terminal.soc, 0.6);
  }
  EXPECT_NEAR(comp[0][0], comp[0][1], 0.02 * comp[0][1]) << "fixed: ADP vs DP";
  EXPECT_NEAR(comp[1][0], comp[1][1], 0.08 * comp[1][1]) << "flexible: ADP vs DP";
  EXPECT_LE(comp[1][0], 1.005 * comp[0][0]) << "flexible ADP vs fixed ADP";
  EXPECT_LT(comp[1][1], comp[0][1]) << "flexible DP vs fixed DP";
}

}  // namespace
}  // namespace powerflex
