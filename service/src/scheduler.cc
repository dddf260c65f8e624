#include "powerflex/service/scheduler.h"

#include <algorithm>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "powerflex/core/check.h"

namespace powerflex::service {

namespace {

bool InRange(const char* field, long long value, long long lo, long long hi, std::string* error) {
  if (value >= lo && value <= hi) return true;
  if (error != nullptr) {
    *error = std::string("SchedulerOptions.") + field + " = " + std::to_string(value) +
             ": must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  }
  return false;
}

}  // namespace

bool SchedulerOptions::IsValid(std::string* error) const {
  if (!InRange("task_size", task_size, 1, 100000, error)) return false;
  if (!InRange("in_flight_per_thread", in_flight_per_thread, 1, 1000, error)) return false;
  if (!InRange("max_task_errors", max_task_errors, 1, 1000, error)) return false;
  if (task_deadline <= Duration::zero()) {
    if (error != nullptr) {
      *error = "SchedulerOptions.task_deadline = " +
               std::to_string(std::chrono::duration<double>(task_deadline).count()) +
               " s: must be > 0";
    }
    return false;
  }
  if (first_task_id < 1 || first_task_id > (std::uint64_t{1} << 63)) {
    if (error != nullptr) {
      *error = "SchedulerOptions.first_task_id = " + std::to_string(first_task_id) +
               ": must be in [1, 2^63]";
    }
    return false;
  }
  return true;
}

const char* ToString(TaskKind kind) {
  switch (kind) {
    case TaskKind::kTargets: return "targets";
    case TaskKind::kFit: return "fit";
  }
  return "unknown";
}

const char* ToString(ResultDisposition d) {
  switch (d) {
    case ResultDisposition::kAccepted: return "accepted";
    case ResultDisposition::kDuplicate: return "duplicate";
    case ResultDisposition::kStale: return "stale";
    case ResultDisposition::kMismatched: return "mismatched";
    case ResultDisposition::kErrorReassigned: return "error_reassigned";
  }
  return "unknown";
}

std::string StepProgress::Describe() const {
  std::ostringstream os;
  if (phase == TaskKind::kFit) {
    os << "step " << step << " fit: " << tasks_done << "/" << tasks_total << " members";
  } else {
    os << "step " << step << ": " << tasks_done << "/" << tasks_total << " tasks";
  }
  if (waiting_for_workers) {
    os << ", waiting for workers";
  } else {
    os << ", " << tasks_in_flight << " in flight, " << workers.size()
       << (workers.size() == 1 ? " worker" : " workers");
  }
  return os.str();
}

StepScheduler::StepScheduler(const SchedulerOptions& options, const Clock& clock)
    : options_(options), clock_(clock), next_task_id_(options.first_task_id) {
  std::string error;
  if (!options_.IsValid(&error)) throw std::invalid_argument(error);
}

void StepScheduler::BeginStep(const std::string& job_id, int step, Eigen::Matrix3Xd states) {
  if (job_id.empty()) throw std::invalid_argument("StepScheduler::BeginStep: empty job id");
  if (step < 0) {
    throw std::invalid_argument("StepScheduler::BeginStep: step " + std::to_string(step) +
                                ", expected >= 0");
  }
  if (states.cols() == 0) {
    throw std::invalid_argument("StepScheduler::BeginStep: step " + std::to_string(step) +
                                " has no sample");
  }
  if (states.cols() > std::numeric_limits<int>::max()) {
    throw std::invalid_argument("StepScheduler::BeginStep: too many samples");
  }
  job_id_ = job_id;
  step_ = step;
  states_ = std::move(states);
  const int h = static_cast<int>(states_.cols());
  targets_ = Eigen::VectorXd::Constant(h, std::numeric_limits<double>::quiet_NaN());
  argmin_.assign(static_cast<std::size_t>(h), Input{});
  status_.assign(static_cast<std::size_t>(h), TargetStatus::kNoAdmissibleInput);
  tasks_.clear();
  for (int first = 0; first < h; first += options_.task_size) {
    Task t;
    t.id = next_task_id_++;
    t.first_sample = first;
    t.count = std::min(options_.task_size, h - first);
    tasks_.push_back(t);
  }
  tasks_done_ = 0;
  samples_done_ = 0;
  failure_.clear();
  phase_ = TaskKind::kTargets;
  fit_params_ = 0;
  member_params_.clear();
  member_fits_.clear();
  for (auto& [id, w] : workers_) {
    w.in_flight = 0;
    w.done = 0;
  }
}

void StepScheduler::BeginFit(int members, int params) {
  if (phase_ != TaskKind::kTargets || !Complete()) {
    throw std::logic_error("StepScheduler::BeginFit: the targets of step " +
                           std::to_string(step_) + " are not complete");
  }
  if (members < 1 || params < 1) {
    throw std::invalid_argument("StepScheduler::BeginFit: " + std::to_string(members) +
                                " members of " + std::to_string(params) +
                                " parameters, expected >= 1 each");
  }
  phase_ = TaskKind::kFit;
  targets_ids_ = {tasks_.front().id, tasks_.back().id + 1};
  fit_params_ = params;
  member_params_.assign(static_cast<std::size_t>(members), Eigen::VectorXd());
  member_fits_.assign(static_cast<std::size_t>(members), FitSummary{});
  tasks_.clear();
  for (int m = 0; m < members; ++m) {
    Task t;
    t.id = next_task_id_++;
    t.first_sample = 0;
    t.count = static_cast<int>(states_.cols());
    t.member = m;
    tasks_.push_back(t);
  }
  tasks_done_ = 0;
  for (auto& [id, w] : workers_) {
    w.in_flight = 0;
    w.done = 0;
  }
}

StepScheduler::Task* StepScheduler::FindTask(std::uint64_t id) {
  if (tasks_.empty() || id < tasks_.front().id) return nullptr;
  const std::uint64_t index = id - tasks_.front().id;
  if (index >= tasks_.size()) return nullptr;
  return &tasks_[static_cast<std::size_t>(index)];
}

int StepScheduler::MaxInFlight(const Worker& w) const {
  const long long m = static_cast<long long>(options_.in_flight_per_thread) *
                      std::max(1, w.info.threads);
  return static_cast<int>(std::min<long long>(m, 1000000));
}

void StepScheduler::Requeue(Task* task) {
  PF_CHECK(task->state == TaskState::kInFlight);
  auto it = workers_.find(task->worker);
  if (it != workers_.end() && it->second.in_flight > 0) --it->second.in_flight;
  task->state = TaskState::kPending;
  task->worker.clear();
}

void StepScheduler::UpdateWorkers(const std::vector<WorkerInfo>& live) {
  std::set<std::string> ids;
  for (const WorkerInfo& info : live) ids.insert(info.id);
  std::vector<std::string> lost;
  for (const auto& [id, w] : workers_) {
    if (ids.count(id) == 0) lost.push_back(id);
  }
  for (const std::string& id : lost) OnWorkerLost(id);
  for (const WorkerInfo& info : live) {
    if (info.id.empty()) continue;
    workers_[info.id].info = info;
  }
}

void StepScheduler::OnWorkerLost(const std::string& worker_id) {
  auto it = workers_.find(worker_id);
  if (it == workers_.end()) return;
  for (Task& t : tasks_) {
    if (t.state == TaskState::kInFlight && t.worker == worker_id) {
      Requeue(&t);
      ++counters_.reassigned_lost;
    }
  }
  workers_.erase(it);
}

std::map<std::string, int> StepScheduler::InFlightByWorker() const {
  std::map<std::string, int> out;
  for (const auto& [id, w] : workers_) {
    if (w.in_flight > 0) out.emplace(id, w.in_flight);
  }
  return out;
}

std::vector<TaskAssignment> StepScheduler::Dispatch(std::size_t max_tasks,
                                                    std::map<std::string, int>* pool) {
  std::vector<TaskAssignment> out;
  if (step_ < 0 || Complete() || Failed() || max_tasks == 0) return out;
  // A worker's load: its tasks of this job, or of the whole pool when given.
  auto load_of = [&](const std::string& id, const Worker& w) {
    if (pool == nullptr) return w.in_flight;
    auto it = pool->find(id);
    return it == pool->end() ? w.in_flight : std::max(w.in_flight, it->second);
  };
  const TimePoint now = clock_.Now();
  for (Task& t : tasks_) {
    if (t.state == TaskState::kInFlight && now >= t.deadline) {
      t.avoid.insert(t.worker);
      Requeue(&t);
      ++counters_.reassigned_deadline;
    }
  }
  for (Task& t : tasks_) {
    if (out.size() >= max_tasks) break;
    if (t.state != TaskState::kPending) continue;
    // Workers that missed this task's deadline or answered it with an error get it again
    // only if no other worker is live (else a hung worker would take it back forever).
    bool others = false;
    for (const auto& [id, w] : workers_) {
      if (w.info.state != "stopping" && t.avoid.count(id) == 0) others = true;
    }
    // The eligible worker with the lowest load in_flight / max (compared exactly as
    // in_flight_a * max_b < in_flight_b * max_a); ties: fewer in flight, then id.
    Worker* best = nullptr;
    std::string best_id;
    int best_load = 0;
    for (auto& [id, w] : workers_) {
      if (w.info.state == "stopping") continue;
      if (others && t.avoid.count(id) != 0) continue;
      const int max = MaxInFlight(w);
      const int load = load_of(id, w);
      if (load >= max) continue;
      if (best != nullptr) {
        const long long lhs = static_cast<long long>(load) * MaxInFlight(*best);
        const long long rhs = static_cast<long long>(best_load) * max;
        if (lhs > rhs || (lhs == rhs && load >= best_load)) continue;
      }
      best = &w;
      best_id = id;
      best_load = load;
    }
    if (best == nullptr) continue;  // every worker it may go to is full (or there is none)
    ++t.attempt;
    t.state = TaskState::kInFlight;
    t.worker = best_id;
    t.deadline = now + options_.task_deadline;
    ++best->in_flight;
    if (pool != nullptr) ++(*pool)[best_id];
    ++counters_.tasks_sent;
    TaskAssignment a;
    a.job_id = job_id_;
    a.step = step_;
    a.task_id = t.id;
    a.attempt = t.attempt;
    a.worker_id = best_id;
    a.kind = phase_;
    a.first_sample = t.first_sample;
    a.states = states_.middleCols(t.first_sample, t.count);
    if (phase_ == TaskKind::kFit) {
      a.member = t.member;
      a.targets = targets_;
      a.status = status_;
    }
    out.push_back(std::move(a));
  }
  return out;
}

ResultDisposition StepScheduler::OnResult(const TaskOutcome& o) {
  if (o.job_id != job_id_) {
    ++counters_.mismatched;
    return ResultDisposition::kMismatched;
  }
  if (o.step != step_) {
    ++counters_.stale;
    return ResultDisposition::kStale;
  }
  if (phase_ == TaskKind::kFit && o.kind == TaskKind::kTargets &&
      o.task_id >= targets_ids_.first && o.task_id < targets_ids_.second) {
    ++counters_.duplicates;  // a late copy of a targets result: the step has all of them
    return ResultDisposition::kDuplicate;
  }
  Task* task = FindTask(o.task_id);
  if (task == nullptr || o.attempt < 0 || o.attempt > task->attempt ||
      o.first_sample != task->first_sample || o.kind != phase_ ||
      (phase_ == TaskKind::kFit && o.member != task->member)) {
    ++counters_.mismatched;
    return ResultDisposition::kMismatched;
  }
  if (task->state == TaskState::kDone) {
    ++counters_.duplicates;
    return ResultDisposition::kDuplicate;
  }
  if (o.status_code != 0) {
    ++counters_.error_results;
    if (o.attempt < task->attempt) {
      ++counters_.stale;  // an error of a superseded attempt: the newer one is under way
      return ResultDisposition::kStale;
    }
    if (task->state == TaskState::kInFlight) Requeue(task);
    task->avoid.insert(o.worker_id);
    if (++task->errors >= options_.max_task_errors && failure_.empty()) {
      const std::string what =
          phase_ == TaskKind::kFit
              ? "fit of member " + std::to_string(task->member)
              : "samples " + std::to_string(task->first_sample) + ".." +
                    std::to_string(task->first_sample + task->count - 1);
      failure_ = "step " + std::to_string(step_) + " task " + std::to_string(task->id) + " (" +
                 what + ") failed " +
                 std::to_string(task->errors) + " times; last from worker '" + o.worker_id +
                 "' (status " + std::to_string(o.status_code) + "): " + o.error;
    }
    return ResultDisposition::kErrorReassigned;
  }
  const auto n = static_cast<std::size_t>(task->count);
  const bool sizes_ok =
      phase_ == TaskKind::kFit
          ? o.params.size() == fit_params_
          : o.targets.size() == task->count && o.argmin.size() == n && o.status.size() == n;
  if (!sizes_ok) {
    ++counters_.mismatched;
    return ResultDisposition::kMismatched;
  }
  if (o.attempt < task->attempt) {
    if (!options_.accept_older_attempts) {
      ++counters_.stale;
      return ResultDisposition::kStale;
    }
    ++counters_.older_attempts_accepted;
  }
  if (task->state == TaskState::kInFlight) {
    auto it = workers_.find(task->worker);
    if (it != workers_.end() && it->second.in_flight > 0) --it->second.in_flight;
    task->worker.clear();
  }
  task->state = TaskState::kDone;
  if (phase_ == TaskKind::kFit) {
    member_params_[static_cast<std::size_t>(task->member)] = o.params;
    member_fits_[static_cast<std::size_t>(task->member)] = o.fit;
  } else {
    targets_.segment(task->first_sample, task->count) = o.targets;
    std::copy(o.argmin.begin(), o.argmin.end(),
              argmin_.begin() + static_cast<std::ptrdiff_t>(task->first_sample));
    std::copy(o.status.begin(), o.status.end(),
              status_.begin() + static_cast<std::ptrdiff_t>(task->first_sample));
    samples_done_ += task->count;
  }
  ++tasks_done_;
  ++counters_.results_accepted;
  auto it = workers_.find(o.worker_id);
  if (it != workers_.end()) ++it->second.done;
  return ResultDisposition::kAccepted;
}

bool StepScheduler::Complete() const {
  return step_ >= 0 && tasks_done_ == static_cast<int>(tasks_.size());
}

StepProgress StepScheduler::Progress() const {
  StepProgress p;
  p.job_id = job_id_;
  p.step = step_;
  p.tasks_total = static_cast<int>(tasks_.size());
  p.tasks_done = tasks_done_;
  for (const Task& t : tasks_) {
    if (t.state == TaskState::kInFlight) ++p.tasks_in_flight;
    if (t.state == TaskState::kPending) ++p.tasks_pending;
  }
  p.samples_total = static_cast<int>(states_.cols());
  p.samples_done = samples_done_;
  p.phase = phase_;
  int eligible = 0;
  for (const auto& [id, w] : workers_) {
    WorkerLoad load;
    load.threads = w.info.threads;
    load.in_flight = w.in_flight;
    load.max_in_flight = MaxInFlight(w);
    load.tasks_done = w.done;
    p.workers.emplace(id, load);
    if (w.info.state != "stopping") ++eligible;
  }
  p.waiting_for_workers = step_ >= 0 && !Complete() && !Failed() && eligible == 0;
  p.counters = counters_;
  return p;
}

}  // namespace powerflex::service
