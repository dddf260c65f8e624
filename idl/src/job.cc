// JobSpec: conversion and validation.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "powerflex/core/vehicle_model.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"
#include "checks.h"

namespace powerflex::idl {

// ---------------------------------------------------------------------------------------------
// JobSpec.

std::string ConfigToml(const msg::JobSpec& m) {
  return std::string(m.config_toml().begin(), m.config_toml().end());
}

void SetConfigToml(msg::JobSpec& m, const std::string& text) {
  m.config_toml(std::vector<char>(text.begin(), text.end()));
}

msg::JobSpec ToJobSpec(const std::string& job_id, std::uint64_t epoch, const ProblemConfig& config,
                       const DriveCycle& cycle, const EngineMapData& engine, Mode mode) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToJobSpec: job id " + Quoted(job_id) + " is not valid");
  if (epoch == 0) throw std::invalid_argument("ToJobSpec: epoch must be >= 1");
  if (cycle.Steps() < 1) throw std::invalid_argument("ToJobSpec: the cycle has no step");
  msg::JobSpec m;
  m.job_id(job_id);
  m.epoch(epoch);
  SetConfigToml(m, io::ConfigToToml(config));
  m.config_digest(io::ConfigDigest(config));
  m.cycle_name(cycle.name);
  m.cycle_speeds_mps(cycle.speed_mps);
  m.cycle_digest(io::CycleDigest(cycle));
  m.map_speed_rad_s(engine.speed_rad_s);
  m.map_torque_Nm(engine.torque_Nm);
  m.map_fuel_g_s(engine.fuel_g_s);
  m.full_load_speed_rad_s(engine.full_load_speed_rad_s);
  m.full_load_torque_Nm(engine.full_load_torque_Nm);
  m.mode(ModeToOctet(mode));
  m.steps(cycle.Steps());
  return m;
}

namespace {

ValidationResult ValidateJobSpecImpl(const msg::JobSpec& m, const std::string& expected_job_id,
                                     std::uint64_t held_epoch, const Limits& limits,
                                     JobContent* content) {
  const std::string job_id = Str(m.job_id());
  if (expected_job_id.empty()) {
    if (auto r = CheckId("JobSpec.job_id", job_id); !r) return r;
  } else if (auto r = CheckJobId("JobSpec.job_id", job_id, expected_job_id); !r) {
    return r;
  }
  if (m.epoch() == 0 || m.epoch() < held_epoch) {
    return ValidationResult::Fail(
        Why("JobSpec.epoch", m.epoch(),
            "expected >= 1 and not older than the held epoch " + std::to_string(held_epoch)));
  }
  Mode mode{};
  if (!ModeFromOctet(m.mode(), &mode)) {
    return ValidationResult::Fail(
        Why("JobSpec.mode", static_cast<int>(m.mode()), "expected 0 (fixed) or 1 (flexible)"));
  }
  if (m.steps() < 1 || m.steps() > limits.max_steps) {
    return ValidationResult::Fail(
        Why("JobSpec.steps", m.steps(), "expected [1, " + std::to_string(limits.max_steps) + "]"));
  }
  const auto& speeds = m.cycle_speeds_mps();
  if (static_cast<std::int64_t>(speeds.size()) != static_cast<std::int64_t>(m.steps()) + 1) {
    return ValidationResult::Fail(
        Why("JobSpec.cycle_speeds_mps.size()", speeds.size(),
            "expected steps + 1 = " + std::to_string(static_cast<std::int64_t>(m.steps()) + 1)));
  }
  std::size_t bad = 0;
  if (!internal::AllFinite(speeds, &bad))
    return ValidationResult::Fail(NotFinite("JobSpec.cycle_speeds_mps", bad, speeds[bad]));
  for (std::size_t i = 0; i < speeds.size(); ++i) {
    if (speeds[i] < 0.0) {
      return ValidationResult::Fail(
          Why(("JobSpec.cycle_speeds_mps[" + std::to_string(i) + "]").c_str(), speeds[i],
              "expected >= 0"));
    }
  }
  // Engine map: sizes first (with overflow-safe products), then the core's own checks.
  const auto n_speed = static_cast<std::int64_t>(m.map_speed_rad_s().size());
  const auto n_torque = static_cast<std::int64_t>(m.map_torque_Nm().size());
  const std::int64_t max_axis = limits.max_map_points;
  if (n_speed > max_axis || n_torque > max_axis ||
      static_cast<std::int64_t>(m.full_load_speed_rad_s().size()) > max_axis ||
      static_cast<std::int64_t>(m.full_load_torque_Nm().size()) > max_axis) {
    return ValidationResult::Fail(
        "JobSpec engine map: a vector is longer than Limits.max_map_points = " +
        std::to_string(max_axis));
  }
  if (n_speed * n_torque > limits.max_map_points) {
    return ValidationResult::Fail(Why("JobSpec engine map: speeds x torques", n_speed * n_torque,
                                      "expected at most " + std::to_string(limits.max_map_points)));
  }
  if (static_cast<std::int64_t>(m.map_fuel_g_s().size()) != n_speed * n_torque) {
    return ValidationResult::Fail(
        Why("JobSpec.map_fuel_g_s.size()", m.map_fuel_g_s().size(),
            "expected speeds x torques = " + std::to_string(n_speed * n_torque)));
  }
  if (static_cast<std::int64_t>(m.config_toml().size()) > limits.max_config_bytes) {
    return ValidationResult::Fail(
        Why("JobSpec.config_toml.size()", m.config_toml().size(),
            "expected at most " + std::to_string(limits.max_config_bytes)));
  }
  if (m.config_toml().empty())
    return ValidationResult::Fail("JobSpec.config_toml: empty, expected the config's TOML text");

  JobContent job;
  job.job_id = job_id;
  job.epoch = m.epoch();
  job.mode = mode;
  job.steps = m.steps();
  job.engine.speed_rad_s = m.map_speed_rad_s();
  job.engine.torque_Nm = m.map_torque_Nm();
  job.engine.fuel_g_s = m.map_fuel_g_s();
  job.engine.full_load_speed_rad_s = m.full_load_speed_rad_s();
  job.engine.full_load_torque_Nm = m.full_load_torque_Nm();
  try {
    job.engine.Validate();
  } catch (const std::exception& e) {
    return ValidationResult::Fail(std::string("JobSpec engine map: ") + e.what());
  }
  try {
    job.config = io::ParseConfigToml(ConfigToml(m), "JobSpec.config_toml");
  } catch (const std::exception& e) {
    return ValidationResult::Fail(e.what());
  }
  job.cycle.name = Str(m.cycle_name());
  // The time step travels once, in the config (time_step_s, checked by its parser); the
  // cycle's samples are that far apart. A sender whose cycle had another step could not have
  // built its VehicleModel (core's check), and its cycle digest would not match this cycle's.
  job.cycle.time_step_s = job.config.time_step_s;
  job.cycle.speed_mps = speeds;
  job.config_digest = io::ConfigDigest(job.config);
  if (job.config_digest != Str(m.config_digest())) {
    return ValidationResult::Fail("JobSpec.config_digest: " + Quoted(Str(m.config_digest())) +
                                  ", expected the digest of config_toml " +
                                  Quoted(job.config_digest));
  }
  job.cycle_digest = io::CycleDigest(job.cycle);
  if (job.cycle_digest != Str(m.cycle_digest())) {
    return ValidationResult::Fail("JobSpec.cycle_digest: " + Quoted(Str(m.cycle_digest())) +
                                  ", expected the digest of the cycle " + Quoted(job.cycle_digest));
  }
  // Every receiver builds the job's VehicleModel from it: a job it could not build (core's own
  // checks, e.g. fewer than two feasible torques at some speed of the map; found by
  // fuzz/job_spec_cdr) is refused here rather than thrown where the job is taken.
  try {
    const VehicleModel model(job.config, job.engine, job.cycle);
  } catch (const std::exception& e) {
    return ValidationResult::Fail(std::string("JobSpec: no vehicle model can be built from it: ") +
                                  e.what());
  }
  if (content) *content = std::move(job);
  return ValidationResult::Ok();
}

}  // namespace

ValidationResult ValidateJobSpec(const msg::JobSpec& m, const std::string& expected_job_id,
                                 std::uint64_t held_epoch, const Limits& limits,
                                 JobContent* content) {
  // Nothing may escape: a received message is never a crash (allocation failures included).
  return internal::Guarded("JobSpec", [&] {
    return ValidateJobSpecImpl(m, expected_job_id, held_epoch, limits, content);
  });
}

JobContent FromJobSpec(const msg::JobSpec& m) {
  JobContent job;
  const ValidationResult r = ValidateJobSpec(m, "", 0, Limits{}, &job);
  if (!r) throw std::invalid_argument("FromJobSpec: " + r.reason);
  return job;
}

}  // namespace powerflex::idl
