#pragma once
// powerflex-controller --online: a vehicle on the road that replans as it drives (core/online.h
// says what it does). It drives the whole road on a clock (real time, or --time-scale times
// faster); every T seconds it submits the next H seconds of its plan to the training service
// (powerflex-coordinator --service) as a job of its own on job_request, keeps driving on the
// sets it holds, and uses a horizon's models from the first step after all of them arrived on
// the model topic (each set checked as JobIntake checks a job's models). R(k) of each horizon
// is computed here from its plan (the same bits as the service's). Writes trajectory.csv,
// horizons.csv (per horizon: submission, arrival, steps driven) and summary.json (Fuel_comp,
// fallback share by reason, time to a complete set p50/p99, the real-time margin).

#include <string>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/mode.h"
#include "powerflex/core/online.h"
#include "powerflex/dds/node.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/health.h"

namespace powerflex::controller {

struct OnlineControllerOptions {
  dds::NodeOptions node;
  std::string log_level = "info";
  std::string out_dir;
  ProblemConfig config;      ///< of every horizon's job (kappa resolved on the road if unset)
  DriveCycle road;           ///< what the car must really drive
  EngineMapData engine;
  Mode mode = Mode::kFlexible;
  OnlineOptions online;      ///< horizon and renewal in steps, the plans' error
  HorizonEnd horizon_end = HorizonEnd::kValue;  ///< the intermediate horizons' terminal cost
  double time_scale = 1.0;   ///< drive seconds per wall second, (0, 1000]
  std::string job_prefix;    ///< horizon r is job "<prefix>-h<r>"
  double connect_timeout_s = 30.0;  ///< for a training service to be there
  int threads = 1;           ///< the rollout's simulations and R(k)
  runtime::Reporter* reporter = nullptr;  ///< not owned; null: none
  runtime::HealthFile* health = nullptr;  ///< not owned; null: none
};

/// Exit codes: 0 done (the road's end in the terminal set), 3 done but outside it, 1 no
/// service or a failure, 130 stopped by a signal.
int RunOnlineController(const OnlineControllerOptions& options);

}  // namespace powerflex::controller
