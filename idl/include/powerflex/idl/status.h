#pragma once
// The status messages (no core counterpart) (conversion.h says how the functions behave).

#include <string>

#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// worker_id IsValidId, threads in [1, limits.max_threads], state one of idle/busy/stopping,
/// in_flight >= 0, job_id empty or IsValidId.
ValidationResult ValidateWorkerStatusMsg(const msg::WorkerStatusMsg& m, const Limits& limits = {});

/// job_id == expected_job_id, steps_total in [1, limits.max_steps], step in [0, steps_total]
/// (steps_total: no step started yet), tasks_done <= tasks_total, workers >= 0, last_fit_rmse
/// and eta_s NaN (unknown) or finite and >= 0, state one of starting/training/done/failed.
ValidationResult ValidateJobProgressMsg(const msg::JobProgressMsg& m,
                                        const std::string& expected_job_id,
                                        const Limits& limits = {});

}  // namespace powerflex::idl
