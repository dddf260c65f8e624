#pragma once
// The transport of the distributed service behind small interfaces, in core types (DESIGN.md
// section 5). The coordinator sends tasks through a TaskSink, receives outcomes from a
// ResultSource, learns which workers are alive from a WorkerDirectory and publishes each
// trained step through a ModelPublisher. A DDS implementation converts to and from the IDL
// messages (and validates what it receives, idl/conversion.h); InMemoryTransport
// (in_memory_transport.h) is the fake the logic is tested with.

#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/lm_trainer.h"
#include "powerflex/core/mlp.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/service/clock.h"

namespace powerflex::service {

/// What a task asks a worker for. (TaskMsg.kind.)
enum class TaskKind {
  kTargets,  ///< the Bellman targets of a batch of the step's samples (ComputeBellmanTargets)
  kFit,      ///< one ensemble member of phi_k fitted to the step's samples (FitMember)
};
const char* ToString(TaskKind kind);

/// One task, assigned to one worker. (TaskMsg.) A targets task holds samples first_sample ..
/// first_sample + states.cols() - 1 of a step; a fit task holds all of them (first_sample 0)
/// with their targets and statuses, and the member to fit.
struct TaskAssignment {
  std::string job_id;
  int step = 0;
  std::uint64_t task_id = 0;  ///< unique within a job (across steps)
  int attempt = 0;            ///< 0 at the first dispatch, +1 per reassignment
  std::string worker_id;      ///< the only worker that should compute it
  TaskKind kind = TaskKind::kTargets;
  int first_sample = 0;
  Eigen::Matrix3Xd states;    ///< [dx_m, dv_mps, soc] per column
  int member = 0;             ///< kFit: the ensemble member, [0, adp.ensemble_size)
  Eigen::VectorXd targets;    ///< kFit: one per state; empty for kTargets
  std::vector<TargetStatus> status;  ///< kFit: one per state; empty for kTargets
};

/// A worker's answer to a task. (ResultMsg, already validated by the transport.)
struct TaskOutcome {
  std::string job_id;
  int step = 0;
  std::uint64_t task_id = 0;
  int attempt = 0;
  std::string worker_id;      ///< who computed it
  TaskKind kind = TaskKind::kTargets;
  int first_sample = 0;
  /// kTargets: ComputeBellmanTargets' outputs, one per state of the task (empty when
  /// status_code != 0).
  Eigen::VectorXd targets;
  std::vector<Input> argmin;
  std::vector<TargetStatus> status;
  /// kFit: the member, its fitted parameters (Mlp layout) and its fit summary.
  int member = 0;
  Eigen::VectorXd params;
  FitSummary fit;
  double compute_s = 0.0;     ///< the worker's compute time, seconds
  int status_code = 0;        ///< 0 ok; otherwise an error (idl::kResultMissingInputs, ...)
  std::string error;          ///< the worker's reason when status_code != 0
};

/// A live worker as the directory sees it. (WorkerStatusMsg + liveliness.)
struct WorkerInfo {
  std::string id;
  int threads = 1;            ///< OpenMP threads it computes with, >= 1
  int in_flight = 0;          ///< tasks it reports holding (informative; the scheduler counts its own)
  std::string state;          ///< "idle", "busy" or "stopping" (a stopping worker gets no task)
  TimePoint last_seen{};
};

/// Where the coordinator sends tasks. Send never blocks for long and never throws for a
/// worker that has gone (the task is then simply lost; the scheduler re-assigns it).
class TaskSink {
 public:
  virtual ~TaskSink() = default;
  virtual void Send(const TaskAssignment& task) = 0;
};

/// Where the coordinator receives outcomes.
class ResultSource {
 public:
  virtual ~ResultSource() = default;
  /// Returns the outcomes received since the last call, waiting up to `timeout` for the first
  /// one (by the transport's clock); an empty vector when none arrived.
  virtual std::vector<TaskOutcome> Wait(Duration timeout) = 0;
};

/// The workers that are alive.
class WorkerDirectory {
 public:
  virtual ~WorkerDirectory() = default;
  /// Workers alive now (liveliness asserted, status received).
  virtual std::vector<WorkerInfo> LiveWorkers() = 0;
  /// Ids whose liveliness was lost since the last call, each event once, oldest first. A
  /// worker restarted under the same id shows up here and then in LiveWorkers again: the tasks
  /// it held died with the old process.
  virtual std::vector<std::string> TakeLostWorkers() = 0;
};

/// Where trained networks go (the model topic: keyed by job and step, durable).
class ModelPublisher {
 public:
  virtual ~ModelPublisher() = default;
  virtual void Publish(const std::string& job_id, int step, std::uint64_t version, const Mlp& net,
                       const FitSummary& fit) = 0;
};

}  // namespace powerflex::service
