#include "powerflex/service/job_cache.h"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <utility>

#include "powerflex/idl/catalogue.h"
#include "powerflex/idl/status.h"

namespace powerflex::service {
namespace {

// The bulk bytes of a message held before its job (JobCacheOptions::max_early_bytes).
std::size_t BulkBytes(const msg::ReachLayerMsg& m) {
  return (m.soc_lo().size() + m.soc_hi().size()) * sizeof(float);
}
std::size_t BulkBytes(const msg::ModelMsg& m) { return m.params().size() * sizeof(double); }

// The participant part of a sender (SenderOf: "<GUID prefix>|<entity id>").
std::string ParticipantOf(const std::string& sender) { return sender.substr(0, sender.find('|')); }

bool Ended(const std::string& state) {
  return state == idl::kJobDone || state == idl::kJobFailed || state == idl::kJobCancelled;
}

}  // namespace

JobCache::JobCache(JobCacheOptions options, runtime::DropCounter* drops,
                   std::shared_ptr<spdlog::logger> log)
    : options_(std::move(options)), drops_(drops), log_(std::move(log)) {
  if (drops_ == nullptr || log_ == nullptr) {
    throw std::invalid_argument("JobCache: the drop counter and the log must be given");
  }
  if (options_.max_jobs < 1 || options_.max_jobs > 100000) {
    throw std::invalid_argument("JobCacheOptions.max_jobs = " + std::to_string(options_.max_jobs) +
                                ": must be in [1, 100000]");
  }
  if (options_.max_bytes < 1) {
    throw std::invalid_argument("JobCacheOptions.max_bytes = 0: must be >= 1");
  }
  if (options_.max_early < 1 || options_.max_early > 10000000) {
    throw std::invalid_argument("JobCacheOptions.max_early = " +
                                std::to_string(options_.max_early) +
                                ": must be in [1, 10000000]");
  }
  if (options_.max_early_bytes < 1) {
    throw std::invalid_argument("JobCacheOptions.max_early_bytes = 0: must be >= 1");
  }
  if (!options_.only_job.empty() && !idl::IsValidId(options_.only_job)) {
    throw std::invalid_argument("job id '" + options_.only_job +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
}

const JobIntake* JobCache::Find(const std::string& job_id) const {
  auto it = entries_.find(job_id);
  if (it == entries_.end() || !it->second.intake->has_job()) return nullptr;
  return it->second.intake.get();
}

void JobCache::Touch(const std::string& job_id) {
  auto it = entries_.find(job_id);
  if (it != entries_.end()) it->second.used = ++tick_;
}

std::vector<std::string> JobCache::job_ids() const {
  std::vector<std::string> ids;
  for (const auto& [id, e] : entries_) ids.push_back(id);
  return ids;
}

std::size_t JobCache::bytes() const {
  std::size_t total = 0;
  for (const auto& [id, e] : entries_) total += e.intake->MemoryBytes();
  return total;
}

bool JobCache::MakeRoom(const std::string& for_job, std::size_t jobs) {
  for (;;) {
    const bool full = entries_.size() > jobs || bytes() > options_.max_bytes;
    if (!full) return true;
    // The idle job used least recently.
    auto victim = entries_.end();
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (busy_.count(it->first) != 0) continue;
      if (victim == entries_.end() || it->second.used < victim->second.used) victim = it;
    }
    if (victim == entries_.end()) return false;
    log_->warn("job cache full ({} jobs, {} bytes; limits {} jobs, {} bytes): evicting job {} "
               "for job {}", entries_.size(), bytes(), options_.max_jobs, options_.max_bytes,
               victim->first, for_job);
    if (evicted_.size() >= options_.max_jobs) evicted_.erase(evicted_.begin());
    evicted_.insert(victim->first);
    entries_.erase(victim);
    ++evictions_;
  }
}

bool JobCache::EndedBy(const std::string& job_id, const std::string& sender) const {
  auto it = ended_.find(job_id);
  return it != ended_.end() && it->second == ParticipantOf(sender);
}

JobCache::Entry JobCache::NewEntry(const std::string& job_id) {
  JobIntakeOptions o;
  o.job_id = job_id;
  o.follow_epochs = true;
  o.keep_versions = false;
  o.max_early = options_.max_early;
  Entry e;
  e.intake = std::make_unique<JobIntake>(o, drops_, log_);
  return e;
}

std::vector<std::string> JobCache::Poll(const JobInboxes& in) {
  std::vector<std::string> announced;
  // The writers that left, before anything is taken: what they sent before is taken below.
  std::set<std::string> gone_jobs;
  std::set<std::string> gone_inputs;
  if (in.jobs != nullptr) {
    for (std::string& g : in.jobs->TakeGone()) gone_jobs.insert(std::move(g));
  }
  if (in.reach != nullptr) {
    for (std::string& g : in.reach->TakeGone()) gone_inputs.insert(std::move(g));
  }
  if (in.models != nullptr) {
    for (std::string& g : in.models->TakeGone()) gone_inputs.insert(std::move(g));
  }
  // The jobs' progress: a job that ended, by the word of the participant that announced it,
  // is no longer needed here (tasks come only while a job trains). Kept by job id, since its
  // announcement may come after its end (a worker that joins late gets both from durable
  // writers, in either order); forgotten when that participant says the job runs again.
  // Another participant's word is ignored: a peer cannot end a job it did not announce, and
  // a restarted service's word counts once it has announced the job again.
  if (in.progress != nullptr) {
    msg::JobProgressMsg p;
    std::string sender;
    while (in.progress->Take(&p, &sender)) {
      if (const idl::ValidationResult v = idl::ValidateJobProgressMsg(p, ""); !v) {
        drops_->Drop("job_progress", sender, v.reason);
        continue;
      }
      const std::string state = p.state().to_string();
      if (state == idl::kJobRefused) continue;  // about a request, not the job
      const std::string id = p.job_id().to_string();
      const std::string from = ParticipantOf(sender);
      auto it = ended_.find(id);
      if (Ended(state)) {
        if (it == ended_.end()) {
          if (ended_.size() >= kMaxEnded) {  // bounded: the oldest ends are forgotten
            ended_.erase(ended_order_.front());
            ended_order_.pop_front();
          }
          ended_order_.push_back(id);
        }
        ended_[id] = from;
      } else if (it != ended_.end() && it->second == from) {
        ended_.erase(it);
        ended_order_.erase(std::find(ended_order_.begin(), ended_order_.end(), id));
      }
    }
  }
  // Jobs first: a layer or model of a job announced in this poll goes straight to it.
  if (in.jobs != nullptr) {
    msg::JobSpec spec;
    std::string sender;
    while (in.jobs->Take(&spec, &sender)) {
      const std::string id = spec.job_id().to_string();
      if (!options_.only_job.empty() && id != options_.only_job) {
        drops_->Drop("job", sender, "JobSpec.job_id: '" + id.substr(0, 64) +
                                        "', expected this worker's job '" + options_.only_job + "'");
        continue;
      }
      if (!idl::IsValidId(id)) {
        drops_->Drop("job", sender, "JobSpec.job_id: not 1-64 characters of [A-Za-z0-9._-]");
        continue;
      }
      auto it = entries_.find(id);
      Entry* e = it == entries_.end() ? nullptr : &it->second;
      if (e == nullptr && EndedBy(id, sender)) continue;  // ended (a late join): not needed
      const std::string from = sender;
      const std::uint64_t epoch = spec.epoch();
      std::uint64_t held = 0;
      bool taken = false;  // a new job, or new content
      if (e == nullptr) {
        // A new job is validated (by its own intake) before any held job is evicted for it:
        // a peer's invalid announcements under new ids evict nothing (issue 16).
        Entry fresh = NewEntry(id);
        fresh.jobs.Push(std::move(spec), std::move(sender));
        if (!fresh.intake->Poll({&fresh.jobs, nullptr, nullptr})) continue;  // refused, counted
        if (!MakeRoom(id, options_.max_jobs - 1)) {
          drops_->Drop("job", from,
                       "job cache full: " + std::to_string(entries_.size()) + " jobs of " +
                           std::to_string(bytes()) + " bytes, all with tasks held (limits " +
                           std::to_string(options_.max_jobs) + " jobs, " +
                           std::to_string(options_.max_bytes) + " bytes)");
          continue;
        }
        e = &(entries_[id] = std::move(fresh));
        e->used = ++tick_;
        evicted_.erase(id);  // announced again: taken again
        taken = true;
      } else {
        // To its intake at once, so that a poll holds one announcement at a time, however
        // many the reader had (a peer's flood of 1 MiB ones, issue 16).
        held = e->intake->has_job() ? e->intake->content().epoch : 0;
        e->jobs.Push(std::move(spec), std::move(sender));
        taken = e->intake->Poll({&e->jobs, nullptr, nullptr});
      }
      if (taken) {
        // Only its writer serves it.
        e->announced_by = {from};
        if (std::find(announced.begin(), announced.end(), id) == announced.end()) {
          announced.push_back(id);
        }
      } else if (e->intake->has_job() && e->intake->content().epoch == epoch) {
        if (epoch != held) {
          // The same content in a newer epoch (a restarted service): its writer serves the
          // job from now on, not whoever announced an older epoch.
          e->announced_by = {from};
        } else {
          e->announced_by.insert(from);  // the held epoch delivered again, by another writer
        }
      }
    }
  }
  // Layers and models: to their job, or held until it is announced. The bytes held are
  // counted again as the held ones are placed.
  early_bytes_ = 0;
  auto route = [&](auto* inbox, auto& held, const char* topic, const char* type,
                   auto queue_of) {
    using Message = typename std::decay_t<decltype(held)>::value_type::first_type;
    std::decay_t<decltype(held)> still;
    auto place = [&](Message&& m, std::string&& sender) {
      const std::string id = m.job_id().to_string();
      if (!options_.only_job.empty() && id != options_.only_job) {
        // Never announced to this worker (its announcements are dropped): not held.
        drops_->Drop(topic, sender, std::string(type) + ".job_id: '" + id.substr(0, 64) +
                                        "', expected this worker's job '" + options_.only_job +
                                        "'");
        return;
      }
      auto it = entries_.find(id);
      if (it != entries_.end()) {
        // Applied at once, like the announcements above.
        Entry& e = it->second;
        queue_of(e).Push(std::move(m), std::move(sender));
        e.intake->Poll({nullptr, &e.reach, &e.models});
      } else if (evicted_.count(id) != 0) {
        drops_->Drop(topic, sender, "job '" + id + "' was evicted from the job cache");
      } else if (EndedBy(id, sender)) {
        return;  // of a job that ended (a late join gets the served jobs' inputs): not needed
      } else if (still.size() >= options_.max_early) {
        drops_->Drop(topic, sender, "more than " + std::to_string(options_.max_early) +
                                        " held before their job is announced");
      } else if (early_bytes_ + BulkBytes(m) > options_.max_early_bytes) {
        drops_->Drop(topic, sender, "more than " + std::to_string(options_.max_early_bytes) +
                                        " bytes of layers and models held before their job "
                                        "is announced");
      } else {
        early_bytes_ += BulkBytes(m);
        still.emplace_back(std::move(m), std::move(sender));
      }
    };
    for (auto& [m, sender] : held) place(std::move(m), std::move(sender));
    if (inbox != nullptr) {
      Message m;
      std::string sender;
      while (inbox->Take(&m, &sender)) place(std::move(m), std::move(sender));
    }
    held = std::move(still);
  };
  route(in.reach, early_reach_, "reach", "ReachLayerMsg",
        [](Entry& e) -> auto& { return e.reach; });
  route(in.models, early_models_, "model", "ModelMsg",
        [](Entry& e) -> auto& { return e.models; });
  // A job whose announcing writers all left, or that ended by the word of one of their
  // participants (above), is no longer needed: it goes once no task of it is held (not as
  // evicted: announced again, by a service restarted or asked again, it is taken again with
  // whatever layers and models arrive first).
  for (auto& [id, e] : entries_) {
    for (const std::string& g : gone_jobs) e.announced_by.erase(g);
    auto ended = ended_.find(id);
    if (ended != ended_.end() &&
        std::any_of(e.announced_by.begin(), e.announced_by.end(),
                    [&](const std::string& w) { return ParticipantOf(w) == ended->second; })) {
      e.announced_by.clear();
    }
  }
  // Held for a job not yet announced: what came from a writer that left, or of a job that its
  // sender's participant said ended, will never be needed.
  {
    auto drop_held = [&](auto& held) {
      for (auto it = held.begin(); it != held.end();) {
        if (gone_inputs.count(it->second) != 0 ||
            EndedBy(it->first.job_id().to_string(), it->second)) {
          early_bytes_ -= BulkBytes(it->first);
          it = held.erase(it);
        } else {
          ++it;
        }
      }
    };
    drop_held(early_reach_);
    drop_held(early_models_);
  }
  for (auto it = entries_.begin(); it != entries_.end();) {
    if (it->second.announced_by.empty() && busy_.count(it->first) == 0) {
      log_->info("job {} retired: it ended, or every writer that announced it left; {} jobs "
                 "held", it->first, entries_.size() - 1);
      it = entries_.erase(it);
      ++retirements_;
    } else {
      ++it;
    }
  }
  // What was taken may have grown the jobs past the byte bound: the least recently used idle
  // ones go (the newest last).
  if (!MakeRoom("the inputs received", options_.max_jobs) && !over_said_) {
    log_->warn("job cache over its bound ({} bytes of {}), every job has tasks held", bytes(),
               options_.max_bytes);
    over_said_ = true;
  }
  if (bytes() <= options_.max_bytes) over_said_ = false;
  for (auto it = announced.begin(); it != announced.end();) {
    it = entries_.count(*it) != 0 ? it + 1 : announced.erase(it);
  }
  return announced;
}

}  // namespace powerflex::service
