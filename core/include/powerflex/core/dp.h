#pragma once
// Exact grid dynamic programming over the same input grid and the same admissible set as ADP
// (X' in R(k+1), Eq. (31)): the optimality reference (DESIGN.md section 4). 1-D (SoC) for fixed
// demand, 3-D (dx, dv, SoC) for flexible demand.
//
// V_N = psi exactly (never tabulated). For k < N, V_k is tabulated at the grid nodes in R(k)
// (+inf elsewhere) and read between nodes by interpolation: bilinear in (dx, dv) at the two
// neighbouring SoC nodes, then linear in SoC, each stage over the finite corners only (weights
// renormalised), +inf when no corner is finite. The same function serves the backward pass
// and the rollout, so both see identical values.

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
  int steps() const { return steps_; }
  int first_step() const { return first_step_; }

  const DpGrid& grid() const { return grid_; }
  Mode mode() const { return mode_; }
  /// Table entry at node (ix, iv, is) of step k.
  double& At(int k, std::size_t ix, std::size_t iv, int is);
  double At(int k, std::size_t ix, std::size_t iv, int is) const;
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
  /// Nodes inside R(k) where no candidate had a finite interpolated value (interpolation
  /// artefacts at the edge of the reachable set); their value is +inf.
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
