#pragma once
// The bodies of the network-input fuzz targets (issue 16, "Network input fuzzed"): one per
// message type of idl/powerflex.idl, shared by the libFuzzer executables (fuzz/
// libfuzzer_main.cc with POWERFLEX_FUZZ_MESSAGES) and the corpus replay test of the default
// suite (tests/fuzz/replay_test.cc). Library powerflex_fuzz_message_targets (links
// powerflex::idl, hence Fast DDS); the file-loader targets of targets.h do not need it.
//
// An input is one sample's bytes as a DataReader receives them: the SerializedPayload_t, a
// 4-byte encapsulation header then the CDR. Each body does what a receiving process does with
// it, in the same order:
//   1. the TopicDataType the processes register (idl::WireType<XxxPubSubType>, wire.h)
//      deserialize()s the payload; false: the sample is never delivered (kRejected). For a
//      keyed type getKey() runs on the result as well, as Fast DDS does for a sample that
//      came without a key hash.
//   2. the receiver's Validate* with its Limits and its JobContext (kRejected with the reason);
//   3. when valid, the receiver's conversions and what it builds from them (kLoaded).
// Steps 2 and 3 may not throw except where the receiver catches (said per target in
// message_targets.cc); anything else that escapes, a crash or a sanitizer report is a bug.
//
// The job every receiver knows is the captured one (tests/fuzz/corpus/README.md): the JobSpec
// in tests/fuzz/captured_job.cdr, read once (kCapturedJobFile) and decoded with the same code.
//
// Targets (corpus directories tests/fuzz/corpus/<name>/):
//   job_spec_cdr       JobSpec        a worker's JobCache + JobIntake (also the controller's)
//   reach_layer_cdr    ReachLayerMsg  JobIntake::ApplyLayer of the captured job
//   task_cdr           TaskMsg        a worker's TaskProcessor (worker id kWorkerId)
//   result_cdr         ResultMsg      the coordinator's DdsTransport::Wait (issued tasks below)
//   model_cdr          ModelMsg       JobIntake::ApplyModel, latest and keep_versions paths
//   worker_status_cdr  WorkerStatusMsg  the coordinator's DdsTransport::PollStatus
//   job_progress_cdr   JobProgressMsg   `powerflex submit` / the online controller
//   job_request_cdr    JobRequestMsg    the service's TakeRequests and Submit checks

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "powerflex/fuzz/targets.h"

namespace powerflex::fuzz {

/// The worker id the task target's receiver has (the capture's worker).
extern const char* const kWorkerId;
/// The coordinator's --task-size of the captured job: the result target's issued tasks are the
/// step's samples cut into tasks of this many (first_sample 0, kTaskSize, ...).
extern const int kTaskSize;
/// tests/fuzz/captured_job.cdr under the source dir.
std::string CapturedJobFile();

Result FuzzJobSpecCdr(std::string_view data);
Result FuzzReachLayerCdr(std::string_view data);
Result FuzzTaskCdr(std::string_view data);
Result FuzzResultCdr(std::string_view data);
Result FuzzModelCdr(std::string_view data);
Result FuzzWorkerStatusCdr(std::string_view data);
Result FuzzJobProgressCdr(std::string_view data);
Result FuzzJobRequestCdr(std::string_view data);

/// Every message target, in a fixed order.
const std::vector<Target>& MessageTargets();

/// The message target called `name`, or nullptr.
const Target* FindMessageTarget(std::string_view name);

}  // namespace powerflex::fuzz
