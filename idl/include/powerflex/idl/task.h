#pragma once
// A batch of states <-> TaskMsg (conversion.h says how the functions behave).

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// A task of step k: the states (one per column, [dx_m, dv_mps, soc]) are samples
/// first_sample .. first_sample + states.cols() - 1 of the step. Throws std::invalid_argument
/// on an invalid id, a negative first_sample or an empty batch.
msg::TaskMsg ToTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                       std::uint32_t attempt, const std::string& worker_id,
                       std::int64_t first_sample, const Eigen::Ref<const Eigen::Matrix3Xd>& states);

/// Validates a received task: job id, step in [0, job.steps), worker_id equal to
/// expected_worker_id (when not empty; otherwise any IsValidId id), count in
/// [1, limits.max_states_per_task], first_sample >= 0 and first_sample + count <=
/// limits.max_samples_per_step, states.size() == 3 * count, every state finite.
ValidationResult ValidateTaskMsg(const msg::TaskMsg& m, const JobContext& job,
                                 const std::string& expected_worker_id, const Limits& limits = {});

/// The states of a task, 3 x count. Throws std::invalid_argument if count < 0 or
/// states.size() != 3 * count.
Eigen::Matrix3Xd FromTaskMsg(const msg::TaskMsg& m);

}  // namespace powerflex::idl
