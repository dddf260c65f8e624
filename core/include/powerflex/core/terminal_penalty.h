#pragma once
// The terminal penalty psi, Eqs. (34)-(35).

#include "powerflex/core/config.h"
#include "powerflex/core/mode.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

/// One c_i of Eq. (35): 0 inside [low, high], rising linearly to gamma at the terminal bound;
/// +infinity outside the terminal interval (such a state is not in R(N)).
double PenaltyComponent(double x, const Interval& terminal, const Interval& zero_cost,
                        double gamma);

/// psi(X) = max(c1, c2, c3), Eq. (34). In fixed mode dx = dv = 0 by construction and only the
/// SoC component counts. +infinity outside the terminal set. With
/// bounds.final_soc_value_g_per_unit_soc = kappa > 0 (fuel_comp.in_objective) it adds
/// kappa * (terminal_soc.hi - SoC): the final charge valued as Fuel_comp values it, Eq. (37).
double TerminalPenalty(const State& x, const ProblemBounds& bounds, Mode mode);

/// The dx and dv part of Eq. (34) in flexible mode, max(c1, c2) (+inf outside the terminal
/// set); 0 in fixed mode.
double MotionPenalty(double dx_m, double dv_mps, const ProblemBounds& bounds, Mode mode);

/// TerminalPenalty at SoC `soc` with the motion part given (MotionPenalty of the same
/// state): the same value, for loops over SoC at one (dx, dv).
double TerminalPenaltyGivenMotion(double motion, double soc, const ProblemBounds& bounds,
                                  Mode mode);

}  // namespace powerflex
