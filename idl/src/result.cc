// ResultMsg: conversion and validation.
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

// Sizes and statuses of a successful result (what FromResultMsg relies on).
ValidationResult CheckResultStructure(const msg::ResultMsg& m, std::int64_t expected_count) {
  const auto n = static_cast<std::size_t>(expected_count);
  if (m.targets().size() != n) {
    return ValidationResult::Fail(Why("ResultMsg.targets.size()", m.targets().size(),
                                      "expected the task's count " + std::to_string(n)));
  }
  if (m.argmin_w_e().size() != n) {
    return ValidationResult::Fail(
        Why("ResultMsg.argmin_w_e.size()", m.argmin_w_e().size(), "expected " + std::to_string(n)));
  }
  if (m.argmin_dT().size() != n) {
    return ValidationResult::Fail(
        Why("ResultMsg.argmin_dT.size()", m.argmin_dT().size(), "expected " + std::to_string(n)));
  }
  if (m.sample_status().size() != n) {
    return ValidationResult::Fail(Why("ResultMsg.sample_status.size()", m.sample_status().size(),
                                      "expected " + std::to_string(n)));
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (m.sample_status()[i] > static_cast<std::uint8_t>(TargetStatus::kNonFinite)) {
      return ValidationResult::Fail("ResultMsg.sample_status[" + std::to_string(i) + "] = " +
                                    std::to_string(m.sample_status()[i]) + ", expected 0, 1 or 2");
    }
  }
  return ValidationResult::Ok();
}

// A successful fit result: its parameters and summary (what FromFitResultMsg relies on).
ValidationResult CheckFitResult(const msg::ResultMsg& m, const Limits& limits) {
  if (m.params().empty() || static_cast<std::int64_t>(m.params().size()) > limits.max_params) {
    return ValidationResult::Fail(
        Why("ResultMsg.params.size()", m.params().size(),
            "expected [1, Limits.max_params = " + std::to_string(limits.max_params) + "]"));
  }
  std::size_t bad = 0;
  if (!AllFinite(m.params(), &bad))
    return ValidationResult::Fail(NotFinite("ResultMsg.params", bad, m.params()[bad]));
  const std::size_t others = m.targets().size() + m.argmin_w_e().size() + m.argmin_dT().size() +
                             m.sample_status().size();
  if (others != 0) {
    return ValidationResult::Fail(
        Why("ResultMsg target sequences (total size)", others, "expected 0 for a fit task"));
  }
  return CheckFitFields("ResultMsg", m.fit_iterations(), Str(m.fit_termination()),
                        m.fit_train_rmse(), m.fit_holdout_rmse(), m.fit_effective_params(),
                        m.fit_alpha(), m.fit_beta());
}

}  // namespace internal

// ---------------------------------------------------------------------------------------------
// ResultMsg.

namespace {

msg::ResultMsg ResultHeader(const msg::TaskMsg& task, const std::string& worker_id,
                            double compute_s) {
  if (!IsValidId(worker_id)) {
    throw std::invalid_argument("ToResultMsg: worker id " + Quoted(worker_id) + " is not valid");
  }
  msg::ResultMsg m;
  m.job_id(task.job_id());
  m.step(task.step());
  m.task_id(task.task_id());
  m.attempt(task.attempt());
  m.worker_id(worker_id);
  m.first_sample(task.first_sample());
  m.compute_s(compute_s);
  m.kind(task.kind());
  m.member(task.member());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  m.fit_train_rmse(nan);
  m.fit_holdout_rmse(nan);
  m.fit_effective_params(nan);
  m.fit_alpha(nan);
  m.fit_beta(nan);
  return m;
}

}  // namespace

msg::ResultMsg ToResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                           const Eigen::Ref<const Eigen::VectorXd>& targets,
                           const std::vector<Input>& argmin,
                           const std::vector<TargetStatus>& sample_status, double compute_s) {
  const auto n = static_cast<std::size_t>(task.count() < 0 ? 0 : task.count());
  if (static_cast<std::size_t>(targets.size()) != n || argmin.size() != n ||
      sample_status.size() != n) {
    throw std::invalid_argument("ToResultMsg: " + std::to_string(targets.size()) + " targets, " +
                                std::to_string(argmin.size()) + " argmins, " +
                                std::to_string(sample_status.size()) + " statuses for a task of " +
                                std::to_string(n) + " states");
  }
  msg::ResultMsg m = ResultHeader(task, worker_id, compute_s);
  m.targets().assign(targets.data(), targets.data() + targets.size());
  m.argmin_w_e().resize(n);
  m.argmin_dT().resize(n);
  m.sample_status().resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    m.argmin_w_e()[i] = argmin[i].w_e_rad_s;
    m.argmin_dT()[i] = argmin[i].dT_Nm;
    m.sample_status()[i] = static_cast<std::uint8_t>(sample_status[i]);
  }
  m.status(kResultOk);
  return m;
}

msg::ResultMsg ToFitResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                              const Eigen::Ref<const Eigen::VectorXd>& params,
                              const FitSummary& fit, double compute_s) {
  if (task.kind() != kTaskFit) {
    throw std::invalid_argument("ToFitResultMsg: task " + std::to_string(task.task_id()) +
                                " is not a fit task");
  }
  msg::ResultMsg m = ResultHeader(task, worker_id, compute_s);
  m.params().assign(params.data(), params.data() + params.size());
  internal::SetFitFields(fit, &m);
  m.status(kResultOk);
  return m;
}

msg::ResultMsg ToErrorResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                                std::int32_t status, const std::string& error_message,
                                double compute_s) {
  if (status == kResultOk) throw std::invalid_argument("ToErrorResultMsg: status must not be 0");
  msg::ResultMsg m = ResultHeader(task, worker_id, compute_s);
  m.status(status);
  m.error_message(error_message.substr(0, 256));
  return m;
}

ValidationResult ValidateResultMsg(const msg::ResultMsg& m, const JobContext& job,
                                   const msg::TaskMsg& issued, const Limits& limits) {
  return internal::Guarded("ResultMsg", [&]() -> ValidationResult {
    if (auto r = CheckJobId("ResultMsg.job_id", Str(m.job_id()), job.job_id); !r) return r;
    if (m.step() < 0 || m.step() >= job.steps) {
      return ValidationResult::Fail(
          Why("ResultMsg.step", m.step(), "expected [0, N = " + std::to_string(job.steps) + ")"));
    }
    if (m.step() != issued.step()) {
      return ValidationResult::Fail(Why(
          "ResultMsg.step", m.step(), "expected the task's step " + std::to_string(issued.step())));
    }
    if (m.task_id() != issued.task_id()) {
      return ValidationResult::Fail(
          Why("ResultMsg.task_id", m.task_id(),
              "expected the issued task " + std::to_string(issued.task_id())));
    }
    if (m.first_sample() != issued.first_sample()) {
      return ValidationResult::Fail(
          Why("ResultMsg.first_sample", m.first_sample(),
              "expected the task's " + std::to_string(issued.first_sample())));
    }
    if (m.attempt() > issued.attempt()) {
      return ValidationResult::Fail(
          Why("ResultMsg.attempt", m.attempt(),
              "expected at most the issued attempt " + std::to_string(issued.attempt())));
    }
    if (auto r = CheckId("ResultMsg.worker_id", Str(m.worker_id())); !r) return r;
    if (!(std::isfinite(m.compute_s()) && m.compute_s() >= 0.0)) {
      return ValidationResult::Fail(
          Why("ResultMsg.compute_s", m.compute_s(), "expected finite >= 0"));
    }
    if (m.kind() != issued.kind()) {
      return ValidationResult::Fail(Why("ResultMsg.kind", static_cast<int>(m.kind()),
                                        "expected the task's kind " +
                                            std::to_string(static_cast<int>(issued.kind()))));
    }
    if (m.member() != issued.member()) {
      return ValidationResult::Fail(
          Why("ResultMsg.member", m.member(), "expected the task's " + std::to_string(issued.member())));
    }
    if (m.status() != kResultOk) return ValidationResult::Ok();
    if (m.kind() == kTaskFit) return internal::CheckFitResult(m, limits);
    if (!m.params().empty()) {
      return ValidationResult::Fail(
          Why("ResultMsg.params.size()", m.params().size(), "expected 0 for a targets task"));
    }
    if (issued.count() < 1 || issued.count() > limits.max_states_per_task) {
      return ValidationResult::Fail(
          Why("ResultMsg: the issued task's count", issued.count(),
              "expected [1, " + std::to_string(limits.max_states_per_task) + "]"));
    }
    if (auto r = internal::CheckResultStructure(m, issued.count()); !r) return r;
    for (std::size_t i = 0; i < m.targets().size(); ++i) {
      if (m.sample_status()[i] == static_cast<std::uint8_t>(TargetStatus::kOk) &&
          !std::isfinite(m.targets()[i])) {
        return ValidationResult::Fail(
            NotFinite("ResultMsg.targets (status ok)", i, m.targets()[i]));
      }
    }
    std::size_t bad = 0;
    if (!internal::AllFinite(m.argmin_w_e(), &bad))
      return ValidationResult::Fail(NotFinite("ResultMsg.argmin_w_e", bad, m.argmin_w_e()[bad]));
    if (!internal::AllFinite(m.argmin_dT(), &bad))
      return ValidationResult::Fail(NotFinite("ResultMsg.argmin_dT", bad, m.argmin_dT()[bad]));
    return ValidationResult::Ok();
  });
}

TaskResult FromResultMsg(const msg::ResultMsg& m) {
  if (m.kind() != kTaskTargets) {
    throw std::invalid_argument("FromResultMsg: kind " + std::to_string(m.kind()) +
                                " is not a targets result");
  }
  if (m.status() != kResultOk) {
    throw std::invalid_argument("FromResultMsg: status " + std::to_string(m.status()) +
                                " is an error");
  }
  if (auto r = internal::CheckResultStructure(m, static_cast<std::int64_t>(m.targets().size()));
      !r) {
    throw std::invalid_argument("FromResultMsg: " + r.reason);
  }
  const std::size_t n = m.targets().size();
  TaskResult out;
  out.task_id = m.task_id();
  out.first_sample = m.first_sample();
  out.targets = Eigen::Map<const Eigen::VectorXd>(m.targets().data(), static_cast<Eigen::Index>(n));
  out.argmin.resize(n);
  out.sample_status.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    out.argmin[i] = Input{m.argmin_w_e()[i], m.argmin_dT()[i]};
    out.sample_status[i] = static_cast<TargetStatus>(m.sample_status()[i]);
  }
  out.compute_s = m.compute_s();
  return out;
}

}  // namespace powerflex::idl

namespace powerflex::idl {

FitResult FromFitResultMsg(const msg::ResultMsg& m) {
  if (m.kind() != kTaskFit || m.status() != kResultOk) {
    throw std::invalid_argument("FromFitResultMsg: kind " + std::to_string(m.kind()) +
                                ", status " + std::to_string(m.status()) +
                                ": not a successful fit result");
  }
  FitResult out;
  out.member = m.member();
  out.params = Eigen::Map<const Eigen::VectorXd>(m.params().data(),
                                                 static_cast<Eigen::Index>(m.params().size()));
  if (!internal::GetFitFields(m, &out.fit)) {
    throw std::invalid_argument("FromFitResultMsg: fit_termination " +
                                Quoted(Str(m.fit_termination())) + " is unknown");
  }
  out.compute_s = m.compute_s();
  return out;
}

}  // namespace powerflex::idl
