#include "powerflex/core/fit_kernel.h"

#include <algorithm>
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

constexpr int kLanes = 4;
using V = Simd<double>::V;

PF_AI void Load(const double* p, V& v) { std::memcpy(&v, p, sizeof(v)); }
PF_AI void Store(double* p, const V& v) { std::memcpy(p, &v, sizeof(v)); }

// The network as the kernel reads it; W of layer l is column-major out x in at
// params + off[l] (entry (i, j) at i + j * out), then b.
struct NetView {
  const int* sizes;
  int layers;
  const double* params;
  const Eigen::Index* off;
  const int* act_off;
};

// One block of 4 samples: x holds the inputs (input j at [j * 4 + lane]), act receives the
// hidden activations (unit u at [u * 4 + lane]), y the outputs.
PF_AI void ForwardBlock(const NetView& net, const double* x, double* act, double* y) {
  const double* in = x;
  for (int l = 0; l < net.layers; ++l) {
    const int ni = net.sizes[l];
    const int no = net.sizes[l + 1];
    const double* W = net.params + net.off[l];
    const double* b = W + no * ni;
    const bool hidden = l + 1 < net.layers;
    double* out = hidden ? act + net.act_off[l] * kLanes : y;
    for (int i = 0; i < no; ++i) {
      V acc = V{} + b[i];
      for (int j = 0; j < ni; ++j) {
        V a;
        Load(in + j * kLanes, a);
        acc = acc + W[i + j * no] * a;
      }
      if (hidden) VTanh<double>(acc);
      Store(out + i * kLanes, acc);
    }
    in = out;
  }
}

// Writes `lanes` (1..4) values of v to p.
PF_AI void StoreLanes(double* p, const V& v, int lanes) {
  if (lanes == kLanes) {
    Store(p, v);
  } else {
    double tmp[kLanes];
    Store(tmp, v);
    std::memcpy(p, tmp, sizeof(double) * static_cast<std::size_t>(lanes));
  }
}

// The backward pass of one block: delta of layer l's outputs, from the last layer down;
// J(s, p) at J[p * ld + s] for the block's `lanes` samples starting at J's row 0.
// d and d_next: scratch of the widest hidden layer's units.
PF_AI void JacobianBlock(const NetView& net, const double* x, const double* act, double* J,
                         Eigen::Index ld, int lanes, double* d, double* d_next) {
  const int L = net.layers;
  const V one = V{} + 1.0;
  auto input_of = [&](int l) { return l == 0 ? x : act + net.act_off[l - 1] * kLanes; };
  // Last layer (one output): d y / d W(0, j) = a_j, d y / d b = 1.
  {
    const int ni = net.sizes[L - 1];
    const double* a = input_of(L - 1);
    double* col = J + net.off[L - 1] * ld;
    for (int j = 0; j < ni; ++j) {
      V v;
      Load(a + j * kLanes, v);
      StoreLanes(col + j * ld, v, lanes);
    }
    StoreLanes(col + ni * ld, one, lanes);
    if (L == 1) return;
    // delta of the last hidden layer: W(L-1)(0, j) (1 - a_j^2).
    const double* W = net.params + net.off[L - 1];
    for (int j = 0; j < ni; ++j) {
      V v;
      Load(a + j * kLanes, v);
      Store(d + j * kLanes, W[j] * (one - v * v));
    }
  }
  for (int l = L - 2; l >= 0; --l) {
    const int ni = net.sizes[l];
    const int no = net.sizes[l + 1];
    const double* a = input_of(l);
    double* col = J + net.off[l] * ld;
    for (int j = 0; j < ni; ++j) {
      V aj;
      Load(a + j * kLanes, aj);
      for (int i = 0; i < no; ++i) {
        V di;
        Load(d + i * kLanes, di);
        StoreLanes(col + (i + j * no) * ld, di * aj, lanes);
      }
    }
    for (int i = 0; i < no; ++i) {
      V di;
      Load(d + i * kLanes, di);
      StoreLanes(col + (no * ni + i) * ld, di, lanes);
    }
    if (l == 0) break;
    // delta of layer l's inputs: (sum_i W(l)(i, j) d_i) (1 - a_j^2), i in order.
    const double* W = net.params + net.off[l];
    for (int j = 0; j < ni; ++j) {
      V acc;
      Load(d, acc);
      acc = W[j * no] * acc;
      for (int i = 1; i < no; ++i) {
        V di;
        Load(d + i * kLanes, di);
        acc = acc + W[i + j * no] * di;
      }
      V aj;
      Load(a + j * kLanes, aj);
      Store(d_next + j * kLanes, acc * (one - aj * aj));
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

PF_AI void ForwardChunkAny(const ChunkArgs& c, double* y_norm) {
  const Eigen::Index blocks = (c.len + kLanes - 1) / kLanes;
  for (Eigen::Index b = 0; b < blocks; ++b) {
    double y[kLanes];
    ForwardBlock(c.net, c.x + b * c.in_units * kLanes, c.act + b * c.hidden_units * kLanes, y);
    const int lanes = static_cast<int>(std::min<Eigen::Index>(kLanes, c.len - b * kLanes));
    std::memcpy(y_norm + b * kLanes, y, sizeof(double) * static_cast<std::size_t>(lanes));
  }
}

PF_AI void JacobianChunkAny(const ChunkArgs& c, double* J, Eigen::Index ld, double* d,
                            double* d_next) {
  const Eigen::Index blocks = (c.len + kLanes - 1) / kLanes;
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const int lanes = static_cast<int>(std::min<Eigen::Index>(kLanes, c.len - b * kLanes));
    JacobianBlock(c.net, c.x + b * c.in_units * kLanes, c.act + b * c.hidden_units * kLanes,
                  J + b * kLanes, ld, lanes, d, d_next);
  }
}

void ForwardChunkBaseline(const ChunkArgs& c, double* y_norm) { ForwardChunkAny(c, y_norm); }
void JacobianChunkBaseline(const ChunkArgs& c, double* J, Eigen::Index ld, double* d,
                           double* d_next) {
  JacobianChunkAny(c, J, ld, d, d_next);
}

#if defined(__x86_64__) || defined(__i386__)
// "avx2" without "fma": the same IEEE operations as the baseline path, one AVX op per vector.
__attribute__((target("avx2"))) void ForwardChunkAvx2(const ChunkArgs& c, double* y_norm) {
  ForwardChunkAny(c, y_norm);
}
__attribute__((target("avx2"))) void JacobianChunkAvx2(const ChunkArgs& c, double* J,
                                                       Eigen::Index ld, double* d,
                                                       double* d_next) {
  JacobianChunkAny(c, J, ld, d, d_next);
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
                     Eigen::Index chunk, bool allow_avx2)
    : sizes_(net.layer_sizes()), n_(X.cols()), chunk_(chunk), avx2_(allow_avx2 && CpuHasAvx2()) {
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
  if (avx2_) return ForwardChunkAvx2(args, y_norm);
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
  if (avx2_) return JacobianChunkAvx2(args, rows, ld, d, d_next);
#endif
  JacobianChunkBaseline(args, rows, ld, d, d_next);
}

const char* FitKernel::Isa() const { return avx2_ ? "avx2" : "sse2"; }

}  // namespace internal
}  // namespace powerflex
