#include "powerflex/core/reachable_set.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/check.h"
#include "powerflex/core/parallel_for.h"
#include "powerflex/core/rng.h"

namespace powerflex {
namespace internal {
namespace {

constexpr double kShrink = 1e-12;  // inward margin on every stored interval

// Rounds toward +inf / -inf when narrowing to float, so stored intervals only shrink.
float FloatUp(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}
float FloatDown(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) > x) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}

struct Span {
  double lo;
  double hi;
};

// The widest connected component of a union of closed intervals (unsorted input). Returns
// an empty span (lo > hi) when there is none. shortcut = false: always by the sorted sweep
// (the same result; the tests' reference).
Span WidestComponent(std::vector<Span>* spans, bool shortcut) {
  Span best{1.0, 0.0};
  if (spans->empty()) return best;
  // The common case (shortcut): the spans share a point (the largest lo is at most the
  // smallest hi), so their union is one interval, [smallest lo, largest hi]: what the sweep
  // below returns, without the sort.
  if (shortcut) {
    double max_lo = -std::numeric_limits<double>::infinity();
    double min_hi = std::numeric_limits<double>::infinity();
    double min_lo = std::numeric_limits<double>::infinity();
    double max_hi = -std::numeric_limits<double>::infinity();
    for (const Span& s : *spans) {
      max_lo = std::max(max_lo, s.lo);
      min_hi = std::min(min_hi, s.hi);
      min_lo = std::min(min_lo, s.lo);
      max_hi = std::max(max_hi, s.hi);
    }
    if (max_lo <= min_hi) return Span{min_lo, max_hi};
  }
  std::sort(spans->begin(), spans->end(),
            [](const Span& a, const Span& b) { return a.lo < b.lo || (a.lo == b.lo && a.hi < b.hi); });
  Span cur = (*spans)[0];
  auto consider = [&best](const Span& s) {
    if (!(best.lo <= best.hi) || s.hi - s.lo > best.hi - best.lo) best = s;
  };
  for (std::size_t i = 1; i < spans->size(); ++i) {
    const Span& s = (*spans)[i];
    if (s.lo <= cur.hi) {
      cur.hi = std::max(cur.hi, s.hi);
    } else {
      consider(cur);
      cur = s;
    }
  }
  consider(cur);
  return best;
}

// Battery power at step k for dv and input (dT, w_e) with the engine torque T_e given: the
// same arithmetic as VehicleModel::Powertrain (a test checks they agree), without the map.
struct FastPower {
  double kc, r, rs, rr, mu_m, mu_g;
  double operator()(double v_plan, double T_d, double dv, double dT, double w_e,
                    double T_e) const {
    const double w_r = kc * (v_plan + dv) / r;
    const double w_g = ((rs + rr) * w_e - rr * w_r) / rs;
    const double T_m = (T_d + dT) / kc - (rr / (rs + rr)) * T_e;
    const double T_g = -(rs / (rs + rr)) * T_e;
    const double pm = T_m * w_r;
    const double pg = T_g * w_g;
    return (pm > 0.0 ? pm / mu_m : pm * mu_m) + (pg > 0.0 ? pg / mu_g : pg * mu_g);
  }
};

// The intersection [*lo, *hi] of the intervals of R(k+1)'s cells in rows ja..jb and columns
// ia..ib; *all = false if one of them is empty.
void ScanNextCells(const ReachLayer& next, int nx, int ia, int ib, int ja, int jb, double* lo,
                   double* hi, bool* all) {
  *lo = -std::numeric_limits<double>::infinity();
  *hi = std::numeric_limits<double>::infinity();
  *all = true;
  for (int jj = ja; jj <= jb; ++jj) {
    for (int ii = ia; ii <= ib; ++ii) {
      const std::size_t c = static_cast<std::size_t>(jj * nx + ii);
      if (!(next.soc_lo[c] <= next.soc_hi[c])) {
        *all = false;
        return;
      }
      *lo = std::max(*lo, static_cast<double>(next.soc_lo[c]));
      *hi = std::min(*hi, static_cast<double>(next.soc_hi[c]));
    }
  }
}

}  // namespace

// A thread's scratch for the flexible layers (ReachableSets::Compute): the spans of the cell
// at hand and, per (row, t), the last merge over w with the next-cell intervals it was for.
struct MergeCache {
  struct Entry {
    bool valid = false;
    double lo_next = 0.0;
    double hi_next = 0.0;
    std::vector<Span> runs;
  };
  std::vector<Entry> entries;
  std::vector<Span> spans;
  void Reset(std::size_t n) {
    if (entries.size() < n) entries.resize(n);
    for (Entry& e : entries) e.valid = false;
  }
};

namespace {

// What every layer's recursion reads of the plant, set up once per Compute.
struct ReachPlant {
  ReachPlant(const VehicleModel& plant_model, const ReachGrid& cell_grid)
      : model(plant_model),
        grid(cell_grid),
        w_grid(plant_model.engine_speed_grid()),
        T_e(w_grid.size()),
        power{plant_model.vehicle().final_drive_ratio, plant_model.vehicle().wheel_radius_m,
              plant_model.vehicle().sun_radius_m,      plant_model.vehicle().ring_radius_m,
              plant_model.vehicle().motor_eff,         plant_model.vehicle().generator_eff},
        n_steps(plant_model.steps()),
        dt(plant_model.dt_s()),
        p_max(plant_model.vehicle().MaxBatteryPower_W()),
        soc_lo_box(plant_model.config().bounds.soc.lo),
        soc_hi_box(plant_model.config().bounds.soc.hi) {
    // Engine torque per w_e grid value (it depends on nothing else), Eq. (13).
    for (std::size_t w = 0; w < w_grid.size(); ++w) {
      T_e[w] = w_grid[w] > 0.0 ? model.engine().OperatingTorque_Nm(w_grid[w]) : 0.0;
    }
  }
  const VehicleModel& model;
  const ReachGrid& grid;
  const std::vector<double>& w_grid;  // engine speed grid, rad/s
  std::vector<double> T_e;            // engine torque per w_grid value, N m
  FastPower power;
  int n_steps;
  double dt;
  double p_max;
  double soc_lo_box;
  double soc_hi_box;
};

// The (dx, dv) cell grid of a mode: ReachOptions' cells over the state box in flexible mode
// (std::invalid_argument if a cell is larger than the box), one cell in fixed mode.
ReachGrid MakeGrid(const ProblemConfig& cfg, Mode mode) {
  if (mode != Mode::kFlexible) return ReachGrid{0.0, 0.0, 1.0, 1.0, 1, 1};
  const ProblemBounds& b = cfg.bounds;
  ReachGrid g;
  g.cell_dx_m = cfg.reach.cell_dx_m;
  g.cell_dv_mps = cfg.reach.cell_dv_mps;
  g.dx_lo_m = b.dx_m.lo;
  g.dv_lo_mps = b.dv_mps.lo;
  g.nx = static_cast<int>(std::floor(b.dx_m.Width() / g.cell_dx_m + 1e-9));
  g.nv = static_cast<int>(std::floor(b.dv_mps.Width() / g.cell_dv_mps + 1e-9));
  if (g.nx < 1 || g.nv < 1) {
    throw std::invalid_argument("reach cells larger than the state box");
  }
  return g;
}

// R(N): the terminal set of Eq. (34) (cells wholly inside it; SoC interval clipped to the
// box). `last` starts empty.
void TerminalLayer(const ReachPlant& plant, Mode mode, ReachLayer* last) {
  const ProblemBounds& b = plant.model.config().bounds;
  const ReachGrid& g = plant.grid;
  const double lo = std::max(b.terminal_soc.lo, plant.soc_lo_box) + kShrink;
  const double hi = std::min(b.terminal_soc.hi, plant.soc_hi_box) - kShrink;
  if (mode == Mode::kFixed) {
    last->soc_lo[0] = FloatUp(lo);
    last->soc_hi[0] = FloatDown(hi);
    return;
  }
  const double min_dv = plant.model.MinDv(plant.n_steps);
  for (int iv = 0; iv < g.nv; ++iv) {
    const double v0 = g.dv_lo_mps + iv * g.cell_dv_mps;
    const double v1 = v0 + g.cell_dv_mps;
    if (v0 < b.terminal_dv_mps.lo - 1e-12 || v1 > b.terminal_dv_mps.hi + 1e-12) continue;
    if (v0 < min_dv - 1e-12) continue;
    for (int ix = 0; ix < g.nx; ++ix) {
      const double x0 = g.dx_lo_m + ix * g.cell_dx_m;
      const double x1 = x0 + g.cell_dx_m;
      if (x0 < b.terminal_dx_m.lo - 1e-12 || x1 > b.terminal_dx_m.hi + 1e-12) continue;
      last->soc_lo[static_cast<std::size_t>(iv * g.nx + ix)] = FloatUp(lo);
      last->soc_hi[static_cast<std::size_t>(iv * g.nx + ix)] = FloatDown(hi);
    }
  }
}

// Fixed demand, Eq. (31) with dx = dv = 0 and dT_d = 0: R(k) for k = N-1 .. 0, each one SoC
// interval, exactly: the widest component of the union over the grid w_e within the P_batt
// limit of [lo' - dSoC, hi' - dSoC] (R(k+1) = [lo', hi'], Eq. (10)), clipped to the SoC box.
// A step whose R(k+1) is empty stays empty, and is not reported to `progress`.
void FixedLayers(const ReachPlant& plant, bool reuse_merges,
                 const ReachableSets::Progress& progress, std::vector<ReachLayer>* layers) {
  const VehicleModel& model = plant.model;
  const std::size_t nw = plant.w_grid.size();
  for (int k = plant.n_steps - 1; k >= 0; --k) {
    const ReachLayer& next = (*layers)[static_cast<std::size_t>(k) + 1];
    ReachLayer& cur = (*layers)[static_cast<std::size_t>(k)];
    const PlanPoint& plan = model.plan()[static_cast<std::size_t>(k)];
    if (next.CellEmpty(0)) continue;
    std::vector<Span> spans;
    for (std::size_t w = 0; w < nw; ++w) {
      const double P =
          plant.power(plan.v_mps, plan.T_d_Nm, 0.0, 0.0, plant.w_grid[w], plant.T_e[w]);
      if (!(P <= plant.p_max)) continue;
      const double d = plant.dt * model.SocRate_per_s(P);
      Span s{std::max(static_cast<double>(next.soc_lo[0]) - d, plant.soc_lo_box) + kShrink,
             std::min(static_cast<double>(next.soc_hi[0]) - d, plant.soc_hi_box) - kShrink};
      if (s.lo <= s.hi) spans.push_back(s);
    }
    const Span best = WidestComponent(&spans, reuse_merges);
    if (best.lo <= best.hi) {
      cur.soc_lo[0] = FloatUp(best.lo);
      cur.soc_hi[0] = FloatDown(best.hi);
    }
    if (progress) progress(k, plant.n_steps);
  }
}

// What the cells of one flexible step read of their dv row (FlexibleRows writes it, the
// cells read it); allocated once for every step (a step rewrites what it reads). Entry
// (j, t) is dv row j and dT_d grid index t.
struct RowBrackets {
  RowBrackets(std::size_t rows, std::size_t n_t, std::size_t n_w)
      : nt(n_t),
        nw(n_w),
        edge_power((rows + 1) * n_t * n_w),
        sorted_dmin(rows * n_t * n_w),
        sorted_dmax(rows * n_t * n_w),
        feasible(rows * n_t, 0),
        next_cell_v_lo(rows * n_t, -1),
        next_cell_v_hi(rows * n_t, -1) {}
  std::size_t nt;
  std::size_t nw;
  std::size_t row_size() const { return nt * nw; }
  double& EdgePower(int e, std::size_t t, std::size_t w) {
    return edge_power[(static_cast<std::size_t>(e) * nt + t) * nw + w];
  }
  std::vector<double> edge_power;  // P_batt at each row edge (dv) and input (t, w)
  // The feasible inputs' dSoC brackets sorted by dmin descending (interval lo ascending),
  // contiguous from (j, t)'s slot of nw (what the merge reads), and how many there are.
  std::vector<double> sorted_dmin;
  std::vector<double> sorted_dmax;
  std::vector<int> feasible;
  // The image's dv' cell range in R(k+1); -1 when outside the grid.
  std::vector<int> next_cell_v_lo;
  std::vector<int> next_cell_v_hi;
};

// Flexible demand, step k, per dv row j and input (t, w): the bracket [dmin, dmax] of dSoC
// over the row's dv range (Eq. (10) at the extremes of P_batt, DESIGN.md section 2), or
// infeasible (P_batt limit somewhere in the row); and the dv' cell range of the row's image.
void FlexibleRows(const ReachPlant& plant, const std::vector<double>& t_grid, int k, int threads,
                  RowBrackets* rb) {
  const VehicleModel& model = plant.model;
  const VehicleParams& p = model.vehicle();
  const ReachGrid& g = plant.grid;
  const PlanPoint& plan = model.plan()[static_cast<std::size_t>(k)];
  const std::vector<double>& w_grid = plant.w_grid;
  const std::size_t nt = rb->nt;
  const std::size_t nw = rb->nw;
  const std::size_t row_size = rb->row_size();
  const int nv = g.nv;
  const double min_dv = model.MinDv(k);
  // Battery power at every row edge (dv) and input: independent entries, on the threads.
  ParallelFor(0, nv + 1, threads, [&](std::int64_t edge) {
    const int e = static_cast<int>(edge);
    const double dv = g.dv_lo_mps + e * g.cell_dv_mps;
    for (std::size_t t = 0; t < nt; ++t) {
      for (std::size_t w = 0; w < nw; ++w) {
        rb->EdgePower(e, t, w) =
            plant.power(plan.v_mps, plan.T_d_Nm, dv, t_grid[t], w_grid[w], plant.T_e[w]);
      }
    }
  });
  // Every entry the cells read below is written for this step first (the rows that are
  // skipped are skipped by the cells too), except the next-cell rows: reset.
  std::fill(rb->next_cell_v_lo.begin(), rb->next_cell_v_lo.end(), -1);
  std::fill(rb->next_cell_v_hi.begin(), rb->next_cell_v_hi.end(), -1);
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  // Rows are independent (each writes its own slices), so they run on the threads too.
  ParallelFor(0, nv, threads, [&](std::int64_t row) {
    const int j = static_cast<int>(row);
    const double v0 = g.dv_lo_mps + j * g.cell_dv_mps;
    const double v1 = v0 + g.cell_dv_mps;
    if (v0 < min_dv - 1e-12) return;  // part of the row would reverse
    // The row's scratch: one t's brackets, their feasibility and their order.
    std::vector<double> dmin(nw), dmax(nw);
    std::vector<unsigned char> ok(nw);
    std::vector<int> order(nw);
    for (std::size_t t = 0; t < nt; ++t) {
      // Image dv' range; dv' is increasing in dv (checked).
      double x_unused, a, c;
      model.StepFlexible(k, 0.0, v0, t_grid[t], &x_unused, &a);
      model.StepFlexible(k, 0.0, v1, t_grid[t], &x_unused, &c);
      PF_CHECK(c >= a);
      const int ja = g.CellV(a);
      const int jc = g.CellV(c);
      if (ja >= 0 && jc >= 0) {
        rb->next_cell_v_lo[static_cast<std::size_t>(j) * nt + t] = ja;
        rb->next_cell_v_hi[static_cast<std::size_t>(j) * nt + t] = jc;
      }
      const std::size_t base = static_cast<std::size_t>(j) * row_size + t * nw;
      std::fill(ok.begin(), ok.end(), 0);
      for (std::size_t w = 0; w < nw; ++w) {
        const double pa = rb->EdgePower(j, t, w);
        const double pb = rb->EdgePower(j + 1, t, w);
        const double pmax = std::max(pa, pb);
        double pmin = std::min(pa, pb);
        // Kinks: motor speed zero (v + dv = 0) and generator speed zero.
        const double kink_motor = -plan.v_mps;
        const double kink_gen =
            (rs + rr) * w_grid[w] * p.wheel_radius_m / (rr * p.final_drive_ratio) - plan.v_mps;
        for (double kink : {kink_motor, kink_gen}) {
          if (kink > v0 && kink < v1) {
            pmin = std::min(pmin, plant.power(plan.v_mps, plan.T_d_Nm, kink, t_grid[t], w_grid[w],
                                              plant.T_e[w]));
          }
        }
        if (!(pmax <= plant.p_max)) continue;
        ok[w] = 1;
        dmin[w] = plant.dt * model.SocRate_per_s(pmax);
        dmax[w] = plant.dt * model.SocRate_per_s(pmin);
      }
      int* ord = order.data();
      std::iota(ord, ord + nw, 0);
      std::sort(ord, ord + nw, [&](int x, int y) {
        return dmin[static_cast<std::size_t>(x)] > dmin[static_cast<std::size_t>(y)];
      });
      // The feasible inputs' brackets in that order, contiguous (what the merge reads).
      int m = 0;
      for (std::size_t q = 0; q < nw; ++q) {
        const std::size_t w = static_cast<std::size_t>(ord[q]);
        if (!ok[w]) continue;
        rb->sorted_dmin[base + static_cast<std::size_t>(m)] = dmin[w];
        rb->sorted_dmax[base + static_cast<std::size_t>(m)] = dmax[w];
        ++m;
      }
      rb->feasible[static_cast<std::size_t>(j) * nt + t] = m;
    }
  });
}

// Flexible demand, step k: each cell's SoC interval of R(k) (Eq. (31), the construction of
// reachable_set.h) from R(k+1) = `next` and the rows' brackets, into `cur` (which starts
// empty). `caches`: one per thread.
void FlexibleCells(const ReachPlant& plant, int k, int threads, bool reuse_merges,
                   const RowBrackets& rb, const ReachLayer& next, std::vector<MergeCache>* caches,
                   ReachLayer* cur) {
  const ReachGrid& g = plant.grid;
  const double dt = plant.dt;
  const double soc_lo_box = plant.soc_lo_box;
  const double soc_hi_box = plant.soc_hi_box;
  const std::size_t nt = rb.nt;
  const std::size_t nw = rb.nw;
  const std::size_t row_size = rb.row_size();
  const int nv = g.nv;
  const int nx = g.nx;
  const double min_dv = plant.model.MinDv(k);
  // Per thread and (row j, t): the last (lo_next, hi_next) merged and its runs. Cells of a
  // row are taken in order within a chunk, and most see the same next-cell intervals as
  // their left neighbour (80-90 % measured), so their merge over w is the same list of runs:
  // reusing it gives the same spans in the same order, whatever thread or chunk.
  for (MergeCache& mc : *caches) mc.Reset(static_cast<std::size_t>(nv) * nt);
  ParallelForWithThread(
      0, g.cells(), threads,
      [&](int thread, std::int64_t cell) {
        MergeCache& cache = (*caches)[static_cast<std::size_t>(thread)];
        std::vector<Span>& spans = cache.spans;
        spans.clear();
        const int j = static_cast<int>(cell / nx);
        const int i = static_cast<int>(cell % nx);
        const double v0 = g.dv_lo_mps + j * g.cell_dv_mps;
        const double v1 = v0 + g.cell_dv_mps;
        if (v0 < min_dv - 1e-12) return;
        const double x0 = g.dx_lo_m + i * g.cell_dx_m;
        const double x1 = x0 + g.cell_dx_m;
        const int ia = g.CellX(x0 + dt * v0);
        const int ib = g.CellX(x1 + dt * v1);
        if (ia < 0 || ib < 0) return;
        // The next-cell intervals depend on (ja, jb) only within a cell: neighbouring t
        // often share them.
        int prev_ja = -1;
        int prev_jb = -1;
        double lo_next = 0.0;
        double hi_next = 0.0;
        bool all = false;
        for (std::size_t t = 0; t < nt; ++t) {
          const int ja = rb.next_cell_v_lo[static_cast<std::size_t>(j) * nt + t];
          const int jb = rb.next_cell_v_hi[static_cast<std::size_t>(j) * nt + t];
          if (ja < 0) continue;
          if (ja != prev_ja || jb != prev_jb) {
            prev_ja = ja;
            prev_jb = jb;
            ScanNextCells(next, nx, ia, ib, ja, jb, &lo_next, &hi_next, &all);
          }
          if (!all || !(lo_next <= hi_next)) continue;
          MergeCache::Entry& memo = cache.entries[static_cast<std::size_t>(j) * nt + t];
          if (reuse_merges && memo.valid && memo.lo_next == lo_next && memo.hi_next == hi_next) {
            spans.insert(spans.end(), memo.runs.begin(), memo.runs.end());
            continue;
          }
          // Merge over w in lo order.
          memo.runs.clear();
          const std::size_t base = static_cast<std::size_t>(j) * row_size + t * nw;
          const double* smin = &rb.sorted_dmin[base];
          const double* smax = &rb.sorted_dmax[base];
          const int m = rb.feasible[static_cast<std::size_t>(j) * nt + t];
          // The common case first (with reuse_merges): the non-empty spans share a point,
          // so they merge into one run, [the first's lo (lo ascends with q), the largest
          // hi]: the loop's result, from one branch-free pass.
          if (reuse_merges) {
            const double inf = std::numeric_limits<double>::infinity();
            double first_lo = inf;  // the smallest lo: the first non-empty span's
            double max_lo = -inf, min_hi = inf, max_hi = -inf;
            for (int q = 0; q < m; ++q) {
              const double lo = std::max(lo_next - smin[q], soc_lo_box) + kShrink;
              const double hi = std::min(hi_next - smax[q], soc_hi_box) - kShrink;
              const bool ok = lo <= hi;
              first_lo = ok ? std::min(first_lo, lo) : first_lo;
              max_lo = ok ? std::max(max_lo, lo) : max_lo;
              min_hi = ok ? std::min(min_hi, hi) : min_hi;
              max_hi = ok ? std::max(max_hi, hi) : max_hi;
            }
            if (!(first_lo <= max_hi)) {  // no span
              memo.valid = true;
              memo.lo_next = lo_next;
              memo.hi_next = hi_next;
              continue;
            }
            if (max_lo <= min_hi) {
              memo.runs.push_back(Span{first_lo, max_hi});
              memo.valid = true;
              memo.lo_next = lo_next;
              memo.hi_next = hi_next;
              spans.insert(spans.end(), memo.runs.begin(), memo.runs.end());
              continue;
            }
          }
          Span run{1.0, 0.0};
          for (int q = 0; q < m; ++q) {
            Span s{std::max(lo_next - smin[q], soc_lo_box) + kShrink,
                   std::min(hi_next - smax[q], soc_hi_box) - kShrink};
            if (!(s.lo <= s.hi)) continue;
            if (!(run.lo <= run.hi)) {
              run = s;
            } else if (s.lo <= run.hi) {
              run.hi = std::max(run.hi, s.hi);
            } else {
              memo.runs.push_back(run);
              run = s;
            }
          }
          if (run.lo <= run.hi) memo.runs.push_back(run);
          memo.valid = true;
          memo.lo_next = lo_next;
          memo.hi_next = hi_next;
          spans.insert(spans.end(), memo.runs.begin(), memo.runs.end());
        }
        const Span best = WidestComponent(&spans, reuse_merges);
        if (best.lo <= best.hi) {
          cur->soc_lo[static_cast<std::size_t>(cell)] = FloatUp(best.lo);
          cur->soc_hi[static_cast<std::size_t>(cell)] = FloatDown(best.hi);
        }
      },
      64);
}

// Flexible demand: R(k) for k = N-1 .. 0, each step's rows (FlexibleRows), then its cells
// (FlexibleCells); `progress` after each step.
void FlexibleLayers(const ReachPlant& plant, int threads, bool reuse_merges,
                    const ReachableSets::Progress& progress, std::vector<ReachLayer>* layers) {
  const std::vector<double>& t_grid = plant.model.torque_deviation_grid();
  RowBrackets rb(static_cast<std::size_t>(plant.grid.nv), t_grid.size(), plant.w_grid.size());
  std::vector<MergeCache> caches(static_cast<std::size_t>(ThreadCount(threads)));
  for (int k = plant.n_steps - 1; k >= 0; --k) {
    const ReachLayer& next = (*layers)[static_cast<std::size_t>(k) + 1];
    ReachLayer& cur = (*layers)[static_cast<std::size_t>(k)];
    FlexibleRows(plant, t_grid, k, threads, &rb);
    FlexibleCells(plant, k, threads, reuse_merges, rb, next, &caches, &cur);
    if (progress) progress(k, plant.n_steps);
  }
}

}  // namespace

}  // namespace internal

int ReachGrid::CellX(double dx_m) const {
  const double t = (dx_m - dx_lo_m) / cell_dx_m;
  if (!(t >= 0.0) || t > nx) return -1;
  return std::min(static_cast<int>(t), nx - 1);
}

int ReachGrid::CellV(double dv_mps) const {
  const double t = (dv_mps - dv_lo_mps) / cell_dv_mps;
  if (!(t >= 0.0) || t > nv) return -1;
  return std::min(static_cast<int>(t), nv - 1);
}

ReachableSets ReachableSets::Compute(const VehicleModel& model, Mode mode, int threads,
                                     const Progress& progress, bool reuse_merges) {
  ReachableSets out;
  out.mode_ = mode;
  out.grid_ = internal::MakeGrid(model.config(), mode);
  ReachLayer empty;
  empty.soc_lo.assign(static_cast<std::size_t>(out.grid_.cells()), 1.0f);
  empty.soc_hi.assign(static_cast<std::size_t>(out.grid_.cells()), 0.0f);
  out.layers_.assign(static_cast<std::size_t>(model.steps()) + 1, empty);
  const internal::ReachPlant plant(model, out.grid_);
  internal::TerminalLayer(plant, mode, &out.layers_.back());
  if (progress) progress(model.steps(), model.steps());
  if (mode == Mode::kFixed) {
    internal::FixedLayers(plant, reuse_merges, progress, &out.layers_);
  } else {
    internal::FlexibleLayers(plant, threads, reuse_merges, progress, &out.layers_);
  }
  return out;
}

ReachableSets ReachableSets::FromLayers(Mode mode, const ReachGrid& grid,
                                        std::vector<ReachLayer> layers) {
  const std::size_t n = static_cast<std::size_t>(grid.cells());
  for (std::size_t k = 0; k < layers.size(); ++k) {
    if (layers[k].soc_lo.size() != n || layers[k].soc_hi.size() != n) {
      std::ostringstream os;
      os << "reachable set layer " << k << " has " << layers[k].soc_lo.size() << "/"
         << layers[k].soc_hi.size() << " cells, expected " << n;
      throw std::invalid_argument(os.str());
    }
  }
  ReachableSets out;
  out.mode_ = mode;
  out.grid_ = grid;
  out.layers_ = std::move(layers);
  return out;
}

ReachableSets ReachableSets::Empty(Mode mode, const ReachGrid& grid, int steps) {
  if (steps < 1) throw std::invalid_argument("reachable sets need at least one step");
  ReachLayer empty;
  empty.soc_lo.assign(static_cast<std::size_t>(grid.cells()), 1.0f);
  empty.soc_hi.assign(static_cast<std::size_t>(grid.cells()), 0.0f);
  return FromLayers(mode, grid, std::vector<ReachLayer>(static_cast<std::size_t>(steps) + 1, empty));
}

void ReachableSets::SetLayer(int k, ReachLayer layer) {
  const std::size_t n = static_cast<std::size_t>(grid_.cells());
  if (k < 0 || k > steps() || layer.soc_lo.size() != n || layer.soc_hi.size() != n) {
    throw std::invalid_argument("reachable set layer " + std::to_string(k) + " does not fit (" +
                                std::to_string(layer.soc_lo.size()) + " cells, expected " +
                                std::to_string(n) + ", steps " + std::to_string(steps()) + ")");
  }
  layers_[static_cast<std::size_t>(k)] = std::move(layer);
}

bool ReachableSets::SocInterval(int k, double dx_m, double dv_mps, double* lo,
                                double* hi) const {
  if (k < 0 || k > steps()) return false;
  int cell = 0;
  if (mode_ == Mode::kFlexible) {
    const int ix = grid_.CellX(dx_m);
    const int iv = grid_.CellV(dv_mps);
    if (ix < 0 || iv < 0) return false;
    cell = iv * grid_.nx + ix;
  }
  const ReachLayer& layer = layers_[static_cast<std::size_t>(k)];
  if (layer.CellEmpty(cell)) return false;
  *lo = layer.soc_lo[static_cast<std::size_t>(cell)];
  *hi = layer.soc_hi[static_cast<std::size_t>(cell)];
  return true;
}

bool ReachableSets::Contains(int k, const State& x) const {
  double lo = 0.0;
  double hi = 0.0;
  if (!SocInterval(k, x.dx_m, x.dv_mps, &lo, &hi)) return false;
  return x.soc >= lo && x.soc <= hi;
}

bool ReachableSets::Empty(int k) const {
  const ReachLayer& layer = layers_[static_cast<std::size_t>(k)];
  for (int c = 0; c < grid_.cells(); ++c) {
    if (!layer.CellEmpty(c)) return false;
  }
  return true;
}

ReachReport ReachableSets::Report(int k) const {
  ReachReport r;
  r.step = k;
  const ReachLayer& layer = layers_[static_cast<std::size_t>(k)];
  const double cell_area = mode_ == Mode::kFlexible ? grid_.cell_dx_m * grid_.cell_dv_mps : 0.0;
  double width_sum = 0.0;
  r.soc_min = std::numeric_limits<double>::infinity();
  r.soc_max = -std::numeric_limits<double>::infinity();
  for (int c = 0; c < grid_.cells(); ++c) {
    if (layer.CellEmpty(c)) continue;
    const double lo = layer.soc_lo[static_cast<std::size_t>(c)];
    const double hi = layer.soc_hi[static_cast<std::size_t>(c)];
    ++r.cells;
    width_sum += hi - lo;
    r.area_m_mps += cell_area;
    r.volume += (mode_ == Mode::kFlexible ? cell_area : 1.0) * (hi - lo);
    r.soc_min = std::min(r.soc_min, lo);
    r.soc_max = std::max(r.soc_max, hi);
  }
  if (r.cells > 0) {
    r.mean_soc_width = width_sum / r.cells;
  } else {
    r.soc_min = r.soc_max = 0.0;
  }
  return r;
}

ReachSampler::ReachSampler(const ReachableSets& sets, int k)
    : ReachSampler(sets, k,
                   StateBox{{-std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::infinity()},
                            {-std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::infinity()},
                            {-std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::infinity()}}) {}

ReachSampler::ReachSampler(const ReachableSets& sets, int k, const StateBox& window)
    : sets_(&sets), k_(k) {
  const ReachLayer& layer = sets.layer(k);
  const ReachGrid& g = sets.grid();
  const bool flexible = sets.mode() == Mode::kFlexible;
  for (int c = 0; c < g.cells(); ++c) {
    if (layer.CellEmpty(c)) continue;
    Piece p{c, true, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double area = 1.0;  // of the cell, in cells: the uniform sampler weighs by SoC width only
    if (flexible) {
      // The cell [x0, x0 + cell_dx) x [v0, v0 + cell_dv) clipped to the window.
      const double x0 = g.dx_lo_m + (c % g.nx) * g.cell_dx_m;
      const double v0 = g.dv_lo_mps + (c / g.nx) * g.cell_dv_mps;
      const double x1 = x0 + g.cell_dx_m;
      const double v1 = v0 + g.cell_dv_mps;
      p.whole_cell = window.dx_m.lo <= x0 && window.dx_m.hi >= x1 && window.dv_mps.lo <= v0 &&
                     window.dv_mps.hi >= v1;
      p.dx_lo = std::max(x0, window.dx_m.lo);
      p.dx_hi = std::min(x1, window.dx_m.hi);
      p.dv_lo = std::max(v0, window.dv_mps.lo);
      p.dv_hi = std::min(v1, window.dv_mps.hi);
      if (!(p.dx_hi > p.dx_lo) || !(p.dv_hi > p.dv_lo)) continue;
      if (!p.whole_cell) {
        area = ((p.dx_hi - p.dx_lo) / g.cell_dx_m) * ((p.dv_hi - p.dv_lo) / g.cell_dv_mps);
      }
    }
    p.soc_lo = std::max(static_cast<double>(layer.soc_lo[static_cast<std::size_t>(c)]),
                        window.soc.lo);
    p.soc_hi = std::min(static_cast<double>(layer.soc_hi[static_cast<std::size_t>(c)]),
                        window.soc.hi);
    const double w = p.soc_hi - p.soc_lo;
    if (!(w > 0.0)) continue;
    total_ += p.whole_cell ? w : area * w;
    pieces_.push_back(p);
    cumulative_.push_back(total_);
  }
}

State ReachSampler::Draw(std::uint64_t seed, std::uint64_t index) const {
  PF_CHECK(!empty());
  CounterRng rng(seed, 0x5eac4ab1eULL + static_cast<std::uint64_t>(k_), index);
  const double u = rng.Uniform() * total_;
  std::size_t pos = static_cast<std::size_t>(
      std::upper_bound(cumulative_.begin(), cumulative_.end(), u) - cumulative_.begin());
  pos = std::min(pos, pieces_.size() - 1);
  const Piece& p = pieces_[pos];
  State x;
  if (sets_->mode() == Mode::kFlexible) {
    const ReachGrid& g = sets_->grid();
    const int ix = p.cell % g.nx;
    const int iv = p.cell / g.nx;
    // Uniform in the half-open piece, so the point's cell is this one by the floor rule.
    if (p.whole_cell) {
      x.dx_m = g.dx_lo_m + (ix + rng.Uniform()) * g.cell_dx_m;
      x.dv_mps = g.dv_lo_mps + (iv + rng.Uniform()) * g.cell_dv_mps;
    } else {
      x.dx_m = p.dx_lo + rng.Uniform() * (p.dx_hi - p.dx_lo);
      x.dv_mps = p.dv_lo + rng.Uniform() * (p.dv_hi - p.dv_lo);
    }
    const bool clipped = !p.whole_cell;
    if (g.CellX(x.dx_m) != ix || (clipped && x.dx_m >= p.dx_hi)) x.dx_m = p.dx_lo;
    if (g.CellV(x.dv_mps) != iv || (clipped && x.dv_mps >= p.dv_hi)) x.dv_mps = p.dv_lo;
  } else {
    x.dx_m = 0.0;
    x.dv_mps = 0.0;
  }
  x.soc = std::min(p.soc_hi, p.soc_lo + rng.Uniform() * (p.soc_hi - p.soc_lo));
  return x;
}

}  // namespace powerflex
