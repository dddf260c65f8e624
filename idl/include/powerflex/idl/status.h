#pragma once
// The status messages (no core counterpart) (conversion.h says how the functions behave).

#include <string>

#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// worker_id IsValidId, threads in [1, limits.max_threads], state one of idle/busy/stopping,
/// in_flight >= 0, job_id empty or IsValidId.
ValidationResult ValidateWorkerStatusMsg(const msg::WorkerStatusMsg& m, const Limits& limits = {});

/// job_id == expected_job_id (empty: any IsValidId id), steps_total in [1, limits.max_steps]
/// ([0, ...] for a refused job), step in [0, steps_total] (steps_total: no step started yet),
/// tasks_done <= tasks_total, workers >= 0, last_fit_rmse and eta_s NaN (unknown) or finite
/// and >= 0, state one of queued/starting/training/done/failed/cancelled/refused.
ValidationResult ValidateJobProgressMsg(const msg::JobProgressMsg& m,
                                        const std::string& expected_job_id,
                                        const Limits& limits = {});

}  // namespace powerflex::idl
