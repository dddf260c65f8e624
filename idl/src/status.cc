// WorkerStatusMsg and JobProgressMsg: validation.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "checks.h"

namespace powerflex::idl {

// ---------------------------------------------------------------------------------------------
// Status messages.

ValidationResult ValidateWorkerStatusMsg(const msg::WorkerStatusMsg& m, const Limits& limits) {
  return internal::Guarded("WorkerStatusMsg", [&]() -> ValidationResult {
    if (auto r = CheckId("WorkerStatusMsg.worker_id", Str(m.worker_id())); !r) return r;
    if (m.threads() < 1 || m.threads() > limits.max_threads) {
      return ValidationResult::Fail(
          Why("WorkerStatusMsg.threads", m.threads(),
              "expected [1, " + std::to_string(limits.max_threads) + "]"));
    }
    const std::string state = Str(m.state());
    if (state != kWorkerIdle && state != kWorkerBusy && state != kWorkerStopping) {
      return ValidationResult::Fail("WorkerStatusMsg.state: " + Quoted(state) +
                                    ", expected idle, busy or stopping");
    }
    if (m.in_flight() < 0) {
      return ValidationResult::Fail(
          Why("WorkerStatusMsg.in_flight", m.in_flight(), "expected >= 0"));
    }
    if (!Str(m.job_id()).empty()) {
      if (auto r = CheckId("WorkerStatusMsg.job_id", Str(m.job_id())); !r) return r;
    }
    return ValidationResult::Ok();
  });
}

ValidationResult ValidateJobProgressMsg(const msg::JobProgressMsg& m,
                                        const std::string& expected_job_id, const Limits& limits) {
  return internal::Guarded("JobProgressMsg", [&]() -> ValidationResult {
    if (expected_job_id.empty()) {
      if (auto r = CheckId("JobProgressMsg.job_id", Str(m.job_id())); !r) return r;
    } else if (auto r = CheckJobId("JobProgressMsg.job_id", Str(m.job_id()), expected_job_id); !r) {
      return r;
    }
    const std::string state = Str(m.state());
    // A refused job may be one whose steps were never known.
    const int min_steps = state == kJobRefused ? 0 : 1;
    if (m.steps_total() < min_steps || m.steps_total() > limits.max_steps) {
      return ValidationResult::Fail(Why("JobProgressMsg.steps_total", m.steps_total(),
                                        "expected [1, " + std::to_string(limits.max_steps) + "]"));
    }
    if (m.step() < 0 || m.step() > m.steps_total()) {
      return ValidationResult::Fail(
          Why("JobProgressMsg.step", m.step(),
              "expected [0, steps_total = " + std::to_string(m.steps_total()) + "]"));
    }
    if (m.tasks_done() > m.tasks_total()) {
      return ValidationResult::Fail(
          Why("JobProgressMsg.tasks_done", m.tasks_done(),
              "expected at most tasks_total = " + std::to_string(m.tasks_total())));
    }
    if (m.workers() < 0)
      return ValidationResult::Fail(Why("JobProgressMsg.workers", m.workers(), "expected >= 0"));
    if (!internal::FitRmse(m.last_fit_rmse())) {
      return ValidationResult::Fail(
          Why("JobProgressMsg.last_fit_rmse", m.last_fit_rmse(), "expected NaN or finite >= 0"));
    }
    if (!internal::FitRmse(m.eta_s())) {
      return ValidationResult::Fail(
          Why("JobProgressMsg.eta_s", m.eta_s(), "expected NaN or finite >= 0"));
    }
    if (state != kJobStarting && state != kJobTraining && state != kJobDone &&
        state != kJobFailed && state != kJobQueued && state != kJobCancelled &&
        state != kJobRefused) {
      return ValidationResult::Fail(
          "JobProgressMsg.state: " + Quoted(state) +
          ", expected queued, starting, training, done, failed, cancelled or refused");
    }
    return ValidationResult::Ok();
  });
}

}  // namespace powerflex::idl
