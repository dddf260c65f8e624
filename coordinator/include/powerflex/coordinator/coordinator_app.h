#pragma once
// powerflex-coordinator: owns one job (config + cycle + mode). Computes R(N) .. R(0) and
// publishes them with the job, walks k = N-1 .. 0 dispatching the sampled states to the live
// workers (service::RunDistributedTraining), fits and publishes phi_k, and writes the job
// directory: summary.json (with the same model_digest as `powerflex solve --method adp`),
// model_set.json, fits.csv, reach.csv. It then keeps serving the models (TRANSIENT_LOCAL) to
// late joiners until stopped, unless --exit-when-done.

#include <fstream>
#include <memory>
#include <optional>
#include <string>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/adp.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/node.h"
#include "powerflex/idl/conversion.h"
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
  int threads = 1;                  ///< for R(k) and the fits (workers have the rest)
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

/// Loads the checkpoints job_dir/steps/phi_k.json for k = N-1 down to the first missing or
/// refused one (a refused file is renamed to .corrupt and logged), removes the checkpoints
/// below that gap and leftover .tmp files, and returns how many steps were loaded into *set.
int LoadCheckpoints(const std::string& job_dir, const std::string& config_digest,
                    const std::string& cycle_digest, AdpModelSet* set, spdlog::logger& log);

/// Rewrites fits.csv with the header and the complete rows of the steps `resumed` holds, and
/// returns it open for appending the rest.
std::ofstream OpenFitsCsv(const std::string& path, const AdpModelSet& resumed);

/// Runs the job; returns the process exit code (0 done, 1 failed).
int RunCoordinator(const CoordinatorOptions& options);

}  // namespace powerflex::coordinator
