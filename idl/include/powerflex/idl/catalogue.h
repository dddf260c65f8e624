#pragma once
// The topic catalogue: topic names and QoS profiles, the task filter, the state strings and result codes, ids, the mode octet (conversion.h says how the functions behave).

#include <cstdint>
#include <string>

#include "powerflex/core/terminal_penalty.h"

namespace powerflex::idl {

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
inline constexpr TopicSpec kJobRequestTopic{"job_request", "powerflex_requests_writer",
                                            "powerflex_requests_reader"};
/// Every topic, for loops (tests, tools).
inline constexpr TopicSpec kAllTopics[] = {kJobTopic,         kReachTopic, kTaskTopic,
                                           kResultTopic,      kModelTopic, kWorkerStatusTopic,
                                           kJobProgressTopic, kJobRequestTopic};

/// The partition of the writers of the jobs a training service still serves after they ended
/// (done, failed or cancelled; --retain-finished): their job, reach and model writers move
/// there from the default partition when the job ends (dds::Node::MoveGroup). Controllers and
/// clients read both partitions (dds::NodeOptions::read_served); a worker reads the default
/// one only, so a worker that joins late never receives the inputs of a job that ended.
inline constexpr char kServedPartition[] = "served";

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
/// The default job id of a cycle window and mode: the characters outside [A-Za-z0-9._-]
/// become single '-', cut to 64. "cycle_udds[190-250s]", "flexible" ->
/// "cycle_udds-190-250s-flexible".
std::string DefaultJobId(const std::string& cycle_name, const std::string& mode);

/// WorkerStatusMsg.state values.
inline constexpr char kWorkerIdle[] = "idle";
inline constexpr char kWorkerBusy[] = "busy";
inline constexpr char kWorkerStopping[] = "stopping";
/// JobProgressMsg.state values.
inline constexpr char kJobStarting[] = "starting";
inline constexpr char kJobTraining[] = "training";
inline constexpr char kJobDone[] = "done";
inline constexpr char kJobFailed[] = "failed";
inline constexpr char kJobQueued[] = "queued";        ///< accepted by the service, waiting
inline constexpr char kJobCancelled[] = "cancelled";  ///< cancelled by a request
inline constexpr char kJobRefused[] = "refused";      ///< not accepted (message says why)
/// JobRequestMsg.action values.
inline constexpr char kRequestSubmit[] = "submit";
inline constexpr char kRequestCancel[] = "cancel";

/// TaskMsg.kind and ResultMsg.kind: what a task asks for.
inline constexpr std::uint8_t kTaskTargets = 0;  ///< the Bellman targets of a batch of samples
inline constexpr std::uint8_t kTaskFit = 1;      ///< the fit of one ensemble member of phi_k

/// ResultMsg.status values (0 ok, anything else an error; these are the ones workers send).
inline constexpr std::int32_t kResultOk = 0;
inline constexpr std::int32_t kResultMissingInputs = 1;  ///< phi_{k+1} or R(k+1) not available
inline constexpr std::int32_t kResultComputeError = 2;   ///< the computation (targets or fit) failed

/// Mode <-> the octet of the messages (0 fixed, 1 flexible).
std::uint8_t ModeToOctet(Mode mode);
/// False (and *mode untouched) for an octet other than 0 or 1.
bool ModeFromOctet(std::uint8_t octet, Mode* mode);

}  // namespace powerflex::idl
