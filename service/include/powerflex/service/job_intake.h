#pragma once
// What a worker and a controller receive of a job, in one component: the job (JobSpec), its
// reachable sets R(0..N) (one ReachLayerMsg each) and its trained networks (ModelMsg), each
// validated against the job before anything uses it (idl/conversion.h), with the layers and
// models that arrive before their job held back, up to one cap, and every rejected message
// counted and logged (runtime::DropCounter). The messages come from idl::Inbox sources: DDS
// readers in the processes, idl::QueueInbox in the tests (tests/intake).
//
// The two users differ only by options: a worker follows its job's epochs (a restarted
// coordinator re-announces the job; the same content keeps what was received, other content
// starts over) and keeps the newest version of each step's network; a controller keeps the
// first job it receives and each model version as a set of its own, to drive with a complete
// one.

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/inbox.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/runtime/log.h"

namespace powerflex::service {

struct JobIntakeOptions {
  /// The job to take; empty: any job (a worker started without --job).
  std::string job_id;
  /// true: a newer epoch of the held job replaces it (the worker); false: the first valid job
  /// stays (the controller): a later announcement of the same content only moves the held
  /// epoch on, and one of other content is dropped and counted, like an invalid one.
  bool follow_epochs = true;
  /// false: one set with the newest version of each step (the worker); true: one set per
  /// version, each validated on its own (the controller picks a complete version).
  bool keep_versions = false;
  /// Layers and models held until their job is known, each kind; more are dropped. [1, 10^7].
  std::size_t max_early = 100000;
};

/// Where the intake reads from.
struct JobInboxes {
  idl::Inbox<msg::JobSpec>* jobs = nullptr;
  idl::Inbox<msg::ReachLayerMsg>* reach = nullptr;
  idl::Inbox<msg::ModelMsg>* models = nullptr;
  /// JobCache only (a JobIntake ignores it): the jobs' progress, whose end retires them.
  idl::Inbox<msg::JobProgressMsg>* progress = nullptr;
};

class JobIntake {
 public:
  /// Throws std::invalid_argument on options out of range or a null drop counter or log.
  JobIntake(JobIntakeOptions options, runtime::DropCounter* drops,
            std::shared_ptr<spdlog::logger> log);

  /// Takes everything the inboxes hold (jobs first, so that layers and models of a job that
  /// arrives in the same poll are not held back). Returns true when a new job was taken (the
  /// first one, or new content of the held job): everything held before it is gone.
  bool Poll(const JobInboxes& inboxes);

  bool has_job() const { return job_.has_value(); }
  /// The held job (has_job() must be true for these).
  const idl::JobContent& content() const { return job_->content; }
  const VehicleModel& model() const { return *job_->model; }
  int steps() const { return job_ ? job_->model->steps() : -1; }

  /// R(k) received so far: null before the first layer.
  const ReachableSets* reach() const { return job_ ? job_->reach.get() : nullptr; }
  bool HasReach(int k) const;
  int reach_count() const { return job_ ? job_->reach_count : 0; }
  bool ReachComplete() const { return job_ && job_->reach_count == steps() + 1; }

  /// keep_versions = false: the newest network of each step received so far.
  const AdpModelSet& latest() const { return *job_->latest; }
  /// The inputs of a task of step k: R(k+1) and, unless k + 1 == N, phi_{k+1}.
  bool InputsReady(int k) const;

  /// keep_versions = true: the set of one version (null if none of it arrived), the steps it
  /// has, and the newest version with every step (0: none yet).
  const AdpModelSet* version(std::uint64_t v) const;
  int version_steps(std::uint64_t v) const;
  std::uint64_t newest_complete_version() const { return newest_complete_; }
  /// The most steps any version has (progress while waiting).
  int most_version_steps() const;

  /// Layers and models held until their job is known.
  std::size_t held_early() const { return early_reach_.size() + early_models_.size(); }

  /// What the held job takes in memory, estimated: its cycle and engine map, the layers of
  /// R(k) received (two floats per cell) and the networks held (AdpModelSet::MemoryBytes, per
  /// version when keep_versions). 0 without a job.
  std::size_t MemoryBytes() const;

 private:
  struct VersionSet {
    std::unique_ptr<AdpModelSet> set;
    int steps = 0;
  };
  struct Job {
    idl::JobContent content;
    std::unique_ptr<VehicleModel> model;
    std::unique_ptr<ReachableSets> reach;
    std::vector<bool> have_reach;
    int reach_count = 0;
    std::unique_ptr<AdpModelSet> latest;
    std::vector<std::uint64_t> latest_versions;
    std::map<std::uint64_t, VersionSet> versions;
  };
  template <class T>
  using Held = std::vector<std::pair<T, std::string>>;

  bool TakeJobs(idl::Inbox<msg::JobSpec>& jobs);
  void ApplyLayer(const msg::ReachLayerMsg& m, const std::string& sender);
  void ApplyModel(const msg::ModelMsg& m, const std::string& sender);
  static bool SameContent(const idl::JobContent& a, const idl::JobContent& b);

  JobIntakeOptions options_;
  runtime::DropCounter* drops_;
  std::shared_ptr<spdlog::logger> log_;
  std::optional<Job> job_;
  std::uint64_t newest_complete_ = 0;
  Held<msg::ReachLayerMsg> early_reach_;
  Held<msg::ModelMsg> early_models_;
};

}  // namespace powerflex::service
