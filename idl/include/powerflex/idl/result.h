#pragma once
// Bellman targets <-> ResultMsg (conversion.h says how the functions behave).

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// The answer to `task` (ComputeBellmanTargets' outputs, one per state of the task; sizes
/// must equal task.count(), else std::invalid_argument). status = kResultOk.
msg::ResultMsg ToResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                           const Eigen::Ref<const Eigen::VectorXd>& targets,
                           const std::vector<Input>& argmin,
                           const std::vector<TargetStatus>& sample_status, double compute_s);

/// An error answer to `task` (status != 0, empty sequences). Throws std::invalid_argument if
/// status == kResultOk. The message is cut to the IDL bound of 256 characters.
msg::ResultMsg ToErrorResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                                std::int32_t status, const std::string& error_message,
                                double compute_s);

/// The answer to a fit task: the fitted member's parameters (Mlp layout) and its fit
/// summary. Throws std::invalid_argument if `task` is not a fit task.
msg::ResultMsg ToFitResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                              const Eigen::Ref<const Eigen::VectorXd>& params,
                              const FitSummary& fit, double compute_s);

/// Validates a received result against the task it answers (`issued`, as the coordinator
/// sent it last): job id, step, task_id and first_sample equal to the task's, attempt <=
/// issued.attempt() (an older attempt's answer is still the same computation), worker_id
/// IsValidId, compute_s finite and >= 0, kind and member equal to the task's. For status == 0
/// of a targets task also: targets, argmin_w_e, argmin_dT and sample_status of size
/// issued.count(), each status 0, 1 or 2, targets finite where the status is 0 (NaN elsewhere
/// is expected), argmins finite, no params. For status == 0 of a fit task: params in [1,
/// limits.max_params] values, all finite (the caller checks their count against the
/// network), the fit summary as a ModelMsg's, and no target sequences. For status != 0 the
/// sequences are not looked at (the caller re-dispatches the task).
ValidationResult ValidateResultMsg(const msg::ResultMsg& m, const JobContext& job,
                                   const msg::TaskMsg& issued, const Limits& limits = {});

/// A decoded successful result.
struct TaskResult {
  std::uint64_t task_id = 0;
  std::int64_t first_sample = 0;
  Eigen::VectorXd targets;
  std::vector<Input> argmin;
  std::vector<TargetStatus> sample_status;
  double compute_s = 0.0;
};

/// Decodes a targets result; throws std::invalid_argument if it is a fit result, status != 0,
/// the four sequences differ
/// in size or a status value is unknown.
TaskResult FromResultMsg(const msg::ResultMsg& m);

/// A decoded successful fit result.
struct FitResult {
  int member = 0;
  Eigen::VectorXd params;
  FitSummary fit;
  double compute_s = 0.0;
};
/// Decodes a fit result; throws std::invalid_argument if it is not a successful fit result
/// or its termination is unknown.
FitResult FromFitResultMsg(const msg::ResultMsg& m);

}  // namespace powerflex::idl
