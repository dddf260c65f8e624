#pragma once
// A worker's tasks: each received TaskMsg validated against the job (JobIntake), held until
// its inputs (R(k+1), phi_{k+1}) are there, computed (a targets task with
// ComputeBellmanTargets, Eq. (36); a fit task with PrepareFit and FitMember, warm-started from
// the phi_{k+1} received) and answered with a ResultMsg; a task whose inputs do not come within the timeout is answered
// with kResultMissingInputs (the coordinator re-assigns it), one of no job is dropped. Time
// is read from a service::Clock, so the tests (tests/intake) drive the timeout.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <set>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>

#include "powerflex/idl/inbox.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/runtime/log.h"
#include "powerflex/service/clock.h"
#include "powerflex/service/job_intake.h"

namespace powerflex::service {

struct TaskProcessorOptions {
  std::string worker_id;                   ///< tasks addressed to another worker are ignored
  int threads = 1;                         ///< of ComputeBellmanTargets, [1, 256]
  double missing_inputs_timeout_s = 60.0;  ///< > 0
  std::size_t max_pending = 10000;         ///< tasks held; more are dropped, [1, 10^7]
  /// Of those, tasks of a job not (yet) known; more are dropped at once, [1, 10^7].
  std::size_t max_unknown_job = 1000;
};

class TaskProcessor {
 public:
  /// Throws std::invalid_argument on options out of range or a null argument.
  TaskProcessor(TaskProcessorOptions options, const Clock* clock, runtime::DropCounter* drops,
                std::shared_ptr<spdlog::logger> log);

  /// Takes the tasks that arrived (up to max_pending held); those addressed to another worker
  /// are ignored, not counted as drops (every worker receives every task).
  void Take(idl::Inbox<msg::TaskMsg>& tasks);
  /// Computes every held task whose inputs are there, in arrival order, and answers it on
  /// `results`; keeps the others until their timeout. `find` gives the intake of a task's job
  /// (null: not known, the task waits). `after_task` (optional) is called after each answered
  /// task with its job id and the tasks still held. Returns the tasks computed.
  using JobLookup = std::function<const JobIntake*(const std::string& job_id)>;
  int Process(const JobLookup& find, idl::Outbox<msg::ResultMsg>& results,
              const std::function<void(const std::string& job_id, std::size_t held)>& after_task = {});
  /// The same for a worker of one job.
  int Process(const JobIntake& intake, idl::Outbox<msg::ResultMsg>& results);
  /// The jobs of the tasks held.
  std::set<std::string> held_jobs() const;

  std::size_t held() const { return pending_.size(); }
  std::uint64_t done() const { return done_; }
  /// Of done(), the fit tasks.
  std::uint64_t fits_done() const { return fits_done_; }

 private:
  struct Pending {
    msg::TaskMsg task;
    TimePoint received;
    std::string sender;
  };
  bool TimedOut(const Pending& p) const;
  /// The answer to a fit task whose inputs are there (an error result if the fit throws).
  msg::ResultMsg Fit(const JobIntake& intake, const msg::TaskMsg& t, TimePoint t0) const;

  TaskProcessorOptions options_;
  const Clock* clock_;
  runtime::DropCounter* drops_;
  std::shared_ptr<spdlog::logger> log_;
  std::deque<Pending> pending_;
  std::uint64_t done_ = 0;
  std::uint64_t fits_done_ = 0;
};

}  // namespace powerflex::service
