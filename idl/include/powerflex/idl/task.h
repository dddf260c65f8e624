#pragma once
// A batch of states <-> TaskMsg (conversion.h says how the functions behave).

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "powerflex/core/bellman_kernel.h"

#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// A targets task (kind kTaskTargets) of step k: the states (one per column, [dx_m, dv_mps,
/// soc]) are samples first_sample .. first_sample + states.cols() - 1 of the step. Throws
/// std::invalid_argument on an invalid id, a negative first_sample or an empty batch.
msg::TaskMsg ToTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                       std::uint32_t attempt, const std::string& worker_id,
                       std::int64_t first_sample, const Eigen::Ref<const Eigen::Matrix3Xd>& states);

/// A fit task (kind kTaskFit) of step k: ensemble member `member` of phi_k fitted to all of
/// the step's samples (first_sample 0) with their targets and statuses (one per column of
/// `states`). Throws std::invalid_argument on an invalid id, a negative member, an empty step
/// or sizes that differ.
msg::TaskMsg ToFitTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                          std::uint32_t attempt, const std::string& worker_id, int member,
                          const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                          const Eigen::Ref<const Eigen::VectorXd>& targets,
                          const std::vector<TargetStatus>& status);

/// Validates a received task: job id, step in [0, job.steps), worker_id equal to
/// expected_worker_id (when not empty; otherwise any IsValidId id), kind 0 or 1, every state
/// finite, states.size() == 3 * count, first_sample >= 0 and first_sample + count <=
/// limits.max_samples_per_step. A targets task: count in [1, limits.max_states_per_task],
/// member 0, no targets or statuses. A fit task: first_sample 0, count in [1,
/// limits.max_samples_per_step], member in [0, limits.max_ensemble_members), targets and
/// sample_status of size count, each status 0, 1 or 2, targets finite where the status is 0.
ValidationResult ValidateTaskMsg(const msg::TaskMsg& m, const JobContext& job,
                                 const std::string& expected_worker_id, const Limits& limits = {});

/// The states of a task, 3 x count. Throws std::invalid_argument if count < 0 or
/// states.size() != 3 * count.
Eigen::Matrix3Xd FromTaskMsg(const msg::TaskMsg& m);

/// A decoded fit task.
struct FitTask {
  int member = 0;
  Eigen::Matrix3Xd states;
  Eigen::VectorXd targets;
  std::vector<TargetStatus> status;
};
/// Decodes a fit task; throws std::invalid_argument if it is not one or its sizes or
/// statuses are not those ValidateTaskMsg accepts.
FitTask FromFitTaskMsg(const msg::TaskMsg& m);

}  // namespace powerflex::idl
