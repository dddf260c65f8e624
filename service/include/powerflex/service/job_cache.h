#pragma once
// What a worker holds of the jobs it serves: one JobIntake per job (the job, R(0..N), the
// newest network of each step), created when the job is announced, so a worker takes tasks of
// any job in the pool. The messages are routed by job id; layers and models of a job not yet
// announced are held back (up to one cap). The cache is bounded in jobs and in bytes
// (JobIntake::MemoryBytes): a new job, or inputs that make the jobs too big, evict the jobs
// used least recently (their last task longest ago, the newest job last) that have no task
// held; a new job with no room left is dropped with the reason. An evicted job's later layers and models are dropped (counted, with
// the reason), and its later tasks find no job: they are answered as missing inputs, so the
// coordinator gives them to another worker. What is held before its job is announced is
// bounded in messages and in bytes, and a worker of one job holds nothing of another job (it
// could never be announced to it): a peer that sends layers and models of jobs never announced
// cannot make the cache grow without bound (issue 16).
//
// A job is held while it trains: once its progress (job_progress, from the participant that
// announced it) says it ended, or once the writers that announced it have left (the service
// retired the job, or stopped for good), the job goes as soon as no task of it is held, and what is held
// for jobs not yet announced from writers that left goes at once. So a long-lived worker holds
// the jobs its services train, not every job it ever saw (issue 16, the chaos soak's memory
// rule). Both signals: a Fast DDS 2.9.1 discovery server relays the deletion of a writer to
// its clients only sometimes (docs/fastdds.md), a participant's end always.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "powerflex/idl/inbox.h"
#include "powerflex/idl/powerflex.h"
#include "powerflex/runtime/log.h"
#include "powerflex/service/job_intake.h"

namespace powerflex::service {

struct JobCacheOptions {
  /// Take only this job; empty: any job.
  std::string only_job;
  /// Jobs held at most, [1, 100000].
  std::size_t max_jobs = 256;
  /// Estimated bytes of all jobs held at most, >= 1. 2 GiB hold about fifty whole-UDDS
  /// jobs of the default grid (R(k) is about 38 MB of them each).
  std::size_t max_bytes = std::size_t{2} << 30;
  /// Layers and models held before their job is announced, each kind over all jobs,
  /// [1, 10^7].
  std::size_t max_early = 100000;
  /// Bytes of those (their bulk sequences: a layer's cells, a model's parameters), both kinds
  /// together, >= 1. 256 MiB hold the R(k) of six whole-UDDS jobs of the default grid (38 MB
  /// each) that a late-joining worker may receive before their announcements.
  std::size_t max_early_bytes = std::size_t{256} << 20;
};

class JobCache {
 public:
  /// Throws std::invalid_argument on options out of range or a null drop counter or log.
  JobCache(JobCacheOptions options, runtime::DropCounter* drops,
           std::shared_ptr<spdlog::logger> log);

  /// Takes everything the inboxes hold, routes it to its job's intake (jobs first). Returns
  /// the ids of the jobs that were announced or replaced (new content) in this poll.
  std::vector<std::string> Poll(const JobInboxes& inboxes);

  /// The intake of a job (with its job), or null if the job is not held.
  const JobIntake* Find(const std::string& job_id) const;
  /// Marks a job used now (the eviction order) and, with `busy`, as holding tasks (a busy job
  /// is never evicted).
  void Touch(const std::string& job_id);
  void SetBusy(const std::set<std::string>& job_ids) { busy_ = job_ids; }

  std::vector<std::string> job_ids() const;
  std::size_t jobs() const { return entries_.size(); }
  /// Estimated bytes of every job held (JobIntake::MemoryBytes), as of the last Poll.
  std::size_t bytes() const;
  /// Layers and models held before their job is announced, and their bytes (max_early_bytes).
  std::size_t held_early() const { return early_reach_.size() + early_models_.size(); }
  std::size_t held_early_bytes() const { return early_bytes_; }
  std::uint64_t evictions() const { return evictions_; }
  /// Jobs dropped because the writer that announced them left.
  std::uint64_t retirements() const { return retirements_; }
  const JobCacheOptions& options() const { return options_; }

 private:
  struct Entry {
    std::unique_ptr<JobIntake> intake;
    idl::QueueInbox<msg::JobSpec> jobs;
    idl::QueueInbox<msg::ReachLayerMsg> reach;
    idl::QueueInbox<msg::ModelMsg> models;
    std::uint64_t used = 0;  ///< the tick of the last Touch or announcement
    /// The writers (SenderOf) that announced the job as held (its epoch), still there; once
    /// none is, the job goes as soon as it holds no task.
    std::set<std::string> announced_by;
  };
  template <class T>
  using Held = std::vector<std::pair<T, std::string>>;

  /// Evicts idle jobs, least recently used first, until at most `jobs` are held and their
  /// bytes are within the bound; false if that cannot be reached.
  bool MakeRoom(const std::string& for_job, std::size_t jobs);
  /// A job's entry, not yet held (its intake has taken nothing).
  Entry NewEntry(const std::string& job_id);
  /// Whether the participant of `sender` said the job ended (and not since that it runs).
  bool EndedBy(const std::string& job_id, const std::string& sender) const;

  JobCacheOptions options_;
  runtime::DropCounter* drops_;
  std::shared_ptr<spdlog::logger> log_;
  std::map<std::string, Entry> entries_;
  std::set<std::string> busy_;
  Held<msg::ReachLayerMsg> early_reach_;
  Held<msg::ModelMsg> early_models_;
  std::set<std::string> evicted_;  ///< their messages are dropped (bounded: max_jobs ids)
  /// Jobs whose progress said they ended: id -> the participant that said so (bounded).
  static constexpr std::size_t kMaxEnded = 10000;
  std::map<std::string, std::string> ended_;
  std::deque<std::string> ended_order_;
  std::size_t early_bytes_ = 0;  ///< of early_reach_ and early_models_
  std::uint64_t tick_ = 0;
  std::uint64_t evictions_ = 0;
  std::uint64_t retirements_ = 0;
  bool over_said_ = false;
};

}  // namespace powerflex::service
