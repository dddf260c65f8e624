#pragma once
// powerflex-coordinator --service: the long-running training service. It takes jobs at run
// time from the job_request topic (JobRequestMsg: submit a whole JobSpec, or cancel), admits
// them within named bounds (jobs queued, the idl::Limits of a job) or refuses them with the
// reason on job_progress, trains up to max_running at once over one shared pool of workers
// (service::TrainingPool: the fits on the workers, each job's models the bits of `powerflex
// solve`), writes each job's directory under the state directory as the one-job coordinator
// does (checkpoints, fits.csv, reach.csv, model_set.json, summary.json), and serves the inputs
// and models of its running jobs and of the --retain-finished jobs that ended last to late
// joiners (TRANSIENT_LOCAL; each job has writers of its own). An older job is retired: its
// writers are deleted, so that no process keeps its samples any more (the service's histories,
// the workers' caches: service::JobCache), and submitted again with the same content (a new
// request) it is served again from its checkpoints. So the service's memory, and every
// worker's, is bounded by the jobs served, not by every job ever trained (issue 16). Restarted
// on the same state directory, it takes every job up again in submission order: unfinished
// ones resume from their checkpoints (bit-identical), the --retain-finished finished ones
// submitted last are served again, older finished ones are retired.
//
// State directory: jobs/<job id>/ per job, with request.cdr (the submitted JobSpec, CDR as on
// the wire), requests (the request ids taken for it, one per line: a request delivered again
// is not a new one), cancelled (present once cancelled) and the job directory's files.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include <spdlog/spdlog.h>

#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/service/scheduler.h"

namespace powerflex::coordinator {

struct ServiceOptions {
  dds::NodeOptions node;
  std::string state_dir;            ///< created if needed
  int max_running = 4;              ///< jobs trained at once, [1, 1000]
  int max_queued = 64;              ///< jobs waiting to start beyond max_running, [0, 100000];
                                    ///< more are refused
  int retain_finished = 16;         ///< ended jobs still served, the last to end, [0, 100000]
  int threads = 1;                  ///< for R(k)
  service::SchedulerOptions scheduler;
  idl::Limits limits;               ///< what one job may be
  double worker_lease_s = 3.0;
  std::string log_level = "info";
  /// Progress output; null: none. Not owned.
  runtime::Reporter* reporter = nullptr;
  /// --health-file; null: none. States "starting", then "serving" (ready). Not owned.
  runtime::HealthFile* health = nullptr;
};

class DdsTransport;

class ServiceApp {
 public:
  /// Throws std::invalid_argument for options out of range.
  explicit ServiceApp(const ServiceOptions& options);
  ~ServiceApp();
  ServiceApp(const ServiceApp&) = delete;
  ServiceApp& operator=(const ServiceApp&) = delete;

  /// Serves until Stop() (or SIGINT/SIGTERM); 0.
  int Run();
  void Stop();

 private:
  struct Job;
  bool Stopping() const;
  void Recover();
  void TakeRequests();
  void Submit(const idl::JobRequest& request, const msg::JobSpec& spec, const std::string& sender);
  void Cancel(const std::string& job_id, const std::string& sender);
  void StartQueued();
  void Start(Job* job);
  void Finish(Job* job);
  void Fail(Job* job, const std::string& why);
  /// A job has just ended (done, failed or cancelled): its writers move to the served
  /// partition, its end is published and the jobs beyond --retain-finished are retired.
  void Ended(Job* job);
  /// After a job ended: the ended jobs beyond the retain_finished that ended last are retired.
  void Retain();
  void Retire(Job* job);
  void AddRequestId(Job* job, std::uint64_t request_id);
  /// The job's progress (at most once a second unless forced).
  void Publish(Job& job, bool force);
  void PublishRefusal(const std::string& job_id, int steps, const std::string& why);
  int Running() const;
  int Queued() const;

  ServiceOptions opt_;
  std::shared_ptr<spdlog::logger> log_;
  runtime::Reporter no_output_;
  runtime::Reporter& rep_;
  std::atomic<bool> stop_{false};
  std::mutex node_mu_;
  std::unique_ptr<dds::Node> node_;
  std::unique_ptr<dds::Writer<msg::JobProgressMsg>> progress_writer_;
  std::unique_ptr<dds::Reader<msg::JobRequestMsg>> request_reader_;
  std::unique_ptr<DdsTransport> transport_;
  struct Pool;
  std::unique_ptr<Pool> pool_;
  std::map<std::string, std::unique_ptr<Job>> jobs_;
  std::uint64_t next_order_ = 1;
  std::uint64_t next_end_ = 1;  ///< the order in which jobs end (Retain)
};

}  // namespace powerflex::coordinator
