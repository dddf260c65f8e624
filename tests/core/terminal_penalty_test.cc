// psi of Eqs. (34)-(35) on every branch, with the paper's Table A.I values.

#include "powerflex/core/terminal_penalty.h"

#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace powerflex
