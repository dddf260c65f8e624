#pragma once
// Several jobs (JobTraining) trained at once over one shared pool of workers, in one loop
// (DESIGN.md section 5): each round tells every job which workers are lost and live, hands
// out tasks one at a time in turn over the jobs (the job after the one that started the last
// round goes first), each to the worker with the lowest load counting every job's tasks on
// it, then waits for results and gives each to its job (by job id), and moves every job on.
// So a worker never holds more than its limit (SchedulerOptions::in_flight_per_thread times
// its threads) over all jobs, and no job starves another. A job that fails (a task failed
// too often, an empty R(k)) is taken out with its reason; the others go on.
//
// The pool does no I/O of its own and reads time only through the transport. Each job's
// models are the bits they would be alone (JobTraining).

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "powerflex/service/job_training.h"
#include "powerflex/service/transport.h"

namespace powerflex::service {

/// The transport the pool uses; tasks, results and workers must be set and outlive the pool
/// (each job publishes its models through its own ModelPublisher).
struct PoolTransport {
  TaskSink* tasks = nullptr;
  ResultSource* results = nullptr;
  WorkerDirectory* workers = nullptr;
};

/// A job that left the pool in the last Poll.
struct PoolEvent {
  std::string job_id;
  bool failed = false;
  std::string failure;  ///< why, when failed
};

class TrainingPool {
 public:
  /// Throws std::invalid_argument for a null interface or a poll interval <= 0.
  TrainingPool(const PoolTransport& transport, Duration poll_interval);

  /// A job joins the pool (it gets tasks from the next round). `on_poll` (optional) is called
  /// after each dispatch round with the job's progress. Throws std::invalid_argument if a job
  /// of that id is in the pool.
  void Add(std::unique_ptr<JobTraining> job,
           std::function<void(const StepProgress&)> on_poll = {});
  /// The job of that id in the pool, or null.
  JobTraining* Find(const std::string& job_id);
  /// Takes a job out (cancelled): its tasks in flight are forgotten and their results, when
  /// they come, are counted as foreign. Null if no such job.
  std::unique_ptr<JobTraining> Remove(const std::string& job_id);
  /// Jobs in the pool, by id.
  std::vector<std::string> JobIds() const;
  bool empty() const { return jobs_.empty(); }

  /// One round (see the file comment). Returns the jobs that finished or failed in it; a
  /// finished job stays in the pool (Find gives its set) until Remove, a failed one is
  /// removed. Waits at most the poll interval for results.
  std::vector<PoolEvent> Poll();

  /// Results for no job of the pool (cancelled, finished, another coordinator's), dropped.
  std::int64_t foreign_results() const { return foreign_results_; }

 private:
  struct Entry {
    std::unique_ptr<JobTraining> job;
    std::function<void(const StepProgress&)> on_poll;
    bool reported_done = false;
  };
  void DispatchInTurn();

  PoolTransport transport_;
  Duration poll_interval_;
  std::map<std::string, Entry> jobs_;
  std::size_t turn_ = 0;  ///< which job starts the next round's dispatch
  std::int64_t foreign_results_ = 0;
};

}  // namespace powerflex::service
