#pragma once
// Customised ADP (DESIGN.md section 3): Algorithm 1 trains phi_{N-1} .. phi_0 backward in
// time inside the reachable sets, with Bellman targets from Eq. (36); Algorithm 2 is
// RunClosedLoop (controller.h) with the trained set as the cost-to-go.
//
// The pieces are separate so the distributed service runs exactly the same arithmetic:
// DrawSamples (coordinator), ComputeBellmanTargets (workers), FitStep (coordinator). TrainAdp
// strings them together in one process. Every result is a pure function of (config, cycle,
// seed): samples are seeded per (step, index), targets are computed per sample, fits are
// serial, so the models do not depend on threads, workers or arrival order.

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "powerflex/core/bellman_kernel.h"  // ComputeBellmanTargets, TargetStatus
#include "powerflex/core/controller.h"
#include "powerflex/core/cost_to_go.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/mlp.h"

namespace powerflex {

/// phi_0 .. phi_{N-1} for one mode (phi_N = psi exactly, never a network). In fixed mode the
/// networks take [SoC] only; in flexible mode [dx, dv, SoC]. With an exact tail
/// (AdpOptions::exact_tail_steps = M), phi_k for k >= tail_start() = N - M is the DP value
/// V_k and only phi_0 .. phi_{N-M-1} are networks.
class AdpModelSet final : public CostToGo {
 public:
  AdpModelSet() = default;
  /// clamp_nonnegative, log_scale_g: see AdpOptions.
  AdpModelSet(Mode mode, int steps, bool clamp_nonnegative = true, double log_scale_g = 0.0);
  bool clamp_nonnegative() const { return clamp_nonnegative_; }
  double log_scale_g() const { return log_scale_g_; }

  Mode mode() const { return mode_; }
  int steps() const { return static_cast<int>(nets_.size()); }
  /// Network phi_k is present (never for a step of the exact tail).
  bool Has(int k) const { return k >= 0 && k < steps() && nets_[static_cast<std::size_t>(k)].has_value(); }
  /// Every network before tail_start() is present and the tail, if any, is attached.
  bool Complete() const;
  /// First step of the exact tail: steps() when there is none.
  int tail_start() const { return tail_start_; }
  /// Declares that phi_k for k >= first is the exact tail (a model file's header says so;
  /// the values are attached with SetExactTail). first in [0, steps()]; no network there.
  void DeclareExactTail(int first);
  /// Attaches the exact tail V_first .. V_{N-1} (first = tail->first_step(), the declared
  /// one if declared); tail of this set's mode and horizon.
  void SetExactTail(std::shared_ptr<const DpValueFunction> tail);
  const DpValueFunction* exact_tail() const { return tail_.get(); }
  const Mlp& net(int k) const { return *nets_[static_cast<std::size_t>(k)]; }
  const FitSummary& fit(int k) const { return fits_[static_cast<std::size_t>(k)]; }
  void Set(int k, Mlp net, const FitSummary& fit);

  /// phi_k of each column; thread-safe (one workspace per thread): EvaluateNetworkView of
  /// NetworkAt(k). Tail steps: V_k.
  void Evaluate(int k, const Eigen::Ref<const Eigen::Matrix3Xd>& X,
                Eigen::Ref<Eigen::VectorXd> out) const override;
  /// Network phi_k with this set's input rows ([SoC] in fixed mode), clamp and log scale
  /// when Has(k); none on the exact tail (its DP tables go through Evaluate).
  NetworkView NetworkAt(int k) const override;

  /// Bytes of the parameters and normalisations (the paper's memory comparison), plus the
  /// exact tail's tables.
  std::size_t MemoryBytes() const;

  /// Network inputs of a mode: 1 ([SoC]) or 3.
  static int Inputs(Mode mode) { return mode == Mode::kFixed ? 1 : 3; }

 private:
  Mode mode_ = Mode::kFlexible;
  bool clamp_nonnegative_ = true;
  double log_scale_g_ = 0.0;
  std::vector<std::optional<Mlp>> nets_;
  std::vector<FitSummary> fits_;
  int tail_start_ = 0;
  std::shared_ptr<const DpValueFunction> tail_;
};

/// The first step of the exact tail of a config for a horizon of `steps`:
/// steps - min(adp.exact_tail_steps, steps).
int ExactTailStart(const AdpOptions& adp, int steps);

/// The exact tail V_{N-M} .. V_{N-1} of a config (SolveDp from ExactTailStart on); null when
/// adp.exact_tail_steps = 0. Bit-identical whatever `threads`.
std::shared_ptr<const DpValueFunction> SolveExactTail(const VehicleModel& model,
                                                      const ReachableSets& reach, Mode mode,
                                                      int threads,
                                                      const DpProgress& progress = {});

/// Where to concentrate samples (AdpOptions::focus_passes): a window per step k = 0 .. N-1.
struct SampleFocus {
  std::vector<StateBox> windows;
  double fraction = 0.0;  ///< share of the h samples drawn in R(k) and windows[k]
};

/// The window of each step around a run's states X_0 .. X_{N-1}, with the half-widths of
/// `adp` (focus_half_width_*) and its focus_fraction. The run must reach step N - 1.
SampleFocus FocusOn(const RolloutResult& run, int steps, const AdpOptions& adp);

/// The h training states of step k (3 x h), sample l seeded by (seed, k, l). With a focus,
/// the last round(fraction * h) samples are drawn uniformly in R(k) and the step's window
/// (from their own stream, seeded by (seed, k, l) too), or in R(k) when the two do not meet;
/// the first ones are the unfocused draws, bit for bit.
Eigen::Matrix3Xd DrawSamples(const ReachableSets& reach, int k, int h, std::uint64_t seed,
                             const SampleFocus* focus = nullptr);

namespace internal {
/// An ensemble of K networks of one shape and one normalisation (AdpOptions::ensemble_size)
/// as one network of K times the widths with block-diagonal weights, whose output is exactly
/// the members' mean (up to rounding).
Mlp MergeEnsemble(const std::vector<Mlp>& members);
/// Member m of a network made by MergeEnsemble from K members of widths `hidden`: its blocks,
/// the output layer's weights times K, and the shared (mean) output bias.
Mlp EnsembleMember(const Mlp& stored, const std::vector<int>& hidden, int K, int m);
}  // namespace internal

/// Fits phi_k to the valid targets (Algorithm 1 lines 5-10). The last holdout_fraction of the
/// valid samples (by index) is held out. Inputs are normalised by the state box, the output by
/// the targets' mean and spread. Initialisation: phi_{k+1} when warm_start and warm is given
/// (its output layer rescaled so it is the same function under the new normalisation), else
/// Nguyen-Widrow seeded by (seed, k). `observer` (optional) sees every accepted LM step.
/// `threads` (>= 1) share the fit's work; the network does not depend on it (lm_trainer.h).
Mlp FitStep(const ProblemConfig& config, Mode mode, int k,
            const Eigen::Ref<const Eigen::Matrix3Xd>& states,
            const Eigen::Ref<const Eigen::VectorXd>& targets,
            const std::vector<TargetStatus>& status, const Mlp* warm, FitSummary* summary,
            const LmIterationObserver& observer = {}, int threads = 1);

/// One step's fit before training (FitStep's first half, exposed for the benchmarks' peers):
/// the samples with a valid target split into training and holdout sets (inputs x n,
/// physical units; the fitted quantity y, V or its log transform), and the starting network of
/// each ensemble member with its normalisation set (warm start or Nguyen-Widrow, as FitStep).
/// Throws std::runtime_error, as FitStep, when no training sample of step k has a valid target.
struct FitProblem {
  Eigen::MatrixXd X_train;
  Eigen::VectorXd y_train;
  Eigen::MatrixXd X_holdout;
  Eigen::VectorXd y_holdout;
  std::vector<Mlp> start;  ///< adp.ensemble_size networks
};
FitProblem PrepareFit(const ProblemConfig& config, Mode mode, int k,
                      const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                      const Eigen::Ref<const Eigen::VectorXd>& targets,
                      const std::vector<TargetStatus>& status, const Mlp* warm);

/// Member m of a step's fit (FitStep's second half): *net becomes problem.start[m] trained
/// by TrainLm with the step's options. `threads` (>= 1) share the member's fit; the network
/// does not depend on them, so any process may fit any member (the service's fit tasks).
/// Throws std::invalid_argument for m outside [0, start.size()) or a null net.
FitSummary FitMember(const ProblemConfig& config, const FitProblem& problem, int m, Mlp* net,
                     int threads = 1, const LmIterationObserver& observer = {});

/// The stored phi_k from its fitted members (FitStep's end): one member as it is; K > 1
/// merged (internal::MergeEnsemble) with iterations and effective parameters summed, the
/// termination, alpha and beta of member 0 and the RMSEs of the mean. Throws
/// std::invalid_argument unless there is one member and one summary per start network.
Mlp CombineMembers(const FitProblem& problem, std::vector<Mlp> members,
                   const std::vector<FitSummary>& fits, FitSummary* summary);

/// What happened at one step of Algorithm 1.
struct AdpStepReport {
  int step = 0;
  int samples = 0;
  int dropped = 0;          ///< samples without a valid target
  FitSummary fit;
  double target_min = 0.0;
  double target_mean = 0.0;
  double target_max = 0.0;
  double targets_s = 0.0;   ///< wall time of the targets
  double fit_s = 0.0;       ///< wall time of the fit
  int pass = 0;             ///< training pass: 0 uniform, then focused (AdpOptions::focus_passes)
  /// A step of the exact tail, fitted only as the warm start of the steps before it (never
  /// stored; given to the progress callback, not to `reports`).
  bool warm_start_only = false;
};

/// The target statistics of a step into `rep` (samples, dropped, min, mean and max of the
/// valid targets).
void SummariseTargets(const Eigen::Ref<const Eigen::VectorXd>& targets,
                      const std::vector<TargetStatus>& status, AdpStepReport* rep);

/// The end of one step of Algorithm 1, shared by TrainAdp and the distributed coordinator so
/// both run the same arithmetic: the target statistics into `rep`, then FitStep warm-started
/// from phi_{k+1} in `set` (or from `warm_without_net` when the set has no network k+1: the
/// first step before an exact tail), stored as phi_k. `threads` as in FitStep.
void FitAndStoreStep(const ProblemConfig& config, Mode mode, int k,
                     const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                     const Eigen::Ref<const Eigen::VectorXd>& targets,
                     const std::vector<TargetStatus>& status, AdpModelSet* set,
                     AdpStepReport* rep, int threads = 1, const Mlp* warm_without_net = nullptr);

using AdpProgress = std::function<void(const AdpStepReport& report, int steps_total)>;

/// Algorithm 1 in one process; `threads` for the targets and the fits. With
/// adp.focus_passes > 0, after the uniform pass the controller (ClosedLoopOptionsFrom the
/// config) is run from x0 and Algorithm 1 is run again on samples focused on its trajectory
/// (FocusOn), focus_passes times; the models are the last pass's. A pass whose run misses the
/// terminal set ends the passes (its models are kept). `reports` gets every pass's steps.
/// With adp.exact_tail_steps > 0 the tail is solved first (SolveExactTail, `tail_progress`
/// per step) and every pass trains the steps before it; with warm starts the tail's steps
/// are fitted too, as warm starts only (AdpStepReport::warm_start_only; progress counts N
/// fits, else tail_start()).
AdpModelSet TrainAdp(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                     int threads, std::vector<AdpStepReport>* reports,
                     const AdpProgress& progress = {}, const DpProgress& tail_progress = {});

/// TrainAdp with its exact tail given: `tail` must be SolveExactTail of this model, reach and
/// mode (null when adp.exact_tail_steps = 0; std::invalid_argument otherwise, as
/// TrainAdpPass). The tail does not depend on adp.seed, so runs of several seeds of one
/// problem can solve it once; the models are the same bits as TrainAdp's.
AdpModelSet TrainAdpWithTail(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                             int threads, const std::shared_ptr<const DpValueFunction>& tail,
                             std::vector<AdpStepReport>* reports,
                             const AdpProgress& progress = {});

/// One pass of Algorithm 1 (k = N-1 .. 0, or tail->first_step() - 1 .. 0 with an exact tail,
/// which the set then holds) on samples drawn with `focus` (may be null: uniform, the
/// paper); reports and progress as TrainAdp, tagged with `pass`. `tail` must be the config's
/// (SolveExactTail; null when adp.exact_tail_steps = 0): std::invalid_argument otherwise.
AdpModelSet TrainAdpPass(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                         int threads, const SampleFocus* focus, int pass,
                         std::vector<AdpStepReport>* reports, const AdpProgress& progress = {},
                         const std::shared_ptr<const DpValueFunction>& tail = nullptr);

/// The LM options Algorithm 1 uses for a config.
LmTrainerOptions TrainerOptions(const AdpOptions& adp);

}  // namespace powerflex
