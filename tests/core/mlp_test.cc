#include "powerflex/core/mlp.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include "powerflex/core/rng.h"
#include "test_util.h"

// ---------------------------------------------------------------------------------------------
// Allocation counting for the "repeat evaluation does not allocate" test.
//
// Why neither of the two usual tricks is reliable here:
//  - Replacing global operator new misses Eigen: dynamic Eigen matrices get their storage from
//    std::malloc (internal::aligned_malloc), not from operator new.
//  - EIGEN_RUNTIME_NO_MALLOC defined in this test TU only does not instrument mlp.cc, which is
//    compiled without it (that is where the Eigen code under test is instantiated), and its
//    check is an eigen_assert, which NDEBUG removes in Release builds.
// So, like Drake's LimitMalloc, this binary interposes the C allocation functions themselves
// and forwards them to glibc's __libc_* entry points: every heap allocation of the process
// (operator new, std::vector, Eigen) passes through here. free needs no hook. Sanitizers
// install their own allocator, so under ASan/TSan/MSan (or without glibc) the hooks are not
// compiled and the test is skipped. A positive control in the test proves the hooks are live.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define POWERFLEX_TEST_COUNT_MALLOC 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define POWERFLEX_TEST_COUNT_MALLOC 0
#endif
#endif
#if !defined(POWERFLEX_TEST_COUNT_MALLOC)
#if defined(__GLIBC__)
#define POWERFLEX_TEST_COUNT_MALLOC 1
#else
#define POWERFLEX_TEST_COUNT_MALLOC 0
#endif
#endif

namespace powerflex::test {
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<std::int64_t> g_allocations{0};
}  // namespace

/// Where the positive control's pointers escape to.
std::atomic<const void*> g_escape{nullptr};

void NoteAllocation() {
  if (g_count_allocations.load(std::memory_order_relaxed)) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
}

/// Counts the heap allocations made while it is alive (in any thread).
class AllocationCounter {
 public:
  AllocationCounter() {
    g_allocations.store(0);
    g_count_allocations.store(true);
  }
  ~AllocationCounter() { g_count_allocations.store(false); }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
  std::int64_t count() const { return g_allocations.load(); }
};

}  // namespace powerflex::test

#if POWERFLEX_TEST_COUNT_MALLOC
// The C allocation functions must be defined at global scope with C linkage to replace
// glibc's; they are the only definitions outside namespace powerflex.
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* ptr, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);

void* malloc(std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  return __libc_realloc(ptr, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  return __libc_memalign(alignment, size);
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  powerflex::test::NoteAllocation();
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
}  // extern "C"
#endif

namespace powerflex {
namespace {

using test::CompareMatrices;
using ::testing::HasSubstr;

// Uniform [lo, hi) matrix, entry (i, j) from its own counter, so it does not depend on order.
Eigen::MatrixXd RandomMatrix(Eigen::Index rows, Eigen::Index cols, double lo, double hi,
                             std::uint64_t seed) {
  return test::UniformColumns(rows, cols, lo, hi, seed, 7);
}

// A network with parameters uniform in [-1, 1) and a non-trivial normalisation.
Mlp RandomNet(int inputs, std::vector<int> hidden, std::uint64_t seed) {
  Mlp net(inputs, std::move(hidden));
  net.SetParams(RandomMatrix(net.num_params(), 1, -1.0, 1.0, seed));
  MlpNormalization norm;
  norm.input_offset = RandomMatrix(inputs, 1, -2.0, 2.0, seed + 1);
  norm.input_scale = RandomMatrix(inputs, 1, 0.5, 3.0, seed + 2);
  norm.output_offset = 1.7;
  norm.output_scale = -2.5;
  net.set_normalization(norm);
  return net;
}

struct Shape {
  int inputs;
  std::vector<int> hidden;
};

const std::vector<Shape>& TestShapes() {
  static const std::vector<Shape> shapes{{3, {}},     {3, {1}},       {3, {6}},
                                         {3, {5, 4}}, {2, {3, 4, 2}}, {3, {2, 3, 2, 3}}};
  return shapes;
}

TEST(MlpTest, SizesAndLayout) {
  for (const Shape& shape : TestShapes()) {
    Mlp net(shape.inputs, shape.hidden);
    std::vector<int> sizes{shape.inputs};
    sizes.insert(sizes.end(), shape.hidden.begin(), shape.hidden.end());
    sizes.push_back(1);
    EXPECT_EQ(net.layer_sizes(), sizes);
    EXPECT_EQ(net.hidden(), shape.hidden);
    EXPECT_EQ(net.inputs(), shape.inputs);
    EXPECT_EQ(net.num_layers(), static_cast<int>(shape.hidden.size()) + 1);
    Eigen::Index expected_params = 0;
    for (std::size_t l = 0; l + 1 < sizes.size(); ++l) {
      expected_params += Eigen::Index{sizes[l + 1]} * (sizes[l] + 1);
    }
    ASSERT_EQ(net.num_params(), expected_params);
    EXPECT_TRUE(net.params().isZero(0.0));

    // Walk the documented layout independently: layer by layer, W column-major, then b.
    Eigen::Index k = 0;
    for (int l = 0; l < net.num_layers(); ++l) {
      const int in = sizes[static_cast<std::size_t>(l)];
      const int out = sizes[static_cast<std::size_t>(l) + 1];
      EXPECT_EQ(net.ParamOffset(l), k);
      ASSERT_EQ(net.W(l).rows(), out);
      ASSERT_EQ(net.W(l).cols(), in);
      ASSERT_EQ(net.b(l).size(), out);
      auto expect_only = [&](int wl, int row, int col, bool is_bias) {
        // After setting flat entry k to 1, exactly that W/b entry is 1, everything else 0.
        for (int m = 0; m < net.num_layers(); ++m) {
          for (Eigen::Index j = 0; j < net.W(m).cols(); ++j) {
            for (Eigen::Index i = 0; i < net.W(m).rows(); ++i) {
              const bool hit = !is_bias && m == wl && i == row && j == col;
              ASSERT_EQ(net.W(m)(i, j), hit ? 1.0 : 0.0)
                  << "flat " << k << " layer " << m << " W(" << i << "," << j << ")";
            }
          }
          for (Eigen::Index i = 0; i < net.b(m).size(); ++i) {
            const bool hit = is_bias && m == wl && i == row;
            ASSERT_EQ(net.b(m)(i), hit ? 1.0 : 0.0) << "flat " << k << " layer " << m;
          }
        }
      };
      for (int j = 0; j < in; ++j) {
        for (int i = 0; i < out; ++i, ++k) {
          net.mutable_params().setZero();
          net.mutable_params()(k) = 1.0;
          expect_only(l, i, j, false);
        }
      }
      for (int i = 0; i < out; ++i, ++k) {
        net.mutable_params().setZero();
        net.mutable_params()(k) = 1.0;
        expect_only(l, i, 0, true);
      }
    }
    EXPECT_EQ(k, net.num_params());
  }
}

TEST(MlpTest, MutableViewsWriteIntoFlatVector) {
  Mlp net(3, {4, 2});
  net.mutable_W(1)(1, 3) = 5.0;  // layer 1: out 2, in 4 -> offset(1) + 1 + 3 * 2
  net.mutable_b(2)(0) = -7.0;    // layer 2: out 1, in 2 -> offset(2) + 1 * 2 + 0
  EXPECT_EQ(net.params()(net.ParamOffset(1) + 1 + 3 * 2), 5.0);
  EXPECT_EQ(net.params()(net.ParamOffset(2) + 2), -7.0);
  EXPECT_EQ(net.params().cwiseAbs().sum(), 12.0);
  EXPECT_THROW(net.SetParams(Eigen::VectorXd::Zero(3)), std::invalid_argument);
}

TEST(MlpTest, ConstructorRejectsBadSizes) {
  EXPECT_THROW(Mlp(0, {3}), std::invalid_argument);
  try {
    const Mlp net(3, {4, 0});
    FAIL() << "expected an exception, got a network with " << net.num_params() << " params";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("hidden[1] = 0"));
  }
}

TEST(MlpTest, HandComputedOneHiddenUnit) {
  // y = oo + os * (v * tanh(w0 (x0 - c0) / s0 + w1 (x1 - c1) / s1 + b1) + b2)
  const double w0 = 0.8, w1 = -1.3, b1 = 0.25, v = 2.0, b2 = -0.5;
  const double c0 = 10.0, c1 = -3.0, s0 = 4.0, s1 = 0.5, oo = 100.0, os = 20.0;
  Mlp net(2, {1});
  net.mutable_W(0) << w0, w1;
  net.mutable_b(0) << b1;
  net.mutable_W(1) << v;
  net.mutable_b(1) << b2;
  const Eigen::Vector2d x(12.0, -2.8);

  // Default: identity normalisation.
  const double raw = v * std::tanh(w0 * x(0) + w1 * x(1) + b1) + b2;
  EXPECT_DOUBLE_EQ(net.Evaluate(x), raw);

  MlpNormalization norm;
  norm.input_offset = Eigen::Vector2d(c0, c1);
  norm.input_scale = Eigen::Vector2d(s0, s1);
  norm.output_offset = oo;
  norm.output_scale = os;
  net.set_normalization(norm);
  const double y_norm = v * std::tanh(w0 * (x(0) - c0) / s0 + w1 * (x(1) - c1) / s1 + b1) + b2;
  EXPECT_NEAR(net.Evaluate(x), oo + os * y_norm, 1e-13);
  MlpWorkspace ws;
  Eigen::VectorXd out(1);
  net.EvaluateNormalized(x, out, &ws);
  EXPECT_NEAR(out(0), y_norm, 1e-15);

  // dy/dx by hand: os * v * (1 - tanh^2) * w_i / s_i.
  const double th = std::tanh(w0 * (x(0) - c0) / s0 + w1 * (x(1) - c1) / s1 + b1);
  const Eigen::Vector2d grad(os * v * (1 - th * th) * w0 / s0, os * v * (1 - th * th) * w1 / s1);
  EXPECT_TRUE(CompareMatrices(net.InputGradient(x), grad, 1e-12));
}

TEST(MlpTest, SetNormalizationValidates) {
  Mlp net(3, {2});
  MlpNormalization norm;
  norm.input_scale = Eigen::Vector3d(1.0, 0.0, 1.0);
  try {
    net.set_normalization(norm);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("input_scale[1] = 0"));
  }
  norm.input_scale = Eigen::Vector2d(1.0, 1.0);
  EXPECT_THROW(net.set_normalization(norm), std::invalid_argument);
  norm.input_scale.resize(0);
  norm.output_scale = 0.0;
  try {
    net.set_normalization(norm);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("output_scale = 0"));
  }
  // Empty input vectors are stored as identity.
  norm.output_scale = 2.0;
  net.set_normalization(norm);
  EXPECT_TRUE(CompareMatrices(net.normalization().input_offset, Eigen::Vector3d::Zero(), 0.0));
  EXPECT_TRUE(CompareMatrices(net.normalization().input_scale, Eigen::Vector3d::Ones(), 0.0));
}

TEST(MlpTest, BatchedEqualsPerSample) {
  std::uint64_t seed = 100;
  for (const Shape& shape : TestShapes()) {
    const Mlp net = RandomNet(shape.inputs, shape.hidden, seed);
    const Eigen::MatrixXd X = RandomMatrix(shape.inputs, 37, -5.0, 5.0, seed + 10);
    MlpWorkspace ws;
    Eigen::VectorXd y(X.cols());
    net.Evaluate(X, y, &ws);
    Eigen::VectorXd y_single(X.cols());
    for (Eigen::Index s = 0; s < X.cols(); ++s) y_single(s) = net.Evaluate(X.col(s));
    EXPECT_TRUE(CompareMatrices(y, y_single, 0.0));

    // The same workspace with fewer samples (a block with an outer stride) gives the same.
    Eigen::VectorXd y_few(5);
    net.Evaluate(X.middleCols(3, 5), y_few, &ws);
    EXPECT_TRUE(CompareMatrices(y_few, y.segment(3, 5), 0.0));

    // The Jacobian call's outputs are the normalised outputs.
    Eigen::VectorXd y_norm(X.cols());
    Eigen::MatrixXd J(X.cols(), net.num_params());
    net.EvaluateJacobian(X, y_norm, J, &ws);
    const MlpNormalization& norm = net.normalization();
    const Eigen::VectorXd expected_norm =
        ((y.array() - norm.output_offset) / norm.output_scale).matrix();
    EXPECT_TRUE(CompareMatrices(y_norm, expected_norm, 1e-13));
    seed += 100;
  }
}

TEST(MlpTest, JacobianMatchesCentralDifferences) {
  std::uint64_t seed = 200;
  for (const Shape& shape : TestShapes()) {
    Mlp net = RandomNet(shape.inputs, shape.hidden, seed);
    const Eigen::MatrixXd X = RandomMatrix(shape.inputs, 9, -4.0, 4.0, seed + 10);
    const Eigen::Index n = X.cols();
    MlpWorkspace ws;
    Eigen::VectorXd y_norm(n);
    Eigen::MatrixXd J(n, net.num_params());
    net.EvaluateJacobian(X, y_norm, J, &ws);

    // Central differences with h = 1e-5: truncation ~h^2 |y'''| ~ 1e-10 and rounding
    // ~1e-16 / h ~ 1e-11 for O(1) values, far below the 1e-6 tolerance; an indexing or
    // backpropagation error is O(0.1).
    const double h = 1e-5;
    const Eigen::VectorXd p0 = net.params();
    Eigen::VectorXd y_plus(n), y_minus(n);
    for (Eigen::Index k = 0; k < net.num_params(); ++k) {
      net.mutable_params()(k) = p0(k) + h;
      net.EvaluateNormalized(X, y_plus, &ws);
      net.mutable_params()(k) = p0(k) - h;
      net.EvaluateNormalized(X, y_minus, &ws);
      net.mutable_params()(k) = p0(k);
      const Eigen::VectorXd fd = (y_plus - y_minus) / (2 * h);
      for (Eigen::Index s = 0; s < n; ++s) {
        const double rel = std::abs(J(s, k) - fd(s)) / std::max(1.0, std::abs(fd(s)));
        EXPECT_LT(rel, 1e-6) << "param " << k << " sample " << s << " J " << J(s, k) << " fd "
                             << fd(s) << " hidden layers " << shape.hidden.size();
      }
    }
    seed += 100;
  }
}

TEST(MlpTest, InputGradientMatchesCentralDifferences) {
  std::uint64_t seed = 300;
  for (const Shape& shape : TestShapes()) {
    const Mlp net = RandomNet(shape.inputs, shape.hidden, seed);
    const Eigen::MatrixXd X = RandomMatrix(shape.inputs, 5, -4.0, 4.0, seed + 10);
    for (Eigen::Index s = 0; s < X.cols(); ++s) {
      const Eigen::VectorXd x = X.col(s);
      const Eigen::VectorXd grad = net.InputGradient(x);
      ASSERT_EQ(grad.size(), shape.inputs);
      for (int i = 0; i < shape.inputs; ++i) {
        // Inputs are physical with scales in [0.5, 3): h = 1e-5 keeps the FD error ~1e-9.
        const double h = 1e-5;
        Eigen::VectorXd xp = x, xm = x;
        xp(i) += h;
        xm(i) -= h;
        const double fd = (net.Evaluate(xp) - net.Evaluate(xm)) / (2 * h);
        EXPECT_LT(std::abs(grad(i) - fd) / std::max(1.0, std::abs(fd)), 1e-6)
            << "input " << i << " sample " << s;
      }
    }
    seed += 100;
  }
}

TEST(MlpTest, RepeatedEvaluationDoesNotAllocate) {
  if (!POWERFLEX_TEST_COUNT_MALLOC) GTEST_SKIP() << "allocation hooks unavailable here";
  {
    // Positive control: the hooks see Eigen's and the standard library's allocations. The
    // pointers escape into a global so the compiler cannot elide the allocations.
    test::AllocationCounter counter;
    Eigen::VectorXd v(1000);
    std::vector<int> w(1000);
    test::g_escape.store(v.data());
    test::g_escape.store(w.data());
    EXPECT_GE(counter.count(), 2);
  }
  for (const Shape& shape : TestShapes()) {
    const Mlp net = RandomNet(shape.inputs, shape.hidden, 400);
    const Eigen::MatrixXd X = RandomMatrix(shape.inputs, 64, -3.0, 3.0, 401);
    Eigen::VectorXd y(64), y_norm(64);
    Eigen::MatrixXd J(64, net.num_params());
    MlpWorkspace ws;
    net.Evaluate(X, y, &ws);                  // first use: allocates the buffers
    net.EvaluateJacobian(X, y_norm, J, &ws);  // first Jacobian: allocates the deltas
    {
      test::AllocationCounter counter;
      net.Evaluate(X, y, &ws);
      net.Evaluate(X.leftCols(10), y.head(10), &ws);
      net.EvaluateNormalized(X, y_norm, &ws);
      net.EvaluateJacobian(X, y_norm, J, &ws);
      net.EvaluateJacobian(X.leftCols(7), y_norm.head(7), J.topRows(7), &ws);
      EXPECT_EQ(counter.count(), 0) << "hidden layers " << shape.hidden.size();
    }
    // A pre-sized workspace does not allocate even on its first use.
    MlpWorkspace sized(net, 64);
    {
      test::AllocationCounter counter;
      net.EvaluateJacobian(X, y_norm, J, &sized);
      net.Evaluate(X, y, &sized);
      EXPECT_EQ(counter.count(), 0);
    }
  }
}

TEST(MlpTest, NguyenWidrowRule) {
  const std::uint64_t seed = 42;
  Mlp net(3, {5, 4, 1});
  net.InitializeNguyenWidrow(seed);
  const int L = net.num_layers();
  for (int l = 0; l < L; ++l) {
    // Reproduce the documented draws independently.
    CounterRng rng(seed, Mlp::kNguyenWidrowStream, static_cast<std::uint64_t>(l));
    const auto W = net.W(l);
    const auto b = net.b(l);
    const Eigen::Index S = W.rows();
    const Eigen::Index R = W.cols();
    if (l + 1 == L) {
      for (Eigen::Index j = 0; j < R; ++j) {
        for (Eigen::Index i = 0; i < S; ++i) {
          EXPECT_EQ(W(i, j), rng.Uniform(-Mlp::kOutputInitHalfWidth, Mlp::kOutputInitHalfWidth));
        }
      }
      for (Eigen::Index i = 0; i < S; ++i) {
        EXPECT_EQ(b(i), rng.Uniform(-Mlp::kOutputInitHalfWidth, Mlp::kOutputInitHalfWidth));
      }
      continue;
    }
    Eigen::MatrixXd dir(S, R);
    for (Eigen::Index j = 0; j < R; ++j) {
      for (Eigen::Index i = 0; i < S; ++i) dir(i, j) = rng.Uniform(-1.0, 1.0);
    }
    const double m = 0.7 * std::pow(static_cast<double>(S), 1.0 / static_cast<double>(R));
    for (Eigen::Index i = 0; i < S; ++i) {
      // Row i: 2 m times the unit vector along the drawn direction.
      const Eigen::RowVectorXd expected_row = 2.0 * m * dir.row(i) / dir.row(i).norm();
      EXPECT_TRUE(CompareMatrices(W.row(i), expected_row, 1e-14)) << "layer " << l;
      EXPECT_NEAR(W.row(i).norm(), 2.0 * m, 1e-14);
      const double expected_b =
          S == 1 ? 0.0
                 : 2.0 * m * (-1.0 + 2.0 * static_cast<double>(i) / static_cast<double>(S - 1)) *
                       (dir(i, 0) > 0 ? 1.0 : -1.0);
      EXPECT_NEAR(b(i), expected_b, 1e-14) << "layer " << l << " unit " << i;
    }
  }
  // Deterministic in the seed.
  Mlp same(3, {5, 4, 1});
  same.InitializeNguyenWidrow(seed);
  EXPECT_TRUE(CompareMatrices(same.params(), net.params(), 0.0));
  Mlp other(3, {5, 4, 1});
  other.InitializeNguyenWidrow(seed + 1);
  EXPECT_GT((other.params() - net.params()).norm(), 0.1);
}

TEST(MlpTest, NormalizationFromData) {
  Eigen::MatrixXd X(2, 4);
  X << 1.0, 3.0, 2.0, 5.0,                      //
      7.0, 7.0, 7.0, 7.0;                       // constant row: guarded scale 1
  const Eigen::Vector4d y(1.0, 2.0, 3.0, 6.0);  // mean 3, population variance 3.5
  const MlpNormalization norm = NormalizationFromData(X, y);
  EXPECT_TRUE(CompareMatrices(norm.input_offset, Eigen::Vector2d(3.0, 7.0), 1e-15));
  EXPECT_TRUE(CompareMatrices(norm.input_scale, Eigen::Vector2d(2.0, 1.0), 1e-15));
  EXPECT_NEAR(norm.output_offset, 3.0, 1e-15);
  EXPECT_NEAR(norm.output_scale, std::sqrt(3.5), 1e-15);

  const MlpNormalization flat = NormalizationFromData(X, Eigen::Vector4d::Constant(2.0));
  EXPECT_EQ(flat.output_offset, 2.0);
  EXPECT_EQ(flat.output_scale, 1.0);
  EXPECT_THROW(NormalizationFromData(X, Eigen::Vector3d::Zero()), std::invalid_argument);
}

TEST(MlpTest, NormalizationFromBounds) {
  const Eigen::Vector3d lo(-3.5, -2.5, 0.5);
  const Eigen::Vector3d hi(3.5, 2.5, 0.5);  // degenerate third side: guarded scale 1
  const Eigen::Vector2d y(10.0, 30.0);      // mean 20, population std 10
  const MlpNormalization norm = NormalizationFromBounds(lo, hi, y);
  EXPECT_TRUE(CompareMatrices(norm.input_offset, Eigen::Vector3d(0.0, 0.0, 0.5), 1e-15));
  EXPECT_TRUE(CompareMatrices(norm.input_scale, Eigen::Vector3d(3.5, 2.5, 1.0), 1e-15));
  EXPECT_NEAR(norm.output_offset, 20.0, 1e-14);
  EXPECT_NEAR(norm.output_scale, 10.0, 1e-14);

  // The box corners map to -1 and +1 through a network that passes its first input through.
  Mlp net(3, {});
  net.set_normalization(norm);
  net.mutable_W(0) << 1.0, 0.0, 0.0;
  EXPECT_NEAR(net.Evaluate(Eigen::Vector3d(3.5, 0.0, 0.5)), 20.0 + 10.0 * 1.0, 1e-13);
  EXPECT_NEAR(net.Evaluate(Eigen::Vector3d(-3.5, 0.0, 0.5)), 20.0 - 10.0 * 1.0, 1e-13);

  try {
    NormalizationFromBounds(hi, Eigen::Vector3d(3.5, 2.0, 0.5), y);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("input 1"));
  }
}

TEST(MlpDeathTest, ShapeMismatchIsAnInvariantViolation) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const Mlp net(3, {2});
  MlpWorkspace ws;
  Eigen::VectorXd y(4);
  EXPECT_DEATH(net.Evaluate(Eigen::MatrixXd::Zero(2, 4), y, &ws), "invariant violated");
  EXPECT_DEATH(net.Evaluate(Eigen::MatrixXd::Zero(3, 5), y, &ws), "invariant violated");
}

}  // namespace
}  // namespace powerflex
