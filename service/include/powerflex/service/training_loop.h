#pragma once
// The coordinator's backward walk (Algorithm 1 distributed, DESIGN.md section 5): for
// k = N-1 .. 0, DrawSamples, the targets from the workers through a StepScheduler, the fit
// (by default a fit task per ensemble member on the workers, FitMember; or the coordinator's
// own FitStep), publish phi_k. The arithmetic is TrainAdp's (adp.h) step for step, the targets
// are assembled by sample index and the members by index, so the models are bit-identical to
// TrainAdp's whatever the number of workers, their threads, lost workers, who fitted what or
// the order of the results.

#include <cstdint>
#include <functional>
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

/// The transport the loop uses; all four must be set and outlive the call.
struct ServiceTransport {
  TaskSink* tasks = nullptr;
  ResultSource* results = nullptr;
  WorkerDirectory* workers = nullptr;
  ModelPublisher* models = nullptr;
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
/// adp.exact_tail_steps). The coordinator refuses such a job, and so does
/// RunDistributedTraining.
std::string InProcessOnlyOption(const ProblemConfig& config);

/// Algorithm 1 over the transport. `resume` (may be null): a set of this job whose steps
/// N-1 .. k+1 are done (e.g. loaded from checkpoints); those are taken as they are,
/// republished, and training starts at k. Throws std::invalid_argument for invalid options,
/// a missing transport, a resume set of another shape or an InProcessOnlyOption;
/// std::runtime_error if some R(k) is empty (as TrainAdp) or a step fails (a task collected
/// max_task_errors error results).
/// `reports` (may be null) receives one report per trained step, as TrainAdp's.
AdpModelSet RunDistributedTraining(const VehicleModel& model, const ReachableSets& reach,
                                   Mode mode, const DistributedTrainingOptions& options,
                                   const ServiceTransport& transport, const Clock& clock,
                                   std::vector<AdpStepReport>* reports = nullptr,
                                   const DistributedCallbacks& callbacks = {},
                                   const AdpModelSet* resume = nullptr);

}  // namespace powerflex::service
