#pragma once
// powerflex-coordinator: owns one job (config + cycle + mode). Computes R(N) .. R(0) and
// publishes them with the job, walks k = N-1 .. 0 dispatching the sampled states to the live
// workers (service::RunDistributedTraining), has phi_k fitted (by the workers, one task per
// ensemble member, or itself), publishes it, and writes the job
// directory: summary.json (with the same model_digest as `powerflex solve --method adp`),
// model_set.json, fits.csv, reach.csv. It then keeps serving the models (TRANSIENT_LOCAL) to
// late joiners until stopped, unless --exit-when-done.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <string>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/service/scheduler.h"

#include <spdlog/spdlog.h>

namespace powerflex::coordinator {

struct CoordinatorOptions {
  dds::NodeOptions node;
  ProblemConfig config;
  DriveCycle cycle;
  EngineMapData engine;
  Mode mode = Mode::kFlexible;
  std::string job_id;               ///< IsValidId
  std::string job_dir;              ///< created if needed
  std::uint64_t model_version = 1;  ///< version of the published models
  int threads = 1;                  ///< for R(k) and its own fits (workers have the rest)
  /// true: each step's fit is done by the workers, one task per ensemble member; false: by
  /// the coordinator (service::DistributedTrainingOptions::fits_on_workers).
  bool fits_on_workers = true;
  service::SchedulerOptions scheduler;
  /// Bounds a job must fit before it starts (samples, tasks, network size, steps).
  idl::Limits limits;
  double worker_lease_s = 3.0;      ///< no heartbeat for this long: the worker is lost
  bool exit_when_done = false;
  std::string log_level = "info";
  /// Progress output (--quiet, --json, terminal or plain); null: none. Not owned.
  runtime::Reporter* reporter = nullptr;
  /// --health-file; null: none. Not owned. States: "starting", "reachable_sets" (not ready),
  /// then, once the job is published, "training" / "waiting_for_workers" and "serving"
  /// (ready); the owner's Stop() writes "stopped".
  runtime::HealthFile* health = nullptr;
};

class DdsTransport;

/// The coordinator's process: one job from its options to its job directory. As Fast DDS's
/// examples structure theirs: the constructor checks the job (id, limits, options a
/// distributed job cannot have) and throws std::invalid_argument naming what is wrong; Run()
/// does the work and returns the exit code; Stop(), from any thread (or SIGINT/SIGTERM), ends
/// Run() at its next poll.
class CoordinatorApp {
 public:
  explicit CoordinatorApp(const CoordinatorOptions& options);
  ~CoordinatorApp();
  CoordinatorApp(const CoordinatorApp&) = delete;
  CoordinatorApp& operator=(const CoordinatorApp&) = delete;

  /// R(N) .. R(0), the job and its sets published, the training (service::
  /// RunDistributedTraining) with every step checkpointed, the job directory, then serving
  /// the models until stopped (unless exit_when_done). 0 done, 1 stopped before the end.
  int Run();
  void Stop();

 private:
  bool Stopping() const;
  void Health(const char* state, bool ready);
  void Beat();
  /// The job and R(0..N) on their topics (TRANSIENT_LOCAL: late joiners get them).
  void Announce(const ReachableSets& reach);
  /// The training loop over the workers and the job directory; the exit code.
  int Train(const ReachableSets& reach, DdsTransport* transport);
  void Serve(DdsTransport* transport);
  void PublishProgress(int step, std::uint64_t done, std::uint64_t total, int workers,
                       const char* state);

  CoordinatorOptions opt_;
  std::shared_ptr<spdlog::logger> log_;
  runtime::Reporter no_output_;
  runtime::Reporter& rep_;
  std::unique_ptr<VehicleModel> model_;
  std::atomic<bool> stop_{false};
  std::mutex node_mu_;  ///< node_ between Run() and Stop()
  // The node first: the writers are destroyed before it.
  std::unique_ptr<dds::Node> node_;
  std::unique_ptr<dds::Writer<msg::JobSpec>> job_writer_;
  std::unique_ptr<dds::Writer<msg::ReachLayerMsg>> reach_writer_;
  std::unique_ptr<dds::Writer<msg::JobProgressMsg>> progress_writer_;
  std::chrono::steady_clock::time_point t0_;
  std::chrono::steady_clock::time_point t_train_;
  double last_rmse_ = std::numeric_limits<double>::quiet_NaN();
  int steps_done_ = 0;
  int resumed_steps_ = 0;
};

}  // namespace powerflex::coordinator
