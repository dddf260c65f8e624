#include "powerflex/service/training_loop.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <stdexcept>
#include <memory>
#include <utility>

#include "powerflex/service/training_pool.h"

namespace powerflex::service {

AdpModelSet RunDistributedTraining(const VehicleModel& model, const ReachableSets& reach,
                                   Mode mode, const DistributedTrainingOptions& options,
                                   const ServiceTransport& transport, const Clock& clock,
                                   std::vector<AdpStepReport>* reports,
                                   const DistributedCallbacks& callbacks,
                                   const AdpModelSet* resume) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  if (transport.tasks == nullptr || transport.results == nullptr ||
      transport.workers == nullptr || transport.models == nullptr) {
    throw std::invalid_argument("RunDistributedTraining: the transport has a null interface");
  }
  auto job = std::make_unique<JobTraining>(model, reach, mode, options, transport.models, clock,
                                           reports, callbacks.on_step, resume);
  if (job->Done()) return job->set();
  TrainingPool pool({transport.tasks, transport.results, transport.workers},
                    options.poll_interval);
  const std::string id = job->job_id();
  pool.Add(std::move(job), callbacks.on_poll);
  for (;;) {
    if (callbacks.should_stop && callbacks.should_stop()) return pool.Find(id)->set();
    for (const PoolEvent& e : pool.Poll()) {
      if (e.failed) throw std::runtime_error(e.failure);
    }
    if (pool.Find(id)->Done()) return pool.Find(id)->set();
  }
}

}  // namespace powerflex::service
