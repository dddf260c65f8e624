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
#include "powerflex/service/job_training.h"
#include "powerflex/service/scheduler.h"
#include "powerflex/service/transport.h"

namespace powerflex::service {

/// The transport the loop uses; all four must be set and outlive the call.
struct ServiceTransport {
  TaskSink* tasks = nullptr;
  ResultSource* results = nullptr;
  WorkerDirectory* workers = nullptr;
  ModelPublisher* models = nullptr;
};

/// Algorithm 1 over the transport for one job: a JobTraining alone in a TrainingPool, polled
/// until it is done. `resume` (may be null): a set of this job whose steps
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
