#pragma once
// A request to the training service <-> JobRequestMsg (conversion.h says how the functions
// behave).

#include <cstdint>
#include <string>

#include "powerflex/idl/job.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// A submit: the whole job as ToJobSpec builds it (epoch 1). Throws std::invalid_argument on
/// an invalid id or request id 0 (and as ToJobSpec).
msg::JobRequestMsg ToSubmitRequest(std::uint64_t request_id, const std::string& requester,
                                   const std::string& job_id, const ProblemConfig& config,
                                   const DriveCycle& cycle, const EngineMapData& engine,
                                   Mode mode);
/// A cancel of job_id. Throws std::invalid_argument on an invalid id or request id 0.
msg::JobRequestMsg ToCancelRequest(std::uint64_t request_id, const std::string& requester,
                                   const std::string& job_id);

/// A decoded request: for a submit, the job's content (as ValidateJobSpec gives it).
struct JobRequest {
  std::string job_id;
  std::uint64_t request_id = 0;
  std::string action;     ///< kRequestSubmit or kRequestCancel
  std::string requester;
  JobContent job;         ///< submit only
};

/// Validates a received request: job_id IsValidId, request_id >= 1, requester empty or
/// IsValidId, action submit or cancel; for a submit the job as ValidateJobSpec checks it, with
/// job.job_id equal to job_id. Fills *out (may be null) when valid. Never throws.
ValidationResult ValidateJobRequestMsg(const msg::JobRequestMsg& m, const Limits& limits,
                                       JobRequest* out);

}  // namespace powerflex::idl
