#include "powerflex/core/lm_trainer.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "powerflex/core/fit_kernel.h"
#include "powerflex/core/gram.h"
#include "powerflex/core/parallel_for.h"

namespace powerflex {
namespace internal {

// Samples per chunk of the forward passes and the Jacobian (the unit of work of a thread).
constexpr Eigen::Index kLmChunkSamples = 128;

namespace {

// Guards of the file comment in lm_trainer.h.
constexpr double kMuMin = 1e-20;            // floor of mu after an accepted step (trainbr)
constexpr double kSumSquaresFloor = 1e-20;  // E_D >= this * n, E_W >= this * P
constexpr double kMinAlpha = 1e-300;        // alpha >= this

std::string Num(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

bool Fail(std::string* error, const std::string& field, const std::string& value,
          const std::string& constraint) {
  if (error != nullptr) *error = "LmTrainerOptions." + field + " = " + value + ": " + constraint;
  return false;
}

// gamma = P - 2 alpha tr(H^-1) with H = 2 beta J^T J + 2 alpha I (lower triangle of J^T J in
// `gram`). Returns false if H is numerically not positive definite. `llt` and `scratch`
// (P x P) are reused buffers. fit_kernel: tr(H^-1) by TraceOfInverseFromCholesky, else by a
// triangular solve of the identity (LmTrainerOptions::fit_kernel).
bool EffectiveParams(const Eigen::MatrixXd& gram, double alpha, double beta,
                     Eigen::LLT<Eigen::MatrixXd, Eigen::Lower>* llt, Eigen::MatrixXd* scratch,
                     bool fit_kernel, int threads, double* gamma) {
  const Eigen::Index P = gram.rows();
  *scratch = 2.0 * beta * gram;
  scratch->diagonal().array() += 2.0 * alpha;
  llt->compute(*scratch);
  if (llt->info() != Eigen::Success) return false;
  // tr(H^-1) = tr(L^-T L^-1) = ||L^-1||_F^2.
  double trace = 0.0;
  if (fit_kernel) {
    trace = TraceOfInverseFromCholesky(llt->matrixLLT(), threads);
  } else {
    scratch->setIdentity();
    llt->matrixL().solveInPlace(*scratch);
    trace = scratch->squaredNorm();
  }
  if (!std::isfinite(trace)) return false;
  *gamma = std::clamp(static_cast<double>(P) - 2.0 * alpha * trace, 0.0, static_cast<double>(P));
  return true;
}

// MacKay's re-estimation (Foresee and Hagan 1997, Eq. (8)) with the guards of lm_trainer.h:
// alpha = gamma / (2 E_W), beta = (n - gamma) / (2 E_D); beta keeps its value if n - gamma
// <= 0.
void AlphaBetaFromGamma(double gamma, double e_d, double e_w, Eigen::Index n, Eigen::Index P,
                        double* alpha, double* beta) {
  const double e_w_floor = kSumSquaresFloor * static_cast<double>(P);
  const double e_d_floor = kSumSquaresFloor * static_cast<double>(n);
  *alpha = std::max(gamma / (2.0 * std::max(e_w, e_w_floor)), kMinAlpha);
  const double residual_dof = static_cast<double>(n) - gamma;
  if (residual_dof > 0.0) *beta = residual_dof / (2.0 * std::max(e_d, e_d_floor));
}

void CheckData(const Eigen::Ref<const Eigen::MatrixXd>& X,
               const Eigen::Ref<const Eigen::VectorXd>& y, const char* x_name, const char* y_name,
               int inputs) {
  if (X.cols() > 0 && X.rows() != inputs) {
    throw std::invalid_argument(std::string("TrainLm: ") + x_name + " has " +
                                std::to_string(X.rows()) + " rows, the network has " +
                                std::to_string(inputs) + " inputs");
  }
  if (y.size() != X.cols()) {
    throw std::invalid_argument(std::string("TrainLm: ") + y_name + " has " +
                                std::to_string(y.size()) + " values, " + x_name + " has " +
                                std::to_string(X.cols()) + " samples");
  }
  for (Eigen::Index s = 0; s < X.cols(); ++s) {
    if (!X.col(s).allFinite() || !std::isfinite(y(s))) {
      throw std::invalid_argument(std::string("TrainLm: sample ") + std::to_string(s) + " of " +
                                  x_name + "/" + y_name + " is not finite");
    }
  }
}

}  // namespace
}  // namespace internal

bool LmTrainerOptions::IsValid(std::string* error) const {
  using internal::Fail;
  using internal::Num;
  if (max_iterations < 0 || max_iterations > 10000000) {
    return Fail(error, "max_iterations", std::to_string(max_iterations),
                "must be in [0, 10000000]");
  }
  if (!(param_change_tol >= 0.0) || !std::isfinite(param_change_tol)) {
    return Fail(error, "param_change_tol", Num(param_change_tol), "must be finite and >= 0");
  }
  if (!(min_gradient >= 0.0) || !std::isfinite(min_gradient)) {
    return Fail(error, "min_gradient", Num(min_gradient), "must be finite and >= 0");
  }
  if (!(mu_initial > 0.0) || !std::isfinite(mu_initial)) {
    return Fail(error, "mu_initial", Num(mu_initial), "must be finite and > 0");
  }
  if (!(mu_increase > 1.0) || !std::isfinite(mu_increase)) {
    return Fail(error, "mu_increase", Num(mu_increase), "must be finite and > 1");
  }
  if (!(mu_decrease > 0.0 && mu_decrease < 1.0)) {
    return Fail(error, "mu_decrease", Num(mu_decrease), "must be in (0, 1)");
  }
  if (!(mu_max >= mu_initial) || !std::isfinite(mu_max)) {
    return Fail(error, "mu_max", Num(mu_max),
                "must be finite and >= mu_initial (" + Num(mu_initial) + ")");
  }
  if (!(plain_ridge >= 0.0) || !std::isfinite(plain_ridge)) {
    return Fail(error, "plain_ridge", Num(plain_ridge), "must be finite and >= 0");
  }
  if (!(stall_rmse_tol >= 0.0) || !std::isfinite(stall_rmse_tol)) {
    return Fail(error, "stall_rmse_tol", Num(stall_rmse_tol), "must be finite and >= 0");
  }
  if (stall_window < 1 || stall_window > 100000) {
    return Fail(error, "stall_window", std::to_string(stall_window),
                "must be in [1, 100000]");
  }
  if (threads < 1 || threads > 1024) {
    return Fail(error, "threads", std::to_string(threads), "must be in [1, 1024]");
  }
  return true;
}

const char* ToString(FitSummary::Termination termination) {
  switch (termination) {
    case FitSummary::Termination::kParamChange:
      return "param_change";
    case FitSummary::Termination::kMaxIterations:
      return "max_iterations";
    case FitSummary::Termination::kMuLimit:
      return "mu_limit";
    case FitSummary::Termination::kGradient:
      return "gradient";
    case FitSummary::Termination::kRmseStall:
      return "rmse_stall";
  }
  return "unknown";
}

bool TerminationFromString(const std::string& name, FitSummary::Termination* termination) {
  using T = FitSummary::Termination;
  for (T t : {T::kParamChange, T::kMaxIterations, T::kMuLimit, T::kGradient, T::kRmseStall}) {
    if (name == ToString(t)) {
      *termination = t;
      return true;
    }
  }
  return false;
}

std::string FitSummary::BriefReport() const {
  std::ostringstream os;
  os << "LM: " << ToString(termination) << " after " << iterations << " iterations, train RMSE "
     << train_rmse << ", holdout RMSE " << holdout_rmse << ", effective params " << effective_params
     << ", alpha " << alpha << ", beta " << beta;
  return os.str();
}

FitSummary TrainLm(const Eigen::Ref<const Eigen::MatrixXd>& X_train,
                   const Eigen::Ref<const Eigen::VectorXd>& y_train,
                   const Eigen::Ref<const Eigen::MatrixXd>& X_holdout,
                   const Eigen::Ref<const Eigen::VectorXd>& y_holdout,
                   const LmTrainerOptions& options, Mlp* net,
                   const LmIterationObserver& observer) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("TrainLm: " + error);
  if (net == nullptr) throw std::invalid_argument("TrainLm: net is null");
  if (X_train.cols() == 0) throw std::invalid_argument("TrainLm: X_train has no samples");
  internal::CheckData(X_train, y_train, "X_train", "y_train", net->inputs());
  internal::CheckData(X_holdout, y_holdout, "X_holdout", "y_holdout", net->inputs());
  if (!net->params().allFinite()) {
    throw std::invalid_argument("TrainLm: the network has a non-finite parameter");
  }

  using Termination = FitSummary::Termination;
  const Eigen::Index n = X_train.cols();
  const Eigen::Index P = net->num_params();
  const MlpNormalization& norm = net->normalization();
  // Targets in normalised output space.
  const Eigen::VectorXd t = ((y_train.array() - norm.output_offset) / norm.output_scale).matrix();

  // Fixed chunks of samples, evaluated by any thread: by the fit kernel, or (the reference
  // path) by the Mlp with a workspace per chunk.
  const Eigen::Index chunk = internal::kLmChunkSamples;
  const Eigen::Index chunks = (n + chunk - 1) / chunk;
  const bool use_kernel = options.fit_kernel;
  std::optional<internal::FitKernel> kernel;
  std::vector<MlpWorkspace> ws_chunk;
  if (use_kernel) {
    kernel.emplace(*net, X_train, chunk);
  } else {
    ws_chunk.reserve(static_cast<std::size_t>(chunks));
    for (Eigen::Index c = 0; c < chunks; ++c) {
      ws_chunk.emplace_back(*net, std::min(chunk, n - c * chunk));
    }
  }
  MlpWorkspace ws(*net, std::max<Eigen::Index>(X_holdout.cols(), 1));
  Eigen::VectorXd y_norm(n);
  Eigen::MatrixXd J(n, P);
  Eigen::MatrixXd gram(P, P);  // lower triangle of J^T J
  Eigen::VectorXd jte(P);      // J^T e
  Eigen::MatrixXd A(P, P);
  Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(P);
  Eigen::VectorXd grad(P), dp(P), w_trial(P);
  Eigen::VectorXd w = net->params();

  const int threads = options.threads;
  // y_norm at the network's current parameters, chunk by chunk; with `jacobian` also J (the
  // fit kernel then only runs its backward pass: `forwarded` says y_norm and the chunks'
  // activations are already those of the current parameters; the reference path ignores it).
  auto evaluate = [&](bool jacobian, bool forwarded) {
    const double* params = net->params().data();
    ParallelFor(0, chunks, threads, [&](std::int64_t ci) {
      const Eigen::Index c = static_cast<Eigen::Index>(ci);
      const Eigen::Index s0 = c * chunk;
      const Eigen::Index len = std::min(chunk, n - s0);
      if (use_kernel) {
        if (!forwarded) kernel->Forward(params, c, y_norm.data() + s0);
        if (jacobian) kernel->Jacobian(params, c, J.data(), n);
        return;
      }
      MlpWorkspace* cw = &ws_chunk[static_cast<std::size_t>(c)];
      if (jacobian) {
        net->EvaluateJacobian(X_train.middleCols(s0, len), y_norm.segment(s0, len),
                              J.middleRows(s0, len), cw);
      } else {
        net->EvaluateNormalized(X_train.middleCols(s0, len), y_norm.segment(s0, len), cw);
      }
    });
  };
  // J, J^T J and J^T e at the network's current parameters; returns E_D.
  auto linearize = [&](bool forwarded) {
    evaluate(/*jacobian=*/true, forwarded);
    const Eigen::VectorXd e = y_norm - t;
    internal::LowerGram(J, &gram, threads);
    jte.noalias() = J.transpose() * e;
    return e.squaredNorm();
  };

  double e_d = linearize(/*forwarded=*/false);
  double e_w = w.squaredNorm();
  double alpha = options.plain_ridge;
  double beta = 1.0;
  double gamma = static_cast<double>(P);
  if (options.bayesian) {
    // Foresee and Hagan step 0: gamma = P; beta stays 1 (trainbr's rule) if n <= P.
    internal::AlphaBetaFromGamma(gamma, e_d, e_w, n, P, &alpha, &beta);
  }
  double F = beta * e_d + alpha * e_w;
  double mu = options.mu_initial;
  // Training RMSE in physical units from E_D.
  const auto rmse_of = [&](double sum_sq) {
    return std::abs(norm.output_scale) * std::sqrt(sum_sq / static_cast<double>(n));
  };
  // Stall rule: the RMSE after each accepted step (step 0: the start), a ring of window + 1.
  const bool stall_rule = options.stall_rmse_tol > 0.0;
  const std::size_t ring = static_cast<std::size_t>(options.stall_window) + 1;
  std::vector<double> hist_rmse(stall_rule ? ring : 0);
  if (stall_rule) hist_rmse[0] = rmse_of(e_d);

  FitSummary summary;
  for (;;) {
    if (summary.iterations >= options.max_iterations) {
      summary.termination = Termination::kMaxIterations;
      break;
    }
    grad = 2.0 * beta * jte + 2.0 * alpha * w;
    if (grad.norm() < options.min_gradient) {
      summary.termination = Termination::kGradient;
      break;
    }
    // Levenberg-Marquardt trials: (H + mu I) dp = -grad until F decreases.
    bool accepted = false;
    double e_d_trial = 0.0;
    double e_w_trial = 0.0;
    for (;;) {
      A = 2.0 * beta * gram;
      A.diagonal().array() += 2.0 * alpha + mu;
      llt.compute(A);
      if (llt.info() == Eigen::Success) {
        dp = llt.solve(grad);
        dp = -dp;
        w_trial = w + dp;
        net->mutable_params() = w_trial;
        evaluate(/*jacobian=*/false, /*forwarded=*/false);
        e_d_trial = (y_norm - t).squaredNorm();
        e_w_trial = w_trial.squaredNorm();
        const double F_trial = beta * e_d_trial + alpha * e_w_trial;
        if (std::isfinite(F_trial) && F_trial < F) {
          accepted = true;
          break;
        }
      }
      mu *= options.mu_increase;
      if (mu > options.mu_max) break;
    }
    if (!accepted) {
      net->mutable_params() = w;
      summary.termination = Termination::kMuLimit;
      break;
    }

    mu = std::max(mu * options.mu_decrease, internal::kMuMin);
    ++summary.iterations;
    w = w_trial;
    e_w = e_w_trial;
    // At the trial's parameters: the fit kernel reuses the trial's forward pass, the
    // reference path repeats it (E_D equal to e_d_trial either way).
    e_d = linearize(/*forwarded=*/true);
    if (options.bayesian) {
      double new_gamma = gamma;
      if (internal::EffectiveParams(gram, alpha, beta, &llt, &A, use_kernel, threads,
                                    &new_gamma)) {
        gamma = new_gamma;
        internal::AlphaBetaFromGamma(gamma, e_d, e_w, n, P, &alpha, &beta);
      }
    }
    F = beta * e_d + alpha * e_w;
    const double step_rms = dp.norm() / std::sqrt(static_cast<double>(P));
    if (observer) {
      LmIteration it;
      it.iteration = summary.iterations;
      it.e_d = e_d;
      it.e_w = e_w;
      it.alpha = alpha;
      it.beta = beta;
      it.gamma = gamma;
      it.objective = F;
      it.mu = mu;
      it.step_rms = step_rms;
      it.train_rmse = rmse_of(e_d);
      observer(it);
    }
    if (step_rms <= options.param_change_tol) {
      summary.termination = Termination::kParamChange;
      break;
    }
    if (stall_rule) {
      const std::size_t now = static_cast<std::size_t>(summary.iterations) % ring;
      hist_rmse[now] = rmse_of(e_d);
      // ring = window + 1, so the slot after `now` holds step i - window.
      if (summary.iterations >= options.stall_window &&
          hist_rmse[(now + 1) % ring] - hist_rmse[now] <= options.stall_rmse_tol) {
        summary.termination = Termination::kRmseStall;
        break;
      }
    }
  }

  if (!options.bayesian) {
    double plain_gamma = std::numeric_limits<double>::quiet_NaN();
    internal::EffectiveParams(gram, alpha, beta, &llt, &A, use_kernel, threads, &plain_gamma);
    gamma = plain_gamma;
  }
  summary.effective_params = gamma;
  summary.alpha = alpha;
  summary.beta = beta;
  summary.train_rmse = rmse_of(e_d);
  if (X_holdout.cols() > 0) {
    Eigen::VectorXd y_pred(X_holdout.cols());
    net->Evaluate(X_holdout, y_pred, &ws);
    summary.holdout_rmse =
        std::sqrt((y_pred - y_holdout).squaredNorm() / static_cast<double>(X_holdout.cols()));
  }
  return summary;
}

}  // namespace powerflex
