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

// Kind, sizes and statuses (what FromTaskMsg and FromFitTaskMsg rely on).
ValidationResult CheckTaskStructure(const msg::TaskMsg& m, const Limits& limits) {
  if (m.kind() != kTaskTargets && m.kind() != kTaskFit) {
    return ValidationResult::Fail(Why("TaskMsg.kind", static_cast<int>(m.kind()),
                                      "expected 0 (targets) or 1 (fit)"));
  }
  const bool fit = m.kind() == kTaskFit;
  const std::int64_t max_count = fit ? limits.max_samples_per_step : limits.max_states_per_task;
  if (m.count() < 1 || m.count() > max_count) {
    return ValidationResult::Fail(
        Why("TaskMsg.count", m.count(),
            "expected [1, " + std::to_string(max_count) + "] for a " +
                (fit ? "fit task (Limits.max_samples_per_step)"
                     : "targets task (Limits.max_states_per_task)")));
  }
  const std::int64_t expected = 3 * static_cast<std::int64_t>(m.count());
  if (static_cast<std::int64_t>(m.states().size()) != expected) {
    return ValidationResult::Fail(Why("TaskMsg.states.size()", m.states().size(),
                                      "expected 3 * count = " + std::to_string(expected)));
  }
  if (!fit) {
    if (m.member() != 0) {
      return ValidationResult::Fail(Why("TaskMsg.member", m.member(), "expected 0 for a targets task"));
    }
    if (!m.targets().empty() || !m.sample_status().empty()) {
      return ValidationResult::Fail(
          Why("TaskMsg.targets.size() + sample_status.size()",
              m.targets().size() + m.sample_status().size(), "expected 0 for a targets task"));
    }
    return ValidationResult::Ok();
  }
  if (m.first_sample() != 0) {
    return ValidationResult::Fail(
        Why("TaskMsg.first_sample", m.first_sample(), "expected 0 for a fit task (all samples)"));
  }
  if (m.member() < 0 || m.member() >= limits.max_ensemble_members) {
    return ValidationResult::Fail(
        Why("TaskMsg.member", m.member(),
            "expected [0, Limits.max_ensemble_members = " +
                std::to_string(limits.max_ensemble_members) + ")"));
  }
  const auto n = static_cast<std::size_t>(m.count());
  if (m.targets().size() != n) {
    return ValidationResult::Fail(
        Why("TaskMsg.targets.size()", m.targets().size(), "expected count = " + std::to_string(n)));
  }
  if (m.sample_status().size() != n) {
    return ValidationResult::Fail(Why("TaskMsg.sample_status.size()", m.sample_status().size(),
                                      "expected count = " + std::to_string(n)));
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (m.sample_status()[i] > static_cast<std::uint8_t>(TargetStatus::kNonFinite)) {
      return ValidationResult::Fail("TaskMsg.sample_status[" + std::to_string(i) + "] = " +
                                    std::to_string(m.sample_status()[i]) + ", expected 0, 1 or 2");
    }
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
  m.kind(kTaskTargets);
  m.member(0);
  return m;
}

msg::TaskMsg ToFitTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                          std::uint32_t attempt, const std::string& worker_id, int member,
                          const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                          const Eigen::Ref<const Eigen::VectorXd>& targets,
                          const std::vector<TargetStatus>& status) {
  if (member < 0) throw std::invalid_argument("ToFitTaskMsg: member " + std::to_string(member) + " < 0");
  if (targets.size() != states.cols() || status.size() != static_cast<std::size_t>(states.cols())) {
    throw std::invalid_argument("ToFitTaskMsg: " + std::to_string(targets.size()) + " targets and " +
                                std::to_string(status.size()) + " statuses for " +
                                std::to_string(states.cols()) + " states");
  }
  msg::TaskMsg m = ToTaskMsg(job_id, step, task_id, attempt, worker_id, 0, states);
  m.kind(kTaskFit);
  m.member(member);
  m.targets().assign(targets.data(), targets.data() + targets.size());
  m.sample_status().resize(status.size());
  for (std::size_t i = 0; i < status.size(); ++i) {
    m.sample_status()[i] = static_cast<std::uint8_t>(status[i]);
  }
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
    for (std::size_t i = 0; i < m.targets().size(); ++i) {
      if (m.sample_status()[i] == static_cast<std::uint8_t>(TargetStatus::kOk) &&
          !std::isfinite(m.targets()[i])) {
        return ValidationResult::Fail(NotFinite("TaskMsg.targets (status ok)", i, m.targets()[i]));
      }
    }
    return ValidationResult::Ok();
  });
}

namespace {

Limits Unlimited() {
  Limits unlimited;
  unlimited.max_states_per_task = std::numeric_limits<std::int32_t>::max();
  unlimited.max_samples_per_step = std::numeric_limits<std::int32_t>::max();
  unlimited.max_ensemble_members = std::numeric_limits<std::int32_t>::max();
  return unlimited;
}

}  // namespace

Eigen::Matrix3Xd FromTaskMsg(const msg::TaskMsg& m) {
  if (auto r = internal::CheckTaskStructure(m, Unlimited()); !r) {
    throw std::invalid_argument("FromTaskMsg: " + r.reason);
  }
  return Eigen::Map<const Eigen::Matrix3Xd>(m.states().data(), 3, m.count());
}

FitTask FromFitTaskMsg(const msg::TaskMsg& m) {
  if (m.kind() != kTaskFit) {
    throw std::invalid_argument("FromFitTaskMsg: kind " + std::to_string(m.kind()) +
                                " is not a fit task");
  }
  FitTask out;
  out.states = FromTaskMsg(m);
  out.member = m.member();
  out.targets = Eigen::Map<const Eigen::VectorXd>(m.targets().data(), m.count());
  out.status.resize(m.sample_status().size());
  for (std::size_t i = 0; i < out.status.size(); ++i) {
    out.status[i] = static_cast<TargetStatus>(m.sample_status()[i]);
  }
  return out;
}

}  // namespace powerflex::idl
