#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "powerflex/idl/powerflexTypeObject.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"

namespace powerflex::idl {
namespace internal {
namespace {

// Builds a reason: Why("TaskMsg.count", m.count(), "must be in [1, 100000]").
template <typename T>
std::string Why(const char* field, const T& value, const std::string& expected) {
  std::ostringstream os;
  os.precision(17);
  os << field << ": " << value << ", " << expected;
  return os.str();
}

std::string Quoted(const std::string& s) {
  // Received strings may hold anything; show at most 80 printable characters.
  std::string out = "'";
  for (std::size_t i = 0; i < s.size() && i < 80; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (s.size() > 80) out += "...";
  return out + "'";
}

template <std::size_t N>
std::string Str(const eprosima::fastrtps::fixed_string<N>& s) {
  return s.to_string();
}

bool AllFinite(const std::vector<double>& v, std::size_t* bad) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      *bad = i;
      return false;
    }
  }
  return true;
}

bool AllFinite(const std::vector<float>& v, std::size_t* bad) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      *bad = i;
      return false;
    }
  }
  return true;
}

// "<msg>.<field>[i] = value: not finite".
std::string NotFinite(const char* field, std::size_t index, double value) {
  std::ostringstream os;
  os.precision(17);
  os << field << "[" << index << "] = " << value << ", expected a finite value";
  return os.str();
}

ValidationResult CheckJobId(const char* field, const std::string& got,
                            const std::string& expected) {
  if (got != expected) {
    return ValidationResult::Fail(std::string(field) + ": " + Quoted(got) +
                                  ", expected the known job " + Quoted(expected));
  }
  return ValidationResult::Ok();
}

ValidationResult CheckId(const char* field, const std::string& id) {
  if (!IsValidId(id)) {
    return ValidationResult::Fail(std::string(field) + ": " + Quoted(id) +
                                  ", expected 1..64 characters from [A-Za-z0-9._-]");
  }
  return ValidationResult::Ok();
}

bool FitReal(double x) { return !std::isinf(x); }  // NaN = "not available"
bool FitRmse(double x) { return std::isnan(x) || (std::isfinite(x) && x >= 0.0); }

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
  if (m.fit_iterations() < 0) {
    return ValidationResult::Fail(
        Why("ModelMsg.fit_iterations", m.fit_iterations(), "expected >= 0"));
  }
  FitSummary::Termination termination{};
  if (!TerminationFromString(Str(m.fit_termination()), &termination)) {
    return ValidationResult::Fail("ModelMsg.fit_termination: " + Quoted(Str(m.fit_termination())) +
                                  ", expected param_change, max_iterations, mu_limit, gradient or rmse_stall");
  }
  if (!FitRmse(m.fit_train_rmse())) {
    return ValidationResult::Fail(
        Why("ModelMsg.fit_train_rmse", m.fit_train_rmse(), "expected NaN or finite >= 0"));
  }
  if (!FitRmse(m.fit_holdout_rmse())) {
    return ValidationResult::Fail(
        Why("ModelMsg.fit_holdout_rmse", m.fit_holdout_rmse(), "expected NaN or finite >= 0"));
  }
  if (!FitReal(m.fit_effective_params()) || !FitReal(m.fit_alpha()) || !FitReal(m.fit_beta())) {
    return ValidationResult::Fail(
        "ModelMsg.fit_effective_params/fit_alpha/fit_beta: infinite, "
        "expected finite or NaN");
  }
  return ValidationResult::Ok();
}

ValidationResult CheckReachStructure(const msg::ReachLayerMsg& m, const Limits& limits) {
  if (m.nx() < 1 || m.nv() < 1) {
    return ValidationResult::Fail("ReachLayerMsg.nx/nv: " + std::to_string(m.nx()) + " x " +
                                  std::to_string(m.nv()) + ", expected both >= 1");
  }
  const std::int64_t cells = static_cast<std::int64_t>(m.nx()) * static_cast<std::int64_t>(m.nv());
  if (cells > limits.max_cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.nx * nv", cells,
                                      "expected at most " + std::to_string(limits.max_cells)));
  }
  if (!std::isfinite(m.dx_lo_m()) || !std::isfinite(m.dv_lo_mps())) {
    return ValidationResult::Fail("ReachLayerMsg.dx_lo_m/dv_lo_mps: not finite");
  }
  if (!(std::isfinite(m.cell_dx_m()) && m.cell_dx_m() > 0.0)) {
    return ValidationResult::Fail(
        Why("ReachLayerMsg.cell_dx_m", m.cell_dx_m(), "expected finite > 0"));
  }
  if (!(std::isfinite(m.cell_dv_mps()) && m.cell_dv_mps() > 0.0)) {
    return ValidationResult::Fail(
        Why("ReachLayerMsg.cell_dv_mps", m.cell_dv_mps(), "expected finite > 0"));
  }
  if (static_cast<std::int64_t>(m.soc_lo().size()) != cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.soc_lo.size()", m.soc_lo().size(),
                                      "expected nx * nv = " + std::to_string(cells)));
  }
  if (static_cast<std::int64_t>(m.soc_hi().size()) != cells) {
    return ValidationResult::Fail(Why("ReachLayerMsg.soc_hi.size()", m.soc_hi().size(),
                                      "expected nx * nv = " + std::to_string(cells)));
  }
  std::size_t bad = 0;
  if (!AllFinite(m.soc_lo(), &bad))
    return ValidationResult::Fail(
        NotFinite("ReachLayerMsg.soc_lo", bad, static_cast<double>(m.soc_lo()[bad])));
  if (!AllFinite(m.soc_hi(), &bad))
    return ValidationResult::Fail(
        NotFinite("ReachLayerMsg.soc_hi", bad, static_cast<double>(m.soc_hi()[bad])));
  return ValidationResult::Ok();
}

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

// Runs a validation so that nothing escapes: a received message is never a crash, also when
// an allocation for a reason string fails.
template <typename F>
ValidationResult Guarded(const char* what, F&& f) {
  try {
    return f();
  } catch (const std::exception& e) {
    return ValidationResult::Fail(std::string(what) + ": exception while validating: " + e.what());
  } catch (...) {
    return ValidationResult::Fail(std::string(what) + ": unknown exception while validating");
  }
}

}  // namespace
}  // namespace internal

using internal::CheckId;
using internal::CheckJobId;
using internal::NotFinite;
using internal::Quoted;
using internal::Str;
using internal::Why;

// ---------------------------------------------------------------------------------------------

std::string TopicName(const std::string& prefix, const char* name) {
  if (prefix.empty()) return name;
  if (prefix.back() == '/') return prefix + name;
  return prefix + "/" + name;
}

void RegisterTypeObjects() {
  // The generated function re-adds every object on each call and has no guard of its own.
  static std::once_flag once;
  std::call_once(once, [] { registerpowerflexTypes(); });
}

std::string TaskFilterParameter(const std::string& worker_id) { return "'" + worker_id + "'"; }

bool IsValidId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (const char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::uint8_t ModeToOctet(Mode mode) { return mode == Mode::kFixed ? 0 : 1; }

bool ModeFromOctet(std::uint8_t octet, Mode* mode) {
  if (octet == 0) {
    *mode = Mode::kFixed;
    return true;
  }
  if (octet == 1) {
    *mode = Mode::kFlexible;
    return true;
  }
  return false;
}

bool Limits::IsValid(std::string* error) const {
  auto check = [error](const char* name, std::int64_t value, std::int64_t lo, std::int64_t hi,
                       const char* range) {
    if (value >= lo && value <= hi) return true;
    if (error)
      *error =
          std::string("Limits.") + name + " = " + std::to_string(value) + ": must be in " + range;
    return false;
  };
  return check("max_states_per_task", max_states_per_task, 1, 10000000, "[1, 1e7]") &&
         check("max_samples_per_step", max_samples_per_step, 1, 1000000000, "[1, 1e9]") &&
         check("max_hidden_layers", max_hidden_layers, 0, 6, "[0, 6]") &&
         check("max_layer_width", max_layer_width, 1, 100000, "[1, 1e5]") &&
         check("max_params", max_params, 1, 1000000000, "[1, 1e9]") &&
         check("max_cells", max_cells, 1, 1000000000, "[1, 1e9]") &&
         check("max_steps", max_steps, 1, 1000000, "[1, 1e6]") &&
         check("max_map_points", max_map_points, 4, 100000000, "[4, 1e8]") &&
         check("max_config_bytes", max_config_bytes, 1, 1000000000, "[1, 1e9]") &&
         check("max_threads", max_threads, 1, 1000000, "[1, 1e6]") &&
         check("max_tasks_per_step", max_tasks_per_step, 1, 10000000, "[1, 1e7]");
}

ValidationResult CheckJobWithinLimits(const ProblemConfig& config, int steps, int task_size,
                                      const Limits& limits) {
  std::string error;
  if (!limits.IsValid(&error)) return ValidationResult::Fail(error);
  auto exceeds = [](const std::string& what, std::int64_t value, const char* bound,
                    std::int64_t limit) {
    return ValidationResult::Fail(what + " = " + std::to_string(value) + " exceeds Limits." +
                                  bound + " = " + std::to_string(limit));
  };
  const std::int64_t h = config.adp.samples_per_step;
  if (h > limits.max_samples_per_step) {
    return exceeds("adp.samples_per_step", h, "max_samples_per_step", limits.max_samples_per_step);
  }
  if (task_size < 1) return ValidationResult::Fail("task size " + std::to_string(task_size) + " < 1");
  if (task_size > limits.max_states_per_task) {
    return exceeds("task size", task_size, "max_states_per_task", limits.max_states_per_task);
  }
  const std::int64_t tasks = (h + task_size - 1) / task_size;
  if (tasks > limits.max_tasks_per_step) {
    return exceeds("tasks per step (adp.samples_per_step / task size, rounded up)", tasks,
                   "max_tasks_per_step", limits.max_tasks_per_step);
  }
  // The stored network: an ensemble is one network of K times the widths (config.h).
  const std::vector<int> hidden = EnsembleHiddenLayers(config.adp);
  if (static_cast<std::int64_t>(hidden.size()) > limits.max_hidden_layers) {
    return exceeds("adp.hidden_layers (count)", static_cast<std::int64_t>(hidden.size()),
                   "max_hidden_layers", limits.max_hidden_layers);
  }
  std::int64_t params = 0;
  std::int64_t in = 3;  // the flexible-demand network, the larger of the two
  for (std::size_t l = 0; l < hidden.size(); ++l) {
    if (hidden[l] > limits.max_layer_width) {
      return exceeds("adp.hidden_layers[" + std::to_string(l) + "] * adp.ensemble_size", hidden[l],
                     "max_layer_width",
                     limits.max_layer_width);
    }
    params += static_cast<std::int64_t>(hidden[l]) * (in + 1);
    in = hidden[l];
  }
  params += in + 1;
  if (params > limits.max_params) {
    return exceeds("network parameters (from adp.hidden_layers and adp.ensemble_size)", params,
                   "max_params",
                   limits.max_params);
  }
  if (steps > limits.max_steps) return exceeds("steps of the cycle", steps, "max_steps", limits.max_steps);
  return ValidationResult::Ok();
}

// ---------------------------------------------------------------------------------------------
// JobSpec.

msg::JobSpec ToJobSpec(const std::string& job_id, std::uint64_t epoch, const ProblemConfig& config,
                       const DriveCycle& cycle, const EngineMapData& engine, Mode mode) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToJobSpec: job id " + Quoted(job_id) + " is not valid");
  if (epoch == 0) throw std::invalid_argument("ToJobSpec: epoch must be >= 1");
  if (cycle.Steps() < 1) throw std::invalid_argument("ToJobSpec: the cycle has no step");
  msg::JobSpec m;
  m.job_id(job_id);
  m.epoch(epoch);
  m.config_toml(io::ConfigToToml(config));
  m.config_digest(io::ConfigDigest(config));
  m.cycle_name(cycle.name);
  m.cycle_dt_s(cycle.time_step_s);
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
  if (!(std::isfinite(m.cycle_dt_s()) && m.cycle_dt_s() > 0.0)) {
    return ValidationResult::Fail(Why("JobSpec.cycle_dt_s", m.cycle_dt_s(), "expected finite > 0"));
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
    job.config = io::ParseConfigToml(m.config_toml(), "JobSpec.config_toml");
  } catch (const std::exception& e) {
    return ValidationResult::Fail(e.what());
  }
  job.cycle.name = Str(m.cycle_name());
  job.cycle.time_step_s = m.cycle_dt_s();
  job.cycle.speed_mps = speeds;
  // Same tolerance as VehicleModel's check of the cycle against the config.
  if (std::abs(job.cycle.time_step_s - job.config.time_step_s) > 1e-9 * job.config.time_step_s) {
    return ValidationResult::Fail(
        Why("JobSpec.cycle_dt_s", m.cycle_dt_s(),
            "expected the config's time_step_s = " + std::to_string(job.config.time_step_s)));
  }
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

// ---------------------------------------------------------------------------------------------
// ReachLayerMsg.

msg::ReachLayerMsg ToReachLayerMsg(const std::string& job_id, const ReachableSets& reach, int k) {
  if (!IsValidId(job_id))
    throw std::invalid_argument("ToReachLayerMsg: job id " + Quoted(job_id) + " is not valid");
  if (k < 0 || k > reach.steps()) {
    throw std::invalid_argument("ToReachLayerMsg: step " + std::to_string(k) + " outside [0, " +
                                std::to_string(reach.steps()) + "]");
  }
  const ReachGrid& g = reach.grid();
  const ReachLayer& layer = reach.layer(k);
  msg::ReachLayerMsg m;
  m.job_id(job_id);
  m.step(k);
  m.nx(g.nx);
  m.nv(g.nv);
  m.dx_lo_m(g.dx_lo_m);
  m.dv_lo_mps(g.dv_lo_mps);
  m.cell_dx_m(g.cell_dx_m);
  m.cell_dv_mps(g.cell_dv_mps);
  m.soc_lo(layer.soc_lo);
  m.soc_hi(layer.soc_hi);
  return m;
}

ValidationResult ValidateReachLayerMsg(const msg::ReachLayerMsg& m, const JobContext& job,
                                       const Limits& limits, const ReachGrid* expected_grid) {
  return internal::Guarded("ReachLayerMsg", [&]() -> ValidationResult {
    if (auto r = CheckJobId("ReachLayerMsg.job_id", Str(m.job_id()), job.job_id); !r) return r;
    if (m.step() < 0 || m.step() > job.steps) {
      return ValidationResult::Fail(Why("ReachLayerMsg.step", m.step(),
                                        "expected [0, N = " + std::to_string(job.steps) + "]"));
    }
    if (auto r = internal::CheckReachStructure(m, limits); !r) return r;
    if (job.mode == Mode::kFixed && (m.nx() != 1 || m.nv() != 1)) {
      return ValidationResult::Fail("ReachLayerMsg.nx/nv: " + std::to_string(m.nx()) + " x " +
                                    std::to_string(m.nv()) + ", expected 1 x 1 in fixed mode");
    }
    if (expected_grid) {
      const ReachGrid& g = *expected_grid;
      if (m.nx() != g.nx || m.nv() != g.nv || m.dx_lo_m() != g.dx_lo_m ||
          m.dv_lo_mps() != g.dv_lo_mps || m.cell_dx_m() != g.cell_dx_m ||
          m.cell_dv_mps() != g.cell_dv_mps) {
        return ValidationResult::Fail("ReachLayerMsg grid: " + std::to_string(m.nx()) + " x " +
                                      std::to_string(m.nv()) +
                                      " cells, differs from the job's grid " +
                                      std::to_string(g.nx) + " x " + std::to_string(g.nv));
      }
    }
    return ValidationResult::Ok();
  });
}

ReachLayerStep FromReachLayerMsg(const msg::ReachLayerMsg& m) {
  Limits unlimited;
  unlimited.max_cells = std::numeric_limits<std::int32_t>::max();  // ReachGrid::cells() is an int
  if (auto r = internal::CheckReachStructure(m, unlimited); !r) {
    throw std::invalid_argument("FromReachLayerMsg: " + r.reason);
  }
  ReachLayerStep out;
  out.step = m.step();
  out.grid.nx = m.nx();
  out.grid.nv = m.nv();
  out.grid.dx_lo_m = m.dx_lo_m();
  out.grid.dv_lo_mps = m.dv_lo_mps();
  out.grid.cell_dx_m = m.cell_dx_m();
  out.grid.cell_dv_mps = m.cell_dv_mps();
  out.layer.soc_lo = m.soc_lo();
  out.layer.soc_hi = m.soc_hi();
  return out;
}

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
    if (m.status() != kResultOk) return ValidationResult::Ok();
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
  m.fit_iterations(fit.iterations);
  m.fit_termination(ToString(fit.termination));
  m.fit_train_rmse(fit.train_rmse);
  m.fit_holdout_rmse(fit.holdout_rmse);
  m.fit_effective_params(fit.effective_params);
  m.fit_alpha(fit.alpha);
  m.fit_beta(fit.beta);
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
  out.fit.iterations = m.fit_iterations();
  powerflex::TerminationFromString(Str(m.fit_termination()), &out.fit.termination);
  out.fit.train_rmse = m.fit_train_rmse();
  out.fit.holdout_rmse = m.fit_holdout_rmse();
  out.fit.effective_params = m.fit_effective_params();
  out.fit.alpha = m.fit_alpha();
  out.fit.beta = m.fit_beta();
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
    if (auto r = CheckJobId("JobProgressMsg.job_id", Str(m.job_id()), expected_job_id); !r)
      return r;
    if (m.steps_total() < 1 || m.steps_total() > limits.max_steps) {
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
    const std::string state = Str(m.state());
    if (state != kJobStarting && state != kJobTraining && state != kJobDone &&
        state != kJobFailed) {
      return ValidationResult::Fail("JobProgressMsg.state: " + Quoted(state) +
                                    ", expected starting, training, done or failed");
    }
    return ValidationResult::Ok();
  });
}

}  // namespace powerflex::idl
