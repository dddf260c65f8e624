#pragma once
// One job's backward walk (Algorithm 1 distributed, DESIGN.md section 5) as a state machine,
// so that one loop can move several jobs over one pool of workers (training_pool.h): for
// k = N-1 .. 0, DrawSamples and the targets through the job's StepScheduler, then the fit (a
// fit task per ensemble member on the workers, FitMember, merged here by CombineMembers; or
// this process's own FitStep), then phi_k published. The arithmetic is TrainAdp's (adp.h) step
// for step, the targets are assembled by sample index and the members by index, so the
// models are bit-identical to TrainAdp's whatever the number of workers, their threads, lost
// workers, who fitted what, the other jobs in the pool or the order of the results.
//
// JobTraining does no I/O and owns no transport: the pool moves its tasks and results, and
// its models go out through the ModelPublisher it is given.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/service/clock.h"
#include "powerflex/service/scheduler.h"
#include "powerflex/service/transport.h"

namespace powerflex::service {

struct DistributedTrainingOptions {
  std::string job_id = "job";      ///< non-empty; put in every task and model
  std::uint64_t model_version = 1; ///< version of the published models, >= 1
  SchedulerOptions scheduler;
  /// Longest wait for results before the loop looks at workers and deadlines again, > 0.
  Duration poll_interval = std::chrono::milliseconds(100);
  /// true: each step's fit is one task per ensemble member on the workers (the coordinator
  /// only prepares the problem and merges the members); false: the coordinator fits.
  bool fits_on_workers = true;
  /// Threads of the coordinator's own fits, >= 1 (the models do not depend on it).
  int fit_threads = 1;

  /// False (and *error names the field, its value and the constraint) if not valid.
  bool IsValid(std::string* error) const;
};

struct DistributedCallbacks {
  /// After each dispatch round, before waiting: where the step is (progress display,
  /// "waiting for workers", JobProgressMsg).
  std::function<void(const StepProgress&)> on_poll;
  /// After each step is fitted, before it is published (the coordinator checkpoints on
  /// publish, so what this writes is on disk first), as TrainAdp's progress.
  AdpProgress on_step;
  /// Polled once per round; true: return the (incomplete) set at once.
  std::function<bool()> should_stop;
};

/// Empty if the distributed training trains `config` as TrainAdp would; otherwise why not,
/// naming the key (the options that only `powerflex solve` trains: adp.focus_passes,
/// adp.exact_tail_steps). The coordinator refuses such a job, and so does JobTraining.
std::string InProcessOnlyOption(const ProblemConfig& config);

class JobTraining {
 public:
  /// Checks the job and starts it: `resume` (may be null) is a set of this job whose steps
  /// N-1 .. k+1 are done (e.g. loaded from checkpoints); those are taken as they are,
  /// republished, and training starts at k. model, reach, clock and models must outlive the
  /// object; `reports` (may be null) receives one report per trained step, as TrainAdp's.
  /// Throws std::invalid_argument for invalid options, a null publisher, a resume set of
  /// another shape or an InProcessOnlyOption; std::runtime_error if R(k) is empty.
  JobTraining(const VehicleModel& model, const ReachableSets& reach, Mode mode,
              const DistributedTrainingOptions& options, ModelPublisher* models,
              const Clock& clock, std::vector<AdpStepReport>* reports = nullptr,
              AdpProgress on_step = {}, const AdpModelSet* resume = nullptr);

  const std::string& job_id() const { return options_.job_id; }
  const DistributedTrainingOptions& options() const { return options_; }
  /// The current step's scheduler (the pool dispatches from it and gives it the results).
  StepScheduler& scheduler() { return scheduler_; }
  const StepScheduler& scheduler() const { return scheduler_; }

  /// Moves the job on while its current phase is complete: after the targets the fit
  /// (BeginFit, or the fit here), after the fit phi_k stored, reported and published and the
  /// next step begun. Throws std::runtime_error if the scheduler failed (scheduler().failure())
  /// or a step's fit throws; the job is then dead.
  void Advance();

  /// Every step is trained (set() is complete).
  bool Done() const { return step_ < 0; }
  /// The step being trained (-1 when done) and the steps of N trained so far, resumed ones
  /// included.
  int step() const { return step_; }
  int steps_trained() const;
  int steps_resumed() const { return resumed_; }
  const AdpModelSet& set() const { return set_; }

 private:
  void BeginStep();
  void FinishStep();

  const VehicleModel& model_;
  const ReachableSets& reach_;
  Mode mode_;
  DistributedTrainingOptions options_;
  ModelPublisher* models_;
  const Clock& clock_;
  std::vector<AdpStepReport>* reports_;
  AdpProgress on_step_;
  AdpModelSet set_;
  StepScheduler scheduler_;
  int step_ = -1;
  int resumed_ = 0;
  AdpStepReport rep_;                  ///< of the current step
  std::optional<FitProblem> problem_;  ///< the current step's fit, while on the workers
  TimePoint t_step_{};
  TimePoint t_fit_{};
};

}  // namespace powerflex::service
