#pragma once
// The coordinator's scheduling of one step (DESIGN.md section 5), in two phases. Targets: the
// h sample states are cut into tasks, tasks are assigned explicitly to live workers by load, a
// task whose worker is lost or whose deadline passes is re-assigned, the first valid result of
// each task is kept, and the targets are assembled by sample index. Fit (BeginFit, when the
// workers fit): one task per ensemble member, scheduled the same way, each result kept by
// member. So the outcome does not depend on how many workers there were, who did what, or in
// which order the results came.
//
// StepScheduler is a plain single-threaded class: it does no I/O and reads time only from the
// injected Clock. The caller (RunDistributedTraining) moves messages between it and the
// transport.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/service/clock.h"
#include "powerflex/service/transport.h"

namespace powerflex::service {

struct SchedulerOptions {
  /// Samples per task, [1, 100000] (idl::Limits::max_states_per_task). The last task of a
  /// step holds the remainder.
  int task_size = 100;
  /// Tasks in flight per worker thread, [1, 1000]: a worker with T threads holds at most
  /// in_flight_per_thread * T tasks, so it always has the next one queued.
  int in_flight_per_thread = 2;
  /// Time after dispatch at which a task without result is given to another worker (its
  /// attempt + 1), > 0. Generous by default: a slow worker costs time, a lost one is
  /// usually detected earlier by liveliness.
  Duration task_deadline = std::chrono::seconds(120);
  /// Error results (status_code != 0) one task may collect before the step fails, [1, 1000].
  int max_task_errors = 20;
  /// Accept a result of an older attempt of a task that has no result yet (a slow worker's
  /// answer arriving after its deadline). It is the same computation as the newer attempt
  /// (targets are a pure function of the states), so this only saves time. When false such
  /// results are dropped and counted as stale.
  bool accept_older_attempts = true;
  /// Id of the first task; later tasks count up from it, across steps. A coordinator starts
  /// from a random value in the upper 32 bits, so the task ids of a restarted or another
  /// coordinator on the same topics never collide with its own (a worker's or the DDS
  /// history's leftovers are then "never issued", not mistaken for an answer). >= 1.
  std::uint64_t first_task_id = 1;

  /// False (and *error names the field, its value and the range) if a field is out of range.
  bool IsValid(std::string* error) const;
};

/// Results dropped or actions taken, cumulative over the scheduler's life.
struct SchedulerCounters {
  std::int64_t tasks_sent = 0;           ///< assignments handed out (first dispatches + reassignments)
  std::int64_t results_accepted = 0;     ///< one per task
  std::int64_t older_attempts_accepted = 0;  ///< accepted results of a superseded attempt
  std::int64_t duplicates = 0;           ///< dropped: the task already had its result
  std::int64_t stale = 0;                ///< dropped: another step, or an older attempt (option off)
  std::int64_t mismatched = 0;           ///< dropped: wrong job, unknown task id, attempt never
                                         ///< issued, first_sample or sizes unlike the task
  std::int64_t error_results = 0;        ///< status_code != 0 (the task is re-assigned)
  std::int64_t reassigned_lost = 0;      ///< tasks taken back from a lost worker
  std::int64_t reassigned_deadline = 0;  ///< tasks whose deadline passed
};

/// What Progress() reports about one worker.
struct WorkerLoad {
  int threads = 1;
  int in_flight = 0;
  int max_in_flight = 1;
  std::int64_t tasks_done = 0;  ///< accepted results it computed (this step)
};

/// Where a step is.
struct StepProgress {
  std::string job_id;
  int step = -1;
  int tasks_total = 0;
  int tasks_done = 0;
  int tasks_in_flight = 0;
  int tasks_pending = 0;  ///< waiting for a worker
  int samples_total = 0;
  int samples_done = 0;
  TaskKind phase = TaskKind::kTargets;  ///< kFit: the tasks are the members' fits
  /// Tasks remain but no worker is live: the step waits until one appears.
  bool waiting_for_workers = false;
  std::map<std::string, WorkerLoad> workers;  ///< live workers, by id
  SchedulerCounters counters;

  /// One line, e.g. "step 12: 7/10 tasks, 2 in flight, 2 workers",
  /// "step 12: 7/10 tasks, waiting for workers" or "step 12 fit: 1/5 members, 2 in flight,
  /// 2 workers".
  std::string Describe() const;
};

/// What OnResult did with an outcome.
enum class ResultDisposition {
  kAccepted,
  kDuplicate,
  kStale,
  kMismatched,
  kErrorReassigned,  ///< an error result: the task goes back to the queue
};
const char* ToString(ResultDisposition d);

class StepScheduler {
 public:
  /// Throws std::invalid_argument with the IsValid message if the options are not valid.
  /// `clock` must outlive the scheduler.
  StepScheduler(const SchedulerOptions& options, const Clock& clock);

  /// Starts a step: cuts the samples (one per column, sample l is column l) into tasks of
  /// options.task_size. The previous step's state is dropped (its late results count as
  /// stale). Throws std::invalid_argument if job_id is empty, step < 0 or there is no sample.
  void BeginStep(const std::string& job_id, int step, Eigen::Matrix3Xd states);

  /// Starts the step's fit phase once its targets are Complete(): one fit task per ensemble
  /// member 0 .. members - 1 (new task ids), carrying all of the step's samples, targets and
  /// statuses; a result is accepted only with `params` values. Throws std::logic_error
  /// before the targets are complete and std::invalid_argument for members or params < 1.
  void BeginFit(int members, int params);
  /// The phase the step is in (kTargets after BeginStep, kFit after BeginFit).
  TaskKind phase() const { return phase_; }

  /// The directory's view: workers in `live` are added or updated (threads, state); known
  /// workers missing from it are lost (OnWorkerLost).
  void UpdateWorkers(const std::vector<WorkerInfo>& live);
  /// A worker's liveliness was lost: its in-flight tasks go back to the queue (attempt + 1 at
  /// their next dispatch) and it gets nothing until UpdateWorkers lists it again. Unknown ids
  /// are ignored.
  void OnWorkerLost(const std::string& worker_id);

  /// Re-queues tasks whose deadline passed, then assigns queued tasks (lowest task id first)
  /// to live, non-stopping workers below their in-flight limit, each to the worker with the
  /// lowest load in_flight / max_in_flight (ties: fewer in flight, then id). A task does not
  /// go back to a worker that missed its deadline or answered it with an error while another
  /// worker is live. Returns the assignments to send, at most `max_tasks`. Empty when the
  /// step is complete or failed. `pool` (for a pool shared by several jobs; may be null):
  /// worker id -> tasks in flight there over the whole pool, this job's included; it is the
  /// load and limit of each worker then, and it is updated for the tasks handed out.
  std::vector<TaskAssignment> Dispatch(
      std::size_t max_tasks = std::numeric_limits<std::size_t>::max(),
      std::map<std::string, int>* pool = nullptr);
  /// This job's tasks in flight, by worker (live workers with at least one).
  std::map<std::string, int> InFlightByWorker() const;

  /// Takes an outcome. Checked against the issued task: job, step, task id, attempt <= the
  /// issued one, first_sample and, for status_code 0, the sizes of the three sequences equal
  /// to the task's count (the transport validated the values already).
  ResultDisposition OnResult(const TaskOutcome& outcome);

  /// Every task has its result.
  bool Complete() const;
  /// A task collected max_task_errors error results; failure() says which and why.
  bool Failed() const { return !failure_.empty(); }
  const std::string& failure() const { return failure_; }

  StepProgress Progress() const;
  const SchedulerOptions& options() const { return options_; }

  /// The step's samples and, once Complete(), the assembled outputs by sample index.
  const Eigen::Matrix3Xd& states() const { return states_; }
  const Eigen::VectorXd& targets() const { return targets_; }
  const std::vector<Input>& argmin() const { return argmin_; }
  const std::vector<TargetStatus>& status() const { return status_; }
  /// Once the fit phase is Complete(): each member's parameters and fit summary, by member.
  const std::vector<Eigen::VectorXd>& member_params() const { return member_params_; }
  const std::vector<FitSummary>& member_fits() const { return member_fits_; }

 private:
  enum class TaskState { kPending, kInFlight, kDone };
  struct Task {
    std::uint64_t id = 0;
    int first_sample = 0;
    int count = 0;
    int member = 0;       ///< fit tasks
    TaskState state = TaskState::kPending;
    int attempt = -1;     ///< last issued attempt; -1 before the first dispatch
    std::string worker;   ///< holder while in flight
    TimePoint deadline{};
    int errors = 0;
    std::set<std::string> avoid;  ///< missed its deadline or answered with an error
  };
  struct Worker {
    WorkerInfo info;
    int in_flight = 0;
    std::int64_t done = 0;
  };

  int MaxInFlight(const Worker& w) const;
  void Requeue(Task* task);
  Task* FindTask(std::uint64_t id);

  SchedulerOptions options_;
  const Clock& clock_;
  std::uint64_t next_task_id_;
  std::string job_id_;
  int step_ = -1;
  Eigen::Matrix3Xd states_;
  Eigen::VectorXd targets_;
  std::vector<Input> argmin_;
  std::vector<TargetStatus> status_;
  TaskKind phase_ = TaskKind::kTargets;
  int fit_params_ = 0;
  std::pair<std::uint64_t, std::uint64_t> targets_ids_{0, 0};  ///< [first, end) in the fit phase
  std::vector<Eigen::VectorXd> member_params_;
  std::vector<FitSummary> member_fits_;
  std::vector<Task> tasks_;  ///< by id - first id of the phase
  int tasks_done_ = 0;
  int samples_done_ = 0;
  std::map<std::string, Worker> workers_;
  SchedulerCounters counters_;
  std::string failure_;
};

}  // namespace powerflex::service
