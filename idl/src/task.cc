// TaskMsg: conversion and validation.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "checks.h"

namespace powerflex::idl {
namespace internal {

ValidationResult CheckTaskStructure(const msg::TaskMsg& m, const Limits& limits) {
  if (m.count() < 1 || m.count() > limits.max_states_per_task) {
    return ValidationResult::Fail(
        Why("TaskMsg.count", m.count(),
            "expected [1, " + std::to_string(limits.max_states_per_task) + "]"));
  }
  const std::int64_t expected = 3 * static_cast<std::int64_t>(m.count());
  if (static_cast<std::int64_t>(m.states().size()) != expected) {
    return ValidationResult::Fail(Why("TaskMsg.states.size()", m.states().size(),
                                      "expected 3 * count = " + std::to_string(expected)));
  }
  return ValidationResult::Ok();
}

}  // namespace internal

// ---------------------------------------------------------------------------------------------
// TaskMsg.

msg::TaskMsg ToTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                       std::uint32_t attempt, const std::string& worker_id,
                       std::int64_t first_sample,
                       const Eigen::Ref<const Eigen::Matrix3Xd>& states) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToTaskMsg: job id " + Quoted(job_id) + " is not valid");
  if (!IsValidId(worker_id)) {
    throw std::invalid_argument("ToTaskMsg: worker id " + Quoted(worker_id) + " is not valid");
  }
  if (first_sample < 0) throw std::invalid_argument("ToTaskMsg: first_sample < 0");
  if (states.cols() < 1 || states.cols() > std::numeric_limits<std::int32_t>::max()) {
    throw std::invalid_argument("ToTaskMsg: " + std::to_string(states.cols()) + " states");
  }
  msg::TaskMsg m;
  m.job_id(job_id);
  m.step(step);
  m.task_id(task_id);
  m.attempt(attempt);
  m.worker_id(worker_id);
  m.first_sample(first_sample);
  m.count(static_cast<std::int32_t>(states.cols()));
  std::vector<double>& flat = m.states();
  flat.resize(static_cast<std::size_t>(3 * states.cols()));
  Eigen::Map<Eigen::Matrix3Xd>(flat.data(), 3, states.cols()) = states;
  return m;
}

ValidationResult ValidateTaskMsg(const msg::TaskMsg& m, const JobContext& job,
                                 const std::string& expected_worker_id, const Limits& limits) {
  return internal::Guarded("TaskMsg", [&]() -> ValidationResult {
    if (auto r = CheckJobId("TaskMsg.job_id", Str(m.job_id()), job.job_id); !r) return r;
    if (m.step() < 0 || m.step() >= job.steps) {
      return ValidationResult::Fail(
          Why("TaskMsg.step", m.step(), "expected [0, N = " + std::to_string(job.steps) + ")"));
    }
    const std::string worker = Str(m.worker_id());
    if (expected_worker_id.empty()) {
      if (auto r = CheckId("TaskMsg.worker_id", worker); !r) return r;
    } else if (worker != expected_worker_id) {
      return ValidationResult::Fail("TaskMsg.worker_id: " + Quoted(worker) +
                                    ", expected this worker " + Quoted(expected_worker_id));
    }
    if (auto r = internal::CheckTaskStructure(m, limits); !r) return r;
    if (m.first_sample() < 0 ||
        m.first_sample() > limits.max_samples_per_step - static_cast<std::int64_t>(m.count())) {
      return ValidationResult::Fail(Why("TaskMsg.first_sample", m.first_sample(),
                                        "expected >= 0 with first_sample + count <= " +
                                            std::to_string(limits.max_samples_per_step)));
    }
    std::size_t bad = 0;
    if (!internal::AllFinite(m.states(), &bad))
      return ValidationResult::Fail(NotFinite("TaskMsg.states", bad, m.states()[bad]));
    return ValidationResult::Ok();
  });
}

Eigen::Matrix3Xd FromTaskMsg(const msg::TaskMsg& m) {
  Limits unlimited;
  unlimited.max_states_per_task = std::numeric_limits<std::int32_t>::max();
  if (auto r = internal::CheckTaskStructure(m, unlimited); !r) {
    throw std::invalid_argument("FromTaskMsg: " + r.reason);
  }
  return Eigen::Map<const Eigen::Matrix3Xd>(m.states().data(), 3, m.count());
}

}  // namespace powerflex::idl
