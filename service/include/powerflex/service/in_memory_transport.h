#pragma once
// An in-memory transport for unit tests: tasks go to in-process fake workers that run the real
// core kernel (ComputeBellmanTargets) and the real fit (PrepareFit, FitMember) against the
// models published through this same object, as real workers take phi_{k+1} from the model
// topic. Knobs make it misbehave the way a
// network and crashing processes do: workers killed at once or after n tasks, hung workers,
// results delayed, reordered and duplicated, arbitrary outcomes injected.
//
// Single-threaded and deterministic: the fake workers compute inside Wait(), which advances
// the ManualClock by its timeout when it has nothing to deliver. Not for production use.

#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/service/clock.h"
#include "powerflex/service/transport.h"

namespace powerflex::service {

struct InMemoryTransportOptions {
  std::uint64_t seed = 1;         ///< of the delay / order / duplicate decisions
  bool shuffle_results = false;   ///< each Wait returns its outcomes in a random order
  /// Each result is held back for a random number of Wait calls in [0, max_delay_polls], so
  /// results also overtake each other across calls. >= 0.
  int max_delay_polls = 0;
  /// Probability that a result is delivered a second time (one or more Wait calls later).
  double duplicate_probability = 0.0;
};

class InMemoryTransport final : public TaskSink,
                                public ResultSource,
                                public WorkerDirectory,
                                public ModelPublisher {
 public:
  /// model, reach and clock must outlive the transport. Tasks of any job id not added with
  /// AddJob are computed on this problem.
  InMemoryTransport(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                    ManualClock* clock, const InMemoryTransportOptions& options = {});

  /// Another job the fake workers serve (tasks and models of `job_id`), for a pool of several
  /// jobs. model and reach must outlive the transport.
  void AddJob(const std::string& job_id, const VehicleModel& model, const ReachableSets& reach,
              Mode mode);

  /// A worker joins (or a killed one comes back, with nothing queued). threads >= 1.
  void AddWorker(const std::string& id, int threads = 1);
  /// The worker dies now: its queued tasks and its undelivered results are lost, it leaves
  /// LiveWorkers and a lost event is reported.
  void KillWorker(const std::string& id);
  /// The worker dies when it receives its `n`-th task from now on (n >= 1; that task is lost
  /// too), e.g. in the middle of a step.
  void KillWorkerAfterTasks(const std::string& id, int n);
  /// A hung worker stays live but computes nothing; un-hung, it computes what it queued (those
  /// results arrive late, possibly after a reassignment).
  void SetHung(const std::string& id, bool hung);
  /// The worker's announced state ("idle", "busy", "stopping").
  void SetWorkerState(const std::string& id, const std::string& state);
  /// Delivers `outcome` as is on the next Wait (malformed, wrong-job, late results).
  void InjectOutcome(const TaskOutcome& outcome);

  /// What the fake workers have: every published step (of the constructor's job, or of
  /// job_id when it was added with AddJob).
  const AdpModelSet& published(const std::string& job_id = "") const;
  int publish_count() const { return publish_count_; }
  /// Tasks a worker has received (also while dead: they are lost).
  int tasks_received(const std::string& id) const;
  /// Every assignment sent, in order.
  const std::vector<TaskAssignment>& sent() const { return sent_; }
  int duplicates_delivered() const { return duplicates_delivered_; }

  // TaskSink, ResultSource, WorkerDirectory, ModelPublisher.
  void Send(const TaskAssignment& task) override;
  std::vector<TaskOutcome> Wait(Duration timeout) override;
  std::vector<WorkerInfo> LiveWorkers() override;
  std::vector<std::string> TakeLostWorkers() override;
  void Publish(const std::string& job_id, int step, std::uint64_t version, const Mlp& net,
               const FitSummary& fit) override;

 private:
  struct FakeWorker {
    int threads = 1;
    bool alive = true;
    bool hung = false;
    std::string state = "idle";
    int kill_after = 0;  ///< > 0: dies on receiving this many more tasks
    int received = 0;
    std::vector<TaskAssignment> queue;
  };
  struct Pending {
    long long release_round = 0;
    std::string worker;  ///< lost if this worker dies before delivery (empty: injected)
    TaskOutcome outcome;
  };

  struct Job {
    const VehicleModel* model;
    const ReachableSets* reach;
    Mode mode;
    AdpModelSet models;
  };
  Job& JobOf(const std::string& job_id);
  const Job& JobOf(const std::string& job_id) const;
  TaskOutcome Compute(const FakeWorker& w, const TaskAssignment& task) const;
  void Kill(const std::string& id);
  long long Delay();

  std::map<std::string, Job> jobs_;  ///< "" is the constructor's job
  ManualClock* clock_;
  InMemoryTransportOptions options_;
  std::mt19937_64 rng_;
  std::map<std::string, FakeWorker> workers_;
  std::vector<std::string> lost_;
  std::vector<Pending> pending_;
  long long round_ = 0;
  int publish_count_ = 0;
  std::vector<TaskAssignment> sent_;
  int duplicates_delivered_ = 0;
};

}  // namespace powerflex::service
