// psi of Eqs. (34)-(35) on every branch, with the paper's Table A.I values; the final-SoC
// value of fuel_comp.in_objective by hand, as VehicleModel sets it, and kappa's fit without it.

#include "powerflex/core/terminal_penalty.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "powerflex/core/fuel_compensation.h"
#include "test_util.h"

namespace powerflex {
namespace {

TEST(PenaltyComponentTest, EveryBranch) {
  const Interval term{0.53, 0.67};
  const Interval zero{0.59, 0.63};
  const double g = 100.0;
  EXPECT_TRUE(std::isinf(PenaltyComponent(0.52, term, zero, g)));  // outside R(N)
  EXPECT_NEAR(PenaltyComponent(0.53, term, zero, g), 100.0, 1e-12);  // at the bound: gamma
  // Rising branch: gamma (0.59 - 0.56) / (0.59 - 0.53) = 100 * 0.5.
  EXPECT_NEAR(PenaltyComponent(0.56, term, zero, g), 50.0, 1e-9);
  EXPECT_EQ(PenaltyComponent(0.59, term, zero, g), 0.0);
  EXPECT_EQ(PenaltyComponent(0.61, term, zero, g), 0.0);
  EXPECT_EQ(PenaltyComponent(0.63, term, zero, g), 0.0);
  // Upper branch: gamma (0.66 - 0.63) / (0.67 - 0.63) = 75.
  EXPECT_NEAR(PenaltyComponent(0.66, term, zero, g), 75.0, 1e-9);
  EXPECT_NEAR(PenaltyComponent(0.67, term, zero, g), 100.0, 1e-9);
  EXPECT_TRUE(std::isinf(PenaltyComponent(0.671, term, zero, g)));
  EXPECT_TRUE(std::isinf(PenaltyComponent(std::nan(""), term, zero, g)));
}

// The split the DP's terminal step uses: the motion part max(c1, c2) by hand, and psi from it
// equal, bit for bit, to Eq. (34) written out here from the components, on every branch.
TEST(TerminalPenaltyTest, MotionPartAndTheRestGiveTheWhole) {
  ProblemBounds b;
  // dx = 1.25: 50; dv = -1.25: 75 (as below).
  EXPECT_NEAR(MotionPenalty(1.25, -1.25, b, Mode::kFlexible), 75.0, 1e-9);
  EXPECT_EQ(MotionPenalty(0.2, 0.3, b, Mode::kFlexible), 0.0);
  EXPECT_TRUE(std::isinf(MotionPenalty(2.5, 0.0, b, Mode::kFlexible)));
  EXPECT_EQ(MotionPenalty(2.5, 9.0, b, Mode::kFixed), 0.0);  // fixed: SoC alone
  for (double kappa : {0.0, 480.0}) {
    b.final_soc_value_g_per_unit_soc = kappa;
    for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
      for (const State& x : {State{1.25, -1.0, 0.62}, State{0.1, 0.2, 0.55}, State{0.0, 0.0, 0.6},
                             State{1.9, 1.4, 0.66}, State{2.1, 0.0, 0.6}, State{0.0, 0.0, 0.69}}) {
        const double g = b.penalty_ceiling_g;
        const double c3 = PenaltyComponent(x.soc, b.terminal_soc, b.zero_cost_soc, g);
        const double c1 = PenaltyComponent(x.dx_m, b.terminal_dx_m, b.zero_cost_dx_m, g);
        const double c2 = PenaltyComponent(x.dv_mps, b.terminal_dv_mps, b.zero_cost_dv_mps, g);
        double want = mode == Mode::kFixed ? c3 : std::max({c1, c2, c3});
        if (kappa != 0.0 && std::isfinite(want)) want += kappa * (b.terminal_soc.hi - x.soc);
        const double split =
            TerminalPenaltyGivenMotion(MotionPenalty(x.dx_m, x.dv_mps, b, mode), x.soc, b, mode);
        EXPECT_EQ(split, want) << ToString(mode) << " " << x.dx_m << " " << x.dv_mps << " "
                               << x.soc;
        EXPECT_EQ(TerminalPenalty(x, b, mode), want);
      }
    }
  }
}

TEST(TerminalPenaltyTest, MaxOfComponents) {
  const ProblemBounds b;
  // dx = 1.25: 100 (1.25 - 0.5) / (2 - 0.5) = 50; dv = -1.0: 100 (0.5) / 1.0 = 50;
  // SoC = 0.62: 0. Max = 50.
  EXPECT_NEAR(TerminalPenalty(State{1.25, -1.0, 0.62}, b, Mode::kFlexible), 50.0, 1e-9);
  // dv = -1.25: 100 * 0.75 = 75 dominates.
  EXPECT_NEAR(TerminalPenalty(State{1.25, -1.25, 0.62}, b, Mode::kFlexible), 75.0, 1e-9);
  EXPECT_EQ(TerminalPenalty(State{0.5, -0.5, 0.6}, b, Mode::kFlexible), 0.0);
  EXPECT_TRUE(std::isinf(TerminalPenalty(State{2.1, 0.0, 0.6}, b, Mode::kFlexible)));
  // Fixed demand counts only SoC.
  EXPECT_EQ(TerminalPenalty(State{2.1, 0.0, 0.6}, b, Mode::kFixed), 0.0);
  EXPECT_NEAR(TerminalPenalty(State{0, 0, 0.56}, b, Mode::kFixed), 50.0, 1e-9);
}

// psi + kappa (terminal_soc.hi - SoC), by hand with kappa = 200 and terminal_soc.hi = 0.67.
TEST(TerminalPenaltyTest, FinalSocValue) {
  ProblemBounds b;
  b.final_soc_value_g_per_unit_soc = 200.0;
  // In the zero-cost band: 200 * (0.67 - 0.60) = 14.
  EXPECT_NEAR(TerminalPenalty(State{0, 0, 0.60}, b, Mode::kFixed), 14.0, 1e-9);
  // Below it: 100 (0.59 - 0.56) / 0.06 = 50, plus 200 * 0.11 = 22.
  EXPECT_NEAR(TerminalPenalty(State{0, 0, 0.56}, b, Mode::kFixed), 72.0, 1e-9);
  // Flexible: max(50 (dx = 1.25), 0, 0) + 200 * (0.67 - 0.62) = 60.
  EXPECT_NEAR(TerminalPenalty(State{1.25, 0.0, 0.62}, b, Mode::kFlexible), 60.0, 1e-9);
  // At the top of the terminal set the value is 0: psi >= 0 throughout, as V* >= 0 needs.
  EXPECT_NEAR(TerminalPenalty(State{0, 0, 0.67}, b, Mode::kFixed), 100.0, 1e-9);
  EXPECT_TRUE(std::isinf(TerminalPenalty(State{0, 0, 0.52}, b, Mode::kFixed)));
  EXPECT_TRUE(std::isinf(TerminalPenalty(State{2.1, 0, 0.60}, b, Mode::kFlexible)));
}

TEST(TerminalPenaltyTest, InObjectiveTakesKappaFromTheConfig) {
  ProblemConfig c;
  const DriveCycle cycle = test::UddsWindow(190, 200);
  EXPECT_EQ(VehicleModel(c, test::PriusEngine(), cycle).bounds().final_soc_value_g_per_unit_soc,
            0.0);
  c.fuel_comp.kappa_g_per_unit_soc = 250.0;  // kappa alone changes nothing
  EXPECT_EQ(VehicleModel(c, test::PriusEngine(), cycle).bounds().final_soc_value_g_per_unit_soc,
            0.0);
  c.fuel_comp.in_objective = true;
  EXPECT_EQ(VehicleModel(c, test::PriusEngine(), cycle).bounds().final_soc_value_g_per_unit_soc,
            250.0);
  c.fuel_comp.kappa_g_per_unit_soc.reset();
  try {
    const VehicleModel m(c, test::PriusEngine(), cycle);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("fuel_comp.in_objective = true needs kappa"),
              std::string::npos)
        << e.what();
  }
}

// kappa is fitted on the paper's objective: in_objective (and the kappa it would use) does not
// change the fit.
TEST(TerminalPenaltyTest, KappaFitIgnoresInObjective) {
  ProblemConfig c;
  const DriveCycle cycle = test::UddsWindow(190, 210);
  const KappaFit plain = FitKappa(c, test::PriusEngine(), cycle, DefaultKappaTargets(c), 0.002, 2);
  c.fuel_comp.kappa_g_per_unit_soc = 1000.0;
  c.fuel_comp.in_objective = true;
  const KappaFit with = FitKappa(c, test::PriusEngine(), cycle, DefaultKappaTargets(c), 0.002, 2);
  ASSERT_TRUE(plain.ok);
  EXPECT_EQ(with.kappa_g_per_unit_soc, plain.kappa_g_per_unit_soc);
  EXPECT_EQ(with.fuel_g, plain.fuel_g);
}

}  // namespace
}  // namespace powerflex
