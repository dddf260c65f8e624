#include "powerflex/service/task_processor.h"

#include <Eigen/Core>
#include <exception>
#include <stdexcept>
#include <utility>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/bellman_kernel.h"
#include "powerflex/idl/conversion.h"

namespace powerflex::service {
namespace {

double Seconds(Duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

TaskProcessor::TaskProcessor(TaskProcessorOptions options, const Clock* clock,
                             runtime::DropCounter* drops, std::shared_ptr<spdlog::logger> log)
    : options_(std::move(options)), clock_(clock), drops_(drops), log_(std::move(log)) {
  if (clock_ == nullptr || drops_ == nullptr || log_ == nullptr) {
    throw std::invalid_argument("TaskProcessor: the clock, drop counter and log must be given");
  }
  if (!idl::IsValidId(options_.worker_id)) {
    throw std::invalid_argument("worker id '" + options_.worker_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  if (options_.threads < 1 || options_.threads > 256) {
    throw std::invalid_argument("--threads " + std::to_string(options_.threads) +
                                " outside [1, 256]");
  }
  if (!(options_.missing_inputs_timeout_s > 0.0)) {
    throw std::invalid_argument("TaskProcessorOptions.missing_inputs_timeout_s = " +
                                std::to_string(options_.missing_inputs_timeout_s) +
                                ": must be > 0");
  }
  if (options_.max_pending < 1 || options_.max_pending > 10000000) {
    throw std::invalid_argument("TaskProcessorOptions.max_pending = " +
                                std::to_string(options_.max_pending) +
                                ": must be in [1, 10000000]");
  }
  if (options_.max_unknown_job < 1 || options_.max_unknown_job > 10000000) {
    throw std::invalid_argument("TaskProcessorOptions.max_unknown_job = " +
                                std::to_string(options_.max_unknown_job) +
                                ": must be in [1, 10000000]");
  }
}

void TaskProcessor::Take(idl::Inbox<msg::TaskMsg>& tasks) {
  msg::TaskMsg t;
  std::string sender;
  while (tasks.Take(&t, &sender)) {
    // Every worker receives every task (no writer or reader filter, worker/src/worker_app.cc):
    // another worker's is not a fault, and is not counted.
    if (t.worker_id().to_string() != options_.worker_id) continue;
    if (pending_.size() >= options_.max_pending) {
      drops_->Drop("task", sender,
                   "more than " + std::to_string(options_.max_pending) + " tasks pending");
      continue;
    }
    pending_.push_back(Pending{std::move(t), clock_->Now(), std::move(sender)});
  }
}

bool TaskProcessor::TimedOut(const Pending& p) const {
  return Seconds(clock_->Now() - p.received) > options_.missing_inputs_timeout_s;
}

int TaskProcessor::Process(const JobIntake& intake, idl::Outbox<msg::ResultMsg>& results) {
  // One job: a task of another job is validated against it (and dropped with the reason).
  return Process(
      [&](const std::string&) { return intake.has_job() ? &intake : nullptr; }, results);
}

std::set<std::string> TaskProcessor::held_jobs() const {
  std::set<std::string> jobs;
  for (const Pending& p : pending_) jobs.insert(p.task.job_id().to_string());
  return jobs;
}

int TaskProcessor::Process(const JobLookup& find, idl::Outbox<msg::ResultMsg>& results,
                           const std::function<void(const std::string&, std::size_t)>& after_task) {
  int computed = 0;
  std::deque<Pending> waiting;
  std::size_t unknown = 0;
  while (!pending_.empty()) {
    Pending p = std::move(pending_.front());
    pending_.pop_front();
    const msg::TaskMsg& t = p.task;
    const std::string job_id = t.job_id().to_string();
    const JobIntake* found = find(job_id);
    if (found == nullptr) {
      if (TimedOut(p)) {
        drops_->Drop("task", p.sender, "no job announced for task " + std::to_string(t.task_id()));
      } else if (unknown >= options_.max_unknown_job) {
        drops_->Drop("task", p.sender,
                     "more than " + std::to_string(options_.max_unknown_job) +
                         " tasks held of jobs not known");
      } else {
        ++unknown;
        waiting.push_back(std::move(p));
      }
      continue;
    }
    const JobIntake& intake = *found;
    const idl::ValidationResult v =
        idl::ValidateTaskMsg(t, intake.content().Context(), options_.worker_id);
    if (!v) {
      drops_->Drop("task", p.sender, v.reason);
      continue;
    }
    if (!intake.InputsReady(t.step())) {
      if (TimedOut(p)) {
        results.Write(idl::ToErrorResultMsg(t, options_.worker_id, idl::kResultMissingInputs,
                                            "phi_{k+1} or R(k+1) not received in time", 0.0));
      } else {
        waiting.push_back(std::move(p));
      }
      continue;
    }
    const TimePoint t0 = clock_->Now();
    if (t.kind() == idl::kTaskFit) {
      if (!results.Write(Fit(intake, t, t0))) {
        log_->error("could not write the result of fit task {}", t.task_id());
      }
      ++done_;
      ++fits_done_;
      ++computed;
      if (after_task) after_task(job_id, pending_.size() + waiting.size());
      continue;
    }
    const Eigen::Matrix3Xd states = idl::FromTaskMsg(t);
    Eigen::VectorXd targets(states.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    const int n = intake.steps();
    try {
      ComputeBellmanTargets(intake.model(), *intake.reach(), intake.content().mode, t.step(),
                            states, t.step() + 1 < n ? &intake.latest() : nullptr,
                            options_.threads, targets, &argmin, &status);
    } catch (const std::exception& e) {
      results.Write(idl::ToErrorResultMsg(t, options_.worker_id, idl::kResultComputeError,
                                          e.what(), Seconds(clock_->Now() - t0)));
      continue;
    }
    if (!results.Write(idl::ToResultMsg(t, options_.worker_id, targets, argmin, status,
                                        Seconds(clock_->Now() - t0)))) {
      log_->error("could not write the result of task {}", t.task_id());
    }
    ++done_;
    ++computed;
    if (after_task) after_task(job_id, pending_.size() + waiting.size());
  }
  pending_ = std::move(waiting);
  return computed;
}

msg::ResultMsg TaskProcessor::Fit(const JobIntake& intake, const msg::TaskMsg& t,
                                  TimePoint t0) const {
  // The coordinator's FitStep split (adp.h): this step's problem from the samples and targets
  // sent, warm-started from the phi_{k+1} received (what the coordinator's set holds), and
  // member `member` fitted; the coordinator merges the members.
  try {
    const idl::FitTask task = idl::FromFitTaskMsg(t);
    const int n = intake.steps();
    const AdpModelSet& latest = intake.latest();
    const Mlp* warm = t.step() + 1 < n && latest.Has(t.step() + 1) ? &latest.net(t.step() + 1) : nullptr;
    const ProblemConfig& config = intake.model().config();
    if (task.member >= config.adp.ensemble_size) {
      return idl::ToErrorResultMsg(t, options_.worker_id, idl::kResultComputeError,
                                   "member " + std::to_string(task.member) +
                                       " outside the job's adp.ensemble_size = " +
                                       std::to_string(config.adp.ensemble_size),
                                   0.0);
    }
    const FitProblem problem = PrepareFit(config, intake.content().mode, t.step(), task.states,
                                          task.targets, task.status, warm);
    Mlp net = problem.start[static_cast<std::size_t>(task.member)];
    const FitSummary fit = FitMember(config, problem, task.member, &net, options_.threads);
    return idl::ToFitResultMsg(t, options_.worker_id, net.params(), fit,
                               Seconds(clock_->Now() - t0));
  } catch (const std::exception& e) {
    return idl::ToErrorResultMsg(t, options_.worker_id, idl::kResultComputeError, e.what(),
                                 Seconds(clock_->Now() - t0));
  }
}

}  // namespace powerflex::service
