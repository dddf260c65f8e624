// ModelMsg: conversion and validation.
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

// The checks of a ModelMsg that need no job: the structure FromModelMsg relies on.
ValidationResult CheckModelStructure(const msg::ModelMsg& m, const Limits& limits) {
  Mode mode{};
  if (!ModeFromOctet(m.mode(), &mode)) {
    return ValidationResult::Fail(
        Why("ModelMsg.mode", static_cast<int>(m.mode()), "expected 0 (fixed) or 1 (flexible)"));
  }
  if (m.steps_total() < 1 || m.steps_total() > limits.max_steps) {
    return ValidationResult::Fail(Why("ModelMsg.steps_total", m.steps_total(),
                                      "expected [1, " + std::to_string(limits.max_steps) + "]"));
  }
  if (m.step() < 0 || m.step() >= m.steps_total()) {
    return ValidationResult::Fail(
        Why("ModelMsg.step", m.step(),
            "expected [0, steps_total = " + std::to_string(m.steps_total()) + ")"));
  }
  const std::vector<std::int32_t>& sizes = m.layer_sizes();
  const std::int64_t max_entries = static_cast<std::int64_t>(limits.max_hidden_layers) + 2;
  if (sizes.size() < 2 || static_cast<std::int64_t>(sizes.size()) > max_entries) {
    return ValidationResult::Fail(
        Why("ModelMsg.layer_sizes.size()", sizes.size(),
            "expected [2, " + std::to_string(max_entries) + "] ({inputs, hidden..., 1})"));
  }
  const int inputs = AdpModelSet::Inputs(mode);
  if (sizes.front() != inputs) {
    return ValidationResult::Fail(
        Why("ModelMsg.layer_sizes[0]", sizes.front(),
            "expected " + std::to_string(inputs) + " inputs for mode " + ToString(mode)));
  }
  if (sizes.back() != 1) {
    return ValidationResult::Fail(
        Why("ModelMsg.layer_sizes[last]", sizes.back(), "expected 1 output"));
  }
  std::int64_t expected_params = 0;
  for (std::size_t l = 1; l < sizes.size(); ++l) {
    if (l + 1 < sizes.size() && (sizes[l] < 1 || sizes[l] > limits.max_layer_width)) {
      return ValidationResult::Fail("ModelMsg.layer_sizes[" + std::to_string(l) +
                                    "]: " + std::to_string(sizes[l]) + ", expected [1, " +
                                    std::to_string(limits.max_layer_width) + "]");
    }
    // Each factor is <= max(3, max_layer_width) <= 1e5, so no overflow.
    expected_params +=
        static_cast<std::int64_t>(sizes[l]) * (static_cast<std::int64_t>(sizes[l - 1]) + 1);
  }
  if (expected_params > limits.max_params) {
    return ValidationResult::Fail(Why("ModelMsg.layer_sizes (parameters)", expected_params,
                                      "expected at most " + std::to_string(limits.max_params)));
  }
  if (static_cast<std::int64_t>(m.params().size()) != expected_params) {
    return ValidationResult::Fail(Why("ModelMsg.params.size()", m.params().size(),
                                      "expected " + std::to_string(expected_params) +
                                          " (sum of out * (in + 1) over layer_sizes)"));
  }
  std::size_t bad = 0;
  if (!AllFinite(m.params(), &bad))
    return ValidationResult::Fail(NotFinite("ModelMsg.params", bad, m.params()[bad]));
  const auto n_in = static_cast<std::size_t>(inputs);
  if (m.input_offset().size() != n_in) {
    return ValidationResult::Fail(Why("ModelMsg.input_offset.size()", m.input_offset().size(),
                                      "expected " + std::to_string(inputs)));
  }
  if (m.input_scale().size() != n_in) {
    return ValidationResult::Fail(Why("ModelMsg.input_scale.size()", m.input_scale().size(),
                                      "expected " + std::to_string(inputs)));
  }
  if (!AllFinite(m.input_offset(), &bad)) {
    return ValidationResult::Fail(NotFinite("ModelMsg.input_offset", bad, m.input_offset()[bad]));
  }
  if (!AllFinite(m.input_scale(), &bad)) {
    return ValidationResult::Fail(NotFinite("ModelMsg.input_scale", bad, m.input_scale()[bad]));
  }
  for (std::size_t i = 0; i < n_in; ++i) {
    if (m.input_scale()[i] == 0.0) {
      return ValidationResult::Fail("ModelMsg.input_scale[" + std::to_string(i) +
                                    "] = 0, expected a non-zero scale");
    }
  }
  if (!std::isfinite(m.output_offset())) {
    return ValidationResult::Fail(
        Why("ModelMsg.output_offset", m.output_offset(), "expected a finite value"));
  }
  if (!std::isfinite(m.output_scale()) || m.output_scale() == 0.0) {
    return ValidationResult::Fail(
        Why("ModelMsg.output_scale", m.output_scale(), "expected a finite non-zero value"));
  }
  if (!(std::isfinite(m.log_scale_g()) && m.log_scale_g() >= 0.0 && m.log_scale_g() <= 1000.0)) {
    return ValidationResult::Fail(
        Why("ModelMsg.log_scale_g", m.log_scale_g(), "expected [0, 1000]"));
  }
  return CheckFitFields("ModelMsg", m.fit_iterations(), Str(m.fit_termination()),
                        m.fit_train_rmse(), m.fit_holdout_rmse(), m.fit_effective_params(),
                        m.fit_alpha(), m.fit_beta());
}

}  // namespace internal

// ---------------------------------------------------------------------------------------------
// ModelMsg.

msg::ModelMsg ToModelMsg(const std::string& job_id, const AdpModelSet& set, int k,
                         std::uint64_t version, const std::string& config_digest) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToModelMsg: job id " + Quoted(job_id) + " is not valid");
  if (!set.Has(k))
    throw std::invalid_argument("ToModelMsg: the set has no model for step " + std::to_string(k));
  if (version == 0) throw std::invalid_argument("ToModelMsg: version must be >= 1");
  const Mlp& net = set.net(k);
  const FitSummary& fit = set.fit(k);
  const MlpNormalization& norm = net.normalization();
  msg::ModelMsg m;
  m.job_id(job_id);
  m.step(k);
  m.version(version);
  m.config_digest(config_digest);
  m.mode(ModeToOctet(set.mode()));
  m.layer_sizes().assign(net.layer_sizes().begin(), net.layer_sizes().end());
  m.params().assign(net.params().data(), net.params().data() + net.params().size());
  m.input_offset().assign(norm.input_offset.data(),
                          norm.input_offset.data() + norm.input_offset.size());
  m.input_scale().assign(norm.input_scale.data(),
                         norm.input_scale.data() + norm.input_scale.size());
  m.output_offset(norm.output_offset);
  m.output_scale(norm.output_scale);
  m.clamp_nonnegative(set.clamp_nonnegative());
  m.log_scale_g(set.log_scale_g());
  internal::SetFitFields(fit, &m);
  m.steps_total(set.steps());
  return m;
}

ValidationResult ValidateModelMsg(const msg::ModelMsg& m, const JobContext& job,
                                  std::uint64_t held_version, const Limits& limits) {
  return internal::Guarded("ModelMsg", [&]() -> ValidationResult {
    if (auto r = CheckJobId("ModelMsg.job_id", Str(m.job_id()), job.job_id); !r) return r;
    if (m.steps_total() != job.steps) {
      return ValidationResult::Fail(Why("ModelMsg.steps_total", m.steps_total(),
                                        "expected the job's N = " + std::to_string(job.steps)));
    }
    if (m.step() < 0 || m.step() >= job.steps) {
      return ValidationResult::Fail(
          Why("ModelMsg.step", m.step(), "expected [0, N = " + std::to_string(job.steps) + ")"));
    }
    if (m.version() == 0 || m.version() < held_version) {
      return ValidationResult::Fail(
          Why("ModelMsg.version", m.version(),
              "expected >= 1 and not older than the held version " + std::to_string(held_version)));
    }
    if (m.mode() != ModeToOctet(job.mode)) {
      return ValidationResult::Fail(Why("ModelMsg.mode", static_cast<int>(m.mode()),
                                        std::string("expected the job's mode ") +
                                            ToString(job.mode) + " (" +
                                            std::to_string(ModeToOctet(job.mode)) + ")"));
    }
    if (!job.config_digest.empty() && Str(m.config_digest()) != job.config_digest) {
      return ValidationResult::Fail("ModelMsg.config_digest: " + Quoted(Str(m.config_digest())) +
                                    ", expected the job's " + Quoted(job.config_digest));
    }
    // The digest is the sender's word; these two decide whether the model fits the job's model
    // set at all (ApplyModelMsg), so a model that passed could not be stored (found by
    // fuzz_model_cdr: a worker died on one with clamp_nonnegative flipped).
    if (job.clamp_nonnegative && m.clamp_nonnegative() != *job.clamp_nonnegative) {
      return ValidationResult::Fail(
          Why("ModelMsg.clamp_nonnegative", m.clamp_nonnegative() ? "true" : "false",
              std::string("expected the job's adp.clamp_nonnegative = ") +
                  (*job.clamp_nonnegative ? "true" : "false")));
    }
    if (job.log_scale_g && !(m.log_scale_g() == *job.log_scale_g)) {
      return ValidationResult::Fail(
          Why("ModelMsg.log_scale_g", m.log_scale_g(),
              "expected the job's adp.target_log_scale_g = " + std::to_string(*job.log_scale_g)));
    }
    return internal::CheckModelStructure(m, limits);
  });
}

ModelStep FromModelMsg(const msg::ModelMsg& m) {
  if (auto r = internal::CheckModelStructure(m, Limits{}); !r) {
    throw std::invalid_argument("FromModelMsg: " + r.reason);
  }
  const std::vector<std::int32_t>& sizes = m.layer_sizes();
  std::vector<int> hidden(sizes.begin() + 1, sizes.end() - 1);
  ModelStep out;
  out.step = m.step();
  out.version = m.version();
  out.net = Mlp(sizes.front(), std::move(hidden));
  out.net.SetParams(Eigen::Map<const Eigen::VectorXd>(
      m.params().data(), static_cast<Eigen::Index>(m.params().size())));
  MlpNormalization norm;
  norm.input_offset = Eigen::Map<const Eigen::VectorXd>(
      m.input_offset().data(), static_cast<Eigen::Index>(m.input_offset().size()));
  norm.input_scale = Eigen::Map<const Eigen::VectorXd>(
      m.input_scale().data(), static_cast<Eigen::Index>(m.input_scale().size()));
  norm.output_offset = m.output_offset();
  norm.output_scale = m.output_scale();
  out.net.set_normalization(norm);
  internal::GetFitFields(m, &out.fit);  // validated: the termination is known
  return out;
}

AdpModelSet MakeModelSet(const msg::ModelMsg& m) {
  Mode mode{};
  if (!ModeFromOctet(m.mode(), &mode)) {
    throw std::invalid_argument("MakeModelSet: mode " + std::to_string(m.mode()) + " is unknown");
  }
  if (m.steps_total() < 1) {
    throw std::invalid_argument("MakeModelSet: steps_total " + std::to_string(m.steps_total()) +
                                " < 1");
  }
  return AdpModelSet(mode, m.steps_total(), m.clamp_nonnegative(), m.log_scale_g());
}

void ApplyModelMsg(const msg::ModelMsg& m, AdpModelSet* set) {
  if (set == nullptr) throw std::invalid_argument("ApplyModelMsg: null set");
  ModelStep decoded = FromModelMsg(m);
  if (m.mode() != ModeToOctet(set->mode()) || m.steps_total() != set->steps() ||
      m.clamp_nonnegative() != set->clamp_nonnegative() ||
      !(m.log_scale_g() == set->log_scale_g())) {
    std::ostringstream os;
    os.precision(17);
    os << "ApplyModelMsg: model (mode " << static_cast<int>(m.mode()) << ", steps_total "
       << m.steps_total() << ", clamp " << m.clamp_nonnegative() << ", log_scale_g "
       << m.log_scale_g() << ") does not fit the set (mode "
       << static_cast<int>(ModeToOctet(set->mode())) << ", steps " << set->steps() << ", clamp "
       << set->clamp_nonnegative() << ", log_scale_g " << set->log_scale_g() << ")";
    throw std::invalid_argument(os.str());
  }
  set->Set(decoded.step, std::move(decoded.net), decoded.fit);
}

}  // namespace powerflex::idl
