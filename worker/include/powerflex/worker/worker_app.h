#pragma once
// powerflex-worker: announces itself, takes the tasks addressed to it, of any job, computes
// them with the core on N OpenMP threads (Bellman targets, Eq. (36); or the fit of one
// ensemble member) and returns them. Each job, its R(k+1) and phi_{k+1} come from the job,
// reachable-set and model topics (RELIABLE + TRANSIENT_LOCAL, so a worker that joins late gets
// them) into service::JobCache (one JobIntake per job, bounded in jobs and bytes); the tasks
// go through service::TaskProcessor. This class is the DDS wiring, the heartbeat and the
// status.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/runtime/log.h"
#include "powerflex/service/clock.h"
#include "powerflex/service/job_cache.h"
#include "powerflex/service/task_processor.h"
#include "powerflex/dds/job_readers.h"
#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"

namespace powerflex::worker {

struct WorkerOptions {
  dds::NodeOptions node;
  std::string worker_id;            ///< unique on the domain + prefix; IsValidId
  int threads = 1;                  ///< OpenMP threads for the targets, [1, 256]
  std::string job_id;               ///< empty: serve every job announced
  std::size_t cache_max_jobs = 256;                   ///< JobCacheOptions::max_jobs
  std::size_t cache_max_bytes = std::size_t{2} << 30;  ///< JobCacheOptions::max_bytes
  double status_period_s = 0.5;     ///< WorkerStatus heartbeat
  double missing_inputs_timeout_s = 60.0;  ///< a task waits this long for phi_{k+1}, R(k+1)
  std::string log_level = "info";
  /// --json status events and the final summary (runtime/console.h); null: none. Not owned.
  runtime::Reporter* reporter = nullptr;
  /// --health-file; null: none. Not owned. States: "starting" (not ready), then, once the
  /// DDS participant is up, "idle" or "working" (ready); the owner's Stop() writes "stopped".
  runtime::HealthFile* health = nullptr;
};

class WorkerApp {
 public:
  explicit WorkerApp(const WorkerOptions& options);  // throws naming the failed entity
  /// Runs until Stop() or SIGINT/SIGTERM.
  void Run();
  void Stop() { node_->Stop(); }
  std::uint64_t tasks_done() const { return tasks_done_.load(); }

 private:

  /// The jobs, their R(k) and models (JobCache).
  void PollInputs();
  /// Takes the tasks that arrived and computes those whose inputs are there (TaskProcessor).
  void ProcessTasks();
  void PublishStatus(const char* state);
  /// Health state and --json status events (at most one a second), from the main loop.
  void ReportStatus(bool force);

  WorkerOptions options_;
  std::shared_ptr<spdlog::logger> log_;
  std::unique_ptr<dds::Node> node_;
  runtime::DropCounter drops_;
  dds::JobInputReaders inputs_;
  std::unique_ptr<dds::Reader<msg::JobProgressMsg>> progress_reader_;  // ends retire jobs
  std::unique_ptr<dds::Reader<msg::TaskMsg>> task_reader_;
  std::unique_ptr<dds::Writer<msg::ResultMsg>> result_writer_;
  std::unique_ptr<dds::Writer<msg::WorkerStatusMsg>> status_writer_;
  std::unique_ptr<service::JobCache> cache_;
  service::SteadyClock clock_;
  std::unique_ptr<service::TaskProcessor> processor_;
  // Read by the heartbeat thread.
  std::atomic<std::uint64_t> tasks_done_{0};
  std::atomic<std::int32_t> in_flight_{0};
  std::atomic<bool> busy_{false};
  std::mutex status_mutex_;  ///< status_job_id_ and the status writer
  std::string status_job_id_;
  std::string reported_state_;
  std::uint64_t reported_tasks_ = 0;
  std::chrono::steady_clock::time_point reported_at_{};
  std::chrono::steady_clock::time_point last_task_at_{};  ///< end of the last computed task
  std::mutex heartbeat_mutex_;
  std::condition_variable heartbeat_cv_;
  bool heartbeat_stop_ = false;
};

}  // namespace powerflex::worker
