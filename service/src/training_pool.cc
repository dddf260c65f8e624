#include "powerflex/service/training_pool.h"

#include <exception>
#include <stdexcept>
#include <utility>

namespace powerflex::service {

TrainingPool::TrainingPool(const PoolTransport& transport, Duration poll_interval)
    : transport_(transport), poll_interval_(poll_interval) {
  if (transport_.tasks == nullptr || transport_.results == nullptr ||
      transport_.workers == nullptr) {
    throw std::invalid_argument("TrainingPool: the transport has a null interface");
  }
  if (poll_interval_ <= Duration::zero()) {
    throw std::invalid_argument("TrainingPool: the poll interval must be > 0");
  }
}

void TrainingPool::Add(std::unique_ptr<JobTraining> job,
                       std::function<void(const StepProgress&)> on_poll) {
  if (job == nullptr) throw std::invalid_argument("TrainingPool::Add: null job");
  const std::string id = job->job_id();
  if (jobs_.count(id) != 0) {
    throw std::invalid_argument("TrainingPool::Add: job '" + id + "' is already in the pool");
  }
  jobs_.emplace(id, Entry{std::move(job), std::move(on_poll), false});
}

JobTraining* TrainingPool::Find(const std::string& job_id) {
  auto it = jobs_.find(job_id);
  return it == jobs_.end() ? nullptr : it->second.job.get();
}

std::unique_ptr<JobTraining> TrainingPool::Remove(const std::string& job_id) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return nullptr;
  std::unique_ptr<JobTraining> job = std::move(it->second.job);
  jobs_.erase(it);
  return job;
}

std::vector<std::string> TrainingPool::JobIds() const {
  std::vector<std::string> ids;
  for (const auto& [id, e] : jobs_) ids.push_back(id);
  return ids;
}

void TrainingPool::DispatchInTurn() {
  std::vector<Entry*> order;
  for (auto& [id, e] : jobs_) {
    if (!e.job->Done()) order.push_back(&e);
  }
  if (order.empty()) return;
  const std::size_t start = turn_++ % order.size();
  // Tasks in flight per worker over all jobs, kept up to date as tasks go out.
  std::map<std::string, int> total;
  for (Entry* e : order) {
    for (const auto& [w, n] : e->job->scheduler().InFlightByWorker()) total[w] += n;
  }
  bool any = true;
  while (any) {
    any = false;
    for (std::size_t i = 0; i < order.size(); ++i) {
      StepScheduler& s = order[(start + i) % order.size()]->job->scheduler();
      for (const TaskAssignment& task : s.Dispatch(1, &total)) {  // counts it in total
        transport_.tasks->Send(task);
        any = true;
      }
    }
  }
}

std::vector<PoolEvent> TrainingPool::Poll() {
  std::vector<PoolEvent> events;
  const std::vector<std::string> lost = transport_.workers->TakeLostWorkers();
  const std::vector<WorkerInfo> live = transport_.workers->LiveWorkers();
  for (auto& [id, e] : jobs_) {
    if (e.job->Done()) continue;
    for (const std::string& w : lost) e.job->scheduler().OnWorkerLost(w);
    e.job->scheduler().UpdateWorkers(live);
  }
  DispatchInTurn();
  for (auto& [id, e] : jobs_) {
    if (!e.job->Done() && e.on_poll) e.on_poll(e.job->scheduler().Progress());
  }
  for (const TaskOutcome& o : transport_.results->Wait(poll_interval_)) {
    auto it = jobs_.find(o.job_id);
    if (it == jobs_.end() || it->second.job->Done()) {
      ++foreign_results_;
      continue;
    }
    it->second.job->scheduler().OnResult(o);
  }
  for (auto it = jobs_.begin(); it != jobs_.end();) {
    Entry& e = it->second;
    try {
      e.job->Advance();
    } catch (const std::exception& ex) {
      events.push_back(PoolEvent{it->first, true, ex.what()});
      it = jobs_.erase(it);
      continue;
    }
    if (e.job->Done() && !e.reported_done) {
      e.reported_done = true;
      events.push_back(PoolEvent{it->first, false, {}});
    }
    ++it;
  }
  return events;
}

}  // namespace powerflex::service
