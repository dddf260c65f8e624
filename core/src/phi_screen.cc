#include "powerflex/core/phi_screen.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "powerflex/core/check.h"
#include "powerflex/core/mlp_float.h"

namespace powerflex {
namespace internal {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The SIMD copies of one double network, cached per thread (a step's calls all use the same
// phi_{k+1}); the key is the network's address, its parameters and its normalisation (a
// model replaced in place, e.g. a new model version, is copied again).
struct SimdCopies {
  const Mlp* source = nullptr;
  Eigen::VectorXd params;
  FloatMlp f;  // holds the normalisation it was copied with
  DoubleSimdMlp d;
  void Update(const Mlp& mlp) {
    const MlpNormalization& n = mlp.normalization();
    const MlpNormalization& held = f.normalization();
    if (source == &mlp && params.size() == mlp.params().size() && params == mlp.params() &&
        held.input_offset.size() == n.input_offset.size() &&
        held.input_scale.size() == n.input_scale.size() && held.input_offset == n.input_offset &&
        held.input_scale == n.input_scale && held.output_offset == n.output_offset &&
        held.output_scale == n.output_scale) {
      return;
    }
    source = &mlp;
    params = mlp.params();
    f = FloatMlp(mlp);
    d = DoubleSimdMlp(mlp);
  }
};

// Per-thread working memory (one thread_local lookup per call, not per access).
struct Scratch {
  SimdCopies copies;
  std::vector<float> in_f, out_f;
  std::vector<double> in_d, out_d, raw;
  std::vector<int> keep1, keep2;
  std::vector<std::size_t> gb1, gb2;
  Eigen::Matrix3Xd next;
  Eigen::VectorXd exact;
};

// One level of the screen over candidates idx[0 .. m) (all candidates if idx is null), grouped
// by gb (group g: positions gb[g] .. gb[g+1]-1 of idx). Evaluates them with `net` (normalised
// inputs computed exactly as Mlp::Forward does; the error bound for their largest), writes
// their screened values into value[], and appends the candidates to look at again to `keep`,
// with their group boundaries in `keep_gb`. Dropped ones get +inf, sure zeros +0.
template <typename T>
void Level(const SimdMlp<T>& net, const ScreenCandidates& cand, bool clamp, const int* idx,
           std::size_t m, const std::size_t* gb, std::size_t groups, std::vector<T>& in, std::vector<T>& out, std::vector<double>& raw, double* value,
           std::vector<int>* keep, std::vector<std::size_t>* keep_gb) {
  const MlpNormalization& norm = net.normalization();
  const int rows = net.inputs();
  const long lanes = SimdMlp<T>::kLanes;
  const long padded = (static_cast<long>(m) + lanes - 1) / lanes * lanes;
  in.resize(static_cast<std::size_t>(rows * padded));
  out.resize(static_cast<std::size_t>(padded));
  const double* src[3] = {cand.dx, cand.dv, cand.soc};
  double amax = 0.0;
  for (int r = 0; r < rows; ++r) {
    const double* sr = rows == 1 ? cand.soc : src[r];  // fixed demand: [SoC]
    const double o = norm.input_offset(r);
    const double sc = norm.input_scale(r);
    T* row = in.data() + r * padded;
    for (std::size_t j = 0; j < m; ++j) {
      const long c = idx != nullptr ? idx[j] : static_cast<long>(j);
      const double v = (sr[c * cand.stride] - o) / sc;
      amax = std::max(amax, std::abs(v));
      row[j] = static_cast<T>(v);
    }
    std::fill(row + m, row + padded, T{0});  // the last vector's unused lanes
  }
  net.EvaluateNormalized(in.data(), padded, padded, out.data());
  raw.resize(m);
  for (std::size_t j = 0; j < m; ++j) {
    // As EvaluateNetworkView (no log scale here): the output map, then the clamp at 0.
    double v = norm.output_offset + norm.output_scale * static_cast<double>(out[j]);
    raw[j] = v;
    if (clamp) v = std::max(v, 0.0);
    value[idx != nullptr ? idx[j] : static_cast<int>(j)] = v;
  }
  const double scale = std::abs(norm.output_scale);
  const double bound = scale * net.OutputErrorBound(amax);
  const double* fuel = cand.fuel;
  keep->clear();
  keep_gb->assign(1, 0);
  for (std::size_t g = 0; g < groups; ++g) {
    const std::size_t lo = gb[g];
    const std::size_t hi = gb[g + 1];
    double best = kInf;
    double max_abs = std::abs(norm.output_offset) + scale;
    bool finite = true;
    for (std::size_t j = lo; j < hi; ++j) {
      const int c = idx != nullptr ? idx[j] : static_cast<int>(j);
      const double cost = fuel[c] + value[c];
      finite = finite && std::isfinite(cost);
      best = std::min(best, cost);
      max_abs = std::max(max_abs, std::abs(fuel[c]) + std::abs(value[c]));
    }
    const double E = 2.0 * bound + 1e-12 * max_abs;
    for (std::size_t j = lo; j < hi; ++j) {
      const int c = idx != nullptr ? idx[j] : static_cast<int>(j);
      if (!finite) {
        keep->push_back(c);
      } else if (fuel[c] + value[c] <= best + 2.0 * E) {
        if (clamp && raw[j] + E < 0.0) {
          value[c] = 0.0;  // the double value is max(v, 0) = +0 for sure
        } else {
          keep->push_back(c);
        }
      } else {
        value[c] = kInf;
      }
    }
    keep_gb->push_back(keep->size());
  }
}

}  // namespace

bool ScreenedPhiValues(const CostToGo& phi, int k1, const ScreenCandidates& cand,
                       double* value, ScreenStats* stats) {
  const NetworkView view = phi.NetworkAt(k1);
  if (!view || view.log_scale_g > 0.0) return false;
  PF_CHECK(cand.group_begin != nullptr && cand.group_begin[0] == 0);
  const std::size_t m = cand.group_begin[cand.groups];
  if (m == 0) return true;
  const Mlp& mlp = *view.net;
  PF_CHECK(mlp.inputs() == (view.soc_only ? 1 : 3));
  thread_local Scratch scratch;
  Scratch& w = scratch;
  w.copies.Update(mlp);
  const bool clamp = view.clamp_nonnegative;
  Level(w.copies.f, cand, clamp, nullptr, m, cand.group_begin, cand.groups, w.in_f, w.out_f,
        w.raw, value, &w.keep1, &w.gb1);
  w.keep2.clear();
  if (!w.keep1.empty()) {
    Level(w.copies.d, cand, clamp, w.keep1.data(), w.keep1.size(), w.gb1.data(), cand.groups,
          w.in_d, w.out_d, w.raw, value, &w.keep2, &w.gb2);
  }
  const Eigen::Index me = static_cast<Eigen::Index>(w.keep2.size());
  if (me > 0) {
    if (w.next.cols() < me) {
      w.next.resize(3, me);
      w.exact.resize(me);
    }
    for (Eigen::Index j = 0; j < me; ++j) {
      const long c = w.keep2[static_cast<std::size_t>(j)];
      w.next.col(j) << cand.dx[c * cand.stride], cand.dv[c * cand.stride],
          cand.soc[c * cand.stride];
    }
    phi.Evaluate(k1, w.next.leftCols(me), w.exact.head(me));
    for (Eigen::Index j = 0; j < me; ++j) {
      value[w.keep2[static_cast<std::size_t>(j)]] = w.exact(j);
    }
  }
  if (stats != nullptr) {
    stats->candidates += static_cast<long>(m);
    stats->double_screen += static_cast<long>(w.keep1.size());
    stats->exact += static_cast<long>(me);
  }
  return true;
}

}  // namespace internal
}  // namespace powerflex
