#pragma once
// Levenberg-Marquardt training of an Mlp with Bayesian regularisation, as MATLAB's trainbr
// (MacKay 1992; Foresee and Hagan 1997): the "Bayesian regularization backpropagation" with
// which the paper fits phi_k, and the stopping rule of its Algorithm 1 (DESIGN.md section 3).
//
// Everything is in the network's normalised output space: with t = (y - output_offset) /
// output_scale and e = y_norm - t,
//   E_D = sum_s e_s^2,  E_W = sum_p w_p^2,  F = beta * E_D + alpha * E_W.
// Each iteration takes the Levenberg-Marquardt step
//   (H + mu I) dp = -grad F,  H = 2 beta J^T J + 2 alpha I  (Gauss-Newton Hessian),
// with J = d y_norm / d params. A step is accepted if it lowers F (then mu *= mu_decrease),
// otherwise mu *= mu_increase and the step is recomputed. After each accepted step, with J
// and H at the new parameters and the old alpha, beta (as trainbr):
//   gamma = P - 2 alpha tr(H^-1),  alpha = gamma / (2 E_W),  beta = (n - gamma) / (2 E_D),
// with P parameters and n samples. Initially (Foresee and Hagan's step 0) gamma = P, and
// beta = 1 if n <= P (trainbr's rule; (n - P) / (2 E_D) would be <= 0). Guards:
//   - gamma is clamped to [0, P] (rounding in the trace can push it a hair outside);
//   - beta keeps its value if n - gamma <= 0 (gamma < rank(J) <= n holds exactly, so this
//     only catches rounding);
//   - E_D is floored at 1e-20 * n and E_W at 1e-20 * P (RMS 1e-10 in normalised units), so
//     an exact fit or all-zero parameters do not divide by zero; alpha is floored at 1e-300;
//   - if H is numerically not positive definite (Cholesky fails), alpha, beta and gamma keep
//     their previous values;
//   - a trial step whose Cholesky fails, or whose F is not finite, counts as rejected.
// Deterministic: the same inputs give bit-identical results for the same build on the same
// machine, whatever `threads`. Threads split work whose every result is computed by one thread
// in a fixed order: the forward passes and the Jacobian by fixed chunks of samples (a sample's
// values do not depend on the chunk), J^T J by column blocks (gram.h: one summation order per
// entry, the one of the column dot products used before); J^T e, E_D, the Cholesky
// factorisations and everything else are serial. No Eigen general matrix-matrix product in
// the loop (the only product Eigen parallelises). (Eigen's blocked Cholesky picks its kernel
// blocking from the detected cache sizes; on another machine it could in principle round
// differently.)

#include <Eigen/Core>
#include <functional>
#include <limits>
#include <string>

#include "powerflex/core/mlp.h"

namespace powerflex {

/// Options of TrainLm. Defaults follow MATLAB's trainbr (mu 0.005, x10, x0.1, mu_max 1e10,
/// min_grad 1e-7) and the project's Algorithm 1 settings (AdpOptions).
struct LmTrainerOptions {
  /// IterMax of Algorithm 1: at most this many accepted steps. [0, 10000000]; 0 only
  /// evaluates the current network.
  int max_iterations = 200;
  /// alpha of Algorithm 1: stop when the accepted step's RMS parameter change
  /// ||dp||_2 / sqrt(P) is <= this (parameters are dimensionless, acting on normalised
  /// inputs and outputs). [0, inf); 0 stops only on an exactly zero change.
  double param_change_tol = 1e-6;
  /// Stop when ||grad F||_2 < this before a step (F as in the file comment, so the scale is
  /// that of beta * E_D, about n / 2 with Bayesian regularisation). [0, inf); 0 disables.
  double min_gradient = 1e-7;
  /// Initial Levenberg-Marquardt damping mu (units of H). (0, mu_max].
  double mu_initial = 0.005;
  /// Factor on mu after a rejected step. (1, inf).
  double mu_increase = 10.0;
  /// Factor on mu after an accepted step. (0, 1). mu never drops below 1e-20 (as trainbr).
  double mu_decrease = 0.1;
  /// Stop when mu exceeds this. [mu_initial, inf), finite.
  double mu_max = 1e10;
  /// true: Bayesian regularisation (alpha, beta re-estimated after each accepted step).
  /// false: plain Levenberg-Marquardt on F = E_D + plain_ridge * E_W (beta = 1 fixed).
  bool bayesian = true;
  /// alpha of the plain mode (a tiny ridge that keeps H definite). [0, inf), finite.
  double plain_ridge = 1e-10;
  /// Stall rule: stop after accepted step i >= stall_window if the training RMSE, in physical
  /// output units, fell by at most this over the last stall_window accepted steps:
  ///   rmse(w_{i - stall_window}) - rmse(w_i) <= stall_rmse_tol.
  /// An absolute tolerance on purpose: Bellman targets are noise-free, so Bayesian
  /// regularisation keeps raising beta and E_D keeps falling by a few % per 10 steps for
  /// hundreds of steps (measured, docs/performance.md); every relative criterion (of F, E_D or
  /// gamma) then fires late or never, while the absolute gains are far below what changes a
  /// decision. A pure function of the fit's data and starting parameters. [0, inf), finite; 0
  /// disables the rule.
  double stall_rmse_tol = 0.0;
  /// The window of the stall rule, in accepted steps. [1, 100000].
  int stall_window = 10;
  /// true: the forward passes and the Jacobian by the fit kernel (fit_kernel.h: vectorised,
  /// FastTanh, the accepted trial's forward pass reused for the Jacobian), and tr(H^-1) of the
  /// Bayesian re-estimation from the Cholesky factor by TraceOfInverseFromCholesky. false: the
  /// reference evaluation by Mlp (glibc tanh, one sample column at a time, the forward pass
  /// repeated after each accepted step) and tr(H^-1) by a triangular solve of the identity,
  /// kept for the benchmarks' side-by-side ratio and the tests. The two differ by rounding
  /// only, but a fit carries that into every model's bits. Jobs take it from
  /// AdpOptions::fit_kernel (true by default); this struct's default is the reference.
  bool fit_kernel = false;
  /// Threads for the forward passes, the Jacobian and J^T J (see the file comment: the
  /// result does not depend on it). [1, 1024].
  int threads = 1;

  /// True if every field is in range. Otherwise false, and *error (if not null) names the
  /// first bad field, its value and the violated constraint, e.g.
  /// "LmTrainerOptions.mu_decrease = 2: must be in (0, 1)".
  bool IsValid(std::string* error) const;
};

/// The outcome of TrainLm.
struct FitSummary {
  /// Why training stopped.
  enum class Termination {
    kParamChange,    ///< RMS parameter change <= param_change_tol (Algorithm 1)
    kMaxIterations,  ///< max_iterations accepted steps were taken
    kMuLimit,        ///< mu exceeded mu_max: no step lowers F any more
    kGradient,       ///< ||grad F|| < min_gradient
    kRmseStall,      ///< training RMSE fell by <= stall_rmse_tol over stall_window steps
  };

  int iterations = 0;  ///< accepted steps (parameter updates)
  Termination termination = Termination::kMaxIterations;
  double train_rmse = std::numeric_limits<double>::quiet_NaN();  ///< physical output units
  /// RMS error on the holdout set, physical output units; NaN if there is no holdout set.
  double holdout_rmse = std::numeric_limits<double>::quiet_NaN();
  /// gamma = P - 2 alpha tr(H^-1) at the final parameters: the number of parameters the data
  /// determine. In plain mode computed once at the end with alpha = plain_ridge, beta = 1.
  double effective_params = std::numeric_limits<double>::quiet_NaN();
  double alpha = std::numeric_limits<double>::quiet_NaN();  ///< final weight-decay weight
  double beta = std::numeric_limits<double>::quiet_NaN();   ///< final data-misfit weight

  /// One line: termination, iterations, RMSEs, gamma, alpha, beta.
  std::string BriefReport() const;
};

/// "param_change", "max_iterations", "mu_limit", "gradient" or "rmse_stall".
const char* ToString(FitSummary::Termination termination);
/// The inverse of ToString: true and *termination set when `name` is one of its names (the
/// one list every reader of fit summaries uses: model files, DDS messages).
bool TerminationFromString(const std::string& name, FitSummary::Termination* termination);

/// The state after one accepted step of TrainLm (for measurements and tests).
struct LmIteration {
  int iteration = 0;         ///< accepted steps so far (1 for the first)
  double e_d = 0.0;          ///< E_D at the new parameters (normalised units)
  double e_w = 0.0;          ///< E_W at the new parameters
  double alpha = 0.0;        ///< re-estimated alpha (the plain ridge in plain mode)
  double beta = 0.0;         ///< re-estimated beta (1 in plain mode)
  double gamma = 0.0;        ///< effective parameters after re-estimation (P in plain mode)
  double objective = 0.0;    ///< F = beta E_D + alpha E_W with the values above
  double mu = 0.0;           ///< damping after the step
  double step_rms = 0.0;     ///< ||dp||_2 / sqrt(P)
  double train_rmse = 0.0;   ///< physical output units
};
using LmIterationObserver = std::function<void(const LmIteration&)>;

/// Trains `net` in place from its current parameters (pass a trained network to warm-start),
/// using its normalisation (set it first, e.g. with NormalizationFromBounds). X_train is
/// inputs x n_train (one sample per column, physical units), y_train has n_train >= 1 values;
/// the holdout set (may have 0 columns) is only evaluated, never trained on.
/// Throws std::invalid_argument if `options` is invalid (with the IsValid message), `net` is
/// null, shapes do not match, or the data contain a non-finite value.
FitSummary TrainLm(const Eigen::Ref<const Eigen::MatrixXd>& X_train,
                   const Eigen::Ref<const Eigen::VectorXd>& y_train,
                   const Eigen::Ref<const Eigen::MatrixXd>& X_holdout,
                   const Eigen::Ref<const Eigen::VectorXd>& y_holdout,
                   const LmTrainerOptions& options, Mlp* net,
                   const LmIterationObserver& observer = {});

}  // namespace powerflex
