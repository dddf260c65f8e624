#pragma once
// What a receiver accepts (Limits), the outcome of a validation, the job a message must belong to (conversion.h says how the functions behave).

#include <cstdint>
#include <optional>
#include <string>
#include <utility>

#include "powerflex/core/config.h"
#include "powerflex/core/terminal_penalty.h"

namespace powerflex::idl {

/// What a receiver accepts at most. The defaults cover every configuration the project's
/// ProblemConfig::IsValid accepts, with a margin, while keeping one message below ~100 MB.
struct Limits {
  /// TaskMsg.count and the ResultMsg sequences: states of one task. [1, 10^5] (IDL bound). 10^5 states
  /// are 2.4 MB of doubles; a step has at most 10^6 samples (AdpOptions.samples_per_step).
  std::int64_t max_states_per_task = 100000;
  /// first_sample + count of a task: samples of one step. [1, 10^6] (IDL bound). AdpOptions allows 10^6.
  std::int64_t max_samples_per_step = 1000000;
  /// Hidden layers of a network. [0, 6] (the IDL bounds layer_sizes to 8 entries).
  /// AdpOptions allows 1..4; an affine model (0) is a valid Mlp.
  int max_hidden_layers = 4;
  /// Width of a hidden layer. [1, 10^5]. AdpOptions allows 256.
  std::int64_t max_layer_width = 256;
  /// Parameters of one network. [1, 10^6] (IDL bound). Four 256-wide layers have 198,401.
  std::int64_t max_params = 1000000;
  /// Cells of a reachable-set layer, nx * nv. [1, 4 * 10^6] (IDL bound). The paper's box (7 m x 5 m/s) with
  /// the smallest cells ReachOptions is likely to see (1 cm x 1 cm/s) has 350,000; 4 * 10^6
  /// cells are 32 MB of floats per layer.
  std::int64_t max_cells = 4000000;
  /// N, control steps of a job. [1, 10^6] (IDL bound) (a 10^6 s cycle at 1 s is 11.6 days).
  std::int64_t max_steps = 1000000;
  /// Engine map grid points (speed x torque) and each map vector. [4, 10^6] (IDL bound).
  std::int64_t max_map_points = 1000000;
  /// Bytes of JobSpec.config_toml. [1, 2^20] (IDL bound). configs/paper.toml is about 2 KB.
  std::int64_t max_config_bytes = 1 << 20;
  /// WorkerStatusMsg.threads. [1, 10^6].
  std::int64_t max_threads = 4096;
  /// Ensemble members of a network, TaskMsg.member < this. [1, 1000]. AdpOptions allows 16.
  std::int64_t max_ensemble_members = 16;
  /// Tasks of one step, ceil(samples / task size). [1, 10^7]. Every task is one message each
  /// way and one entry of the coordinator's tables.
  std::int64_t max_tasks_per_step = 100000;

  /// True if every field is within its range; otherwise false and *error (if not null)
  /// names the field, its value and the range ("Limits.max_cells = 0: must be in [1, 1e9]").
  bool IsValid(std::string* error) const;
};

/// The outcome of a Validate* call. `ok` false: `reason` says which field, which value and
/// what was expected. Converts to bool.
struct ValidationResult {
  bool ok = true;
  std::string reason;
  explicit operator bool() const { return ok; }
  static ValidationResult Ok() { return {}; }
  static ValidationResult Fail(std::string why) { return {false, std::move(why)}; }
};

/// Whether a job fits `limits` before it starts: the samples of a step
/// (adp.samples_per_step <= max_samples_per_step), the tasks of a step (ceil(samples /
/// task_size) <= max_tasks_per_step, task_size <= max_states_per_task), the network (hidden
/// layers, widths, parameters of the widest model) and the steps. The reason names the
/// configured field, its value and the bound, e.g. "adp.samples_per_step = 2000000 exceeds
/// Limits.max_samples_per_step = 1000000".
ValidationResult CheckJobWithinLimits(const ProblemConfig& config, int steps, int task_size,
                                      const Limits& limits);

/// What a receiver knows about the job a message must belong to.
struct JobContext {
  std::string job_id;  ///< the message's job_id must equal this
  int steps = 0;       ///< N of the job: model steps 0..N-1, reach steps 0..N
  Mode mode = Mode::kFlexible;
  std::string config_digest;  ///< ModelMsg.config_digest must equal it; empty: not checked
  /// The job's adp.clamp_nonnegative and adp.target_log_scale_g: ModelMsg.clamp_nonnegative
  /// and log_scale_g must equal them (a model of other ones cannot be stored in the job's
  /// model set: ApplyModelMsg throws); unset: not checked. JobContent::Context() sets both.
  std::optional<bool> clamp_nonnegative{};
  std::optional<double> log_scale_g{};
};

}  // namespace powerflex::idl
