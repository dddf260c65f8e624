#include "powerflex/core/mlp_float.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "powerflex/core/check.h"
#include "cpu_features.h"
#include "simd_tanh.h"

// SimdMlp::OutputErrorBound assumes IEEE round-to-nearest arithmetic evaluated as written.
#ifdef __FAST_MATH__
#error "mlp_float.cc must not be built with -ffast-math (the screen's error bound needs IEEE)"
#endif

namespace powerflex {
namespace internal {
namespace {

template <typename T>
constexpr long kLanesOf = SimdMlp<T>::kLanes;

// The vectors a path computes with: Simd<T>::V (32 bytes: AVX2, or SSE2 pairs on the
// baseline) or W64<T>::V (64 bytes, AVX-512F). VL = lanes of one vector; a path walks the
// candidates VL at a time (kLanes, the padding unit, is a multiple of both widths).
template <typename T>
struct W64;
template <>
struct W64<float> {
  typedef float V __attribute__((vector_size(64)));
  typedef std::int32_t VI __attribute__((vector_size(64)));
};
template <>
struct W64<double> {
  typedef double V __attribute__((vector_size(64)));
  typedef std::int64_t VI __attribute__((vector_size(64)));
};
template <typename T, typename V>
struct IntOf {
  using type = typename Simd<T>::VI;
};
template <typename T>
struct IntOf<T, typename W64<T>::V> {
  using type = typename W64<T>::VI;
};
template <typename T, typename V>
constexpr long kVl = static_cast<long>(sizeof(V) / sizeof(T));

template <typename T, typename V>
PF_AI void LoadV(const T* p, V& v) {
  std::memcpy(&v, p, sizeof(v));
}
template <typename T, typename V>
PF_AI void StoreV(T* p, const V& v) {
  std::memcpy(p, &v, sizeof(v));
}

// z = act(W a + b) for one block; W row-major OUT x IN with rows `ld` apart (IN: a dense
// layer; an ensemble's diagonal block reads IN columns of longer rows). Summation order: b,
// then j = 0..IN-1.
template <typename T, typename V, int IN, int OUT, bool kTanh>
PF_AI void Layer(const T* W, const T* b, const V* a, V* z, long ld = IN) {
  V acc[OUT];
#pragma GCC unroll 16
  for (int i = 0; i < OUT; ++i) acc[i] = V{} + b[i];
#pragma GCC unroll 16
  for (int j = 0; j < IN; ++j) {
#pragma GCC unroll 16
    for (int i = 0; i < OUT; ++i) acc[i] = acc[i] + W[i * ld + j] * a[j];
  }
#pragma GCC unroll 16
  for (int i = 0; i < OUT; ++i) {
    if (kTanh) VTanhOf<T, V, typename IntOf<T, V>::type>(acc[i]);
    z[i] = acc[i];
  }
}

template <typename T>
struct NetView {
  const int* sizes;
  int layers;
  const T* W;
  const T* b;
  const long* w_off;
  const long* b_off;
  const int* j_lo;  // per row (indexed as b): the columns that can be non-zero, [j_lo, j_hi)
  const int* j_hi;
  int ensemble;  // K > 1: the (I, 8K, 8K, 1) mean of K 8-8 networks (SimdMlp::ensemble_); else 0
};

// The weights and biases of a network of three layers (the fixed-shape paths below).
template <typename T>
struct ThreeLayers {
  const T* W[3];
  const T* b[3];
  explicit ThreeLayers(const NetView<T>& net) {
    for (int l = 0; l < 3; ++l) {
      W[l] = net.W + net.w_off[l];
      b[l] = net.b + net.b_off[l];
    }
  }
};

// The default shapes (I, H1, H2, 1) with everything in registers.
template <typename T, typename V, int I, int H1, int H2, bool kTanh>
PF_AI void FixedNet(const NetView<T>& net, const T* in, long stride, long n, T* out) {
  const ThreeLayers<T> L(net);
  for (long c = 0; c < n; c += kVl<T, V>) {
    V a0[I], a1[H1], a2[H2], y[1];
    for (int j = 0; j < I; ++j) LoadV<T>(in + j * stride + c, a0[j]);
    Layer<T, V, I, H1, kTanh>(L.W[0], L.b[0], a0, a1);
    Layer<T, V, H1, H2, kTanh>(L.W[1], L.b[1], a1, a2);
    Layer<T, V, H2, 1, false>(L.W[2], L.b[2], a2, y);
    StoreV<T>(out + c, y[0]);
  }
}

// The mean of K networks (I, 8, 8, 1) stored as one (I, 8K, 8K, 1) network whose middle layer
// is block-diagonal (an ensemble, adp.h): member by member in registers. Every sum is the
// generic path's: a hidden row sums its member's 8 columns (the columns outside its block
// are zero, so the generic path skips them; zeros inside it are added by both: +0 + b_i is
// never -0, so a zero product changes no sum), and the output sums the 8K units in order,
// member after member. The same bits as GenericNet (tested).
template <typename T, typename V, int I, bool kTanh>
PF_AI void EnsembleNet(const NetView<T>& net, const T* in, long stride, long n, T* out) {
  const long width = 8L * net.ensemble;
  const ThreeLayers<T> L(net);
  for (long c = 0; c < n; c += kVl<T, V>) {
    V a0[I];
    for (int j = 0; j < I; ++j) LoadV<T>(in + j * stride + c, a0[j]);
    V y = V{} + L.b[2][0];
    for (int m = 0; m < net.ensemble; ++m) {
      V a1[8], a2[8];
      Layer<T, V, I, 8, kTanh>(L.W[0] + 8L * m * I, L.b[0] + 8 * m, a0, a1);
      Layer<T, V, 8, 8, kTanh>(L.W[1] + 8L * m * width + 8L * m, L.b[1] + 8 * m, a1, a2, width);
#pragma GCC unroll 8
      for (int j = 0; j < 8; ++j) y = y + L.W[2][8 * m + j] * a2[j];
    }
    StoreV<T>(out + c, y);
  }
}

// Any shape, the same arithmetic order as Layer; activations in a thread-local buffer
// (2 * width vectors of lanes, read and written with unaligned moves).
template <typename T, typename V, bool kTanh>
PF_AI void GenericNet(const NetView<T>& net, const T* in, long stride, long n, T* out, T* buf,
                      int width) {
  constexpr long L = kVl<T, V>;
  for (long c = 0; c < n; c += L) {
    T* cur = buf;
    T* nxt = buf + width * L;
    for (int j = 0; j < net.sizes[0]; ++j) {
      V a;
      LoadV<T>(in + j * stride + c, a);
      StoreV<T>(cur + j * L, a);
    }
    for (int l = 0; l < net.layers; ++l) {
      const int ni = net.sizes[l];
      const int no = net.sizes[l + 1];
      const T* W = net.W + net.w_off[l];
      const T* b = net.b + net.b_off[l];
      const int* lo = net.j_lo + net.b_off[l];
      const int* hi = net.j_hi + net.b_off[l];
      for (int i = 0; i < no; ++i) {
        V acc = V{} + b[i];
        // The row's exactly-zero weights outside [lo, hi) add nothing (see j_lo_ in
        // mlp_float.h): the same bits as the sum over every j.
        for (int j = lo[i]; j < hi[i]; ++j) {
          V a;
          LoadV<T>(cur + j * L, a);
          acc = acc + W[i * ni + j] * a;
        }
        if (kTanh && l + 1 < net.layers) VTanhOf<T, V, typename IntOf<T, V>::type>(acc);
        StoreV<T>(nxt + i * L, acc);
      }
      T* t = cur;
      cur = nxt;
      nxt = t;
    }
    std::memcpy(out + c, cur, sizeof(V));
  }
}

template <typename T, typename V, bool kTanh>
PF_AI void Dispatch(const NetView<T>& net, const T* in, long stride, long n, T* out, T* buf,
                    int width) {
  const int* s = net.sizes;
  if (net.layers == 3 && s[1] == 8 && s[2] == 8) {
    if (s[0] == 3) return FixedNet<T, V, 3, 8, 8, kTanh>(net, in, stride, n, out);
    if (s[0] == 1) return FixedNet<T, V, 1, 8, 8, kTanh>(net, in, stride, n, out);
  }
  if (net.ensemble > 1) {
    if (s[0] == 3) return EnsembleNet<T, V, 3, kTanh>(net, in, stride, n, out);
    if (s[0] == 1) return EnsembleNet<T, V, 1, kTanh>(net, in, stride, n, out);
  }
  GenericNet<T, V, kTanh>(net, in, stride, n, out, buf, width);
}

template <typename T, typename V>
PF_AI void EvalAny(const NetView<T>& net, const T* in, long stride, long n, T* out, T* buf,
                   int width, bool tanh) {
  if (tanh) {
    Dispatch<T, V, true>(net, in, stride, n, out, buf, width);
  } else {
    Dispatch<T, V, false>(net, in, stride, n, out, buf, width);
  }
}

template <typename T>
void EvalBaseline(const NetView<T>& net, const T* in, long stride, long n, T* out, T* buf,
                  int width, bool tanh) {
  EvalAny<T, typename Simd<T>::V>(net, in, stride, n, out, buf, width, tanh);
}

#if defined(POWERFLEX_KERNEL_AVX2) && (defined(__x86_64__) || defined(__i386__))
template <typename T>
__attribute__((target("avx2,fma"))) void EvalAvx2(const NetView<T>& net, const T* in,
                                                  long stride, long n, T* out, T* buf,
                                                  int width, bool tanh) {
  EvalAny<T, typename Simd<T>::V>(net, in, stride, n, out, buf, width, tanh);
}
// The same source with 64-byte vectors: every lane takes the operations of an AVX2 lane,
// with the same contractions to FMA (tested: the same bits as the AVX2 path).
template <typename T>
__attribute__((target("avx2,fma,avx512f"))) void EvalAvx512(const NetView<T>& net,
                                                            const T* in, long stride, long n,
                                                            T* out, T* buf, int width,
                                                            bool tanh) {
  EvalAny<T, typename W64<T>::V>(net, in, stride, n, out, buf, width, tanh);
}
bool HasAvx2Path() { return CpuHasAvx2Fma(); }
bool HasAvx512Path() { return CpuHasAvx2Fma() && CpuHasAvx512f(); }
#else
bool HasAvx2Path() { return false; }  // the vector paths are not built (POWERFLEX_KERNEL_AVX2=OFF)
bool HasAvx512Path() { return false; }
#endif

VectorIsa PathFor(VectorIsa max_isa) {
  if (max_isa >= VectorIsa::kAvx512 && HasAvx512Path()) return VectorIsa::kAvx512;
  if (max_isa >= VectorIsa::kAvx2 && HasAvx2Path()) return VectorIsa::kAvx2;
  return VectorIsa::kBaseline;
}

template <typename T>
void Eval(const NetView<T>& net, const T* in, long stride, long n, T* out, bool tanh,
          VectorIsa isa) {
  PF_CHECK(n % kLanesOf<T> == 0);
  int width = 0;
  for (int l = 0; l <= net.layers; ++l) width = width > net.sizes[l] ? width : net.sizes[l];
  thread_local std::vector<T> storage;
  const std::size_t need = static_cast<std::size_t>(2 * width * kLanesOf<T>);
  if (storage.size() < need) storage.resize(need);
  T* buf = storage.data();
#if defined(POWERFLEX_KERNEL_AVX2) && (defined(__x86_64__) || defined(__i386__))
  if (isa == VectorIsa::kAvx512) return EvalAvx512<T>(net, in, stride, n, out, buf, width, tanh);
  if (isa == VectorIsa::kAvx2) return EvalAvx2<T>(net, in, stride, n, out, buf, width, tanh);
#endif
  (void)isa;
  EvalBaseline<T>(net, in, stride, n, out, buf, width, tanh);
}

}  // namespace
}  // namespace internal

template <typename T>
SimdMlp<T>::SimdMlp(const Mlp& net, bool skip_zero_columns, internal::VectorIsa max_isa)
    : sizes_(net.layer_sizes()), norm_(net.normalization()), isa_(internal::PathFor(max_isa)) {
  for (int l = 0; l < net.num_layers(); ++l) {
    const Eigen::Map<const Eigen::MatrixXd> W = net.W(l);
    const Eigen::Map<const Eigen::VectorXd> b = net.b(l);
    w_off_.push_back(static_cast<long>(W_.size()));
    b_off_.push_back(static_cast<long>(b_.size()));
    for (Eigen::Index i = 0; i < W.rows(); ++i) {
      const std::size_t row_start = W_.size();
      for (Eigen::Index j = 0; j < W.cols(); ++j) W_.push_back(static_cast<T>(W(i, j)));
      const T* row = W_.data() + row_start;
      int lo = 0;
      int hi = static_cast<int>(W.cols());
      if (skip_zero_columns) {
        while (lo < hi && row[lo] == T(0)) ++lo;
        while (hi > lo && row[hi - 1] == T(0)) --hi;
      }
      j_lo_.push_back(lo);
      j_hi_.push_back(hi);
      row_abs_w_.push_back(W.row(i).cwiseAbs().sum());
      abs_b_.push_back(std::abs(b(i)));
    }
    for (Eigen::Index i = 0; i < b.size(); ++i) b_.push_back(static_cast<T>(b(i)));
  }
  // An ensemble of K 8-8 networks (adp.h's MergeEnsemble): (1 or 3, 8K, 8K, 1) with every
  // row of the middle layer inside its diagonal block (with the zero columns skipped, as
  // the generic path sums them).
  const std::size_t L = sizes_.size();
  if (skip_zero_columns && L == 4 && (sizes_[0] == 1 || sizes_[0] == 3) && sizes_[3] == 1 &&
      sizes_[1] == sizes_[2] && sizes_[1] % 8 == 0 && sizes_[1] > 8) {
    const int K = sizes_[1] / 8;
    bool blocks = true;
    for (int i = 0; i < sizes_[2]; ++i) {
      const std::size_t row = static_cast<std::size_t>(b_off_[1] + i);
      const int m = i / 8;
      blocks = blocks && j_lo_[row] >= 8 * m && j_hi_[row] <= 8 * m + 8;
    }
    if (blocks) ensemble_ = K;
  }
}

template <typename T>
double SimdMlp<T>::OutputErrorBound(double max_abs_input) const {
  // float: u = 2^-24, the double network's own rounding is left to the callers' margin.
  // double: u = 2^-53, and both networks round (a different order, FMA or not), so each
  // rounding term counts twice.
  constexpr bool kSingle = sizeof(T) == sizeof(float);
  constexpr double u = kSingle ? 5.9604644775390625e-8 : 1.1102230246251565e-16;
  constexpr double rounding = kSingle ? 1.0 : 2.0;
  constexpr double kTanhError = kSingle ? kFastTanhErrorFloat : kFastTanhErrorDouble;
  double D = u * max_abs_input;  // inputs rounded to T
  double A = max_abs_input;
  const std::size_t layers = sizes_.empty() ? 0 : sizes_.size() - 1;
  std::size_t row = 0;
  for (std::size_t l = 0; l < layers; ++l) {
    const double in = static_cast<double>(sizes_[l]);
    double next = 0.0;
    for (int i = 0; i < sizes_[l + 1]; ++i, ++row) {
      next = std::max(next, row_abs_w_[row] * D + rounding * (in + 3.0) * u *
                                                      (abs_b_[row] + row_abs_w_[row] * (A + D)));
    }
    D = l + 1 < layers ? next + kTanhError : next;
    A = 1.0;
  }
  return D;
}

template <typename T>
void SimdMlp<T>::EvaluateNormalized(const T* in, long stride, long n, T* out) const {
  const internal::NetView<T> v{sizes_.data(), static_cast<int>(sizes_.size()) - 1, W_.data(),
                               b_.data(),     w_off_.data(), b_off_.data(),
                               j_lo_.data(),  j_hi_.data(),  ensemble_};
  internal::Eval<T>(v, in, stride, n, out, /*tanh=*/true, isa_);
}

template <typename T>
void SimdMlp<T>::MatmulOnly(const T* in, long stride, long n, T* out) const {
  const internal::NetView<T> v{sizes_.data(), static_cast<int>(sizes_.size()) - 1, W_.data(),
                               b_.data(),     w_off_.data(), b_off_.data(),
                               j_lo_.data(),  j_hi_.data(),  ensemble_};
  internal::Eval<T>(v, in, stride, n, out, /*tanh=*/false, isa_);
}

template <typename T>
double SimdMlp<T>::MatmulFlopsPerCandidate() const {
  double f = 0.0;
  for (std::size_t r = 0; r < j_lo_.size(); ++r) f += 2.0 * (j_hi_[r] - j_lo_[r]);
  return f;
}

template <typename T>
const char* SimdMlp<T>::Isa() const {
  switch (isa_) {
    case internal::VectorIsa::kAvx512:
      return "avx512+fma";
    case internal::VectorIsa::kAvx2:
      return "avx2+fma";
    case internal::VectorIsa::kBaseline:
      break;
  }
  return "sse2";
}

template class SimdMlp<float>;
template class SimdMlp<double>;

namespace {
template <typename T>
T OneFastTanh(T x) {
  T in[internal::Simd<T>::kLanes32] = {x};
  typename internal::Simd<T>::V v;
  internal::LoadV<T>(in, v);
  internal::VTanh<T>(v);
  internal::StoreV<T>(in, v);
  return in[0];
}
}  // namespace

float FastTanh(float x) { return OneFastTanh(x); }
double FastTanh(double x) { return OneFastTanh(x); }

}  // namespace powerflex
