#pragma once
// The one place where DDS messages (idl/powerflex.idl, generated into powerflex::msg) and the
// core types meet (DESIGN.md section 5, idl/README.md).
//
// Two kinds of functions:
//   - To*Msg / From*Msg convert. To* take trusted local data. From* expect a message that
//     passed its Validate* function; they re-check the structure they rely on and throw
//     std::invalid_argument (with the Validate* reason) if it does not hold, so a skipped
//     validation is a loud error, never undefined behaviour.
//   - Validate* check a received message before anything uses it: sizes consistent with each
//     other and within Limits, values finite and in range, job id and step known, version not
//     older than the one held. They never throw and never crash, whatever the content (NaN,
//     negative or huge counts, empty strings, mismatched sequences); the reason names the
//     field, its value and what was expected, e.g.
//     "TaskMsg.states.size(): 299, expected 3 * count = 300".
//
// Identifiers (job ids, worker ids) are 1..64 characters from [A-Za-z0-9._-], so they fit the
// IDL bounds and can be put in topic names and content-filter parameters without quoting.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/mlp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

// ---------------------------------------------------------------------------------------------
// Topics and QoS profiles (deploy/qos/powerflex_profiles.xml).

/// A topic: its name below the runtime prefix and the XML profiles of its endpoints.
struct TopicSpec {
  const char* name;            ///< topic name below the prefix, see TopicName
  const char* writer_profile;  ///< data_writer profile_name in powerflex_profiles.xml
  const char* reader_profile;  ///< data_reader profile_name
};

inline constexpr TopicSpec kJobTopic{"job", "powerflex_jobs_writer", "powerflex_jobs_reader"};
inline constexpr TopicSpec kReachTopic{"reach", "powerflex_reach_writer", "powerflex_reach_reader"};
inline constexpr TopicSpec kTaskTopic{"task", "powerflex_tasks_writer", "powerflex_tasks_reader"};
inline constexpr TopicSpec kResultTopic{"result", "powerflex_results_writer",
                                        "powerflex_results_reader"};
inline constexpr TopicSpec kModelTopic{"model", "powerflex_models_writer",
                                       "powerflex_models_reader"};
inline constexpr TopicSpec kWorkerStatusTopic{"worker_status", "powerflex_status_writer",
                                              "powerflex_status_reader"};
inline constexpr TopicSpec kJobProgressTopic{"job_progress", "powerflex_progress_writer",
                                             "powerflex_progress_reader"};
/// Every topic, for loops (tests, tools).
inline constexpr TopicSpec kAllTopics[] = {kJobTopic,        kReachTopic, kTaskTopic,
                                           kResultTopic,     kModelTopic, kWorkerStatusTopic,
                                           kJobProgressTopic};

/// Participant profiles: loopback UDP + 16 MiB shared memory (one machine, the default), and
/// UDP on every interface + shared memory (several hosts).
inline constexpr char kParticipantProfile[] = "powerflex_participant";
inline constexpr char kParticipantProfileLan[] = "powerflex_participant_lan";

/// "<prefix>/<name>". A trailing '/' of the prefix is not doubled; an empty prefix gives
/// `name` alone. Example: TopicName("pf/test-4711", kModelTopic.name) == "pf/test-4711/model".
std::string TopicName(const std::string& prefix, const char* name);

/// Content filter of a worker's task reader: it receives only tasks assigned to it.
/// Parameter %0 is TaskFilterParameter(worker_id).
inline constexpr char kTaskFilterExpression[] = "worker_id = %0";
/// The quoted filter parameter ("'worker-1'"); worker_id must satisfy IsValidId.
std::string TaskFilterParameter(const std::string& worker_id);

/// Registers the generated TypeObjects of every message with Fast DDS (idempotent, thread-
/// safe). Call once before creating topics: the SQL content filter of a worker's task reader
/// (kTaskFilterExpression) needs the TaskMsg TypeObject, and create_contentfilteredtopic
/// fails without it.
void RegisterTypeObjects();

/// 1..64 characters from [A-Za-z0-9._-].
bool IsValidId(const std::string& id);

/// WorkerStatusMsg.state values.
inline constexpr char kWorkerIdle[] = "idle";
inline constexpr char kWorkerBusy[] = "busy";
inline constexpr char kWorkerStopping[] = "stopping";
/// JobProgressMsg.state values.
inline constexpr char kJobStarting[] = "starting";
inline constexpr char kJobTraining[] = "training";
inline constexpr char kJobDone[] = "done";
inline constexpr char kJobFailed[] = "failed";

/// ResultMsg.status values (0 ok, anything else an error; these are the ones workers send).
inline constexpr std::int32_t kResultOk = 0;
inline constexpr std::int32_t kResultMissingInputs = 1;  ///< phi_{k+1} or R(k+1) not available
inline constexpr std::int32_t kResultComputeError = 2;   ///< the target computation failed

// ---------------------------------------------------------------------------------------------
// Validation.

/// What a receiver accepts at most. The defaults cover every configuration the project's
/// ProblemConfig::IsValid accepts, with a margin, while keeping one message below ~100 MB.
struct Limits {
  /// TaskMsg.count and the ResultMsg sequences: states of one task. [1, 10^7]. 10^5 states
  /// are 2.4 MB of doubles; a step has at most 10^6 samples (AdpOptions.samples_per_step).
  std::int64_t max_states_per_task = 100000;
  /// first_sample + count of a task: samples of one step. [1, 10^9]. AdpOptions allows 10^6.
  std::int64_t max_samples_per_step = 1000000;
  /// Hidden layers of a network. [0, 6] (the IDL bounds layer_sizes to 8 entries).
  /// AdpOptions allows 1..4; an affine model (0) is a valid Mlp.
  int max_hidden_layers = 4;
  /// Width of a hidden layer. [1, 10^5]. AdpOptions allows 256.
  std::int64_t max_layer_width = 256;
  /// Parameters of one network. [1, 10^9]. Four 256-wide layers have 198,401.
  std::int64_t max_params = 1000000;
  /// Cells of a reachable-set layer, nx * nv. [1, 10^9]. The paper's box (7 m x 5 m/s) with
  /// the smallest cells ReachOptions is likely to see (1 cm x 1 cm/s) has 350,000; 4 * 10^6
  /// cells are 32 MB of floats per layer.
  std::int64_t max_cells = 4000000;
  /// N, control steps of a job. [1, 10^6] (a 10^6 s cycle at 1 s is 11.6 days).
  std::int64_t max_steps = 1000000;
  /// Engine map grid points (speed x torque) and each map vector. [4, 10^8].
  std::int64_t max_map_points = 1000000;
  /// Bytes of JobSpec.config_toml. [1, 10^9]. configs/paper.toml is about 2 KB.
  std::int64_t max_config_bytes = 1 << 20;
  /// WorkerStatusMsg.threads. [1, 10^6].
  std::int64_t max_threads = 4096;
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
};

// ---------------------------------------------------------------------------------------------
// JobSpec <-> the job's content.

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
  JobContext Context() const { return {job_id, steps, mode, config_digest}; }
};

/// Builds the JobSpec: config_toml = io::ConfigToToml(config), both digests computed here,
/// steps = cycle.Steps(). Throws std::invalid_argument if job_id is not IsValidId, epoch is 0
/// or the cycle has no step.
msg::JobSpec ToJobSpec(const std::string& job_id, std::uint64_t epoch, const ProblemConfig& config,
                       const DriveCycle& cycle, const EngineMapData& engine, Mode mode);

/// Validates a received JobSpec: job_id (equal to expected_job_id, or any IsValidId id when
/// expected_job_id is empty), epoch >= 1 and >= held_epoch (0: none held), steps in
/// [1, limits.max_steps] and equal to cycle_speeds_mps.size() - 1, speeds finite and >= 0,
/// cycle_dt_s finite > 0 and equal to the config's time_step_s, config_toml parsed strictly by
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

// ---------------------------------------------------------------------------------------------
// ReachableSets layer k <-> ReachLayerMsg.

/// R(k) of `reach`. Throws std::invalid_argument unless 0 <= k <= reach.steps() and job_id
/// is IsValidId.
msg::ReachLayerMsg ToReachLayerMsg(const std::string& job_id, const ReachableSets& reach, int k);

/// Validates a received layer: job id, step in [0, job.steps], nx, nv >= 1 (both 1 in fixed
/// mode), nx * nv <= limits.max_cells, grid origin finite, cell sizes finite and > 0,
/// soc_lo and soc_hi of size nx * nv with finite values. If expected_grid is not null the
/// grid must equal it exactly.
ValidationResult ValidateReachLayerMsg(const msg::ReachLayerMsg& m, const JobContext& job,
                                       const Limits& limits = {},
                                       const ReachGrid* expected_grid = nullptr);

/// One decoded layer. Collect layers 0..N and call ReachableSets::FromLayers(mode, grid, ...).
struct ReachLayerStep {
  int step = 0;
  ReachGrid grid;
  ReachLayer layer;
};

/// Decodes a layer; throws std::invalid_argument if its structure is inconsistent (sizes,
/// non-positive grid dimensions).
ReachLayerStep FromReachLayerMsg(const msg::ReachLayerMsg& m);

// ---------------------------------------------------------------------------------------------
// A batch of states <-> TaskMsg.

/// A task of step k: the states (one per column, [dx_m, dv_mps, soc]) are samples
/// first_sample .. first_sample + states.cols() - 1 of the step. Throws std::invalid_argument
/// on an invalid id, a negative first_sample or an empty batch.
msg::TaskMsg ToTaskMsg(const std::string& job_id, int step, std::uint64_t task_id,
                       std::uint32_t attempt, const std::string& worker_id,
                       std::int64_t first_sample, const Eigen::Ref<const Eigen::Matrix3Xd>& states);

/// Validates a received task: job id, step in [0, job.steps), worker_id equal to
/// expected_worker_id (when not empty; otherwise any IsValidId id), count in
/// [1, limits.max_states_per_task], first_sample >= 0 and first_sample + count <=
/// limits.max_samples_per_step, states.size() == 3 * count, every state finite.
ValidationResult ValidateTaskMsg(const msg::TaskMsg& m, const JobContext& job,
                                 const std::string& expected_worker_id, const Limits& limits = {});

/// The states of a task, 3 x count. Throws std::invalid_argument if count < 0 or
/// states.size() != 3 * count.
Eigen::Matrix3Xd FromTaskMsg(const msg::TaskMsg& m);

// ---------------------------------------------------------------------------------------------
// Bellman targets <-> ResultMsg.

/// The answer to `task` (ComputeBellmanTargets' outputs, one per state of the task; sizes
/// must equal task.count(), else std::invalid_argument). status = kResultOk.
msg::ResultMsg ToResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                           const Eigen::Ref<const Eigen::VectorXd>& targets,
                           const std::vector<Input>& argmin,
                           const std::vector<TargetStatus>& sample_status, double compute_s);

/// An error answer to `task` (status != 0, empty sequences). Throws std::invalid_argument if
/// status == kResultOk. The message is cut to the IDL bound of 256 characters.
msg::ResultMsg ToErrorResultMsg(const msg::TaskMsg& task, const std::string& worker_id,
                                std::int32_t status, const std::string& error_message,
                                double compute_s);

/// Validates a received result against the task it answers (`issued`, as the coordinator
/// sent it last): job id, step, task_id and first_sample equal to the task's, attempt <=
/// issued.attempt() (an older attempt's answer is still the same computation), worker_id
/// IsValidId, compute_s finite and >= 0. For status == 0 also: targets, argmin_w_e,
/// argmin_dT and sample_status of size issued.count(), each status 0, 1 or 2, targets finite
/// where the status is 0 (NaN elsewhere is expected), argmins finite. For status != 0 the
/// sequences are not looked at (the caller re-dispatches the task).
ValidationResult ValidateResultMsg(const msg::ResultMsg& m, const JobContext& job,
                                   const msg::TaskMsg& issued, const Limits& limits = {});

/// A decoded successful result.
struct TaskResult {
  std::uint64_t task_id = 0;
  std::int64_t first_sample = 0;
  Eigen::VectorXd targets;
  std::vector<Input> argmin;
  std::vector<TargetStatus> sample_status;
  double compute_s = 0.0;
};

/// Decodes a result; throws std::invalid_argument if status != 0, the four sequences differ
/// in size or a status value is unknown.
TaskResult FromResultMsg(const msg::ResultMsg& m);

// ---------------------------------------------------------------------------------------------
// AdpModelSet step k <-> ModelMsg.

/// phi_k of `set` with its normalisation and fit summary. Throws std::invalid_argument if
/// !set.Has(k), version is 0 or job_id is not IsValidId.
msg::ModelMsg ToModelMsg(const std::string& job_id, const AdpModelSet& set, int k,
                         std::uint64_t version, const std::string& config_digest);

/// Validates a received model: job id, steps_total == job.steps, step in [0, job.steps),
/// mode equal to job.mode, config_digest equal to job.config_digest (when that is not empty),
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

// ---------------------------------------------------------------------------------------------
// Status messages (no core counterpart).

/// worker_id IsValidId, threads in [1, limits.max_threads], state one of idle/busy/stopping,
/// in_flight >= 0, job_id empty or IsValidId.
ValidationResult ValidateWorkerStatusMsg(const msg::WorkerStatusMsg& m, const Limits& limits = {});

/// job_id == expected_job_id, steps_total in [1, limits.max_steps], step in [0, steps_total]
/// (steps_total: no step started yet), tasks_done <= tasks_total, workers >= 0, last_fit_rmse
/// and eta_s NaN (unknown) or finite and >= 0, state one of starting/training/done/failed.
ValidationResult ValidateJobProgressMsg(const msg::JobProgressMsg& m,
                                        const std::string& expected_job_id,
                                        const Limits& limits = {});

// ---------------------------------------------------------------------------------------------

/// Mode <-> the octet of the messages (0 fixed, 1 flexible).
std::uint8_t ModeToOctet(Mode mode);
/// False (and *mode untouched) for an octet other than 0 or 1.
bool ModeFromOctet(std::uint8_t octet, Mode* mode);

}  // namespace powerflex::idl
