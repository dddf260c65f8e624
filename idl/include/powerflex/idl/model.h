#pragma once
// AdpModelSet step k <-> ModelMsg (conversion.h says how the functions behave).

#include <cstdint>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/mlp.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// phi_k of `set` with its normalisation and fit summary. Throws std::invalid_argument if
/// !set.Has(k), version is 0 or job_id is not IsValidId.
msg::ModelMsg ToModelMsg(const std::string& job_id, const AdpModelSet& set, int k,
                         std::uint64_t version, const std::string& config_digest);

/// Validates a received model: job id, steps_total == job.steps, step in [0, job.steps),
/// mode equal to job.mode, config_digest equal to job.config_digest (when that is not empty),
/// clamp_nonnegative and log_scale_g equal to the job's (when set in `job`),
/// version >= 1 and >= held_version (0: none held; equal is accepted, it is a re-delivery),
/// layer_sizes = {Inputs(mode), h_1..h_H, 1} with 0 <= H <= limits.max_hidden_layers and each
/// h in [1, limits.max_layer_width], params.size() equal to what the sizes imply (sum of
/// out * (in + 1)) and <= limits.max_params, params finite, input_offset/input_scale of size
/// Inputs(mode), finite, scales != 0, output offset/scale finite with scale != 0,
/// log_scale_g finite in [0, 1000], fit_iterations >= 0, fit_termination one of the four
/// ToString(Termination) names, the fit's real numbers not infinite (NaN means "not
/// available") and the RMSEs not negative.
ValidationResult ValidateModelMsg(const msg::ModelMsg& m, const JobContext& job,
                                  std::uint64_t held_version, const Limits& limits = {});

/// A decoded network.
struct ModelStep {
  int step = 0;
  std::uint64_t version = 0;
  Mlp net{1, {}};  // replaced by the decoded network
  FitSummary fit;
};

/// Decodes a model; throws std::invalid_argument if its structure is inconsistent (the
/// checks of ValidateModelMsg that do not need a JobContext, with default Limits).
ModelStep FromModelMsg(const msg::ModelMsg& m);

/// An empty AdpModelSet shaped as the model's job (mode, steps_total, clamp, log scale).
/// Throws std::invalid_argument on an unknown mode or steps_total < 1.
AdpModelSet MakeModelSet(const msg::ModelMsg& m);

/// Decodes `m` and stores it as step m.step() of *set. Throws std::invalid_argument if the
/// model does not fit the set (mode, steps, clamp_nonnegative or log_scale_g differ, or
/// FromModelMsg throws).
void ApplyModelMsg(const msg::ModelMsg& m, AdpModelSet* set);

}  // namespace powerflex::idl
