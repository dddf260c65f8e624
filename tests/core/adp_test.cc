// ADP: Bellman targets against brute force and against the DP backward pass, determinism,
// and Algorithm 1 + 2 end to end.

#include "powerflex/core/adp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "powerflex/core/dp.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/model_set_io.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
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
// loops and the ADP's candidate search), and Algorithm 2 gives the DP trajectory.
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
      EXPECT_NEAR(targets(static_cast<Eigen::Index>(n)), expected[n], 1e-9) << "k " << k;
    }
  }
  // Algorithm 2 with the DP values: the plant trajectory's cost is the DP optimum's value at
  // x0 within the interpolation error (both the trajectory and V_0 use the same tables).
  const RolloutResult run = RunController(model, reach, mode, InitialState(cfg, mode), dp);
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
    const RolloutResult adp = RunController(model, reach, mode, InitialState(cfg, mode), set);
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
    const RolloutResult dp = RunController(model, reach, mode, InitialState(cfg, mode), values);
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
