#include "powerflex/service/in_memory_transport.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <utility>

namespace powerflex::service {

InMemoryTransport::InMemoryTransport(const VehicleModel& model, const ReachableSets& reach,
                                     Mode mode, ManualClock* clock,
                                     const InMemoryTransportOptions& options)
    : clock_(clock), options_(options), rng_(options.seed) {
  AddJob("", model, reach, mode);
  if (clock_ == nullptr) throw std::invalid_argument("InMemoryTransport: null clock");
  if (options_.max_delay_polls < 0) {
    throw std::invalid_argument("InMemoryTransportOptions.max_delay_polls = " +
                                std::to_string(options_.max_delay_polls) + ": must be >= 0");
  }
}

void InMemoryTransport::AddJob(const std::string& job_id, const VehicleModel& model,
                               const ReachableSets& reach, Mode mode) {
  jobs_.insert_or_assign(job_id, Job{&model, &reach, mode,
                                     AdpModelSet(mode, model.steps(),
                                                 model.config().adp.clamp_nonnegative,
                                                 model.config().adp.target_log_scale_g)});
}

InMemoryTransport::Job& InMemoryTransport::JobOf(const std::string& job_id) {
  auto it = jobs_.find(job_id);
  return it != jobs_.end() ? it->second : jobs_.at("");
}

const InMemoryTransport::Job& InMemoryTransport::JobOf(const std::string& job_id) const {
  auto it = jobs_.find(job_id);
  return it != jobs_.end() ? it->second : jobs_.at("");
}

const AdpModelSet& InMemoryTransport::published(const std::string& job_id) const {
  return JobOf(job_id).models;
}

void InMemoryTransport::AddWorker(const std::string& id, int threads) {
  FakeWorker& w = workers_[id];
  w.threads = std::max(1, threads);
  w.alive = true;
  w.hung = false;
  w.state = "idle";
  w.kill_after = 0;
  w.queue.clear();
}

void InMemoryTransport::Kill(const std::string& id) {
  auto it = workers_.find(id);
  if (it == workers_.end() || !it->second.alive) return;
  it->second.alive = false;
  it->second.queue.clear();
  pending_.erase(std::remove_if(pending_.begin(), pending_.end(),
                                [&](const Pending& p) { return p.worker == id; }),
                 pending_.end());
  lost_.push_back(id);
}

void InMemoryTransport::KillWorker(const std::string& id) { Kill(id); }

void InMemoryTransport::KillWorkerAfterTasks(const std::string& id, int n) {
  auto it = workers_.find(id);
  if (it != workers_.end()) it->second.kill_after = std::max(1, n);
}

void InMemoryTransport::SetHung(const std::string& id, bool hung) {
  auto it = workers_.find(id);
  if (it != workers_.end()) it->second.hung = hung;
}

void InMemoryTransport::SetWorkerState(const std::string& id, const std::string& state) {
  auto it = workers_.find(id);
  if (it != workers_.end()) it->second.state = state;
}

void InMemoryTransport::InjectOutcome(const TaskOutcome& outcome) {
  pending_.push_back(Pending{round_, std::string(), outcome});
}

int InMemoryTransport::tasks_received(const std::string& id) const {
  auto it = workers_.find(id);
  return it == workers_.end() ? 0 : it->second.received;
}

void InMemoryTransport::Send(const TaskAssignment& task) {
  sent_.push_back(task);
  auto it = workers_.find(task.worker_id);
  if (it == workers_.end()) return;  // nobody reads it
  FakeWorker& w = it->second;
  ++w.received;
  if (!w.alive) return;
  if (w.kill_after > 0 && --w.kill_after == 0) {
    Kill(task.worker_id);
    return;
  }
  w.queue.push_back(task);
}

long long InMemoryTransport::Delay() {
  if (options_.max_delay_polls <= 0) return 0;
  std::uniform_int_distribution<int> d(0, options_.max_delay_polls);
  return d(rng_);
}

TaskOutcome InMemoryTransport::Compute(const FakeWorker& w, const TaskAssignment& task) const {
  TaskOutcome o;
  o.job_id = task.job_id;
  o.step = task.step;
  o.task_id = task.task_id;
  o.attempt = task.attempt;
  o.worker_id = task.worker_id;
  o.first_sample = task.first_sample;
  const Job& job = JobOf(task.job_id);
  const VehicleModel& model = *job.model;
  const AdpModelSet& models = job.models;
  const int n = model.steps();
  if (task.step < 0 || task.step >= n) {
    o.status_code = 2;
    o.error = "step " + std::to_string(task.step) + " outside [0, " + std::to_string(n) + ")";
    return o;
  }
  if (task.step + 1 < n && !models.Has(task.step + 1)) {
    o.status_code = 1;  // idl::kResultMissingInputs
    o.error = "phi_" + std::to_string(task.step + 1) + " not received";
    return o;
  }
  const auto t0 = std::chrono::steady_clock::now();
  o.kind = task.kind;
  o.member = task.member;
  if (task.kind == TaskKind::kFit) {
    // As a worker: the step's problem prepared from the states and targets it was sent,
    // warm-started from the phi_{k+1} it has received, and member `member` fitted.
    const FitProblem problem =
        PrepareFit(model.config(), job.mode, task.step, task.states, task.targets, task.status,
                   models.Has(task.step + 1) ? &models.net(task.step + 1) : nullptr);
    Mlp net = problem.start.at(static_cast<std::size_t>(task.member));
    o.fit = FitMember(model.config(), problem, task.member, &net, w.threads);
    o.params = net.params();
    o.compute_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return o;
  }
  o.targets.resize(task.states.cols());
  ComputeBellmanTargets(model, *job.reach, job.mode, task.step, task.states,
                        task.step + 1 < n ? &models : nullptr, w.threads, o.targets, &o.argmin,
                        &o.status);
  o.compute_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

std::vector<TaskOutcome> InMemoryTransport::Wait(Duration timeout) {
  for (auto& [id, w] : workers_) {
    if (!w.alive || w.hung) continue;
    for (const TaskAssignment& task : w.queue) {
      TaskOutcome o = Compute(w, task);
      const long long release = round_ + Delay();
      if (options_.duplicate_probability > 0.0) {
        std::bernoulli_distribution dup(std::min(1.0, options_.duplicate_probability));
        if (dup(rng_)) {
          pending_.push_back(Pending{release + 1 + Delay(), id, o});
          ++duplicates_delivered_;
        }
      }
      pending_.push_back(Pending{release, id, std::move(o)});
    }
    w.queue.clear();
  }
  std::vector<TaskOutcome> out;
  std::vector<Pending> keep;
  for (Pending& p : pending_) {
    if (p.release_round <= round_) {
      out.push_back(std::move(p.outcome));
    } else {
      keep.push_back(std::move(p));
    }
  }
  pending_ = std::move(keep);
  if (options_.shuffle_results) std::shuffle(out.begin(), out.end(), rng_);
  ++round_;
  if (out.empty()) clock_->Advance(timeout);
  return out;
}

std::vector<WorkerInfo> InMemoryTransport::LiveWorkers() {
  std::vector<WorkerInfo> live;
  for (const auto& [id, w] : workers_) {
    if (!w.alive) continue;
    WorkerInfo info;
    info.id = id;
    info.threads = w.threads;
    info.in_flight = static_cast<int>(w.queue.size());
    info.state = w.state;
    info.last_seen = clock_->Now();
    live.push_back(std::move(info));
  }
  return live;
}

std::vector<std::string> InMemoryTransport::TakeLostWorkers() {
  std::vector<std::string> lost;
  lost.swap(lost_);
  return lost;
}

void InMemoryTransport::Publish(const std::string& job_id, int step, std::uint64_t /*version*/,
                                const Mlp& net, const FitSummary& fit) {
  JobOf(job_id).models.Set(step, net, fit);
  ++publish_count_;
}

}  // namespace powerflex::service
