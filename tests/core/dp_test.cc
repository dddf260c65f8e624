// Exact grid DP against closed forms and exhaustive enumeration, and fixed vs flexible.

#include "powerflex/core/dp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>

#include "powerflex/core/controller.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::MakeCycle;
using test::PriusEngine;
using test::ExactReading;
using test::UddsWindow;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A toy with a known cost-to-go: standing still with no rolling resistance (T_d = 0) and one
// engine speed. Each engine-on step charges exactly delta (P_batt = -mu_g T_e w_e) for fuel c;
// off steps change nothing. With the SoC grid step equal to delta, nodes map onto nodes and
//   V_0(s) = min over j = 0..N of  j c + psi(s + j delta).
TEST(DpTest, StandstillSingleIntegratorClosedForm) {
  ProblemConfig cfg;
  cfg.vehicle.rolling_coeff = 0.0;
  cfg.bounds.w_e_rad_s = Interval{0.0, 200.0};
  cfg.input_grid.w_e_step_rad_s = 200.0;  // grid {0, 200}
  const int n = 6;
  const DriveCycle cycle = MakeCycle(std::vector<double>(n + 1, 0.0));
  VehicleModel probe(cfg, PriusEngine(), cycle);
  ASSERT_EQ(probe.engine_speed_grid().size(), 2u);
  const StepResult on = probe.Step(0, State{0, 0, 0.55}, Input{200.0, 0.0});
  ASSERT_TRUE(on.feasible());
  const double delta = on.next.soc - 0.55;
  const double c = on.fuel_g;
  // P_batt = -mu_g T_e w_e (the whole engine power through the generator).
  EXPECT_NEAR(on.pt.P_batt_W, -0.9 * on.pt.T_e_Nm * 200.0, 1e-9);
  ASSERT_GT(delta, 0.003);
  cfg.dp.fixed_soc_step = delta;
  const VehicleModel model(cfg, PriusEngine(), cycle);
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  DpSolveReport report;
  const DpValueFunction v = SolveDp(model, reach, Mode::kFixed, 1, &report);
  int compared = 0;
  for (int node = 0; node < v.grid().nsoc; ++node) {
    const double s = v.grid().soc_lo + node * delta;
    if (!reach.Contains(0, State{0, 0, s})) {
      EXPECT_TRUE(std::isinf(v.At(0, 0, 0, node)));
      continue;
    }
    double expected = kInf;
    for (int j = 0; j <= n; ++j) {
      expected = std::min(expected, j * c + TerminalPenalty(State{0, 0, s + j * delta},
                                                            cfg.bounds, Mode::kFixed));
    }
    ASSERT_TRUE(std::isfinite(expected)) << "s " << s;
    EXPECT_NEAR(v.At(0, 0, 0, node), expected, 1e-6) << "s " << s;
    ++compared;
  }
  EXPECT_GT(compared, 30);
  // From SoC 0.55 the rollout charges just enough (or pays the penalty) as the closed form.
  cfg.initial_state = {0.0, 0.0, 0.55};
  const VehicleModel m55(cfg, PriusEngine(), cycle);
  const RolloutResult run = RunClosedLoop(m55, reach, Mode::kFixed, State{0, 0, 0.55}, v);
  ASSERT_TRUE(run.feasible) << run.reason;
  double best = kInf;
  for (int j = 0; j <= n; ++j) {
    best = std::min(best, j * c + TerminalPenalty(State{0, 0, 0.55 + j * delta}, cfg.bounds,
                                                  Mode::kFixed));
  }
  EXPECT_NEAR(run.fuel_g + run.terminal_penalty_g, best, 1e-6);
}

// One step to go: V_{N-1} at every node equals the exhaustive minimum over the input grid.
TEST(DpTest, LastStepEqualsExhaustiveMinimum) {
  ProblemConfig cfg;
  cfg.dp.dx_step_m = 0.5;
  cfg.dp.dv_step_mps = 0.5;
  cfg.dp.soc_step = 0.005;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(30, 31));
  ASSERT_EQ(model.steps(), 1);
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  DpSolveReport report;
  const DpValueFunction v = SolveDp(model, reach, Mode::kFlexible, 2, &report);
  const DpGrid& g = v.grid();
  int finite = 0;
  for (std::size_t i = 0; i < g.dx_m.size(); ++i) {
    for (std::size_t j = 0; j < g.dv_mps.size(); ++j) {
      for (int s = 0; s < g.nsoc; ++s) {
        const State x{g.dx_m[i], g.dv_mps[j], g.soc_lo + s * g.soc_step};
        double brute = kInf;
        if (reach.Contains(0, x)) {
          for (double dT : model.torque_deviation_grid()) {
            for (double w : model.engine_speed_grid()) {
              const StepResult r = model.Step(0, x, Input{w, dT});
              if (!r.feasible() || !reach.Contains(1, r.next)) continue;
              brute = std::min(brute,
                               r.fuel_g + TerminalPenalty(r.next, cfg.bounds, Mode::kFlexible));
            }
          }
        }
        if (std::isinf(brute)) {
          EXPECT_TRUE(std::isinf(v.At(0, i, j, s)));
        } else {
          EXPECT_NEAR(v.At(0, i, j, s), brute, 1e-9);
          ++finite;
        }
      }
    }
  }
  EXPECT_GT(finite, 1000);
}

// Three steps of fixed demand: every one of the 32^3 input sequences, stepped through the
// plant, gives the true optimum over the grid; the DP rollout cannot beat it and, with a fine
// SoC grid, comes within a small interpolation error of it.
TEST(DpTest, FixedDemandRolloutAgainstEnumeration) {
  ProblemConfig cfg;
  cfg.initial_state = {0.0, 0.0, 0.587};  // just below the zero-cost band: charging pays
  cfg.dp.fixed_soc_step = 0.0001;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(60, 63));
  ASSERT_EQ(model.steps(), 3);
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, 1);
  DpSolveReport report;
  const DpValueFunction v = SolveDp(model, reach, Mode::kFixed, 1, &report);
  const State x0{0, 0, 0.587};
  const RolloutResult run = RunClosedLoop(model, reach, Mode::kFixed, x0, v);
  ASSERT_TRUE(run.feasible) << run.reason;
  const double dp_cost = run.fuel_g + run.terminal_penalty_g;

  const std::vector<double>& w = model.engine_speed_grid();
  double best = kInf;
  std::function<void(int, State, double)> search = [&](int k, State x, double fuel) {
    if (k == model.steps()) {
      best = std::min(best, fuel + TerminalPenalty(x, cfg.bounds, Mode::kFixed));
      return;
    }
    for (double we : w) {
      const StepResult r = model.Step(k, x, Input{we, 0.0});
      if (r.feasible()) search(k + 1, r.next, fuel + r.fuel_g);
    }
  };
  search(0, x0, 0.0);
  ASSERT_TRUE(std::isfinite(best));
  EXPECT_GE(dp_cost, best - 1e-9);
  // SoC grid 1e-4 with psi's slope of 100 g / 0.06 = 1667 g per unit SoC: the interpolation
  // error of V is at most about 1667 * 1e-4 / 4 = 0.04 g per step near a kink.
  EXPECT_LE(dp_cost, best + 0.15) << "dp " << dp_cost << " enumeration " << best;
}

// Fixed demand is the special case dT_d = 0 of flexible demand, so the flexible optimum is
// no worse. Both DPs are approximations (the flexible grid is coarse), hence the tolerance.
TEST(DpTest, FlexibleNoWorseThanFixedAndEndsInTerminalSet) {
  ProblemConfig cfg;
  cfg.dp.dx_step_m = 0.5;
  cfg.dp.dv_step_mps = 0.5;
  cfg.dp.soc_step = 0.001;
  cfg.dp.fixed_soc_step = 0.001;  // the same SoC nodes in both modes
  cfg.reach.cell_dx_m = 0.1;
  cfg.reach.cell_dv_mps = 0.1;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(40, 60));
  double cost[2] = {0, 0};
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    DpSolveReport report;
    const DpValueFunction v = SolveDp(model, reach, mode, 2, &report);
    const RolloutResult run = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), v);
    ASSERT_TRUE(run.feasible) << ToString(mode) << ": " << run.reason;
    EXPECT_TRUE(std::isfinite(TerminalPenalty(run.terminal, cfg.bounds, mode)));
    EXPECT_GT(report.value_memory_bytes, 0u);
    cost[mode == Mode::kFlexible] = run.fuel_g + run.terminal_penalty_g;
  }
  EXPECT_LE(cost[1], cost[0] + 0.05) << "flexible " << cost[1] << " fixed " << cost[0];
}

TEST(DpTest, ThreadCountDoesNotChangeValues) {
  ProblemConfig cfg;
  cfg.dp.dx_step_m = 0.5;
  cfg.dp.dv_step_mps = 0.5;
  cfg.dp.soc_step = 0.005;
  const VehicleModel model(cfg, PriusEngine(), UddsWindow(30, 34));
  const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
  const DpValueFunction a = SolveDp(model, reach, Mode::kFlexible, 1, nullptr);
  const DpValueFunction b = SolveDp(model, reach, Mode::kFlexible, 2, nullptr);
  const DpGrid& g = a.grid();
  for (int k = 0; k < model.steps(); ++k) {
    for (std::size_t i = 0; i < g.dx_m.size(); ++i) {
      for (std::size_t j = 0; j < g.dv_mps.size(); ++j) {
        for (int s = 0; s < g.nsoc; ++s) {
          const double x = a.At(k, i, j, s);
          const double y = b.At(k, i, j, s);
          ASSERT_TRUE(x == y || (std::isinf(x) && std::isinf(y)));
        }
      }
    }
  }
}

// The inner stages of the backward pass, node by node, against the Bellman backup computed
// here with DpValueFunction::Value (the interpolation the controller reads) for every grid
// input, by the rule of dp.h: V_k(node) = min over u with X' in R(k+1) whose reading of
// V_{k+1} is exact of fuel + V_{k+1}(X'), or over all u with X' in R(k+1) when none is. The
// exact minimum differs from the plain one on some nodes, so the rule is what is tested. SoC steps that do not
// divide the SoC box, so the top node lies below the bound and a successor above it has no
// value (braking charges for free, so some successors land there); 40 steps, so R(k) reaches
// the top of the box. Fixed demand: every inner stage; flexible: the first one.
TEST(DpTest, InnerStagesEqualBellmanBackupOfTheirOwnTables) {
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    ProblemConfig cfg;
    cfg.dp.fixed_soc_step = 0.0020855;  // 0.2 / step = 95.9: the top node 0.0019 below 0.7
    cfg.dp.soc_step = 0.0035;      // 0.2 / 0.0035 = 57.1
    cfg.dp.dx_step_m = 0.5;
    cfg.dp.dv_step_mps = 0.5;
    cfg.reach.cell_dx_m = 0.1;
    cfg.reach.cell_dv_mps = 0.1;
    const VehicleModel model(cfg, PriusEngine(), UddsWindow(200, 240));
    const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
    const DpValueFunction v = SolveDp(model, reach, mode, 2, nullptr);
    const DpGrid& g = v.grid();
    const double top = g.soc_lo + (g.nsoc - 1) * g.soc_step;
    ASSERT_GT(top, cfg.bounds.soc.hi - g.soc_step);
    ASSERT_LT(top, cfg.bounds.soc.hi - 1e-6);
    const std::vector<double> t_grid =
        mode == Mode::kFlexible ? model.torque_deviation_grid() : std::vector<double>{0.0};
    const int last = mode == Mode::kFixed ? model.steps() - 2 : 0;
    int finite = 0;
    int above_top = 0;
    int exact_differs = 0;
    int fallback = 0;
    for (int k = 0; k <= last; ++k) {
      for (std::size_t i = 0; i < g.dx_m.size(); ++i) {
        for (std::size_t j = 0; j < g.dv_mps.size(); ++j) {
          for (int s = 0; s < g.nsoc; ++s) {
            const State x{g.dx_m[i], g.dv_mps[j], g.soc_lo + s * g.soc_step};
            if (!reach.Contains(k, x)) continue;
            double brute_exact = kInf;
            double brute_any = kInf;
            for (double dT : t_grid) {
              for (double w : model.engine_speed_grid()) {
                const StepResult r = model.Step(k, x, Input{w, dT});
                if (!r.feasible() || !reach.Contains(k + 1, r.next)) continue;
                if (r.next.soc > top + 1e-9 * g.soc_step) ++above_top;
                const double c = r.fuel_g + v.Value(k + 1, r.next);
                brute_any = std::min(brute_any, c);
                const bool exact = ExactReading(v, k + 1, r.next);
                if (exact) brute_exact = std::min(brute_exact, c);
                // The table's own count of infinite corners agrees with this test's check.
                EXPECT_EQ(v.InfiniteCorners(k + 1, r.next) == 0, exact);
              }
            }
            if (std::isfinite(brute_exact) && brute_exact > brute_any + 1e-9) ++exact_differs;
            if (!std::isfinite(brute_exact) && std::isfinite(brute_any)) ++fallback;
            const double brute = std::isfinite(brute_exact) ? brute_exact : brute_any;
            const double got = v.At(k, i, j, s);
            if (std::isinf(brute)) {
              ASSERT_TRUE(std::isinf(got)) << ToString(mode) << " k " << k << " node " << i
                                           << "," << j << "," << s << ": " << got;
            } else {
              ASSERT_NEAR(got, brute, 1e-9 * std::max(1.0, brute))
                  << ToString(mode) << " k " << k << " node " << i << "," << j << "," << s;
              ++finite;
            }
          }
        }
      }
    }
    EXPECT_GT(finite, 100) << ToString(mode);
    // Both branches of the rule are taken (measured: fixed 17 and 5 nodes of 3646, flexible
    // 574 and 798 of 4332).
    EXPECT_GT(exact_differs, 0) << ToString(mode);
    EXPECT_GT(fallback, 0) << ToString(mode);
    if (mode == Mode::kFixed) {
      EXPECT_GT(above_top, 0) << "no successor above the top node";
    }
  }
}

// Grid convergence of the default 1-D DP (docs/results.md, grid study): refining the SoC grid
// below the default moves the closed-loop cost J = fuel + psi by at most max(0.2 %, 0.02 g)
// on a 60 s window and by at most 0.3 % on the whole UDDS (the default 5e-4 of before was
// 7.4 % off there: 185.9 g against 173.2 g, so this fails if the default is coarsened).
// J = fuel + psi of the DP's own closed loop on `cycle`.
double DpCost(const ProblemConfig& cfg, const DriveCycle& cycle, Mode mode) {
  const VehicleModel model(cfg, PriusEngine(), cycle);
  const ReachableSets reach = ReachableSets::Compute(model, mode, 2);
  const DpValueFunction v = SolveDp(model, reach, mode, 2, nullptr);
  const RolloutResult run = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), v);
  EXPECT_TRUE(run.feasible) << run.reason;
  return run.fuel_g + run.terminal_penalty_g;
}

double FixedDpCost(const ProblemConfig& cfg, const DriveCycle& cycle) {
  return DpCost(cfg, cycle, Mode::kFixed);
}

// `cfg` with the 3-D DP's grid step of one axis halved: 0 dx, 1 dv, 2 SoC.
ProblemConfig WithDpAxisHalved(ProblemConfig cfg, int axis) {
  if (axis == 0) cfg.dp.dx_step_m /= 2;
  if (axis == 1) cfg.dp.dv_step_mps /= 2;
  if (axis == 2) cfg.dp.soc_step /= 2;
  return cfg;
}

TEST(DpGridEndToEndTest, FixedDefaultIsConverged) {
  const ProblemConfig defaults;
  ProblemConfig fine = defaults;
  fine.dp.fixed_soc_step = defaults.dp.fixed_soc_step / 2;
  ProblemConfig finer = defaults;
  finer.dp.fixed_soc_step = defaults.dp.fixed_soc_step / 4;
  const DriveCycle window = UddsWindow(190, 250);
  const double j0 = FixedDpCost(defaults, window);
  for (const ProblemConfig* c : {&fine, &finer}) {
    const double j = FixedDpCost(*c, window);
    EXPECT_LE(std::abs(j0 - j), std::max(0.002 * j, 0.02)) << "step " << c->dp.fixed_soc_step;
  }
  const DriveCycle udds = io::LoadDriveCycleCsv(test::DataPath("cycle_udds.csv"));
  const double whole = FixedDpCost(defaults, udds);
  const double whole_fine = FixedDpCost(finer, udds);
  EXPECT_LE(std::abs(whole - whole_fine), 0.003 * whole_fine) << whole << " vs " << whole_fine;
  EXPECT_GT(whole, 150.0);  // the engine runs: this is not a trivially zero cost
  // The backward pass's exact readings (dp.h) converge even the step of 5e-4 that, read with
  // renormalised weights, rode the SoC floor of the box for most of the cycle: 185.94 g
  // (+7.4 %) then, 173.29 g (+0.08 %) now.
  ProblemConfig coarse = defaults;
  coarse.dp.fixed_soc_step = 5 * defaults.dp.fixed_soc_step;
  const double whole_coarse = FixedDpCost(coarse, udds);
  EXPECT_LE(std::abs(whole_coarse - whole_fine), 0.003 * whole_fine)
      << whole_coarse << " vs " << whole_fine;
}

// The same for the 3-D DP on a short window where the engine runs: refining each axis of the
// default grid in turn moves J by at most max(0.2 %, 0.02 g).
// DISABLED: it does not hold yet (issue 12, docs/results.md). Measured on UDDS 230-245 s with
// renormalised readings: J 5.986 g at the default, 5.935 g with dv halved (-0.85 %), 6.022 g
// with the SoC step halved (+0.6 %); dx halved passed. With the exact readings (session 11):
// 6.006 g at the default, 5.986 g with dx halved (-0.34 %), 5.935 g with dv halved (-1.2 %),
// the SoC step passes: this greedy loop on the paper's objective is not converged along dv.
// About 120 s uncontended. Run it with
//   build/tests/core_dp_test --gtest_also_run_disabled_tests --gtest_filter='DpGrid*'
// and enable it when the flexible DP converges.
TEST(DpGridEndToEndTest, DISABLED_FlexibleDefaultIsConvergedOnAShortWindow) {
  const ProblemConfig defaults;
  const DriveCycle window = UddsWindow(230, 245);
  auto cost = [&](const ProblemConfig& cfg) { return DpCost(cfg, window, Mode::kFlexible); };
  const double j0 = cost(defaults);
  EXPECT_GT(j0, 1.0);  // the engine runs
  for (int axis = 0; axis < 3; ++axis) {
    const double j = cost(WithDpAxisHalved(defaults, axis));
    EXPECT_LE(std::abs(j0 - j), std::max(0.002 * j, 0.02))
        << "axis " << axis << ": default " << j0 << ", refined " << j;
  }
}

// The yardstick of the suite: the flexible DP at configs/powerflex.toml's settings (Fuel_comp as
// the objective with the window's fitted kappa, the closed loop by rollout over 8 candidates)
// on the suite's first window, NGSIM I-80 lane 1 leader (23 s, resampled to 1 s). Halving each
// grid axis in turn moves Fuel_comp by at most max(0.2 %, 0.02 g). Measured by
// bench/dp_grid_study.py (docs/results.md): 6.8444 g at the default, 6.8423 / 6.8422 /
// 6.8444 g with dx / dv / SoC halved. The same study on every suite window is in
// docs/results.md; there are windows where a refined grid's closed loop moves by more (with
// the default the better run), so this guards the default against regressions, it does not
// prove convergence everywhere. About a minute on 2 cores.
TEST(DpGridEndToEndTest, FlexibleRecommendedIsConvergedOnTheFirstSuiteWindow) {
  ProblemConfig cfg = io::LoadConfigToml(std::string(POWERFLEX_SOURCE_DIR) + "/configs/powerflex.toml");
  io::CycleLoadOptions load;
  load.vehicle = 0;
  load.resample_dt_s = 1.0;
  const DriveCycle window =
      io::LoadDriveCycleCsv(test::DataPath("ngsim_i80_platoon_lane1.csv"), load);
  const KappaFit kappa = FitKappa(cfg, PriusEngine(), window, DefaultKappaTargets(cfg), 0.002, 2);
  ASSERT_TRUE(kappa.ok);
  cfg.fuel_comp.kappa_g_per_unit_soc = kappa.kappa_g_per_unit_soc;
  ASSERT_EQ(cfg.dp.rollout_candidates, 8);
  auto fuel_comp = [&](const ProblemConfig& c) {
    const VehicleModel model(c, PriusEngine(), window);
    const ReachableSets reach = ReachableSets::Compute(model, Mode::kFlexible, 2);
    const DpValueFunction v = SolveDp(model, reach, Mode::kFlexible, 2, nullptr);
    ClosedLoopOptions loop;
    loop.rollout_candidates = c.dp.rollout_candidates;
    const RolloutResult run =
        RunClosedLoop(model, reach, Mode::kFlexible, InitialState(c, Mode::kFlexible), v, loop);
    EXPECT_TRUE(run.feasible) << run.reason;
    return CompensatedFuel_g(run.fuel_g, kappa.kappa_g_per_unit_soc, run.terminal.soc,
                             c.initial_state[2]);
  };
  const double j0 = fuel_comp(cfg);
  EXPECT_GT(j0, 1.0);  // the engine runs
  for (int axis = 0; axis < 3; ++axis) {
    const double j = fuel_comp(WithDpAxisHalved(cfg, axis));
    EXPECT_LE(std::abs(j0 - j), std::max(0.002 * j0, 0.02))
        << "axis " << axis << ": default " << j0 << ", refined " << j;
  }
}

// kappa: ending 1 % of SoC higher costs fuel; the fitted slope is positive and of the
// physically expected size (1 unit SoC = V Q = 4.73 MJ; at about 230 g/kWh and 80 % charging
// efficiency, roughly 380 g; DESIGN.md's "1 % of SoC is about 3 g").
TEST(KappaTest, FittedSlopeIsPhysical) {
  const KappaFit fit = FitKappa(ProblemConfig{}, PriusEngine(), UddsWindow(0, 200),
                                DefaultKappaTargets(ProblemConfig{}));
  ASSERT_TRUE(fit.ok);
  EXPECT_GE(fit.final_soc.size(), 4u);
  EXPECT_GT(fit.kappa_g_per_unit_soc, 150.0);
  EXPECT_LT(fit.kappa_g_per_unit_soc, 600.0);
  EXPECT_GT(fit.r_squared, 0.9);
}

TEST(KappaTest, LineFitByHand) {
  const KappaFit f = FitLine({0.58, 0.60, 0.62}, {10.0, 16.0, 22.0});
  ASSERT_TRUE(f.ok);
  EXPECT_NEAR(f.kappa_g_per_unit_soc, 300.0, 1e-9);
  EXPECT_NEAR(f.r_squared, 1.0, 1e-12);
  EXPECT_FALSE(FitLine({0.6}, {1.0}).ok);
  EXPECT_NEAR(CompensatedFuel_g(10.0, 300.0, 0.59, 0.60), 13.0, 1e-12);
}

}  // namespace
}  // namespace powerflex
