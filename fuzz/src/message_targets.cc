#include "powerflex/fuzz/message_targets.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/idl/wire.h"

namespace powerflex::fuzz {

const char* const kWorkerId = "w1";
const int kTaskSize = 8;

std::string CapturedJobFile() {
  return std::string(POWERFLEX_SOURCE_DIR) + "/tests/fuzz/captured_job.cdr";
}

namespace {

using eprosima::fastrtps::rtps::InstanceHandle_t;
using eprosima::fastrtps::rtps::SerializedPayload_t;

[[noreturn]] void Violated(const std::string& what) { throw InvariantViolation(what); }
void Require(bool ok, const char* what) {
  if (!ok) Violated(what);
}

Result Accepted() { return Result{Outcome::kLoaded, ""}; }
Result Rejected(std::string why) {
  Require(!why.empty(), "rejected with an empty reason");
  return Result{Outcome::kRejected, std::move(why)};
}

// Step 1 of message_targets.h: the payload through the registered TopicDataType, as Fast DDS
// hands it over (SerializedPayload_t with data, length and max_size of the sample). A keyed
// type's getKey() also runs on whatever deserialize() left in the object, as
// DataReaderHistory's compute_key_for_change does for a sample without a key hash (it
// ignores deserialize()'s answer).
template <class P, class T>
bool Decode(std::string_view data, T* out) {
  static P type;  // one per type, as a participant registers it once
  SerializedPayload_t payload(static_cast<std::uint32_t>(data.size()));
  std::copy(data.begin(), data.end(), payload.data);
  payload.length = static_cast<std::uint32_t>(data.size());
  const bool ok = type.deserialize(&payload, out);
  if (type.m_isGetKeyDefined) {
    InstanceHandle_t handle;
    type.getKey(out, &handle, false);
  }
  return ok;
}

template <class T>
Result NotDecoded(const char* type) {
  return Rejected(std::string(type) + ": deserialize() refused the payload");
}

// The job every receiver of the other targets holds: tests/fuzz/captured_job.cdr, decoded
// and validated by the same code (a setup error, not a finding, if it does not load).
struct CapturedJob {
  idl::JobContent content;
  idl::JobContext context;
  int samples_per_step = 0;
  int ensemble_size = 0;
  int params = 0;  ///< parameters of the job's network (what a fit result must carry)
};

const CapturedJob& Job() {
  static const CapturedJob job = [] {
    const std::string file = CapturedJobFile();
    std::ifstream in(file, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    msg::JobSpec spec;
    if (bytes.empty() || !Decode<idl::WireType<msg::JobSpecPubSubType>>(bytes, &spec)) {
      throw std::runtime_error("message fuzz targets: cannot decode the captured job " + file);
    }
    CapturedJob j;
    const idl::ValidationResult v = idl::ValidateJobSpec(spec, "", 0, {}, &j.content);
    if (!v) throw std::runtime_error("message fuzz targets: " + file + ": " + v.reason);
    j.context = j.content.Context();
    j.samples_per_step = j.content.config.adp.samples_per_step;
    j.ensemble_size = j.content.config.adp.ensemble_size;
    j.params = static_cast<int>(
        Mlp(AdpModelSet::Inputs(j.content.mode), j.content.config.adp.hidden_layers).num_params());
    return j;
  }();
  return job;
}

// One evaluation of phi_k, as a controller driving with the model does (the value itself may
// be anything).
void EvaluateOnce(const AdpModelSet& set, int k) {
  Eigen::Matrix3Xd x(3, 1);
  x << 0.0, 0.0, 0.6;
  Eigen::VectorXd y(1);
  set.Evaluate(k, x, y);
}

}  // namespace

// A worker's JobCache::Poll (the id check) then JobIntake::TakeJobs: ValidateJobSpec against
// the job's own id and no epoch held (a new job), then the VehicleModel and the empty model
// set of the job, neither inside a try: an exception there stops the worker (the controller's
// intake does the same).
Result FuzzJobSpecCdr(std::string_view data) {
  msg::JobSpec spec;
  if (!Decode<idl::WireType<msg::JobSpecPubSubType>>(data, &spec)) {
    return NotDecoded<msg::JobSpec>("JobSpec");
  }
  const std::string id = spec.job_id().to_string();
  if (!idl::IsValidId(id)) return Rejected("JobSpec.job_id: not 1-64 characters of [A-Za-z0-9._-]");
  idl::JobContent content;
  const idl::ValidationResult v = idl::ValidateJobSpec(spec, id, 0, {}, &content);
  if (!v) return Rejected(v.reason);
  Require(content.job_id == id && content.steps == spec.steps(), "decoded job differs from the message");
  const VehicleModel model(content.config, content.engine, content.cycle);
  Require(model.steps() == content.steps, "VehicleModel steps differ from JobSpec.steps");
  const AdpModelSet latest(content.mode, model.steps(), content.config.adp.clamp_nonnegative,
                           content.config.adp.target_log_scale_g);
  Require(latest.steps() == content.steps, "model set of the wrong size");
  return Accepted();
}

// JobIntake::ApplyLayer of the captured job's first layer: ValidateReachLayerMsg (no grid
// held yet), FromReachLayerMsg, an empty ReachableSets of the grid and SetLayer; none of them
// inside a try.
Result FuzzReachLayerCdr(std::string_view data) {
  const CapturedJob& job = Job();
  msg::ReachLayerMsg m;
  if (!Decode<idl::WireType<msg::ReachLayerMsgPubSubType>>(data, &m)) {
    return NotDecoded<msg::ReachLayerMsg>("ReachLayerMsg");
  }
  const idl::ValidationResult v = idl::ValidateReachLayerMsg(m, job.context, {}, nullptr);
  if (!v) return Rejected(v.reason);
  idl::ReachLayerStep layer = idl::FromReachLayerMsg(m);
  Require(layer.step == m.step(), "decoded layer of another step");
  ReachableSets reach = ReachableSets::Empty(job.content.mode, layer.grid, job.content.steps);
  reach.SetLayer(layer.step, std::move(layer.layer));
  // The same layer again, now with the grid held (the path of every later layer).
  const idl::ValidationResult again =
      idl::ValidateReachLayerMsg(m, job.context, {}, &reach.grid());
  Require(static_cast<bool>(again), "valid layer refused against its own grid");
  return Accepted();
}

// A worker's TaskProcessor::Process: ValidateTaskMsg against the job and its own id, then for
// a targets task FromTaskMsg (not in a try) and the answer's header (ToResultMsg), for a fit
// task TaskProcessor::Fit: FromFitTaskMsg, the member check and PrepareFit inside a try whose
// exceptions become an error result (ToErrorResultMsg). The Bellman targets and the fit
// themselves are not run (core numerics on validated, finite input).
Result FuzzTaskCdr(std::string_view data) {
  const CapturedJob& job = Job();
  msg::TaskMsg t;
  if (!Decode<idl::WireType<msg::TaskMsgPubSubType>>(data, &t)) return NotDecoded<msg::TaskMsg>("TaskMsg");
  const idl::ValidationResult v = idl::ValidateTaskMsg(t, job.context, kWorkerId);
  if (!v) return Rejected(v.reason);
  if (t.kind() == idl::kTaskFit) {
    msg::ResultMsg answer;
    try {
      const idl::FitTask task = idl::FromFitTaskMsg(t);
      Require(task.states.cols() == t.count(), "fit task decoded to another count");
      if (task.member >= job.ensemble_size) {
        answer = idl::ToErrorResultMsg(t, kWorkerId, idl::kResultComputeError,
                                       "member outside the job's adp.ensemble_size", 0.0);
      } else {
        const FitProblem problem =
            PrepareFit(job.content.config, job.content.mode, t.step(), task.states, task.targets,
                       task.status, nullptr);
        Require(problem.start.size() == static_cast<std::size_t>(job.ensemble_size),
                "PrepareFit made another number of start networks");
        Eigen::VectorXd params = problem.start[static_cast<std::size_t>(task.member)].params();
        answer = idl::ToFitResultMsg(t, kWorkerId, params, FitSummary{}, 0.0);
      }
    } catch (const InvariantViolation&) {
      throw;
    } catch (const std::exception& e) {
      answer = idl::ToErrorResultMsg(t, kWorkerId, idl::kResultComputeError, e.what(), 0.0);
    }
    Require(answer.task_id() == t.task_id(), "answer to another task");
    return Accepted();
  }
  const Eigen::Matrix3Xd states = idl::FromTaskMsg(t);
  Require(states.cols() == t.count() && states.allFinite(), "task decoded to other states");
  const Eigen::VectorXd targets = Eigen::VectorXd::Zero(states.cols());
  const std::vector<Input> argmin(static_cast<std::size_t>(states.cols()));
  const std::vector<TargetStatus> status(static_cast<std::size_t>(states.cols()), TargetStatus::kOk);
  const msg::ResultMsg answer = idl::ToResultMsg(t, kWorkerId, targets, argmin, status, 0.0);
  Require(answer.task_id() == t.task_id(), "answer to another task");
  return Accepted();
}

// The coordinator's DdsTransport::Wait: the job looked up by id (the captured one), the task it
// issued looked up by (job id, task id), ValidateResultMsg against it, then FromFitResultMsg or
// FromResultMsg (neither in a try). What was issued: tasks of kTaskSize samples of a step
// (first_sample 0, kTaskSize, ...; the last one shorter), one fit task per ensemble member with
// all the step's samples, every one re-dispatched up to attempt 2, kept as the coordinator keeps
// it (header and count, bulk cleared).
Result FuzzResultCdr(std::string_view data) {
  const CapturedJob& job = Job();
  msg::ResultMsg m;
  if (!Decode<idl::WireType<msg::ResultMsgPubSubType>>(data, &m)) {
    return NotDecoded<msg::ResultMsg>("ResultMsg");
  }
  if (m.job_id().to_string() != job.context.job_id) {
    return Rejected("ResultMsg.job_id: no job being trained here");
  }
  const int samples = job.samples_per_step;
  const std::int64_t first = m.first_sample();
  std::int32_t count = 0;
  if (m.step() < 0 || m.step() >= job.context.steps) {
    count = 0;
  } else if (m.kind() == idl::kTaskTargets && m.member() == 0 && first >= 0 && first < samples &&
             first % kTaskSize == 0) {
    count = static_cast<std::int32_t>(std::min<std::int64_t>(kTaskSize, samples - first));
  } else if (m.kind() == idl::kTaskFit && first == 0 && m.member() >= 0 &&
             m.member() < job.ensemble_size) {
    count = samples;
  }
  if (count == 0) return Rejected("task " + std::to_string(m.task_id()) + " was never issued");
  msg::TaskMsg issued;
  issued.job_id(job.context.job_id);
  issued.step(m.step());
  issued.task_id(m.task_id());
  issued.attempt(2);
  issued.worker_id(kWorkerId);
  issued.first_sample(first);
  issued.count(count);
  issued.kind(m.kind());
  issued.member(m.member());
  const idl::ValidationResult v = idl::ValidateResultMsg(m, job.context, issued);
  if (!v) return Rejected(v.reason);
  if (m.status() == idl::kResultOk && m.kind() == idl::kTaskFit) {
    const idl::FitResult r = idl::FromFitResultMsg(m);
    Require(r.params.size() == static_cast<Eigen::Index>(m.params().size()), "params lost");
    Require(r.params.allFinite(), "non-finite parameter accepted");
  } else if (m.status() == idl::kResultOk) {
    const idl::TaskResult r = idl::FromResultMsg(m);
    Require(r.targets.size() == count && r.argmin.size() == static_cast<std::size_t>(count) &&
                r.sample_status.size() == static_cast<std::size_t>(count),
            "result decoded to sizes other than the task's count");
    for (Eigen::Index i = 0; i < r.targets.size(); ++i) {
      if (r.sample_status[static_cast<std::size_t>(i)] == TargetStatus::kOk) {
        Require(std::isfinite(r.targets(i)), "non-finite target accepted for an ok sample");
      }
    }
  }
  return Accepted();
}

// JobIntake::ApplyModel of the captured job: the worker's path (ValidateModelMsg with no version
// held, ApplyModelMsg into the job's latest set) and the controller's keep_versions path
// (MakeModelSet, ApplyModelMsg); none in a try. Then one evaluation, as a controller driving
// with the model does.
Result FuzzModelCdr(std::string_view data) {
  const CapturedJob& job = Job();
  msg::ModelMsg m;
  if (!Decode<idl::WireType<msg::ModelMsgPubSubType>>(data, &m)) return NotDecoded<msg::ModelMsg>("ModelMsg");
  const idl::ValidationResult v = idl::ValidateModelMsg(m, job.context, 0);
  if (!v) return Rejected(v.reason);
  AdpModelSet latest(job.content.mode, job.content.steps, job.content.config.adp.clamp_nonnegative,
                     job.content.config.adp.target_log_scale_g);
  idl::ApplyModelMsg(m, &latest);
  Require(latest.Has(m.step()), "model not stored");
  AdpModelSet version = idl::MakeModelSet(m);
  idl::ApplyModelMsg(m, &version);
  Require(version.Has(m.step()), "model not stored in its version set");
  EvaluateOnce(latest, m.step());
  return Accepted();
}

// The coordinator's DdsTransport::PollStatus.
Result FuzzWorkerStatusCdr(std::string_view data) {
  msg::WorkerStatusMsg s;
  if (!Decode<idl::WireType<msg::WorkerStatusMsgPubSubType>>(data, &s)) {
    return NotDecoded<msg::WorkerStatusMsg>("WorkerStatusMsg");
  }
  const idl::ValidationResult v = idl::ValidateWorkerStatusMsg(s);
  if (!v) return Rejected(v.reason);
  Require(idl::IsValidId(s.worker_id().to_string()) && s.threads() >= 1, "bad status accepted");
  return Accepted();
}

// `powerflex submit` (its own job) and `powerflex jobs` (any job) and the online controller.
Result FuzzJobProgressCdr(std::string_view data) {
  const CapturedJob& job = Job();
  msg::JobProgressMsg p;
  if (!Decode<idl::WireType<msg::JobProgressMsgPubSubType>>(data, &p)) {
    return NotDecoded<msg::JobProgressMsg>("JobProgressMsg");
  }
  const idl::ValidationResult own = idl::ValidateJobProgressMsg(p, job.context.job_id);
  const idl::ValidationResult any = idl::ValidateJobProgressMsg(p, "");
  Require(!own || static_cast<bool>(any), "progress valid for its job but not for any job");
  if (!any) return Rejected(any.reason);
  return Accepted();
}

// The service's TakeRequests (ValidateJobRequestMsg with the wire limits, the default ones
// here) and Submit's checks: CheckJobWithinLimits with its task size and a VehicleModel built
// inside a try (its error refuses the job).
Result FuzzJobRequestCdr(std::string_view data) {
  msg::JobRequestMsg m;
  if (!Decode<idl::WireType<msg::JobRequestMsgPubSubType>>(data, &m)) {
    return NotDecoded<msg::JobRequestMsg>("JobRequestMsg");
  }
  idl::JobRequest request;
  const idl::ValidationResult v = idl::ValidateJobRequestMsg(m, idl::Limits{}, &request);
  if (!v) return Rejected(v.reason);
  Require(request.job_id == m.job_id().to_string(), "request decoded to another job id");
  if (request.action == idl::kRequestSubmit) {
    Require(request.job.job_id == request.job_id, "submit of another job than its key");
    const idl::ValidationResult within =
        idl::CheckJobWithinLimits(request.job.config, request.job.steps, kTaskSize, idl::Limits{});
    if (!within) return Rejected(within.reason);
    try {
      const VehicleModel check(request.job.config, request.job.engine, request.job.cycle);
    } catch (const std::exception& e) {
      return Rejected(e.what());
    }
  }
  return Accepted();
}

const std::vector<Target>& MessageTargets() {
  // max_len: the largest captured sample of the type with room to grow (a fuzzer's input
  // longer than what real messages are only slows it).
  static const std::vector<Target> kTargets = {
      {"job_spec_cdr", &FuzzJobSpecCdr, 16384},
      {"reach_layer_cdr", &FuzzReachLayerCdr, 8192},
      {"task_cdr", &FuzzTaskCdr, 4096},
      {"result_cdr", &FuzzResultCdr, 4096},
      {"model_cdr", &FuzzModelCdr, 4096},
      {"worker_status_cdr", &FuzzWorkerStatusCdr, 512},
      {"job_progress_cdr", &FuzzJobProgressCdr, 1024},
      {"job_request_cdr", &FuzzJobRequestCdr, 16384},
  };
  return kTargets;
}

const Target* FindMessageTarget(std::string_view name) {
  for (const Target& t : MessageTargets()) {
    if (name == t.name) return &t;
  }
  return nullptr;
}

}  // namespace powerflex::fuzz
