#include "powerflex/core/terminal_penalty.h"

#include <algorithm>
#include <limits>

namespace powerflex {

// Eq. (35).
double PenaltyComponent(double x, const Interval& terminal, const Interval& zero_cost,
                        double gamma) {
  if (!(x >= terminal.lo && x <= terminal.hi)) return std::numeric_limits<double>::infinity();
  if (x < zero_cost.lo) return gamma * (zero_cost.lo - x) / (zero_cost.lo - terminal.lo);
  if (x > zero_cost.hi) return gamma * (x - zero_cost.hi) / (terminal.hi - zero_cost.hi);
  return 0.0;
}

// Eq. (34): psi = max(c1, c2, c3) in flexible mode, c3 in fixed mode.
double MotionPenalty(double dx_m, double dv_mps, const ProblemBounds& b, Mode mode) {
  if (mode != Mode::kFlexible) return 0.0;
  const double gamma = b.penalty_ceiling_g;
  const double c1 = PenaltyComponent(dx_m, b.terminal_dx_m, b.zero_cost_dx_m, gamma);
  const double c2 = PenaltyComponent(dv_mps, b.terminal_dv_mps, b.zero_cost_dv_mps, gamma);
  return std::max(c1, c2);
}

double TerminalPenaltyGivenMotion(double motion, double soc, const ProblemBounds& b, Mode mode) {
  const double c3 = PenaltyComponent(soc, b.terminal_soc, b.zero_cost_soc, b.penalty_ceiling_g);
  // The components are >= 0 or +inf (never NaN or -0): the max is that of Eq. (34).
  double psi = mode == Mode::kFlexible ? std::max(motion, c3) : c3;
  // The final charge at kappa (fuel_comp.in_objective): >= 0 inside the terminal set.
  if (b.final_soc_value_g_per_unit_soc != 0.0 && psi < std::numeric_limits<double>::infinity()) {
    psi += b.final_soc_value_g_per_unit_soc * (b.terminal_soc.hi - soc);
  }
  return psi;
}

double TerminalPenalty(const State& x, const ProblemBounds& b, Mode mode) {
  return TerminalPenaltyGivenMotion(MotionPenalty(x.dx_m, x.dv_mps, b, mode), x.soc, b, mode);
}

}  // namespace powerflex
