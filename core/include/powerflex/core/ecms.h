#pragma once
// ECMS, the equivalent consumption minimisation strategy, with fixed demand (dT_d = 0, state
// [SoC], input [w_e]): the rule-free controller a practitioner would otherwise pick, as a
// baseline beside ADP and the exact DP.
//
// The paper has no ECMS equation; this is the standard formulation (Paganelli et al., "General
// supervisory control policy for the energy optimization of charge-sustaining hybrid electric
// vehicles", JSAE Review 22(4), 2001; Sciarretta, Back and Guzzella, "Optimal control of
// parallel hybrid electric vehicles", IEEE Trans. Control Syst. Technol. 12(3), 2004, where
// lambda is the co-state of Pontryagin's minimum principle). At each step k it picks
//   u_k = argmin over the admissible grid inputs of  fuel_g(u) - lambda * dSoC(u),
// fuel plus the equivalent fuel of the battery charge used, lambda >= 0 in g of fuel per unit
// SoC. Written as a cost-to-go, phi(X') = -lambda * (SoC' - SoC_ref): fuel + phi(X') differs
// from the ECMS cost by a constant of the step, so both have the same argmin.
//
// Admissible: the same input grid and the same candidates as DP and ADP (GenerateCandidates
// with Mode::kFixed): the plant step is feasible and X' lies in R(k+1), so from a state in R(0)
// every step has a candidate and the run ends in the terminal set R(N) whatever lambda is.
// The grid argmin is used as it is (AdpOptions::refine_w_e is not applied).
//
// The last step: RunClosedLoop (Decide) always scores the last step with phi_N = psi, the
// terminal penalty. RunEcms does not: it applies the same lambda rule at every step,
// k = N-1 included, and never evaluates psi to decide (psi is only reported, as
// RolloutResult::terminal_penalty_g). RunClosedLoop with an EcmsCostToGo gives the same
// decisions and trajectory for k = 0 .. N-2 (tested) and differs at most in the last step.
//
// Charge-sustaining ECMS: SolveEcms finds lambda by bisection on [lambda_min, lambda_max] so
// that the run ends within soc_tolerance of a target SoC (default: the initial SoC). A larger
// lambda values battery charge more, so the engine charges more: while no step of the two runs
// has a grid input excluded by R(k+1), the final SoC is non-decreasing in lambda (each step's
// argmin over the same candidates has a non-decreasing dSoC; tested). Runs that touch the
// bounds of R(k) (lambda near 0, or large) break this by up to ~1e-3 SoC (measured on UDDS
// windows). SoC_N(lambda) is also piecewise constant and can jump over the whole band: steps
// with the same plan point switch the engine on at the same lambda (UDDS 190-250 s: five steps
// of constant 25.26 m/s switch together at lambda = 299.36 g per unit SoC, SoC_N jumps from
// 0.591 to 0.609), and then no constant lambda meets a 0.002 tolerance. So the bisection does
// not rely on monotonicity: it keeps a pair with the final SoC below and above the target,
// which any mid-point preserves, counts the mid-points that contradict monotonicity, and when
// the tolerance is never met reports so, with the closest run it evaluated.
//
// Pure numerics: no I/O; progress through an optional callback.

#include <Eigen/Dense>
#include <functional>
#include <optional>
#include <string>

#include "powerflex/core/controller.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

struct EcmsOptions {
  /// Lower end of the lambda bracket, g of fuel per unit SoC. [0, lambda_max), finite.
  /// At 0 the controller is greedy on fuel (drains the battery as far as R(k+1) allows).
  double lambda_min_g_per_unit_soc = 0.0;
  /// Upper end, g per unit SoC. (lambda_min, 1e6], finite. One unit of SoC is V*Q = 4.7 MJ
  /// with the defaults; at ~13 kJ of battery energy per g of fuel (engine ~35 %, generator
  /// and battery losses) the charge-sustaining lambda is a few hundred g per unit SoC
  /// (kappa, DESIGN.md: ~3 g per SoC percent); 2000 charges at every admissible step on the
  /// bundled cycles (the summary says when the target was not met).
  double lambda_max_g_per_unit_soc = 2000.0;
  /// The run meets the target when |SoC_N - target| <= this (fraction of SoC). (0, 0.1].
  /// 0.002: a fifth of the zero-cost band's width below SoC_0, ~0.6 g of fuel by kappa.
  double soc_tolerance = 0.002;
  /// Bisection mid-points at most (each is one closed-loop run). [1, 200]. 40 halvings take
  /// the default bracket below 2e-9 g per unit SoC.
  int max_iterations = 40;
  /// Target final SoC, fraction; unset: the initial state's SoC. If set, in (0, 1).
  std::optional<double> target_soc;

  /// True if every field is in range. Otherwise false, and *error (if not null) names the
  /// first bad field, its value and the violated constraint, e.g.
  /// "EcmsOptions.soc_tolerance = 0: must be in (0, 0.1]".
  bool IsValid(std::string* error) const;
};

/// phi_k(X) = -lambda * (SoC - soc_ref) for every k: the ECMS rule as a CostToGo, so that
/// RunClosedLoop / Decide can run it (with psi at the last step, see the file comment).
class EcmsCostToGo final : public CostToGo {
 public:
  /// lambda in g per unit SoC (finite, >= 0: checked).
  EcmsCostToGo(double lambda_g_per_unit_soc, double soc_ref);
  void Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override;
  double lambda() const { return lambda_; }
  double soc_ref() const { return soc_ref_; }

 private:
  double lambda_;
  double soc_ref_;
};

/// The ECMS decision at step k (0 <= k < N) from x (fixed demand): the first minimum, in
/// candidate order (GenerateCandidates), of fuel_g + phi(X') with phi of EcmsCostToGo; cost
/// is that value. found = false when no candidate is admissible. `scratch` is reused.
Decision DecideEcms(const VehicleModel& model, const ReachableSets& reach, int k,
                    const State& x, const EcmsCostToGo& phi, CandidateSet* scratch);

/// The closed loop from x0 with one lambda: DecideEcms at every step (the last included), the
/// plant stepped exactly as RunClosedLoop does (fuel and states from VehicleModel::Step), the
/// same trajectory rows and the same infeasibility reasons. `reach` must be Mode::kFixed and
/// of the model's horizon (checked). soc_ref only shifts the cost by a constant.
RolloutResult RunEcms(const VehicleModel& model, const ReachableSets& reach, const State& x0,
                      double lambda_g_per_unit_soc, double soc_ref);

/// One evaluated lambda of the bisection (for progress reports and tests).
struct EcmsIteration {
  int iteration = 0;        ///< 0 for the two bracket ends, then 1, 2, ... per mid-point
  double lambda_g_per_unit_soc = 0.0;
  double final_soc = 0.0;
  double fuel_g = 0.0;
  bool feasible = false;
  double bracket_lo = 0.0;  ///< the bracket after this evaluation
  double bracket_hi = 0.0;
};
using EcmsProgress = std::function<void(const EcmsIteration&)>;

struct EcmsResult {
  RolloutResult rollout;             ///< the run of the lambda below
  double lambda_g_per_unit_soc = 0.0;
  double target_soc = 0.0;
  double final_soc = 0.0;            ///< rollout.terminal.soc
  bool target_met = false;           ///< |final_soc - target_soc| <= soc_tolerance
  int iterations = 0;                ///< bisection mid-points evaluated
  int rollouts = 0;                  ///< closed-loop runs in all (mid-points + bracket ends)
  /// Mid-points whose final SoC was below that of the bracket's lower end or above that of
  /// its upper end (contradicting monotonicity in lambda; typically the first mid-points,
  /// where the runs touch the bounds of R(k), see the file comment).
  int non_monotone = 0;
  /// When the target was not met: which way and why ("... at lambda_max", "a jump over the
  /// band between lambda a and b", ...). Empty when met.
  std::string note;

  /// One line: lambda, final SoC against the target, iterations, fuel.
  std::string BriefReport() const;
};

/// Charge-sustaining ECMS: lambda by bisection (see the file comment), then the run with it.
/// The returned rollout is the evaluated run whose final SoC is closest to the target (the
/// first met one when met; of equally close ones the latest, the nearest to the crossing). x0 must be in R(0) (else the rollout is infeasible with
/// RunClosedLoop's reason and lambda_min is reported). Throws std::invalid_argument if
/// `options` is invalid.
EcmsResult SolveEcms(const VehicleModel& model, const ReachableSets& reach, const State& x0,
                     const EcmsOptions& options, const EcmsProgress& progress = {});

namespace internal {

/// The bisection of SolveEcms on an arbitrary run function (lambda -> rollout), so that its
/// handling of non-monotone and discontinuous responses is tested on synthetic functions.
EcmsResult BisectLambda(const std::function<RolloutResult(double lambda)>& run,
                        double target_soc, const EcmsOptions& options,
                        const EcmsProgress& progress);

}  // namespace internal

}  // namespace powerflex
