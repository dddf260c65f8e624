#include "powerflex/core/dp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "powerflex/core/check.h"
#include "powerflex/core/parallel_for.h"

namespace powerflex {
namespace internal {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Linear-interpolation bracket on a node vector: x = (1 - w) * n[i0] + w * n[i1].
struct Bracket {
  bool valid = false;
  std::size_t i0 = 0;
  std::size_t i1 = 0;
  double w = 0.0;
};

Bracket BracketOf(const std::vector<double>& nodes, double x) {
  Bracket b;
  if (nodes.size() == 1) {
    b.valid = true;  // degenerate axis (fixed demand): the single node
    return b;
  }
  if (!(x >= nodes.front() && x <= nodes.back())) return b;
  const auto it = std::upper_bound(nodes.begin(), nodes.end(), x);
  std::size_t i = static_cast<std::size_t>(it - nodes.begin());
  i = std::min(std::max<std::size_t>(i, 1), nodes.size() - 1);
  b.valid = true;
  b.i0 = i - 1;
  b.i1 = i;
  b.w = (x - nodes[b.i0]) / (nodes[b.i1] - nodes[b.i0]);
  return b;
}

// Weighted mean over the finite values with positive weight; +inf if there is none.
inline double FiniteMean2(double v0, double w0, double v1, double w1) {
  double s = 0.0;
  double W = 0.0;
  if (w0 > 0.0 && std::isfinite(v0)) {
    s += w0 * v0;
    W += w0;
  }
  if (w1 > 0.0 && std::isfinite(v1)) {
    s += w1 * v1;
    W += w1;
  }
  return W > 0.0 ? s / W : kInf;
}

// The weighted mean of the values with positive weight, +inf if one of them is not finite:
// the exact reading of the backward pass (no weight renormalised, see dp.h).
inline double ExactMean2(double v0, double w0, double v1, double w1) {
  double s = 0.0;
  if (w0 > 0.0) {
    if (!std::isfinite(v0)) return kInf;
    s += w0 * v0;
  }
  if (w1 > 0.0) {
    if (!std::isfinite(v1)) return kInf;
    s += w1 * v1;
  }
  return s;
}

}  // namespace
}  // namespace internal

DpGrid MakeDpGrid(const ProblemConfig& config, Mode mode) {
  const ProblemBounds& b = config.bounds;
  DpGrid g;
  if (mode == Mode::kFlexible) {
    g.dx_m = UniformGrid(b.dx_m.lo, b.dx_m.hi, config.dp.dx_step_m);
    g.dv_mps = UniformGrid(b.dv_mps.lo, b.dv_mps.hi, config.dp.dv_step_mps);
  } else {
    g.dx_m = {0.0};
    g.dv_mps = {0.0};
  }
  g.soc_lo = b.soc.lo;
  g.soc_step = mode == Mode::kFlexible ? config.dp.soc_step : config.dp.fixed_soc_step;
  g.nsoc = static_cast<int>(UniformGrid(b.soc.lo, b.soc.hi, g.soc_step).size());
  return g;
}

DpValueFunction::DpValueFunction(Mode mode, DpGrid grid, int steps, int first_step)
    : mode_(mode), grid_(std::move(grid)), steps_(steps), first_step_(first_step) {
  PF_CHECK(first_step >= 0 && first_step <= steps);
  values_.assign(grid_.nodes() * static_cast<std::size_t>(steps_ - first_step_),
                 std::numeric_limits<double>::infinity());
}

double& DpValueFunction::At(int k, std::size_t ix, std::size_t iv, int is) {
  const std::size_t nx = grid_.dx_m.size();
  const std::size_t nv = grid_.dv_mps.size();
  return values_[((static_cast<std::size_t>(k - first_step_) * nv + iv) * nx + ix) *
                     static_cast<std::size_t>(grid_.nsoc) +
                 static_cast<std::size_t>(is)];
}

double DpValueFunction::At(int k, std::size_t ix, std::size_t iv, int is) const {
  return const_cast<DpValueFunction*>(this)->At(k, ix, iv, is);
}

const double* DpValueFunction::Column(int k, std::size_t ix, std::size_t iv) const {
  return &const_cast<DpValueFunction*>(this)->At(k, ix, iv, 0);
}

namespace internal {
namespace {

// Stage 1 of Value() and of the second sweep: bilinear in (dx, dv) at SoC node `is` over the
// finite corners.
double Bilinear(const DpValueFunction& f, int k, const Bracket& bx, const Bracket& bv, int is) {
  const double a = FiniteMean2(f.At(k, bx.i0, bv.i0, is), 1.0 - bx.w, f.At(k, bx.i1, bv.i0, is),
                               bx.w);
  const double c = FiniteMean2(f.At(k, bx.i0, bv.i1, is), 1.0 - bx.w, f.At(k, bx.i1, bv.i1, is),
                               bx.w);
  return FiniteMean2(a, 1.0 - bv.w, c, bv.w);
}

// ExactMean2 with its weights' signs known (w0 > 0: u0, w1 > 0: u1) for the values of
// V_{k+1} (finite or +inf, never NaN): the same result, branch-free. A +inf corner of
// positive weight makes the sum +inf, as ExactMean2's early return; the sum starts at 0.0
// as there.
inline double ExactMean2Known(double v0, double w0, bool u0, double v1, double w1, bool u1) {
  double s = 0.0;
  if (u0) s = s + w0 * v0;
  if (u1) s = s + w1 * v1;
  return s;
}

// Stage 1 of the backward pass's exact reading at every SoC node of the column (bx, bv) of
// step k, into column[0 .. nsoc): Bilinear's weights, +inf when a corner of positive weight
// is. The four corner columns are contiguous in SoC, read in one pass the compiler
// vectorises.
void BilinearExactColumn(const DpValueFunction& f, int k, const Bracket& bx, const Bracket& bv,
                         double* column) {
  const int ns = f.grid().nsoc;
  const double* v00 = f.Column(k, bx.i0, bv.i0);
  const double* v10 = f.Column(k, bx.i1, bv.i0);
  const double* v01 = f.Column(k, bx.i0, bv.i1);
  const double* v11 = f.Column(k, bx.i1, bv.i1);
  const double wx0 = 1.0 - bx.w, wx1 = bx.w, wv0 = 1.0 - bv.w, wv1 = bv.w;
  const bool ux0 = wx0 > 0.0, ux1 = wx1 > 0.0, uv0 = wv0 > 0.0, uv1 = wv1 > 0.0;
  for (int s = 0; s < ns; ++s) {
    const double a = ExactMean2Known(v00[s], wx0, ux0, v10[s], wx1, ux1);
    const double c = ExactMean2Known(v01[s], wx0, ux0, v11[s], wx1, ux1);
    column[s] = ExactMean2Known(a, wv0, uv0, c, wv1, uv1);
  }
}

// Where node n's successor reads the SoC axis when every node moves by m + theta nodes
// (0 <= theta < 1): node i0 and the upper node's weight frac, the grid's ends as SocBracket
// treats them (on the bottom node within rounding, on the top node within 1e-9 of a step,
// nothing beyond); false outside the grid.
inline bool NodeReading(int n, int m, double theta, int ns, int* i0, double* frac) {
  *i0 = n + m;
  *frac = theta;
  if (*i0 == -1 && *frac > 1.0 - 1e-9) {
    *i0 = 0;
    *frac = 0.0;
  }
  if (*i0 == ns - 1) {
    if (*frac > 1e-9) return false;
    *frac = 0.0;
  }
  return *i0 >= 0 && *i0 < ns;
}

// SoC position: node index and weight of the upper node; false outside the grid.
bool SocBracket(const DpGrid& g, double soc, int* is0, double* w) {
  const double t = (soc - g.soc_lo) / g.soc_step;
  if (!(t >= 0.0) || t > g.nsoc - 1 + 1e-9) return false;
  int i = static_cast<int>(std::floor(t));
  if (i >= g.nsoc - 1) {
    *is0 = g.nsoc - 1;
    *w = 0.0;
    return true;
  }
  *is0 = i;
  *w = t - i;
  return true;
}

// SoC of node n.
inline double NodeSoc(const DpGrid& g, int n) { return g.soc_lo + n * g.soc_step; }

}  // namespace
}  // namespace internal

double DpValueFunction::Value(int k, const State& x) const {
  using namespace internal;
  PF_CHECK(k >= first_step_ && k < steps_);
  const Bracket bx = BracketOf(grid_.dx_m, mode_ == Mode::kFlexible ? x.dx_m : 0.0);
  const Bracket bv = BracketOf(grid_.dv_mps, mode_ == Mode::kFlexible ? x.dv_mps : 0.0);
  int is0 = 0;
  double w = 0.0;
  if (!bx.valid || !bv.valid || !SocBracket(grid_, x.soc, &is0, &w)) return kInf;
  double col[2];
  col[0] = Bilinear(*this, k, bx, bv, is0);
  col[1] = is0 + 1 < grid_.nsoc ? Bilinear(*this, k, bx, bv, is0 + 1) : kInf;
  return FiniteMean2(col[0], 1.0 - w, col[1], w);
}

int DpValueFunction::InfiniteCorners(int k, const State& x) const {
  using namespace internal;
  PF_CHECK(k >= first_step_ && k < steps_);
  const Bracket bx = BracketOf(grid_.dx_m, mode_ == Mode::kFlexible ? x.dx_m : 0.0);
  const Bracket bv = BracketOf(grid_.dv_mps, mode_ == Mode::kFlexible ? x.dv_mps : 0.0);
  int is0 = 0;
  double w = 0.0;
  if (!bx.valid || !bv.valid || !SocBracket(grid_, x.soc, &is0, &w)) return -1;
  int count = 0;
  for (const auto& [ix, wx] : {std::pair{bx.i0, 1.0 - bx.w}, std::pair{bx.i1, bx.w}}) {
    for (const auto& [iv, wv] : {std::pair{bv.i0, 1.0 - bv.w}, std::pair{bv.i1, bv.w}}) {
      for (const auto& [is, ws] : {std::pair{is0, 1.0 - w}, std::pair{is0 + 1, w}}) {
        if (!(wx > 0.0 && wv > 0.0 && ws > 0.0)) continue;
        if (is >= grid_.nsoc || !std::isfinite(At(k, ix, iv, is))) ++count;
      }
    }
  }
  return count;
}

void DpValueFunction::Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                               Eigen::Ref<Eigen::VectorXd> out) const {
  for (Eigen::Index i = 0; i < X.cols(); ++i) {
    out(i) = Value(k, State{X(0, i), X(1, i), X(2, i)});
  }
}

DpValueFunction SolveDp(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                        int threads, DpSolveReport* report, const DpProgress& progress,
                        int first_step) {
  using namespace internal;
  PF_CHECK(reach.mode() == mode && reach.steps() == model.steps());
  const int n_steps = model.steps();
  PF_CHECK(first_step >= 0 && first_step <= n_steps);
  DpValueFunction f(mode, MakeDpGrid(model.config(), mode), n_steps, first_step);
  const DpGrid& g = f.grid();
  const std::vector<double>& w_grid = model.engine_speed_grid();
  static const std::vector<double> kZero{0.0};
  const std::vector<double>& t_grid = mode == Mode::kFlexible ? model.torque_deviation_grid() : kZero;
  const std::size_t nx = g.dx_m.size();
  const std::size_t nv = g.dv_mps.size();
  const std::size_t nt = t_grid.size();
  const std::size_t nw = w_grid.size();
  const int ns = g.nsoc;
  std::vector<std::size_t> without_value(static_cast<std::size_t>(ThreadCount(threads)), 0);

  for (int k = n_steps - 1; k >= first_step; --k) {
    // dSoC and fuel per (dv node, dT, w_e): they do not depend on dx or SoC.
    std::vector<double> dsoc(nv * nt * nw, 0.0);
    std::vector<double> fuel(nv * nt * nw, 0.0);
    std::vector<unsigned char> ok(nv * nt * nw, 0);
    for (std::size_t j = 0; j < nv; ++j) {
      for (std::size_t t = 0; t < nt; ++t) {
        for (std::size_t w = 0; w < nw; ++w) {
          const std::size_t idx = (j * nt + t) * nw + w;
          ok[idx] = model.SocDeltaAndFuel(k, g.dv_mps[j], Input{w_grid[w], t_grid[t]},
                                          &dsoc[idx], &fuel[idx]) == Infeasibility::kNone;
        }
      }
    }
    const bool terminal_next = (k + 1 == n_steps);
    ParallelForWithThread(
        0, static_cast<std::int64_t>(nx * nv), threads,
        [&](int thread, std::int64_t node2d) {
          const std::size_t j = static_cast<std::size_t>(node2d) / nx;
          const std::size_t i = static_cast<std::size_t>(node2d) % nx;
          const double dx = g.dx_m[i];
          const double dv = g.dv_mps[j];
          double lo = 0.0;
          double hi = 0.0;
          if (!reach.SocInterval(k, dx, dv, &lo, &hi)) return;  // whole column +inf
          // Nodes of this column inside R(k).
          const int n_lo = std::max(0, static_cast<int>(std::ceil((lo - g.soc_lo) / g.soc_step - 1e-9)));
          const int n_hi = std::min(ns - 1, static_cast<int>(std::floor((hi - g.soc_lo) / g.soc_step + 1e-9)));
          if (n_lo > n_hi) return;
          // Two sweeps over the inputs (dp.h): the first reads V_{k+1} exactly (a reading with
          // a corner of positive weight at +inf is +inf) for every node; the second, only when
          // some node of the column is left without a value, reads it over the finite
          // corners for those nodes alone.
          std::vector<double> best(static_cast<std::size_t>(ns), kInf);
          std::vector<double> column(static_cast<std::size_t>(ns), kInf);
          std::vector<int> pending;  // the second sweep's nodes
          auto sweep = [&](bool exact) {
            for (std::size_t t = 0; t < nt; ++t) {
              double dx1 = 0.0;
              double dv1 = 0.0;
              if (mode == Mode::kFlexible) model.StepFlexible(k, dx, dv, t_grid[t], &dx1, &dv1);
              double lo1 = 0.0;
              double hi1 = 0.0;
              if (!reach.SocInterval(k + 1, dx1, dv1, &lo1, &hi1)) continue;
              Bracket bx, bv;
              // psi's dx, dv part at X' (the same for every input of this dT and every node).
              const double motion =
                  terminal_next ? MotionPenalty(dx1, dv1, model.bounds(), mode) : 0.0;
              if (!terminal_next) {
                bx = BracketOf(g.dx_m, dx1);
                bv = BracketOf(g.dv_mps, dv1);
                if (!bx.valid || !bv.valid) continue;
                if (exact) BilinearExactColumn(f, k + 1, bx, bv, column.data());
              }
              for (std::size_t w = 0; w < nw; ++w) {
                const std::size_t idx = (j * nt + t) * nw + w;
                if (!ok[idx]) continue;
                // X' in R(k+1), Eq. (31): the nodes n whose s1 = s_n + dSoC is in [lo1, hi1]
                // (the same predicate as the rollout's, evaluated at the range ends only).
                const double ds = dsoc[idx];
                int a = n_lo;
                int b = n_hi;
                while (a <= b && !(NodeSoc(g, a) + ds >= lo1)) ++a;
                while (a <= b && !(NodeSoc(g, b) + ds <= hi1)) --b;
                if (a > b) continue;
                const double cost_u = fuel[idx];
                if (terminal_next) {
                  if (!std::isfinite(motion)) continue;  // outside the terminal set: +inf
                  for (int n = a; n <= b; ++n) {
                    const double cost = cost_u + TerminalPenaltyGivenMotion(
                                                     motion, NodeSoc(g, n) + ds, model.bounds(),
                                                     mode);
                    double& b_n = best[static_cast<std::size_t>(n)];
                    if (cost < b_n) b_n = cost;
                  }
                  continue;
                }
                // Every node of the column moves by the same dSoC: s1 lies at node n + m plus
                // the fraction theta (one bracket for the whole column).
                const double shift = ds / g.soc_step;
                const int m = static_cast<int>(std::floor(shift));
                const double theta = shift - m;
                // One node of the exact sweep at the grid's ends (NodeReading).
                auto edge = [&](int n) {
                  int i0 = 0;
                  double frac = 0.0;
                  if (!NodeReading(n, m, theta, ns, &i0, &frac)) return;
                  const std::size_t c = static_cast<std::size_t>(i0);
                  const double value =
                      ExactMean2(column[c], 1.0 - frac, i0 + 1 < ns ? column[c + 1] : kInf, frac);
                  const double cost = cost_u + value;
                  double& b_n = best[static_cast<std::size_t>(n)];
                  if (cost < b_n) b_n = cost;
                };
                if (exact) {
                  // The nodes whose reading lies strictly inside the grid, 0 <= n + m <= ns - 2,
                  // in one branch-free loop the compiler vectorises: the same operations as
                  // ExactMean2 (0 + w0 v0 = w0 v0; a +inf corner of positive weight gives +inf
                  // through the sum, as ExactMean2's early return; theta = 0 reads v0 alone).
                  const int in_lo = std::max(a, -m);
                  const int in_hi = std::min(b, ns - 2 - m);
                  if (in_lo <= in_hi) {
                    double* bn = best.data();
                    const double* col = column.data();
                    if (theta > 0.0) {
                      const double w0 = 1.0 - theta;
                      for (int n = in_lo; n <= in_hi; ++n) {
                        const double cost = cost_u + (w0 * col[n + m] + theta * col[n + m + 1]);
                        bn[n] = cost < bn[n] ? cost : bn[n];
                      }
                    } else {
                      for (int n = in_lo; n <= in_hi; ++n) {
                        const double cost = cost_u + col[n + m];
                        bn[n] = cost < bn[n] ? cost : bn[n];
                      }
                    }
                  }
                  // The rest (the grid's ends) node by node below.
                  for (int n = a; n <= b; ++n) {
                    if (n >= in_lo && n <= in_hi) {
                      n = in_hi;
                      continue;
                    }
                    edge(n);
                  }
                  continue;
                }
                const int count = static_cast<int>(pending.size());
                for (int q = 0; q < count; ++q) {
                  const int n = pending[static_cast<std::size_t>(q)];
                  if (n < a || n > b) continue;
                  int i0 = 0;
                  double frac = 0.0;
                  if (!NodeReading(n, m, theta, ns, &i0, &frac)) continue;  // outside the grid
                  const double v0 = Bilinear(f, k + 1, bx, bv, i0);
                  const double v1 = i0 + 1 < ns ? Bilinear(f, k + 1, bx, bv, i0 + 1) : kInf;
                  const double value = FiniteMean2(v0, 1.0 - frac, v1, frac);
                  const double cost = cost_u + value;
                  double& b_n = best[static_cast<std::size_t>(n)];
                  if (cost < b_n) b_n = cost;
                }
              }
            }
          };
          sweep(true);
          if (!terminal_next) {
            for (int n = n_lo; n <= n_hi; ++n) {
              if (!std::isfinite(best[static_cast<std::size_t>(n)])) pending.push_back(n);
            }
            if (!pending.empty()) sweep(false);
          }
          for (int n = n_lo; n <= n_hi; ++n) {
            f.At(k, i, j, n) = best[static_cast<std::size_t>(n)];
            if (!std::isfinite(best[static_cast<std::size_t>(n)])) ++without_value[static_cast<std::size_t>(thread)];
          }
        },
        1);
    if (progress) progress(k, n_steps);
  }
  if (report != nullptr) {
    report->value_memory_bytes = f.MemoryBytes();
    report->nodes_per_step = g.nodes();
    report->reachable_nodes_without_value = 0;
    for (std::size_t c : without_value) report->reachable_nodes_without_value += c;
  }
  return f;
}

}  // namespace powerflex
