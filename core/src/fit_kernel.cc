#include "powerflex/core/fit_kernel.h"

#include <algorithm>
#include <cstdint>
#include <cstring>

#include "powerflex/core/check.h"
#include "cpu_features.h"
#include "powerflex/core/parallel_for.h"
#include "simd_tanh.h"

// The fixed rounding order of fit_kernel.h needs every product and sum rounded on its own.
#ifdef __FAST_MATH__
#error "fit_kernel.cc must not be built with -ffast-math (the fit has a fixed rounding order)"
#endif

namespace powerflex {
namespace internal {
namespace {

// Samples per block: the unit of the layouts below. A block is one 8-double vector under
// AVX-512, two 4-double vectors otherwise (AVX2, or SSE2 pairs on the baseline).
constexpr int kLanes = 8;
using V4 = Simd<double>::V;
using VI4 = Simd<double>::VI;
typedef double V8 __attribute__((vector_size(64)));
typedef std::int64_t VI8 __attribute__((vector_size(64)));

// Vector traits: VT is V4 or V8.
template <typename VT>
struct Vec;
template <>
struct Vec<V4> {
  using I = VI4;
  static constexpr int kWidth = 4;
};
template <>
struct Vec<V8> {
  using I = VI8;
  static constexpr int kWidth = 8;
};

template <typename VT>
PF_AI void Load(const double* p, VT& v) {
  std::memcpy(&v, p, sizeof(v));
}
template <typename VT>
PF_AI void Store(double* p, const VT& v) {
  std::memcpy(p, &v, sizeof(v));
}

// The network as the kernel reads it; W of layer l is column-major out x in at
// params + off[l] (entry (i, j) at i + j * out), then b.
struct NetView {
  const int* sizes;
  int layers;
  const double* params;
  const Eigen::Index* off;
  const int* act_off;
};

// One block of 8 samples in vectors VT (H of them per block): x holds the inputs (input j at
// [j * 8 + lane]), act receives the hidden activations (unit u at [u * 8 + lane]), y the
// outputs.
template <typename VT>
PF_AI void ForwardBlock(const NetView& net, const double* x, double* act, double* y) {
  constexpr int W8 = Vec<VT>::kWidth;
  constexpr int H = kLanes / W8;
  const double* in = x;
  for (int l = 0; l < net.layers; ++l) {
    const int ni = net.sizes[l];
    const int no = net.sizes[l + 1];
    const double* W = net.params + net.off[l];
    const double* b = W + no * ni;
    const bool hidden = l + 1 < net.layers;
    double* out = hidden ? act + net.act_off[l] * kLanes : y;
    for (int i = 0; i < no; ++i) {
      VT acc[H];
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) acc[h] = VT{} + b[i];
      for (int j = 0; j < ni; ++j) {
        _Pragma("GCC unroll 2")
        for (int h = 0; h < H; ++h) {
          VT a;
          Load(in + j * kLanes + h * W8, a);
          acc[h] = acc[h] + W[i + j * no] * a;
        }
      }
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) {
        if (hidden) VTanhOf<double, VT, typename Vec<VT>::I>(acc[h]);
        Store(out + i * kLanes + h * W8, acc[h]);
      }
    }
    in = out;
  }
}

// Writes `lanes` (1..8) values of the block's vectors v[0..H) to p.
template <typename VT>
PF_AI void StoreLanes(double* p, const VT* v, int lanes) {
  constexpr int W8 = Vec<VT>::kWidth;
  constexpr int H = kLanes / W8;
  if (lanes == kLanes) {
    _Pragma("GCC unroll 2")
    for (int h = 0; h < H; ++h) Store(p + h * W8, v[h]);
  } else {
    double tmp[kLanes];
    _Pragma("GCC unroll 2")
    for (int h = 0; h < H; ++h) Store(tmp + h * W8, v[h]);
    std::memcpy(p, tmp, sizeof(double) * static_cast<std::size_t>(lanes));
  }
}

// The backward pass of one block: delta of layer l's outputs, from the last layer down;
// J(s, p) at J[p * ld + s] for the block's `lanes` samples starting at J's row 0.
// d and d_next: scratch of the widest hidden layer's units.
template <typename VT>
PF_AI void JacobianBlock(const NetView& net, const double* x, const double* act, double* J,
                         Eigen::Index ld, int lanes, double* d, double* d_next) {
  constexpr int W8 = Vec<VT>::kWidth;
  constexpr int H = kLanes / W8;
  const int L = net.layers;
  const VT one = VT{} + 1.0;
  auto input_of = [&](int l) { return l == 0 ? x : act + net.act_off[l - 1] * kLanes; };
  // Last layer (one output): d y / d W(0, j) = a_j, d y / d b = 1.
  {
    const int ni = net.sizes[L - 1];
    const double* a = input_of(L - 1);
    double* col = J + net.off[L - 1] * ld;
    for (int j = 0; j < ni; ++j) {
      VT v[H];
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) Load(a + j * kLanes + h * W8, v[h]);
      StoreLanes(col + j * ld, v, lanes);
    }
    VT ones[H];
    _Pragma("GCC unroll 2")
    for (int h = 0; h < H; ++h) ones[h] = one;
    StoreLanes(col + ni * ld, ones, lanes);
    if (L == 1) return;
    // delta of the last hidden layer: W(L-1)(0, j) (1 - a_j^2).
    const double* W = net.params + net.off[L - 1];
    for (int j = 0; j < ni; ++j) {
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) {
        VT v;
        Load(a + j * kLanes + h * W8, v);
        Store(d + j * kLanes + h * W8, W[j] * (one - v * v));
      }
    }
  }
  for (int l = L - 2; l >= 0; --l) {
    const int ni = net.sizes[l];
    const int no = net.sizes[l + 1];
    const double* a = input_of(l);
    double* col = J + net.off[l] * ld;
    for (int j = 0; j < ni; ++j) {
      VT aj[H];
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) Load(a + j * kLanes + h * W8, aj[h]);
      for (int i = 0; i < no; ++i) {
        VT prod[H];
        _Pragma("GCC unroll 2")
        for (int h = 0; h < H; ++h) {
          VT di;
          Load(d + i * kLanes + h * W8, di);
          prod[h] = di * aj[h];
        }
        StoreLanes(col + (i + j * no) * ld, prod, lanes);
      }
    }
    for (int i = 0; i < no; ++i) {
      VT di[H];
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) Load(d + i * kLanes + h * W8, di[h]);
      StoreLanes(col + (no * ni + i) * ld, di, lanes);
    }
    if (l == 0) break;
    // delta of layer l's inputs: (sum_i W(l)(i, j) d_i) (1 - a_j^2), i in order.
    const double* W = net.params + net.off[l];
    for (int j = 0; j < ni; ++j) {
      _Pragma("GCC unroll 2")
      for (int h = 0; h < H; ++h) {
        VT acc;
        Load(d + h * W8, acc);
        acc = W[j * no] * acc;
        for (int i = 1; i < no; ++i) {
          VT di;
          Load(d + i * kLanes + h * W8, di);
          acc = acc + W[i + j * no] * di;
        }
        VT aj;
        Load(a + j * kLanes + h * W8, aj);
        Store(d_next + j * kLanes + h * W8, acc * (one - aj * aj));
      }
    }
    std::swap(d, d_next);
  }
}

struct ChunkArgs {
  NetView net;
  const double* x;  // the chunk's first block
  double* act;      // the chunk's activations
  Eigen::Index len;
  int in_units;
  int hidden_units;
};

template <typename VT>
PF_AI void ForwardChunkAny(const ChunkArgs& c, double* y_norm) {
  const Eigen::Index blocks = (c.len + kLanes - 1) / kLanes;
  for (Eigen::Index b = 0; b < blocks; ++b) {
    double y[kLanes];
    ForwardBlock<VT>(c.net, c.x + b * c.in_units * kLanes, c.act + b * c.hidden_units * kLanes,
                     y);
    const int lanes = static_cast<int>(std::min<Eigen::Index>(kLanes, c.len - b * kLanes));
    std::memcpy(y_norm + b * kLanes, y, sizeof(double) * static_cast<std::size_t>(lanes));
  }
}

template <typename VT>
PF_AI void JacobianChunkAny(const ChunkArgs& c, double* J, Eigen::Index ld, double* d,
                            double* d_next) {
  const Eigen::Index blocks = (c.len + kLanes - 1) / kLanes;
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const int lanes = static_cast<int>(std::min<Eigen::Index>(kLanes, c.len - b * kLanes));
    JacobianBlock<VT>(c.net, c.x + b * c.in_units * kLanes,
                      c.act + b * c.hidden_units * kLanes, J + b * kLanes, ld, lanes, d, d_next);
  }
}

void ForwardChunkBaseline(const ChunkArgs& c, double* y_norm) {
  ForwardChunkAny<V4>(c, y_norm);
}
void JacobianChunkBaseline(const ChunkArgs& c, double* J, Eigen::Index ld, double* d,
                           double* d_next) {
  JacobianChunkAny<V4>(c, J, ld, d, d_next);
}

#if defined(__x86_64__) || defined(__i386__)
// "avx2" and "avx512f" without "fma": the same IEEE operations as the baseline path, one AVX
// op per 4-double (AVX2) or 8-double (AVX-512) vector.
__attribute__((target("avx2"))) void ForwardChunkAvx2(const ChunkArgs& c, double* y_norm) {
  ForwardChunkAny<V4>(c, y_norm);
}
__attribute__((target("avx2"))) void JacobianChunkAvx2(const ChunkArgs& c, double* J,
                                                       Eigen::Index ld, double* d,
                                                       double* d_next) {
  JacobianChunkAny<V4>(c, J, ld, d, d_next);
}
__attribute__((target("avx2,avx512f"))) void ForwardChunkAvx512(const ChunkArgs& c,
                                                                double* y_norm) {
  ForwardChunkAny<V8>(c, y_norm);
}
__attribute__((target("avx2,avx512f"))) void JacobianChunkAvx512(const ChunkArgs& c, double* J,
                                                                 Eigen::Index ld, double* d,
                                                                 double* d_next) {
  JacobianChunkAny<V8>(c, J, ld, d, d_next);
}
#endif

// Columns j0 .. j0 + G - 1 of L^-1 (G <= kTraceGroup), each by forward substitution from its
// own diagonal entry as InverseColumn below, side by side: x holds row i of the group at
// x[i * kTraceGroup + r], so that one load of L(i, m) serves every column of the group and
// the update of a row is one vector operation. Column r takes exactly InverseColumn's
// operations in its order (each starts at m = j0 + r; the rows are element-wise), so the
// grouping changes no bit. Writes the group's squared norms, each summed in row order.
constexpr int kTraceGroup = 8;

PF_AI void InverseColumnGroup(const double* L, Eigen::Index P, Eigen::Index j0, int G,
                              double* x, double* norms) {
  constexpr int R = kTraceGroup;
  for (Eigen::Index i = j0; i < P; ++i) {
    for (int r = 0; r < R; ++r) x[i * R + r] = (r < G && i == j0 + r) ? 1.0 : 0.0;
  }
  // The group's first rows: column r joins at m = j0 + r.
  const Eigen::Index head_end = std::min<Eigen::Index>(P, j0 + G);
  for (Eigen::Index m = j0; m < head_end; ++m) {
    const double* col = L + m * P;
    for (int r = 0; r <= static_cast<int>(m - j0); ++r) {
      const double xm = x[m * R + r] / col[m];
      x[m * R + r] = xm;
      for (Eigen::Index i = m + 1; i < P; ++i) x[i * R + r] = x[i * R + r] - col[i] * xm;
    }
  }
  // Every column active (a padding lane, r >= G, stays 0: 0 / L(m, m) = 0, 0 - L(i, m) 0 = 0).
  for (Eigen::Index m = head_end; m < P; ++m) {
    const double* col = L + m * P;
    double xm[R];
    _Pragma("GCC unroll 8")
    for (int r = 0; r < R; ++r) {
      xm[r] = x[m * R + r] / col[m];
      x[m * R + r] = xm[r];
    }
    for (Eigen::Index i = m + 1; i < P; ++i) {
      const double l = col[i];
      _Pragma("GCC unroll 8")
      for (int r = 0; r < R; ++r) x[i * R + r] = x[i * R + r] - l * xm[r];
    }
  }
  for (int r = 0; r < G; ++r) {
    double sum = 0.0;
    for (Eigen::Index i = j0 + r; i < P; ++i) sum += x[i * R + r] * x[i * R + r];  // in order
    norms[r] = sum;
  }
}

// Column j of L^-1 into x[j .. P) (the entries above j are zero), then its squared norm: the
// definition the grouped substitution above follows (the tests compare the two).
double InverseColumnSquaredNorm(const double* L, Eigen::Index P, Eigen::Index j, double* x) {
  x[j] = 1.0;
  for (Eigen::Index i = j + 1; i < P; ++i) x[i] = 0.0;
  for (Eigen::Index m = j; m < P; ++m) {
    const double* col = L + m * P;
    const double xm = x[m] / col[m];
    x[m] = xm;
    for (Eigen::Index i = m + 1; i < P; ++i) x[i] = x[i] - col[i] * xm;  // element-wise
  }
  double sum = 0.0;
  for (Eigen::Index i = j; i < P; ++i) sum += x[i] * x[i];  // in order
  return sum;
}

void TraceGroupBaseline(const double* L, Eigen::Index P, Eigen::Index j0, int G, double* x,
                        double* norms) {
  InverseColumnGroup(L, P, j0, G, x, norms);
}

#if defined(__x86_64__) || defined(__i386__)
__attribute__((target("avx2"))) void TraceGroupAvx2(const double* L, Eigen::Index P,
                                                    Eigen::Index j0, int G, double* x,
                                                    double* norms) {
  InverseColumnGroup(L, P, j0, G, x, norms);
}
__attribute__((target("avx2,avx512f"))) void TraceGroupAvx512(const double* L, Eigen::Index P,
                                                              Eigen::Index j0, int G, double* x,
                                                              double* norms) {
  InverseColumnGroup(L, P, j0, G, x, norms);
}
#endif

}  // namespace

double TraceOfInverseColumnByColumn(const Eigen::MatrixXd& L) {
  PF_CHECK(L.rows() == L.cols());
  const Eigen::Index P = L.rows();
  std::vector<double> x(static_cast<std::size_t>(P));
  double trace = 0.0;
  for (Eigen::Index j = 0; j < P; ++j) trace += InverseColumnSquaredNorm(L.data(), P, j, x.data());
  return trace;
}

double TraceOfInverseFromCholesky(const Eigen::MatrixXd& L, int threads, VectorIsa max_isa) {
  PF_CHECK(L.rows() == L.cols());
  const Eigen::Index P = L.rows();
  const VectorIsa isa = BestVectorIsa(max_isa);
  const int workers = ThreadCount(threads);
  const std::size_t scratch = static_cast<std::size_t>(P) * kTraceGroup;
  std::vector<double> x(scratch * static_cast<std::size_t>(workers));
  std::vector<double> column(static_cast<std::size_t>(P));
  // Group g costs about kTraceGroup (P - j0)^2 / 2: the longest first, taken dynamically.
  const std::int64_t groups = (P + kTraceGroup - 1) / kTraceGroup;
  ParallelForWithThread(0, groups, threads, [&](int t, std::int64_t g) {
    const Eigen::Index j0 = static_cast<Eigen::Index>(g) * kTraceGroup;
    const int G = static_cast<int>(std::min<Eigen::Index>(kTraceGroup, P - j0));
    double* xt = x.data() + static_cast<std::size_t>(t) * scratch;
    double* norms = column.data() + j0;
#if defined(__x86_64__) || defined(__i386__)
    if (isa == VectorIsa::kAvx512) return TraceGroupAvx512(L.data(), P, j0, G, xt, norms);
    if (isa == VectorIsa::kAvx2) return TraceGroupAvx2(L.data(), P, j0, G, xt, norms);
#endif
    TraceGroupBaseline(L.data(), P, j0, G, xt, norms);
  });
  double trace = 0.0;
  for (const double c : column) trace += c;  // in column order, whatever the threads
  return trace;
}

FitKernel::FitKernel(const Mlp& net, const Eigen::Ref<const Eigen::MatrixXd>& X,
                     Eigen::Index chunk, VectorIsa max_isa)
    : sizes_(net.layer_sizes()), n_(X.cols()), chunk_(chunk), isa_(BestVectorIsa(max_isa)) {
  PF_CHECK(chunk > 0 && chunk % kLanes == 0);
  PF_CHECK(X.rows() == net.inputs());
  for (int l = 0; l < net.num_layers(); ++l) off_.push_back(net.ParamOffset(l));
  int widest = 0;
  for (std::size_t k = 1; k + 1 < sizes_.size(); ++k) {
    act_off_.push_back(hidden_units_);
    hidden_units_ += sizes_[k];
    widest = std::max(widest, sizes_[k]);
  }
  chunks_ = (n_ + chunk_ - 1) / chunk_;
  const Eigen::Index inputs = net.inputs();
  const Eigen::Index blocks = (n_ + kLanes - 1) / kLanes;
  x_.assign(static_cast<std::size_t>(blocks * inputs * kLanes), 0.0);
  const MlpNormalization& norm = net.normalization();
  for (Eigen::Index s = 0; s < blocks * kLanes; ++s) {
    const Eigen::Index src = std::min(s, n_ - 1);  // padding lanes repeat the last sample
    for (Eigen::Index j = 0; j < inputs; ++j) {
      x_[static_cast<std::size_t>((s / kLanes * inputs + j) * kLanes + s % kLanes)] =
          n_ == 0 ? 0.0 : (X(j, src) - norm.input_offset(j)) / norm.input_scale(j);
    }
  }
  act_.resize(static_cast<std::size_t>(chunks_));
  delta_.resize(static_cast<std::size_t>(chunks_));
  for (Eigen::Index c = 0; c < chunks_; ++c) {
    const Eigen::Index cb = (ChunkLength(c) + kLanes - 1) / kLanes;
    act_[static_cast<std::size_t>(c)].assign(static_cast<std::size_t>(cb * hidden_units_ * kLanes),
                                             0.0);
    delta_[static_cast<std::size_t>(c)].assign(static_cast<std::size_t>(2 * widest * kLanes), 0.0);
  }
}

Eigen::Index FitKernel::ChunkLength(Eigen::Index c) const {
  return std::min(chunk_, n_ - c * chunk_);
}

void FitKernel::Forward(const double* params, Eigen::Index c, double* y_norm) {
  PF_CHECK(c >= 0 && c < chunks_);
  const int inputs = sizes_.front();
  const ChunkArgs args{
      NetView{sizes_.data(), static_cast<int>(off_.size()), params, off_.data(), act_off_.data()},
      x_.data() + ChunkBegin(c) * inputs, act_[static_cast<std::size_t>(c)].data(),
      ChunkLength(c), inputs, hidden_units_};
#if defined(__x86_64__) || defined(__i386__)
  if (isa_ == VectorIsa::kAvx512) return ForwardChunkAvx512(args, y_norm);
  if (isa_ == VectorIsa::kAvx2) return ForwardChunkAvx2(args, y_norm);
#endif
  ForwardChunkBaseline(args, y_norm);
}

void FitKernel::Jacobian(const double* params, Eigen::Index c, double* J, Eigen::Index ld) {
  PF_CHECK(c >= 0 && c < chunks_);
  PF_CHECK(ld >= n_);
  const int inputs = sizes_.front();
  const ChunkArgs args{
      NetView{sizes_.data(), static_cast<int>(off_.size()), params, off_.data(), act_off_.data()},
      x_.data() + ChunkBegin(c) * inputs, act_[static_cast<std::size_t>(c)].data(),
      ChunkLength(c), inputs, hidden_units_};
  std::vector<double>& scratch = delta_[static_cast<std::size_t>(c)];
  double* d = scratch.data();
  double* d_next = d + scratch.size() / 2;
  double* rows = J + ChunkBegin(c);
#if defined(__x86_64__) || defined(__i386__)
  if (isa_ == VectorIsa::kAvx512) return JacobianChunkAvx512(args, rows, ld, d, d_next);
  if (isa_ == VectorIsa::kAvx2) return JacobianChunkAvx2(args, rows, ld, d, d_next);
#endif
  JacobianChunkBaseline(args, rows, ld, d, d_next);
}

const char* FitKernel::Isa() const { return ToString(isa_); }

}  // namespace internal
}  // namespace powerflex
