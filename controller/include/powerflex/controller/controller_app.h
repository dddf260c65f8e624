#pragma once
// powerflex-controller: subscribes to a job's models (TRANSIENT_LOCAL: a controller started
// after training still gets every step), runs Algorithm 2 on the job's cycle once every step it
// needs is there, and writes trajectory.csv and summary.json exactly as `powerflex solve`.
// While it runs it swaps in a newer model version as soon as that version is complete; every
// decision uses one version only (the swap happens between decisions).

#include <string>

#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/node.h"

namespace powerflex::controller {

struct ControllerOptions {
  dds::NodeOptions node;
  std::string job_id;             ///< the job to drive (IsValidId)
  std::string out_dir;            ///< trajectory.csv, summary.json
  double step_period_s = 0.0;     ///< wall time per control step (0: as fast as possible)
  double wait_timeout_s = 0.0;    ///< give up waiting for the models after this (0: never)
  std::string log_level = "info";
  /// Progress output (--quiet, --json, terminal or plain); null: none. Not owned.
  runtime::Reporter* reporter = nullptr;
  /// --health-file; null: none. Not owned. States: "waiting_for_models" (not ready), then,
  /// once a complete model set is held, "driving" and "done" (ready); the owner's Stop()
  /// writes "stopped".
  runtime::HealthFile* health = nullptr;
};

/// Returns the process exit code: 0 done (feasible), 3 done but infeasible, 1 failure or
/// timeout, 130 stopped by a signal before finishing.
int RunController(const ControllerOptions& options);

}  // namespace powerflex::controller
