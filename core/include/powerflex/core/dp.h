#pragma once
// Exact grid dynamic programming over the same input grid and the same admissible set as ADP
// (X' in R(k+1), Eq. (31)): the optimality reference (DESIGN.md section 4). 1-D (SoC) for fixed
// demand, 3-D (dx, dv, SoC) for flexible demand.
//
// V_N = psi exactly (never tabulated). For k < N, V_k is tabulated at the grid nodes in R(k)
// (+inf elsewhere) and read between nodes by interpolation: bilinear in (dx, dv) at the two
// neighbouring SoC nodes, then linear in SoC, with the same weights in both readings below.
//
// - The closed loop (Value) reads over the finite corners only (weights renormalised), +inf
//   when no corner is finite, so a state near the edge of the tabulated set has a decision.
// - The backward pass (SolveDp) prefers exact readings: a node's value is the best over the
//   inputs whose next state has every corner of positive weight finite (then the reading is
//   a plain convex combination of node values, no weight renormalised); only a node with no
//   such input takes the best over the renormalised readings (the edge of the tabulated set,
//   where there is no other value to give).
//
// Why: renormalising in the backward pass values a next state near the edge of R(k+1) at its
// interior corners alone, which is optimistic where the value rises towards the edge (the
// state box's dx ends above all), and the error grew as the grid was refined: on HWFET
// 240-300 s the table at the start promised 30.41 / 30.27 / 29.46 g at dx steps 0.25 / 0.125 /
// 0.0625 m while the closed loops realised 30.44 / 30.53 / 31.16 g, riding the dx box edge.
// With exact readings preferred the closed loops agree to 0.001 g over those three steps
// (docs/results.md, the grid study).

#include <cstddef>
#include <functional>
#include <vector>

#include "powerflex/core/controller.h"

namespace powerflex {

/// Node coordinates of the DP grid.
struct DpGrid {
  std::vector<double> dx_m;    ///< one node {0} in fixed mode
  std::vector<double> dv_mps;  ///< one node {0} in fixed mode
  double soc_lo = 0.0;
  double soc_step = 0.0;
  int nsoc = 0;
  std::size_t nodes() const { return dx_m.size() * dv_mps.size() * static_cast<std::size_t>(nsoc); }
};

/// The value tables V_first .. V_{N-1} as a CostToGo (V_N = psi is the caller's, see
/// controller.h); first_step = 0 for the whole horizon, N - M for an exact tail of M steps
/// (AdpOptions::exact_tail_steps).
class DpValueFunction final : public CostToGo {
 public:
  DpValueFunction(Mode mode, DpGrid grid, int steps, int first_step = 0);
  void Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override;
  /// V_k(x) by the interpolation described above (k in first_step .. N-1).
  double Value(int k, const State& x) const;
  /// How many table corners of positive interpolation weight around x are +inf in V_k (0:
  /// the reading is exact); -1 outside the grid. The grid study's diagnostic (dp_trace).
  int InfiniteCorners(int k, const State& x) const;
  int steps() const { return steps_; }
  int first_step() const { return first_step_; }

  const DpGrid& grid() const { return grid_; }
  Mode mode() const { return mode_; }
  /// Table entry at node (ix, iv, is) of step k.
  double& At(int k, std::size_t ix, std::size_t iv, int is);
  double At(int k, std::size_t ix, std::size_t iv, int is) const;
  /// The SoC column of node (ix, iv) of step k: At(k, ix, iv, is) at [is], is < nsoc.
  const double* Column(int k, std::size_t ix, std::size_t iv) const;
  /// Bytes the value tables take (the paper's memory comparison).
  std::size_t MemoryBytes() const { return values_.size() * sizeof(double); }

 private:
  Mode mode_;
  DpGrid grid_;
  int steps_;
  int first_step_;
  std::vector<double> values_;  // [k - first_step][iv][ix][is]
};

struct DpSolveReport {
  std::size_t value_memory_bytes = 0;
  std::size_t nodes_per_step = 0;
  /// Nodes inside R(k) where no candidate had a finite interpolated value, exact or not
  /// (interpolation artefacts at the edge of the reachable set); their value is +inf.
  std::size_t reachable_nodes_without_value = 0;
};

using DpProgress = std::function<void(int step, int steps_total)>;

/// Backward pass over k = N-1 .. first_step (0: the whole horizon; N - M: the tail of M steps
/// only, whose tables are the same bits as the whole pass's). `reach` must be of the same
/// mode and horizon as the model; first_step in [0, N].
DpValueFunction SolveDp(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                        int threads, DpSolveReport* report, const DpProgress& progress = {},
                        int first_step = 0);

/// The grid SolveDp uses for a config and mode.
DpGrid MakeDpGrid(const ProblemConfig& config, Mode mode);

}  // namespace powerflex
