#include "powerflex/core/fit_kernel.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <vector>

#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/mlp.h"
#include "powerflex/core/rng.h"
#include "test_util.h"

namespace powerflex {
namespace {

using internal::FitKernel;
using test::CompareMatrices;

Eigen::MatrixXd Uniform(Eigen::Index rows, Eigen::Index cols, double lo, double hi,
                        std::uint64_t seed) {
  return test::UniformColumns(rows, cols, lo, hi, seed, 21);
}

// A network with random weights of size ~2 (so tanh runs through its whole range, saturated
// units included) and a non-trivial input map.
Mlp RandomNet(int inputs, std::vector<int> hidden, std::uint64_t seed) {
  Mlp net(inputs, std::move(hidden));
  CounterRng rng(seed, 22, 0);
  for (Eigen::Index p = 0; p < net.num_params(); ++p) net.mutable_params()(p) = rng.Uniform(-2, 2);
  MlpNormalization norm;
  norm.input_offset = Eigen::VectorXd::LinSpaced(inputs, 0.1, 0.5);
  norm.input_scale = Eigen::VectorXd::LinSpaced(inputs, 2.0, 0.5);
  norm.output_offset = 3.0;
  norm.output_scale = 7.0;
  net.set_normalization(norm);
  return net;
}

// The kernel's y_norm and J, all chunks, on the given path.
void Evaluate(const Mlp& net, const Eigen::MatrixXd& X, Eigen::Index chunk,
              internal::VectorIsa isa, Eigen::VectorXd* y, Eigen::MatrixXd* J) {
  FitKernel k(net, X, chunk, isa);
  y->resize(X.cols());
  J->resize(X.cols(), net.num_params());
  for (Eigen::Index c = 0; c < k.chunks(); ++c) {
    k.Forward(net.params().data(), c, y->data() + k.ChunkBegin(c));
    k.Jacobian(net.params().data(), c, J->data(), J->rows());
  }
}

const std::vector<std::vector<int>>& Shapes() {
  static const std::vector<std::vector<int>> shapes = {{}, {1}, {5}, {8, 8}, {3, 7, 2}, {16, 16}};
  return shapes;
}

// Against the reference evaluation (Mlp: glibc tanh, Eigen's products): the same function up
// to rounding. The Jacobian also against central differences of Mlp, independently.
TEST(FitKernelTest, MatchesTheMlpAndItsDerivatives) {
  for (const std::vector<int>& hidden : Shapes()) {
    for (int inputs : {1, 3}) {
      for (Eigen::Index n : {1, 5, 131}) {
        const Mlp net = RandomNet(inputs, hidden, 40 + n);
        const Eigen::MatrixXd X = Uniform(inputs, n, -2.0, 2.0, 41);
        Eigen::VectorXd y;
        Eigen::MatrixXd J;
        Evaluate(net, X, 128, internal::VectorIsa::kAvx512, &y, &J);
        MlpWorkspace ws;
        Eigen::VectorXd y_ref(n);
        Eigen::MatrixXd J_ref(n, net.num_params());
        net.EvaluateJacobian(X, y_ref, J_ref, &ws);
        const double scale = 1.0 + y_ref.cwiseAbs().maxCoeff();
        EXPECT_LE((y - y_ref).cwiseAbs().maxCoeff(), 1e-13 * scale)
            << "inputs " << inputs << " layers " << hidden.size() << " n " << n;
        EXPECT_LE((J - J_ref).cwiseAbs().maxCoeff(), 1e-13 * (1.0 + J_ref.cwiseAbs().maxCoeff()))
            << "inputs " << inputs << " layers " << hidden.size() << " n " << n;
        // Central differences at one sample, step 1e-6: error ~1e-10 relative.
        const Eigen::Index s = n - 1;
        for (Eigen::Index p = 0; p < net.num_params(); p += 3) {
          Mlp plus = net;
          Mlp minus = net;
          plus.mutable_params()(p) += 1e-6;
          minus.mutable_params()(p) -= 1e-6;
          Eigen::VectorXd yp(1), ym(1);
          plus.EvaluateNormalized(X.col(s), yp, &ws);
          minus.EvaluateNormalized(X.col(s), ym, &ws);
          const double fd = (yp(0) - ym(0)) / 2e-6;
          EXPECT_NEAR(J(s, p), fd, 1e-7 * (1.0 + std::abs(fd))) << "param " << p;
        }
      }
    }
  }
}

// What the trainer's determinism rests on: a sample's values are the same bits whatever the
// chunk size, its position in a block of 8, and the vector path (SSE2, AVX2 or AVX-512).
TEST(FitKernelTest, SameBitsForAnyChunkingAndEveryVectorPath) {
  using internal::VectorIsa;
  std::cout << "best vector path: " << internal::ToString(internal::BestVectorIsa()) << "\n";
  for (const std::vector<int>& hidden : Shapes()) {
    const Mlp net = RandomNet(3, hidden, 50);
    const Eigen::MatrixXd X = Uniform(3, 333, -1.5, 1.5, 51);
    Eigen::VectorXd y0;
    Eigen::MatrixXd J0;
    Evaluate(net, X, 128, VectorIsa::kAvx512, &y0, &J0);
    for (Eigen::Index chunk : {8, 16, 128, 400}) {
      for (VectorIsa isa : {VectorIsa::kAvx512, VectorIsa::kAvx2, VectorIsa::kBaseline}) {
        Eigen::VectorXd y;
        Eigen::MatrixXd J;
        Evaluate(net, X, chunk, isa, &y, &J);
        EXPECT_TRUE(CompareMatrices(y, y0, 0.0)) << "chunk " << chunk << " " << ToString(isa);
        EXPECT_TRUE(CompareMatrices(J, J0, 0.0)) << "chunk " << chunk << " " << ToString(isa);
      }
    }
    // Shifted by one sample: every sample moves to another lane.
    Eigen::VectorXd y1;
    Eigen::MatrixXd J1;
    Evaluate(net, X.rightCols(332), 128, VectorIsa::kAvx512, &y1, &J1);
    EXPECT_TRUE(CompareMatrices(y1, y0.tail(332), 0.0));
    EXPECT_TRUE(CompareMatrices(J1, J0.bottomRows(332), 0.0));
  }
  const FitKernel k(RandomNet(3, {8, 8}, 52), Uniform(3, 17, -1, 1, 53), 8);
  EXPECT_EQ(k.chunks(), 3);
  EXPECT_EQ(k.ChunkBegin(2), 16);
  EXPECT_EQ(k.ChunkLength(2), 1);
}

// The Jacobian is taken at the parameters of the chunk's last forward pass (the trainer
// evaluates a trial, then linearises there without a second forward pass).
TEST(FitKernelTest, JacobianAfterAnotherForwardPassUsesItsParameters) {
  const Mlp a = RandomNet(3, {8, 8}, 60);
  Mlp b = a;
  b.mutable_params() *= 0.5;
  const Eigen::MatrixXd X = Uniform(3, 50, -1, 1, 61);
  Eigen::VectorXd yb;
  Eigen::MatrixXd Jb;
  Evaluate(b, X, 128, internal::VectorIsa::kAvx512, &yb, &Jb);
  FitKernel k(a, X, 128);
  Eigen::VectorXd y(50);
  Eigen::MatrixXd J(50, a.num_params());
  k.Forward(a.params().data(), 0, y.data());
  k.Jacobian(a.params().data(), 0, J.data(), 50);
  k.Forward(b.params().data(), 0, y.data());
  k.Jacobian(b.params().data(), 0, J.data(), 50);
  EXPECT_TRUE(CompareMatrices(y, yb, 0.0));
  EXPECT_TRUE(CompareMatrices(J, Jb, 0.0));
}

// The trainer on the kernel: the same fit as on the reference evaluation up to rounding
// (a smooth problem, where LM's path is stable), and independent of its threads bit for bit.
TEST(FitKernelTest, TrainerOnTheKernelFitsAsTheReferenceAndIgnoresThreads) {
  const Eigen::MatrixXd X = Uniform(3, 901, -1.0, 1.0, 70);
  Eigen::VectorXd y(901);
  for (Eigen::Index s = 0; s < 901; ++s) y(s) = X(0, s) * X(0, s) + std::sin(X(1, s)) - X(2, s);
  Mlp init(3, {8, 8});
  init.InitializeNguyenWidrow(71);
  init.set_normalization(
      NormalizationFromBounds(-Eigen::Vector3d::Ones(), Eigen::Vector3d::Ones(), y));
  std::vector<Mlp> nets;
  std::vector<FitSummary> fits;
  const int threads[] = {1, 1, 2, 3};  // run 0: the reference evaluation
  for (int run = 0; run < 4; ++run) {
    LmTrainerOptions o;
    o.max_iterations = 30;
    o.fit_kernel = run > 0;
    o.threads = threads[run];
    nets.push_back(init);
    fits.push_back(TrainLm(X.leftCols(800), y.head(800), X.rightCols(101), y.tail(101), o,
                           &nets.back()));
  }
  EXPECT_EQ(fits[1].iterations, fits[0].iterations);
  EXPECT_NEAR(fits[1].train_rmse, fits[0].train_rmse, 1e-6 * fits[0].train_rmse);
  EXPECT_LE((nets[1].params() - nets[0].params()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT(fits[1].train_rmse, 0.02);  // it fits
  for (int run = 2; run < 4; ++run) {
    EXPECT_TRUE(CompareMatrices(nets[run].params(), nets[1].params(), 0.0)) << "run " << run;
    EXPECT_EQ(fits[run].iterations, fits[1].iterations);
    EXPECT_EQ(fits[run].train_rmse, fits[1].train_rmse);
    EXPECT_EQ(fits[run].alpha, fits[1].alpha);
    EXPECT_EQ(fits[run].beta, fits[1].beta);
  }
}

}  // namespace
}  // namespace powerflex

namespace powerflex {
namespace {

// tr(H^-1) from H's Cholesky factor: by hand, against Eigen's inverse, and the same bits on
// every vector path, with any number of threads.
TEST(TraceOfInverseTest, ByHandAgainstTheInverseOnEveryVectorPathAndAnyThreads) {
  Eigen::MatrixXd L(2, 2);
  L << 2.0, 99.0,  // the strict upper triangle is not read
      1.0, 4.0;
  // L^-1 = [1/2 0; -1/8 1/4]: 1/4 + 1/64 + 1/16.
  EXPECT_EQ(internal::TraceOfInverseFromCholesky(L), 0.328125);
  EXPECT_EQ(internal::TraceOfInverseFromCholesky(Eigen::MatrixXd::Identity(5, 5) * 2.0), 1.25);
  for (Eigen::Index P : {1, 3, 7, 8, 9, 16, 17, 113}) {
    const Eigen::MatrixXd B = Uniform(P + 7, P, -1.0, 1.0, 80 + P);
    Eigen::MatrixXd H = B.transpose() * B;
    H.diagonal().array() += 0.01;
    const Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> llt(H);
    ASSERT_EQ(llt.info(), Eigen::Success);
    const double t = internal::TraceOfInverseFromCholesky(llt.matrixLLT());
    const double ref = H.inverse().trace();
    EXPECT_NEAR(t, ref, 1e-10 * ref) << "P " << P;
    // The grouped substitution takes each column's own operations: the plain definition's bits.
    EXPECT_EQ(internal::TraceOfInverseColumnByColumn(llt.matrixLLT()), t) << "P " << P;
    using internal::VectorIsa;
    EXPECT_EQ(internal::TraceOfInverseFromCholesky(llt.matrixLLT(), 1, VectorIsa::kBaseline), t)
        << "P " << P;
    EXPECT_EQ(internal::TraceOfInverseFromCholesky(llt.matrixLLT(), 1, VectorIsa::kAvx2), t)
        << "P " << P;
    EXPECT_EQ(internal::TraceOfInverseFromCholesky(llt.matrixLLT(), 2), t) << "P " << P;
    EXPECT_EQ(internal::TraceOfInverseFromCholesky(llt.matrixLLT(), 3, VectorIsa::kAvx2), t)
        << "P " << P;
  }
  Eigen::MatrixXd singular = Eigen::MatrixXd::Identity(3, 3);
  singular(1, 1) = 0.0;
  EXPECT_FALSE(std::isfinite(internal::TraceOfInverseFromCholesky(singular)));
}

}  // namespace
}  // namespace powerflex
