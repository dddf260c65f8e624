#pragma once
// JobSpec <-> the job's content (conversion.h says how the functions behave).

#include <cstdint>
#include <string>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// Everything a JobSpec carries, decoded.
struct JobContent {
  std::string job_id;
  std::uint64_t epoch = 0;
  ProblemConfig config;
  std::string config_digest;  ///< io::ConfigDigest(config)
  DriveCycle cycle;
  std::string cycle_digest;  ///< io::CycleDigest(cycle)
  EngineMapData engine;
  Mode mode = Mode::kFlexible;
  int steps = 0;  ///< cycle.Steps()

  /// The JobContext of this job for the other Validate* calls.
  JobContext Context() const {
    return {job_id, steps, mode, config_digest, config.adp.clamp_nonnegative,
            config.adp.target_log_scale_g};
  }
};

/// JobSpec.config_toml as text, and set from text (the member is a bounded sequence of char,
/// see idl/powerflex.idl).
std::string ConfigToml(const msg::JobSpec& m);
void SetConfigToml(msg::JobSpec& m, const std::string& text);

/// Builds the JobSpec: config_toml = io::ConfigToToml(config) (the config, and with it the
/// time step, travels once, in this one form), both digests computed here,
/// steps = cycle.Steps(). Throws std::invalid_argument if job_id is not IsValidId, epoch is 0
/// or the cycle has no step.
msg::JobSpec ToJobSpec(const std::string& job_id, std::uint64_t epoch, const ProblemConfig& config,
                       const DriveCycle& cycle, const EngineMapData& engine, Mode mode);

/// Validates a received JobSpec: job_id (equal to expected_job_id, or any IsValidId id when
/// expected_job_id is empty), epoch >= 1 and >= held_epoch (0: none held), steps in
/// [1, limits.max_steps] and equal to cycle_speeds_mps.size() - 1, speeds finite and >= 0,
/// config_toml parsed strictly by
/// io::ParseConfigToml, both digests recomputed and equal to the ones sent, mode 0 or 1, the
/// engine map's sizes consistent (fuel = speeds x torques) and EngineMapData::Validate passing.
/// If `content` is not null and the message is valid, it receives the decoded job (so the
/// config is parsed once).
ValidationResult ValidateJobSpec(const msg::JobSpec& m, const std::string& expected_job_id,
                                 std::uint64_t held_epoch, const Limits& limits = {},
                                 JobContent* content = nullptr);

/// Decodes a JobSpec; throws std::invalid_argument with the ValidateJobSpec reason (any job
/// id, no epoch held, default Limits) if it is not valid.
JobContent FromJobSpec(const msg::JobSpec& m);

}  // namespace powerflex::idl
