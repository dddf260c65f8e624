// JobRequestMsg: conversion and validation.
#include "powerflex/idl/conversion.h"

#include <stdexcept>
#include <utility>

#include "checks.h"

namespace powerflex::idl {
namespace {

msg::JobRequestMsg Header(std::uint64_t request_id, const std::string& requester,
                          const std::string& job_id, const char* action) {
  if (!IsValidId(job_id)) {
    throw std::invalid_argument("job request: job id " + Quoted(job_id) + " is not valid");
  }
  if (!requester.empty() && !IsValidId(requester)) {
    throw std::invalid_argument("job request: requester " + Quoted(requester) + " is not valid");
  }
  if (request_id == 0) throw std::invalid_argument("job request: request id must be >= 1");
  msg::JobRequestMsg m;
  m.job_id(job_id);
  m.request_id(request_id);
  m.action(action);
  m.requester(requester);
  return m;
}

}  // namespace

msg::JobRequestMsg ToSubmitRequest(std::uint64_t request_id, const std::string& requester,
                                   const std::string& job_id, const ProblemConfig& config,
                                   const DriveCycle& cycle, const EngineMapData& engine,
                                   Mode mode) {
  msg::JobRequestMsg m = Header(request_id, requester, job_id, kRequestSubmit);
  m.job(ToJobSpec(job_id, 1, config, cycle, engine, mode));
  return m;
}

msg::JobRequestMsg ToCancelRequest(std::uint64_t request_id, const std::string& requester,
                                   const std::string& job_id) {
  return Header(request_id, requester, job_id, kRequestCancel);
}

ValidationResult ValidateJobRequestMsg(const msg::JobRequestMsg& m, const Limits& limits,
                                       JobRequest* out) {
  return internal::Guarded("JobRequestMsg", [&]() -> ValidationResult {
    const std::string job_id = Str(m.job_id());
    if (auto r = CheckId("JobRequestMsg.job_id", job_id); !r) return r;
    if (m.request_id() == 0) {
      return ValidationResult::Fail("JobRequestMsg.request_id: 0, expected >= 1");
    }
    const std::string requester = Str(m.requester());
    if (!requester.empty()) {
      if (auto r = CheckId("JobRequestMsg.requester", requester); !r) return r;
    }
    const std::string action = Str(m.action());
    JobRequest request;
    request.job_id = job_id;
    request.request_id = m.request_id();
    request.action = action;
    request.requester = requester;
    if (action == kRequestSubmit) {
      // The job's own checks, with "JobRequestMsg.job." before each reason.
      const ValidationResult v = ValidateJobSpec(m.job(), job_id, 0, limits, &request.job);
      if (!v) return ValidationResult::Fail("JobRequestMsg.job: " + v.reason);
    } else if (action != kRequestCancel) {
      return ValidationResult::Fail("JobRequestMsg.action: " + Quoted(action) +
                                    ", expected submit or cancel");
    }
    if (out != nullptr) *out = std::move(request);
    return ValidationResult::Ok();
  });
}

}  // namespace powerflex::idl
