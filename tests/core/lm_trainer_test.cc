#include "powerflex/core/lm_trainer.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "powerflex/core/mlp.h"
#include "powerflex/core/rng.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::CompareMatrices;
using ::testing::HasSubstr;
using Termination = FitSummary::Termination;

constexpr double kPi = 3.14159265358979323846;

// Uniform [lo, hi) samples, column j from its own counter.
Eigen::MatrixXd UniformSamples(Eigen::Index rows, Eigen::Index cols, double lo, double hi,
                               std::uint64_t seed) {
  return test::UniformColumns(rows, cols, lo, hi, seed, 11);
}

// N(0, sigma^2) noise by Box-Muller, sample s from its own counter.
Eigen::VectorXd GaussianNoise(Eigen::Index n, double sigma, std::uint64_t seed) {
  Eigen::VectorXd e(n);
  for (Eigen::Index s = 0; s < n; ++s) {
    CounterRng rng(seed, 13, static_cast<std::uint64_t>(s));
    const double u1 = 1.0 - rng.Uniform();  // (0, 1]
    const double u2 = rng.Uniform();
    e(s) = sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  return e;
}

// The smooth test function f(x) = x0^2 + sin(x1) - x2 on [-1, 1]^3.
Eigen::VectorXd SmoothFunction(const Eigen::MatrixXd& X) {
  Eigen::VectorXd y(X.cols());
  for (Eigen::Index s = 0; s < X.cols(); ++s) {
    y(s) = X(0, s) * X(0, s) + std::sin(X(1, s)) - X(2, s);
  }
  return y;
}

double Rmse(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return std::sqrt((a - b).squaredNorm() / static_cast<double>(a.size()));
}

Eigen::VectorXd Predict(const Mlp& net, const Eigen::MatrixXd& X) {
  Eigen::VectorXd y(X.cols());
  MlpWorkspace ws;
  net.Evaluate(X, y, &ws);
  return y;
}

// A net on the box [-1, 1]^3 with Nguyen-Widrow weights and output normalisation from y.
Mlp MakeNet(std::vector<int> hidden, const Eigen::VectorXd& y, std::uint64_t seed) {
  Mlp net(3, std::move(hidden));
  net.InitializeNguyenWidrow(seed);
  net.set_normalization(
      NormalizationFromBounds(-Eigen::Vector3d::Ones(), Eigen::Vector3d::Ones(), y));
  return net;
}

const Eigen::MatrixXd kNoHoldoutX(3, 0);
const Eigen::VectorXd kNoHoldoutY(0);

TEST(LmTrainerOptionsTest, DefaultsAreValid) {
  std::string error = "untouched";
  EXPECT_TRUE(LmTrainerOptions{}.IsValid(&error));
  EXPECT_EQ(error, "untouched");
  EXPECT_TRUE(LmTrainerOptions{}.IsValid(nullptr));
}

TEST(LmTrainerOptionsTest, MessagesNameFieldValueAndConstraint) {
  struct Case {
    std::function<void(LmTrainerOptions*)> mutate;
    std::string expected;  // field = value
    std::string constraint;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Case> cases{
      {[](LmTrainerOptions* o) { o->max_iterations = -1; }, "max_iterations = -1", "[0, 10000000]"},
      {[](LmTrainerOptions* o) { o->param_change_tol = -0.5; }, "param_change_tol = -0.5", ">= 0"},
      {[nan](LmTrainerOptions* o) { o->param_change_tol = nan; }, "param_change_tol = nan",
       "finite"},
      {[](LmTrainerOptions* o) { o->min_gradient = -1; }, "min_gradient = -1", ">= 0"},
      {[](LmTrainerOptions* o) { o->mu_initial = 0; }, "mu_initial = 0", "> 0"},
      {[](LmTrainerOptions* o) { o->mu_increase = 1; }, "mu_increase = 1", "> 1"},
      {[](LmTrainerOptions* o) { o->mu_decrease = 1; }, "mu_decrease = 1", "(0, 1)"},
      {[](LmTrainerOptions* o) { o->mu_decrease = 0; }, "mu_decrease = 0", "(0, 1)"},
      {[](LmTrainerOptions* o) { o->mu_max = 1e-3; }, "mu_max = 0.001", ">= mu_initial"},
      {[](LmTrainerOptions* o) { o->plain_ridge = -1e-3; }, "plain_ridge = -0.001", ">= 0"},
      {[](LmTrainerOptions* o) { o->stall_rmse_tol = -1; }, "stall_rmse_tol = -1", ">= 0"},
      {[nan](LmTrainerOptions* o) { o->stall_rmse_tol = nan; }, "stall_rmse_tol = nan", "finite"},
      {[](LmTrainerOptions* o) { o->stall_window = 0; }, "stall_window = 0", "[1, 100000]"},
      {[](LmTrainerOptions* o) { o->threads = 0; }, "threads = 0", "[1, 1024]"},
  };
  for (const Case& c : cases) {
    LmTrainerOptions options;
    c.mutate(&options);
    std::string error;
    EXPECT_FALSE(options.IsValid(&error)) << c.expected;
    EXPECT_THAT(error, HasSubstr("LmTrainerOptions." + c.expected));
    EXPECT_THAT(error, HasSubstr(c.constraint));
  }
}

TEST(TrainLmTest, RejectsBadArguments) {
  const Eigen::MatrixXd X = UniformSamples(3, 10, -1, 1, 1);
  Eigen::VectorXd y = SmoothFunction(X);
  Mlp net = MakeNet({4}, y, 1);
  LmTrainerOptions bad;
  bad.mu_decrease = 3.0;
  try {
    TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, bad, &net);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("mu_decrease = 3"));
  }
  const LmTrainerOptions options;
  EXPECT_THROW(TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, nullptr), std::invalid_argument);
  try {
    TrainLm(X.topRows(2), y, kNoHoldoutX, kNoHoldoutY, options, &net);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("X_train has 2 rows"));
  }
  EXPECT_THROW(TrainLm(X, y.head(9), kNoHoldoutX, kNoHoldoutY, options, &net),
               std::invalid_argument);
  EXPECT_THROW(TrainLm(X.leftCols(0), y.head(0), kNoHoldoutX, kNoHoldoutY, options, &net),
               std::invalid_argument);
  EXPECT_THROW(TrainLm(X, y, X, y.head(3), options, &net), std::invalid_argument);
  y(3) = std::numeric_limits<double>::quiet_NaN();
  try {
    TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("sample 3"));
  }
}

TEST(TrainLmTest, ToStringAndBriefReport) {
  EXPECT_STREQ(ToString(Termination::kParamChange), "param_change");
  EXPECT_STREQ(ToString(Termination::kMaxIterations), "max_iterations");
  EXPECT_STREQ(ToString(Termination::kMuLimit), "mu_limit");
  EXPECT_STREQ(ToString(Termination::kGradient), "gradient");
  EXPECT_STREQ(ToString(Termination::kRmseStall), "rmse_stall");
  FitSummary summary;
  summary.iterations = 17;
  summary.termination = Termination::kMuLimit;
  EXPECT_THAT(summary.BriefReport(), HasSubstr("mu_limit after 17 iterations"));
}

// Plain LM recovers an affine function exactly with the affine (0 hidden layers) network: the
// least-squares problem is linear, so LM converges to its unique solution, which reproduces
// the data to rounding. 1e-9 leaves room for the last damped step (mu / (2 n) ~ 1e-6 relative
// per iteration, shrinking tenfold each step).
TEST(TrainLmTest, PlainLmRecoversAffineFunction) {
  const Eigen::MatrixXd X = UniformSamples(3, 50, -2.0, 3.0, 2);
  auto affine = [](const Eigen::MatrixXd& Z) {
    Eigen::VectorXd y(Z.cols());
    for (Eigen::Index s = 0; s < Z.cols(); ++s) {
      y(s) = 2.0 * Z(0, s) - Z(1, s) + 0.5 * Z(2, s) + 3.0;
    }
    return y;
  };
  const Eigen::VectorXd y = affine(X);
  Mlp net(3, {});
  net.InitializeNguyenWidrow(3);
  net.set_normalization(NormalizationFromData(X, y));
  LmTrainerOptions options;
  options.bayesian = false;
  options.param_change_tol = 1e-12;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  EXPECT_LT(summary.iterations, options.max_iterations) << summary.BriefReport();
  const Eigen::MatrixXd X_test = UniformSamples(3, 20, -2.0, 3.0, 4);
  EXPECT_TRUE(CompareMatrices(Predict(net, X_test), affine(X_test), 1e-9));
  EXPECT_TRUE(std::isnan(summary.holdout_rmse));
  EXPECT_LT(summary.train_rmse, 1e-9);
  // All 4 parameters are determined by 50 samples.
  EXPECT_NEAR(summary.effective_params, 4.0, 1e-6);
}

// Bayesian-regularised LM (the default) fits the smooth 3-D function with a 3-10-1 network.
// Tolerance: each term of f is a smooth 1-D function of one input on [-1, 1], which two or
// three tanh units approximate to about 1e-3 (x^2 and sin are nearly even/odd combinations of
// shifted tanh curves); ten units therefore admit a fit well below 1e-3. We allow 5e-3
// (0.6 % of the target standard deviation, 0.83) for an optimiser that stops at 200
// iterations short of the best fit; a broken gradient, step or regularisation update leaves
// errors of 0.05 or more (the best affine fit has RMSE 0.30).
TEST(TrainLmTest, FitsSmoothFunction) {
  const Eigen::MatrixXd X = UniformSamples(3, 400, -1.0, 1.0, 10);
  const Eigen::VectorXd y = SmoothFunction(X);
  const Eigen::MatrixXd X_hold = UniformSamples(3, 1000, -1.0, 1.0, 11);
  const Eigen::VectorXd y_hold = SmoothFunction(X_hold);
  Mlp net = MakeNet({10}, y, 12);
  const FitSummary summary = TrainLm(X, y, X_hold, y_hold, LmTrainerOptions{}, &net);

  // Independent errors, from the trained network's own predictions.
  const double train_rmse = Rmse(Predict(net, X), y);
  const double hold_rmse = Rmse(Predict(net, X_hold), y_hold);
  EXPECT_LT(train_rmse, 5e-3) << summary.BriefReport();
  EXPECT_LT(hold_rmse, 5e-3) << summary.BriefReport();
  EXPECT_NEAR(summary.train_rmse, train_rmse, 1e-12 + 1e-9 * train_rmse);
  EXPECT_NEAR(summary.holdout_rmse, hold_rmse, 1e-12 + 1e-9 * hold_rmse);
  EXPECT_GT(summary.effective_params, 0.0);
  EXPECT_LE(summary.effective_params, static_cast<double>(net.num_params()));
  EXPECT_GT(summary.alpha, 0.0);
  EXPECT_GT(summary.beta, 0.0);
}

// Noisy targets (sigma = 0.1) from the smooth function, 100 training samples and a 3-15-1
// network with 76 parameters. An estimator with gamma well-determined parameters has an
// expected held-out RMSE of about sigma * sqrt(1 + gamma / n) plus its bias; for the
// gamma < 0.6 P = 45.6 required below that is at most 1.2 sigma, and we allow 1.35 sigma for
// the bias and the finite holdout set. Plain LM uses (nearly) all 76 parameters on 100
// samples and fits the noise, for which sqrt(1 + 76 / 100) = 1.33 sigma is only a lower
// bound; Bayesian regularisation must do better. Three initialisations, each must pass.
TEST(TrainLmTest, BayesianRegularizationDoesNotOverfit) {
  const double sigma = 0.1;
  const Eigen::MatrixXd X = UniformSamples(3, 100, -1.0, 1.0, 20);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(100, sigma, 21);
  const Eigen::MatrixXd X_hold = UniformSamples(3, 2000, -1.0, 1.0, 22);
  const Eigen::VectorXd f_hold = SmoothFunction(X_hold);
  const Eigen::VectorXd y_hold = f_hold + GaussianNoise(2000, sigma, 23);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    Mlp bayes = MakeNet({15}, y, seed);
    Mlp plain = bayes;
    ASSERT_EQ(bayes.num_params(), 76);
    const FitSummary br = TrainLm(X, y, X_hold, y_hold, LmTrainerOptions{}, &bayes);
    LmTrainerOptions plain_options;
    plain_options.bayesian = false;
    const FitSummary lm = TrainLm(X, y, X_hold, y_hold, plain_options, &plain);

    const double br_hold = Rmse(Predict(bayes, X_hold), y_hold);
    const double lm_hold = Rmse(Predict(plain, X_hold), y_hold);
    EXPECT_LT(br_hold, 1.35 * sigma) << br.BriefReport();
    EXPECT_LT(br_hold, lm_hold) << br.BriefReport() << " | " << lm.BriefReport();
    // Against the noise-free function the regularised fit is within the noise level.
    EXPECT_LT(Rmse(Predict(bayes, X_hold), f_hold), sigma) << br.BriefReport();
    EXPECT_LT(br.effective_params, 0.6 * static_cast<double>(bayes.num_params()))
        << br.BriefReport();
    // Plain LM fits the training noise: its training error is below the noise level.
    EXPECT_LT(lm.train_rmse, sigma) << lm.BriefReport();
  }
}

// More parameters than samples (3-8-8-1: 113 parameters, 80 noisy samples). This is where
// the initial estimate beta = (n - P) / (2 E_D) is undefined; with trainbr's rule (beta = 1)
// the fit must not collapse to a constant (RMSE 0.83 against the noise-free function, the
// target's standard deviation) nor stop at an affine fit (0.30: the x0^2 term is missed).
// 0.2 requires the curvature; plain LM interpolates the noise and must do worse.
TEST(TrainLmTest, BayesianRegularizationWithMoreParametersThanSamples) {
  const double sigma = 0.1;
  const Eigen::MatrixXd X = UniformSamples(3, 80, -1.0, 1.0, 80);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(80, sigma, 81);
  const Eigen::MatrixXd X_hold = UniformSamples(3, 1000, -1.0, 1.0, 82);
  const Eigen::VectorXd f_hold = SmoothFunction(X_hold);
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    Mlp bayes = MakeNet({8, 8}, y, seed);
    Mlp plain = bayes;
    ASSERT_GT(bayes.num_params(), X.cols());
    const FitSummary br = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, LmTrainerOptions{}, &bayes);
    LmTrainerOptions plain_options;
    plain_options.bayesian = false;
    TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, plain_options, &plain);
    const double br_error = Rmse(Predict(bayes, X_hold), f_hold);
    EXPECT_LT(br_error, 0.2) << br.BriefReport();
    EXPECT_LT(br_error, Rmse(Predict(plain, X_hold), f_hold)) << br.BriefReport();
    EXPECT_GT(br.effective_params, 5.0) << br.BriefReport();
    EXPECT_LT(br.effective_params, static_cast<double>(X.cols())) << br.BriefReport();
  }
}

// At convergence MacKay's re-estimation is at its fixed point: the reported alpha, beta and
// gamma satisfy, to rounding (gamma: to the ~1e-10 error of a difference Jacobian), the
// equations recomputed here from the trained network alone (J by central differences,
// H = 2 beta J^T J + 2 alpha I):
//   gamma = P - 2 alpha tr(H^-1),  alpha = gamma / (2 E_W),  beta = (n - gamma) / (2 E_D).
TEST(TrainLmTest, BayesianHyperparametersAreSelfConsistentAtConvergence) {
  const Eigen::MatrixXd X = UniformSamples(3, 100, -1.0, 1.0, 70);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(100, 0.05, 72);
  Mlp net = MakeNet({4}, y, 71);
  LmTrainerOptions options;
  options.param_change_tol = 1e-9;
  options.max_iterations = 2000;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  // Converged: either the steps fell below 1e-9 or no step lowers F any more (rounding).
  ASSERT_NE(summary.termination, Termination::kMaxIterations) << summary.BriefReport();

  const Eigen::Index n = X.cols();
  const Eigen::Index P = net.num_params();
  const MlpNormalization& norm = net.normalization();
  const Eigen::VectorXd t = ((y.array() - norm.output_offset) / norm.output_scale).matrix();
  const Eigen::VectorXd y_norm =
      ((Predict(net, X).array() - norm.output_offset) / norm.output_scale).matrix();
  const double e_d = (y_norm - t).squaredNorm();
  const double e_w = net.params().squaredNorm();
  Eigen::MatrixXd J(n, P);
  MlpWorkspace ws;
  const double h = 1e-6;
  Eigen::VectorXd plus(n), minus(n);
  Mlp probe = net;
  for (Eigen::Index k = 0; k < P; ++k) {
    probe.mutable_params()(k) = net.params()(k) + h;
    probe.EvaluateNormalized(X, plus, &ws);
    probe.mutable_params()(k) = net.params()(k) - h;
    probe.EvaluateNormalized(X, minus, &ws);
    probe.mutable_params()(k) = net.params()(k);
    J.col(k) = (plus - minus) / (2 * h);
  }
  const Eigen::MatrixXd H =
      2 * summary.beta * J.transpose() * J + 2 * summary.alpha * Eigen::MatrixXd::Identity(P, P);
  const double gamma = static_cast<double>(P) - 2 * summary.alpha * H.inverse().trace();
  EXPECT_NEAR(summary.effective_params, gamma, 1e-6 * static_cast<double>(P));
  EXPECT_NEAR(summary.alpha, summary.effective_params / (2 * e_w), 1e-10 * summary.alpha);
  EXPECT_NEAR(summary.beta, (static_cast<double>(n) - summary.effective_params) / (2 * e_d),
              1e-10 * summary.beta);
  EXPECT_LT(summary.effective_params, static_cast<double>(P));
}

// Every run equal to the first: parameters bit for bit and the whole summary.
void ExpectSameFits(const std::vector<Mlp>& nets, const std::vector<FitSummary>& summaries) {
  for (std::size_t r = 1; r < nets.size(); ++r) {
    EXPECT_TRUE(CompareMatrices(nets[r].params(), nets[0].params(), 0.0)) << "run " << r;
    EXPECT_EQ(summaries[r].iterations, summaries[0].iterations);
    EXPECT_EQ(summaries[r].termination, summaries[0].termination);
    EXPECT_EQ(summaries[r].train_rmse, summaries[0].train_rmse);
    EXPECT_EQ(summaries[r].holdout_rmse, summaries[0].holdout_rmse);
    EXPECT_EQ(summaries[r].effective_params, summaries[0].effective_params);
    EXPECT_EQ(summaries[r].alpha, summaries[0].alpha);
    EXPECT_EQ(summaries[r].beta, summaries[0].beta);
  }
}

TEST(TrainLmTest, DeterministicAndIndependentOfEigenThreads) {
  const Eigen::MatrixXd X = UniformSamples(3, 200, -1.0, 1.0, 30);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(200, 0.05, 31);
  LmTrainerOptions options;
  options.max_iterations = 40;
  const int threads_before = Eigen::nbThreads();
  std::vector<Mlp> nets;
  std::vector<FitSummary> summaries;
  for (int threads : {1, 1, 2}) {
    Eigen::setNbThreads(threads);
    nets.push_back(MakeNet({8, 8}, y, 32));
    summaries.push_back(TrainLm(X, y, X, y, options, &nets.back()));
  }
  Eigen::setNbThreads(threads_before);
  ExpectSameFits(nets, summaries);
}

// The trainer's own threads (forward passes and Jacobian by fixed chunks of 128 samples, J^T J
// by column blocks) change nothing: n = 901 has a short last chunk.
TEST(TrainLmTest, DeterministicAndIndependentOfItsThreads) {
  const Eigen::MatrixXd X = UniformSamples(3, 901, -1.0, 1.0, 33);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(901, 0.05, 34);
  std::vector<Mlp> nets;
  std::vector<FitSummary> summaries;
  for (int threads : {1, 2, 3}) {
    LmTrainerOptions options;
    options.max_iterations = 25;
    options.threads = threads;
    nets.push_back(MakeNet({8, 8}, y, 35));
    summaries.push_back(TrainLm(X.leftCols(800), y.head(800), X.rightCols(101), y.tail(101),
                                options, &nets.back()));
  }
  ExpectSameFits(nets, summaries);
}

// What the chunked trainer relies on: a sample's outputs and Jacobian row are the same bits
// whether it is evaluated with all samples or in a chunk of any size and position.
TEST(TrainLmTest, ChunkedEvaluationEqualsWholeBatch) {
  for (const std::vector<int>& hidden :
       {std::vector<int>{8, 8}, std::vector<int>{5}, std::vector<int>{16, 16}}) {
    for (int inputs : {1, 3}) {
      const Eigen::MatrixXd X = UniformSamples(inputs, 333, -1.5, 1.5, 36);
      Mlp net(inputs, hidden);
      net.InitializeNguyenWidrow(37);
      MlpWorkspace ws;
      Eigen::VectorXd y_all(333);
      Eigen::MatrixXd J_all(333, net.num_params());
      net.EvaluateJacobian(X, y_all, J_all, &ws);
      for (Eigen::Index chunk : {1, 3, 128, 200}) {
        Eigen::VectorXd y(333), y2(333);
        Eigen::MatrixXd J(333, net.num_params());
        for (Eigen::Index s0 = 0; s0 < 333; s0 += chunk) {
          const Eigen::Index len = std::min<Eigen::Index>(chunk, 333 - s0);
          MlpWorkspace w;
          net.EvaluateJacobian(X.middleCols(s0, len), y.segment(s0, len), J.middleRows(s0, len),
                               &w);
          net.EvaluateNormalized(X.middleCols(s0, len), y2.segment(s0, len), &w);
        }
        EXPECT_TRUE(CompareMatrices(y, y_all, 0.0)) << "chunk " << chunk;
        EXPECT_TRUE(CompareMatrices(y2, y_all, 0.0)) << "chunk " << chunk;
        EXPECT_TRUE(CompareMatrices(J, J_all, 0.0)) << "chunk " << chunk;
      }
    }
  }
}

TEST(TrainLmTest, ZeroIterationsLeavesNetworkUntouched) {
  const Eigen::MatrixXd X = UniformSamples(3, 30, -1.0, 1.0, 40);
  const Eigen::VectorXd y = SmoothFunction(X);
  Mlp net = MakeNet({5}, y, 41);
  const Eigen::VectorXd before = net.params();
  LmTrainerOptions options;
  options.max_iterations = 0;
  const FitSummary summary = TrainLm(X, y, X, y, options, &net);
  EXPECT_EQ(summary.termination, Termination::kMaxIterations);
  EXPECT_EQ(summary.iterations, 0);
  EXPECT_TRUE(CompareMatrices(net.params(), before, 0.0));
  const double rmse = Rmse(Predict(net, X), y);
  EXPECT_NEAR(summary.train_rmse, rmse, 1e-12);
  EXPECT_NEAR(summary.holdout_rmse, rmse, 1e-12);
}

TEST(TrainLmTest, WarmStartContinuesFromCurrentParameters) {
  // Training 20 + 20 iterations in two calls lowers the error below the 20-iteration fit:
  // the second call starts where the first ended, not from scratch.
  const Eigen::MatrixXd X = UniformSamples(3, 200, -1.0, 1.0, 50);
  const Eigen::VectorXd y = SmoothFunction(X);
  LmTrainerOptions options;
  options.max_iterations = 20;
  options.bayesian = false;
  Mlp net = MakeNet({6}, y, 51);
  const FitSummary first = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  const FitSummary second = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  ASSERT_EQ(first.termination, Termination::kMaxIterations);
  EXPECT_LT(second.train_rmse, first.train_rmse);
}

TEST(TrainLmTest, MaxIterationsTermination) {
  const Eigen::MatrixXd X = UniformSamples(3, 50, -1.0, 1.0, 60);
  const Eigen::VectorXd y = SmoothFunction(X);
  Mlp net = MakeNet({6}, y, 61);
  LmTrainerOptions options;
  options.max_iterations = 3;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  EXPECT_EQ(summary.termination, Termination::kMaxIterations);
  EXPECT_EQ(summary.iterations, 3);
}

TEST(TrainLmTest, ParamChangeTerminationUsesRmsOfStep) {
  const Eigen::MatrixXd X = UniformSamples(3, 100, -1.0, 1.0, 70);
  const Eigen::VectorXd y = SmoothFunction(X);
  // Bayesian regularisation: a well-posed minimum that LM reaches within max_iterations at the
  // default tolerance 1e-6 (plain LM on this small network keeps growing its weights
  // slowly instead, with steps above 1e-3 after 1000 iterations).
  const LmTrainerOptions options;
  Mlp net = MakeNet({4}, y, 71);
  const Mlp initial = net;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
  ASSERT_EQ(summary.termination, Termination::kParamChange) << summary.BriefReport();
  ASSERT_GE(summary.iterations, 2);

  // Replay with one and two fewer iterations: the last step's RMS change is within the
  // tolerance, the one before is not. Training is deterministic, so the replays follow the
  // same path.
  auto params_after = [&](int iterations) {
    Mlp replay = initial;
    LmTrainerOptions capped = options;
    capped.param_change_tol = 0.0;
    capped.max_iterations = iterations;
    TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, capped, &replay);
    return Eigen::VectorXd(replay.params());
  };
  const double root_p = std::sqrt(static_cast<double>(net.num_params()));
  const Eigen::VectorXd p1 = params_after(summary.iterations - 1);
  const Eigen::VectorXd p2 = params_after(summary.iterations - 2);
  EXPECT_LE((net.params() - p1).norm() / root_p, options.param_change_tol);
  EXPECT_GT((p1 - p2).norm() / root_p, options.param_change_tol);
}

// A network with all parameters zero and targets {+1, -1} (identity normalisation) sits at a
// stationary point: the output-weight columns of J are tanh(0) = 0, the hidden-layer columns
// are scaled by the zero output weights, and the output-bias column sums the errors,
// -(1 - 1) = 0. So grad F = 0 exactly.
TEST(TrainLmTest, GradientAndMuLimitTerminations) {
  Eigen::MatrixXd X(3, 2);
  X << 0.5, -0.5, 0.2, 0.1, -0.3, 0.7;
  const Eigen::Vector2d y(1.0, -1.0);
  LmTrainerOptions options;
  options.bayesian = false;
  {
    Mlp net(3, {3});
    const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
    EXPECT_EQ(summary.termination, Termination::kGradient);
    EXPECT_EQ(summary.iterations, 0);
  }
  {
    // With the gradient test disabled the step is exactly zero, F cannot decrease, and mu
    // grows until it passes mu_max.
    options.min_gradient = 0.0;
    Mlp net(3, {3});
    const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net);
    EXPECT_EQ(summary.termination, Termination::kMuLimit);
    EXPECT_EQ(summary.iterations, 0);
    EXPECT_TRUE(net.params().isZero(0.0));
    EXPECT_NEAR(summary.train_rmse, 1.0, 1e-15);
  }
}

// The observer sees every accepted step; its last record is the final state of the summary.
TEST(TrainLmTest, ObserverSeesEveryAcceptedStep) {
  const Eigen::MatrixXd X = UniformSamples(3, 80, -1.0, 1.0, 90);
  const Eigen::VectorXd y = SmoothFunction(X);
  LmTrainerOptions options;
  options.max_iterations = 25;
  options.param_change_tol = 0.0;
  Mlp net = MakeNet({5}, y, 91);
  Mlp unobserved = net;
  std::vector<LmIteration> trace;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &net,
                                     [&](const LmIteration& it) { trace.push_back(it); });
  TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, options, &unobserved);
  ASSERT_EQ(static_cast<int>(trace.size()), summary.iterations);
  for (std::size_t i = 0; i < trace.size(); ++i) EXPECT_EQ(trace[i].iteration, int(i) + 1);
  const LmIteration& last = trace.back();
  EXPECT_EQ(last.train_rmse, summary.train_rmse);
  EXPECT_EQ(last.gamma, summary.effective_params);
  EXPECT_EQ(last.alpha, summary.alpha);
  EXPECT_EQ(last.beta, summary.beta);
  EXPECT_EQ(last.e_w, net.params().squaredNorm());
  EXPECT_EQ(last.objective, last.beta * last.e_d + last.alpha * last.e_w);
  // The reported RMSE is the network's, computed independently from its predictions.
  EXPECT_NEAR(last.train_rmse, Rmse(Predict(net, X), y), 1e-12 * (1.0 + last.train_rmse));
  // Observing changes nothing.
  EXPECT_TRUE(CompareMatrices(net.params(), unobserved.params(), 0.0));
}

// The stall rule only decides when to stop: it stops at the first step i >= window where the
// training RMSE (physical units) is at most tol below that of step i - window. Checked against
// the RMSEs of the same fit run without the rule (step 0, the start, computed here from the
// network), and the stopped network equals that run truncated at the same step.
TEST(TrainLmTest, RmseStallStopsAtFirstStalledWindow) {
  const Eigen::MatrixXd X = UniformSamples(3, 120, -1.0, 1.0, 100);
  const Eigen::VectorXd y = SmoothFunction(X) + GaussianNoise(120, 0.05, 101);
  const Mlp initial = MakeNet({6}, y, 102);
  LmTrainerOptions free_run;
  free_run.max_iterations = 300;
  free_run.param_change_tol = 0.0;
  free_run.min_gradient = 0.0;
  std::vector<double> rmse{Rmse(Predict(initial, X), y)};
  Mlp free_net = initial;
  TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, free_run, &free_net,
          [&](const LmIteration& it) { rmse.push_back(it.train_rmse); });
  constexpr int kWindow = 5;
  constexpr double kTol = 1e-4;
  int expected_stop = -1;
  for (std::size_t i = kWindow; i < rmse.size(); ++i) {
    if (rmse[i - kWindow] - rmse[i] <= kTol) {
      expected_stop = static_cast<int>(i);
      break;
    }
  }
  ASSERT_GT(expected_stop, kWindow) << "the free run must stall after the first window";
  ASSERT_LT(expected_stop, free_run.max_iterations);

  LmTrainerOptions stall = free_run;
  stall.stall_rmse_tol = kTol;
  stall.stall_window = kWindow;
  Mlp stalled = initial;
  const FitSummary summary = TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, stall, &stalled);
  EXPECT_EQ(summary.termination, Termination::kRmseStall) << summary.BriefReport();
  EXPECT_EQ(summary.iterations, expected_stop);
  Mlp truncated = initial;
  LmTrainerOptions capped = free_run;
  capped.max_iterations = expected_stop;
  TrainLm(X, y, kNoHoldoutX, kNoHoldoutY, capped, &truncated);
  EXPECT_TRUE(CompareMatrices(stalled.params(), truncated.params(), 0.0));
}

}  // namespace
}  // namespace powerflex
