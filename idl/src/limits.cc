// Limits and the check of a job against them before it starts.
#include "powerflex/idl/conversion.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "checks.h"

namespace powerflex::idl {

bool Limits::IsValid(std::string* error) const {
  auto check = [error](const char* name, std::int64_t value, std::int64_t lo, std::int64_t hi,
                       const char* range) {
    if (value >= lo && value <= hi) return true;
    if (error)
      *error =
          std::string("Limits.") + name + " = " + std::to_string(value) + ": must be in " + range;
    return false;
  };
  // The sizes that travel in a sequence cannot exceed its bound in idl/powerflex.idl: a
  // larger limit would admit jobs whose messages no reader can hold.
  return check("max_states_per_task", max_states_per_task, 1, msg::MAX_STATES_PER_TASK,
               "[1, 1e5] (the IDL bound MAX_STATES_PER_TASK)") &&
         check("max_samples_per_step", max_samples_per_step, 1, msg::MAX_SAMPLES_PER_STEP,
               "[1, 1e6] (the IDL bound MAX_SAMPLES_PER_STEP)") &&
         check("max_hidden_layers", max_hidden_layers, 0, 6, "[0, 6]") &&
         check("max_layer_width", max_layer_width, 1, 100000, "[1, 1e5]") &&
         check("max_params", max_params, 1, msg::MAX_PARAMS, "[1, 1e6] (the IDL bound MAX_PARAMS)") &&
         check("max_cells", max_cells, 1, msg::MAX_CELLS, "[1, 4e6] (the IDL bound MAX_CELLS)") &&
         check("max_steps", max_steps, 1, msg::MAX_STEPS, "[1, 1e6] (the IDL bound MAX_STEPS)") &&
         check("max_map_points", max_map_points, 4, msg::MAX_MAP_POINTS,
               "[4, 1e6] (the IDL bound MAX_MAP_POINTS)") &&
         check("max_config_bytes", max_config_bytes, 1, msg::MAX_CONFIG_BYTES,
               "[1, 1048576] (the IDL bound MAX_CONFIG_BYTES)") &&
         check("max_threads", max_threads, 1, 1000000, "[1, 1e6]") &&
         check("max_tasks_per_step", max_tasks_per_step, 1, 10000000, "[1, 1e7]") &&
         check("max_ensemble_members", max_ensemble_members, 1, 1000, "[1, 1000]");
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
  if (config.adp.ensemble_size > limits.max_ensemble_members) {
    return exceeds("adp.ensemble_size", config.adp.ensemble_size, "max_ensemble_members",
                   limits.max_ensemble_members);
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

}  // namespace powerflex::idl
