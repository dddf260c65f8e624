#include "powerflex/core/ecms.h"

#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/check.h"
#include "powerflex/core/terminal_penalty.h"

namespace powerflex {
namespace {

std::string Num(double x, int digits = 6) {
  std::ostringstream os;
  os << std::setprecision(digits) << x;
  return os.str();
}

bool Fail(std::string* error, const std::string& field, const std::string& value,
          const std::string& constraint) {
  if (error != nullptr) *error = "EcmsOptions." + field + " = " + value + ": " + constraint;
  return false;
}

}  // namespace

bool EcmsOptions::IsValid(std::string* error) const {
  if (!(lambda_min_g_per_unit_soc >= 0.0) || !std::isfinite(lambda_min_g_per_unit_soc)) {
    return Fail(error, "lambda_min_g_per_unit_soc", Num(lambda_min_g_per_unit_soc),
                "must be finite and >= 0");
  }
  if (!(lambda_max_g_per_unit_soc > lambda_min_g_per_unit_soc) ||
      !(lambda_max_g_per_unit_soc <= 1e6)) {
    return Fail(error, "lambda_max_g_per_unit_soc", Num(lambda_max_g_per_unit_soc),
                "must be in (lambda_min_g_per_unit_soc (" + Num(lambda_min_g_per_unit_soc) +
                    "), 1e6]");
  }
  if (!(soc_tolerance > 0.0 && soc_tolerance <= 0.1)) {
    return Fail(error, "soc_tolerance", Num(soc_tolerance), "must be in (0, 0.1]");
  }
  if (max_iterations < 1 || max_iterations > 200) {
    return Fail(error, "max_iterations", std::to_string(max_iterations), "must be in [1, 200]");
  }
  if (target_soc && !(*target_soc > 0.0 && *target_soc < 1.0)) {
    return Fail(error, "target_soc", Num(*target_soc), "must be in (0, 1)");
  }
  return true;
}

EcmsCostToGo::EcmsCostToGo(double lambda_g_per_unit_soc, double soc_ref)
    : lambda_(lambda_g_per_unit_soc), soc_ref_(soc_ref) {
  PF_CHECK(std::isfinite(lambda_) && lambda_ >= 0.0);
  PF_CHECK(std::isfinite(soc_ref_));
}

void EcmsCostToGo::Evaluate(int /*k*/, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                            Eigen::Ref<Eigen::VectorXd> out) const {
  PF_CHECK(out.size() == X.cols());
  for (Eigen::Index i = 0; i < X.cols(); ++i) out(i) = -lambda_ * (X(2, i) - soc_ref_);
}

Decision DecideEcms(const VehicleModel& model, const ReachableSets& reach, int k,
                    const State& x, const EcmsCostToGo& phi, CandidateSet* scratch) {
  PF_CHECK(k >= 0 && k < model.steps());
  GenerateCandidates(model, reach, Mode::kFixed, k, x, scratch);
  Decision d;
  const int n = scratch->size();
  if (n == 0) return d;
  phi.Evaluate(k + 1, scratch->next.leftCols(n), scratch->value.head(n));
  // The first minimum in candidate order, as Decide's: fuel + phi(X'), which is
  // fuel - lambda * dSoC plus a constant of the step.
  double best = std::numeric_limits<double>::infinity();
  int arg = -1;
  for (int c = 0; c < n; ++c) {
    const double cost = scratch->fuel_g[static_cast<std::size_t>(c)] + scratch->value(c);
    if (cost < best) {
      best = cost;
      arg = c;
    }
  }
  if (arg < 0) return d;
  d.found = true;
  d.u = scratch->inputs[static_cast<std::size_t>(arg)];
  d.cost = best;
  d.fuel_g = scratch->fuel_g[static_cast<std::size_t>(arg)];
  d.next = State{scratch->next(0, arg), scratch->next(1, arg), scratch->next(2, arg)};
  return d;
}

// The loop of RunClosedLoop (controller.cc) with DecideEcms at every step: same rows, same
// plant step, same reasons.
RolloutResult RunEcms(const VehicleModel& model, const ReachableSets& reach, const State& x0,
                      double lambda_g_per_unit_soc, double soc_ref) {
  PF_CHECK(reach.mode() == Mode::kFixed);
  PF_CHECK(reach.steps() == model.steps());
  const EcmsCostToGo phi(lambda_g_per_unit_soc, soc_ref);
  RolloutResult r;
  const int n = model.steps();
  State x = x0;
  double fuel = 0.0;
  CandidateSet scratch;
  r.trajectory.reserve(static_cast<std::size_t>(n) + 1);
  if (!reach.Contains(0, x)) {
    std::ostringstream os;
    os << "initial state [" << x.dx_m << ", " << x.dv_mps << ", " << x.soc
       << "] is not in R(0): no admissible control sequence reaches the terminal set";
    r.reason = os.str();
    r.terminal = x;
    return r;
  }
  for (int k = 0; k < n; ++k) {
    TrajectoryPoint tp;
    tp.t_s = k * model.dt_s();
    tp.v_mps = model.plan()[static_cast<std::size_t>(k)].v_mps;
    tp.x = x;
    tp.fuel_cum_g = fuel;
    const Decision d = DecideEcms(model, reach, k, x, phi, &scratch);
    if (!d.found) {
      std::ostringstream os;
      os << "no admissible input at step " << k << " from state [" << x.dx_m << ", " << x.dv_mps
         << ", " << x.soc << "]";
      r.reason = os.str();
      r.trajectory.push_back(tp);
      r.terminal = x;
      r.fuel_g = fuel;
      return r;
    }
    const StepResult s = model.Step(k, x, d.u);  // the plant decides what happens
    PF_CHECK(s.feasible());
    tp.u = d.u;
    tp.T_e_Nm = s.pt.T_e_Nm;
    tp.P_e_W = s.pt.P_e_W;
    tp.P_batt_W = s.pt.P_batt_W;
    r.trajectory.push_back(tp);
    fuel += s.fuel_g;
    x = s.next;
  }
  TrajectoryPoint last;
  last.t_s = n * model.dt_s();
  last.v_mps = model.cycle().speed_mps.back();
  last.x = x;
  last.fuel_cum_g = fuel;
  r.trajectory.push_back(last);
  r.terminal = x;
  r.fuel_g = fuel;
  r.terminal_penalty_g = TerminalPenalty(x, model.bounds(), Mode::kFixed);
  r.feasible = std::isfinite(r.terminal_penalty_g);
  if (!r.feasible) r.reason = "terminal state outside the terminal set";
  return r;
}

std::string EcmsResult::BriefReport() const {
  std::ostringstream os;
  os << "lambda " << lambda_g_per_unit_soc << " g/unit SoC, final SoC " << final_soc
     << " (target " << target_soc << (target_met ? ", met" : ", not met") << "), "
     << iterations << " bisection iterations (" << rollouts << " runs), fuel "
     << rollout.fuel_g << " g";
  if (non_monotone > 0) os << ", " << non_monotone << " non-monotone mid-points";
  if (!note.empty()) os << "; " << note;
  return os.str();
}

namespace internal {

EcmsResult BisectLambda(const std::function<RolloutResult(double lambda)>& run,
                        double target_soc, const EcmsOptions& options,
                        const EcmsProgress& progress) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("SolveEcms: " + error);
  const double tol = options.soc_tolerance;
  EcmsResult res;
  res.target_soc = target_soc;
  double best_err = std::numeric_limits<double>::infinity();
  // Runs one lambda; keeps the feasible run closest to the target (the latest of equals: the
  // one nearest the crossing) and an infeasible run (which ends the search).
  auto eval = [&](double lambda, RolloutResult* out) {
    *out = run(lambda);
    ++res.rollouts;
    const double err = out->terminal.soc - target_soc;
    if (!out->feasible || std::abs(err) <= best_err) {
      if (out->feasible) best_err = std::abs(err);
      res.rollout = *out;
      res.lambda_g_per_unit_soc = lambda;
    }
    return err;
  };
  auto report = [&](int iteration, double lambda, const RolloutResult& r, double lo,
                    double hi) {
    if (!progress) return;
    EcmsIteration it;
    it.iteration = iteration;
    it.lambda_g_per_unit_soc = lambda;
    it.final_soc = r.terminal.soc;
    it.fuel_g = r.fuel_g;
    it.feasible = r.feasible;
    it.bracket_lo = lo;
    it.bracket_hi = hi;
    progress(it);
  };
  auto finish = [&](std::string note) {
    res.final_soc = res.rollout.terminal.soc;
    res.target_met = res.rollout.feasible && std::abs(res.final_soc - target_soc) <= tol;
    if (!res.target_met) res.note = std::move(note);
    return res;
  };
  auto infeasible = [&](double lambda, const RolloutResult& r) {
    return finish("run at lambda " + Num(lambda) + " infeasible: " + r.reason);
  };

  double lo = options.lambda_min_g_per_unit_soc;
  double hi = options.lambda_max_g_per_unit_soc;
  RolloutResult r;
  const double err_lo0 = eval(lo, &r);
  report(0, lo, r, lo, hi);
  if (!r.feasible) return infeasible(lo, r);
  if (std::abs(err_lo0) <= tol) return finish("");
  if (err_lo0 > tol) {
    return finish("final SoC " + Num(r.terminal.soc) + " above the target already at " +
                  "lambda_min " + Num(lo));
  }
  const double err_hi0 = eval(hi, &r);
  report(0, hi, r, lo, hi);
  if (!r.feasible) return infeasible(hi, r);
  if (std::abs(err_hi0) <= tol) return finish("");
  if (err_hi0 < -tol) {
    return finish("final SoC " + Num(r.terminal.soc) + " below the target even at " +
                  "lambda_max " + Num(hi));
  }
  // Invariant: err_lo < -tol at lo, err_hi > tol at hi. Any mid-point keeps a pair of that
  // kind, whatever its final SoC, so the bracket always holds a crossing of the target.
  double err_lo = err_lo0;
  double err_hi = err_hi0;
  for (int it = 1; it <= options.max_iterations; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (!(mid > lo && mid < hi)) break;  // the bracket is one ulp wide
    const double err = eval(mid, &r);
    ++res.iterations;
    if (!r.feasible) {
      report(it, mid, r, lo, hi);
      return infeasible(mid, r);
    }
    if (err < err_lo || err > err_hi) ++res.non_monotone;
    if (std::abs(err) <= tol) {
      report(it, mid, r, lo, hi);
      return finish("");
    }
    if (err < 0.0) {
      lo = mid;
      err_lo = err;
    } else {
      hi = mid;
      err_hi = err;
    }
    report(it, mid, r, lo, hi);
  }
  // The bracket still holds a crossing; once it is a millionth of the initial one, call it a
  // jump of the piecewise-constant SoC_N(lambda) over the band.
  const std::string bracket = "final SoC " + Num(target_soc + err_lo) + " at lambda " +
                              Num(lo, 12) + ", " + Num(target_soc + err_hi) + " at lambda " +
                              Num(hi, 12) + "; kept the closest run";
  const double initial = options.lambda_max_g_per_unit_soc - options.lambda_min_g_per_unit_soc;
  if (hi - lo <= 1e-6 * initial) return finish("final SoC jumps over the band: " + bracket);
  return finish("not met after " + std::to_string(res.iterations) + " iterations: " + bracket);
}

}  // namespace internal

EcmsResult SolveEcms(const VehicleModel& model, const ReachableSets& reach, const State& x0,
                     const EcmsOptions& options, const EcmsProgress& progress) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("SolveEcms: " + error);
  const double target = options.target_soc.value_or(x0.soc);
  return internal::BisectLambda(
      [&](double lambda) { return RunEcms(model, reach, x0, lambda, target); }, target,
      options, progress);
}

}  // namespace powerflex
