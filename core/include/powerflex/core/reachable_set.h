#pragma once
// Reachable sets R(N) .. R(0), Eq. (31), computed backward in time (Elbert et al. 2012) with
// the structure DESIGN.md section 2 describes.
//
// Representation (flexible demand): the (dx, dv) box is cut into cells of
// ReachOptions::cell_dx_m x cell_dv_mps. For each step k and cell c, R(k) holds one SoC
// interval [lo, hi] (empty when lo > hi): a boundary-line representation, two numbers per
// cell. A state X is in R(k) when its cell's interval contains its SoC.
//
// Soundness by construction. A cell's interval at step k is the largest connected part of
// the union, over grid inputs u, of the SoC values s such that for EVERY point (dx, dv) of the
// cell the next state under u lies in R(k+1):
//   - the image of the cell under u is bounded by a box (dx' = dx + dt dv is monotone in both,
//     dv' is monotone increasing in dv); every cell of R(k+1) meeting that box must be
//     non-empty, and their intervals' intersection [Lo', Hi'] is used;
//   - dSoC(dv, u) over the cell's dv range is bracketed exactly: P_batt is convex piecewise
//     linear in dv (each machine's electrical power is a convex function of a linear one), so
//     its maximum is at the ends and its minimum at the ends or a kink (motor or generator
//     speed zero); the P_batt limit must hold at the maximum;
//   - then s in [Lo' - dSoC_min, Hi' - dSoC_max], intersected with the SoC box.
// So every state reported reachable has a grid input into R(k+1), and by induction reaches the
// terminal set: the tests check this by rolling sampled states forward. Intervals are shrunk
// by 1e-12 and stored as float rounded inward, so rounding never breaks it.
//
// Fixed demand: dx = dv = 0 and dT_d = 0, R(k) is one SoC interval, computed exactly.

#include <cstdint>
#include <functional>
#include <vector>

#include "powerflex/core/mode.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

/// The (dx, dv) cell grid of the reachable sets.
struct ReachGrid {
  double dx_lo_m = 0.0;
  double dv_lo_mps = 0.0;
  double cell_dx_m = 0.0;
  double cell_dv_mps = 0.0;
  int nx = 1;  ///< cells along dx
  int nv = 1;  ///< cells along dv
  int cells() const { return nx * nv; }
  /// Cell index along dx of a coordinate, or -1 outside the grid. Points on a shared edge
  /// belong to the upper cell; the grid's upper edge belongs to the last cell.
  int CellX(double dx_m) const;
  int CellV(double dv_mps) const;
};

/// R(k) for one k.
struct ReachLayer {
  std::vector<float> soc_lo;  ///< per cell (row-major: cell = iv * nx + ix); empty: lo > hi
  std::vector<float> soc_hi;
  bool CellEmpty(int cell) const { return !(soc_lo[cell] <= soc_hi[cell]); }
};

/// What is plotted of R(k) over time.
struct ReachReport {
  int step = 0;
  int cells = 0;                 ///< non-empty cells
  double area_m_mps = 0.0;       ///< (dx, dv) area of the non-empty cells
  double mean_soc_width = 0.0;   ///< over non-empty cells
  double volume = 0.0;           ///< area x SoC width, summed
  double soc_min = 0.0;          ///< lowest lo over non-empty cells
  double soc_max = 0.0;          ///< highest hi
};

class ReachableSets {
 public:
  using Progress = std::function<void(int step, int steps_total)>;

  /// Computes R(N) .. R(0). Throws std::invalid_argument if the grid does not fit the box.
  /// `threads` as ParallelFor; `progress` (may be empty) after each step. reuse_merges =
  /// false takes none of the shortcuts: it recomputes every cell's merge over the engine
  /// speeds instead of reusing its left neighbour's when their next-cell intervals are equal,
  /// and merges and takes the widest component by the sorted sweep even where the intervals
  /// share a point (one interval, found by a min/max pass). The same sets, bit for bit
  /// (tested); kept for the tests and the benchmarks' side-by-side ratio.
  static ReachableSets Compute(const VehicleModel& model, Mode mode, int threads = 1,
                               const Progress& progress = {}, bool reuse_merges = true);

  Mode mode() const { return mode_; }
  int steps() const { return static_cast<int>(layers_.size()) - 1; }
  const ReachGrid& grid() const { return grid_; }
  const ReachLayer& layer(int k) const { return layers_[static_cast<std::size_t>(k)]; }

  /// X in R(k)? In fixed mode dx and dv are ignored.
  bool Contains(int k, const State& x) const;
  bool Empty(int k) const;

  /// The SoC interval of the cell containing (dx, dv) at step k; false if none.
  bool SocInterval(int k, double dx_m, double dv_mps, double* lo, double* hi) const;

  ReachReport Report(int k) const;

  /// Sets with every layer empty (a receiver fills them with SetLayer as they arrive).
  static ReachableSets Empty(Mode mode, const ReachGrid& grid, int steps);
  /// Replaces layer k (0 <= k <= N); throws std::invalid_argument on a size mismatch.
  void SetLayer(int k, ReachLayer layer);

  /// Rebuilds from layers (e.g. received over the network); sizes are checked.
  static ReachableSets FromLayers(Mode mode, const ReachGrid& grid, std::vector<ReachLayer> layers);

 private:
  Mode mode_ = Mode::kFlexible;
  ReachGrid grid_;
  std::vector<ReachLayer> layers_;  // k = 0 .. N
};

/// A box of states: a sampling window (AdpOptions::focus_passes). In fixed mode only `soc`
/// is used.
struct StateBox {
  Interval dx_m;
  Interval dv_mps;
  Interval soc;
};

/// Draws states uniformly (by volume) in R(k), or in R(k) intersected with a window: sample
/// `index` of `step` with `seed` is the same whatever order or thread draws it.
class ReachSampler {
 public:
  ReachSampler(const ReachableSets& sets, int k);
  /// Uniform in R(k) and `window`; empty() when they do not meet (in a set of volume > 0).
  ReachSampler(const ReachableSets& sets, int k, const StateBox& window);
  bool empty() const { return total_ <= 0.0; }
  State Draw(std::uint64_t seed, std::uint64_t index) const;

 private:
  struct Piece {  // one cell of R(k) clipped to the window: a box of states
    int cell;
    bool whole_cell;  // (dx, dv) not clipped: drawn exactly as the unwindowed sampler does
    double dx_lo, dx_hi, dv_lo, dv_hi, soc_lo, soc_hi;
  };

  const ReachableSets* sets_;
  int k_;
  std::vector<Piece> pieces_;
  std::vector<double> cumulative_;  // cumulative volume
  double total_ = 0.0;
};

}  // namespace powerflex
