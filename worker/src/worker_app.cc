#include "powerflex/worker/worker_app.h"

#include <stdexcept>
#include <thread>

#include "powerflex/runtime/signals.h"

namespace powerflex::worker {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

}  // namespace

WorkerApp::WorkerApp(const WorkerOptions& options)
    : options_(options),
      log_(runtime::MakeLogger("worker", options.worker_id, options.log_level)),
      drops_(log_) {
  if (!idl::IsValidId(options_.worker_id)) {
    throw std::invalid_argument("--id '" + options_.worker_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  if (options_.threads < 1 || options_.threads > 256) {
    throw std::invalid_argument("--threads " + std::to_string(options_.threads) +
                                " outside [1, 256]");
  }
  service::JobIntakeOptions intake;
  intake.job_id = options_.job_id;  // empty: any job
  intake_ = std::make_unique<service::JobIntake>(intake, &drops_, log_);
  options_.node.name = "worker-" + options_.worker_id;
  node_ = std::make_unique<dds::Node>(options_.node);
  job_reader_ = node_->MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  reach_reader_ = node_->MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  model_reader_ = node_->MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  task_reader_ = node_->MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic,
                                                                         options_.worker_id);
  result_writer_ = node_->MakeWriter<msg::ResultMsg, msg::ResultMsgPubSubType>(idl::kResultTopic);
  status_writer_ =
      node_->MakeWriter<msg::WorkerStatusMsg, msg::WorkerStatusMsgPubSubType>(idl::kWorkerStatusTopic);
  // The participant and its endpoints are up.
  if (options_.health != nullptr) options_.health->Set("idle", true);
}

void WorkerApp::ReportStatus(bool force) {
  // "working" while tasks are pending and for a second after the last one, so that a reader
  // of the health file sees more than a flicker between short tasks.
  const bool recent = last_task_at_ != Clock::time_point{} &&
                      Seconds(Clock::now() - last_task_at_) < 1.0;
  const char* state = busy_.load() || recent ? "working" : "idle";
  if (options_.health != nullptr) options_.health->Set(state, true);
  if (options_.reporter == nullptr || !options_.reporter->json()) return;
  const auto now = Clock::now();
  const std::uint64_t done = tasks_done_.load();
  if (!force && (state == reported_state_ && done == reported_tasks_)) return;
  if (!force && Seconds(now - reported_at_) < 1.0) return;
  reported_state_ = state;
  reported_tasks_ = done;
  reported_at_ = now;
  std::string job;
  {
    std::lock_guard<std::mutex> lock(status_mutex_);
    job = status_job_id_;
  }
  options_.reporter->Event("status", {{"id", options_.worker_id},
                                      {"state", state},
                                      {"job_id", job},
                                      {"tasks_done", done},
                                      {"in_flight", in_flight_.load()}});
}

void WorkerApp::Run() {
  log_->info("up: {} thread(s), domain {}, prefix '{}'", options_.threads,
             options_.node.domain_id, options_.node.topic_prefix);
  // The first heartbeat waits until our task reader has matched a coordinator's writer, so a
  // coordinator does not assign tasks to a reader that cannot receive them yet.
  ReportStatus(true);
  while (!node_->stopped() && !runtime::StopRequested() && task_reader_->Matched() == 0) {
    node_->Wait(std::chrono::milliseconds(50));
    ReportStatus(false);
  }
  // Heartbeats come from their own thread, so a long computation never looks like a lost
  // worker to the coordinator.
  std::thread heartbeat([this] {
    while (!node_->stopped() && !runtime::StopRequested()) {
      PublishStatus(busy_.load() ? idl::kWorkerBusy : idl::kWorkerIdle);
      std::unique_lock<std::mutex> lock(heartbeat_mutex_);
      heartbeat_cv_.wait_for(lock, std::chrono::duration<double>(options_.status_period_s),
                             [this] { return heartbeat_stop_; });
      if (heartbeat_stop_) break;
    }
  });
  while (!node_->stopped() && !runtime::StopRequested()) {
    node_->Wait(std::chrono::milliseconds(50));
    PollInputs();
    PollTasks();
    ProcessPending();
    ReportStatus(false);
  }
  {
    std::lock_guard<std::mutex> lock(heartbeat_mutex_);
    heartbeat_stop_ = true;
  }
  heartbeat_cv_.notify_all();
  heartbeat.join();
  PublishStatus(idl::kWorkerStopping);
  log_->info("stopping: {} tasks done, {} messages dropped ({})", tasks_done_.load(), drops_.total(),
             drops_.Describe());
  if (options_.reporter != nullptr) {
    options_.reporter->Summary({{"id", options_.worker_id},
                                {"tasks_done", tasks_done_.load()},
                                {"dropped_messages", drops_.total()},
                                {"dropped_by_topic", drops_.by_topic()}},
                               0);
  }
}

void WorkerApp::PollInputs() {
  if (intake_->Poll({job_reader_.get(), reach_reader_.get(), model_reader_.get()})) {
    std::lock_guard<std::mutex> lock(status_mutex_);
    status_job_id_ = intake_->content().job_id;
  }
}

void WorkerApp::PollTasks() {
  msg::TaskMsg t;
  std::string sender;
  while (task_reader_->Take(&t, &sender)) {
    if (pending_.size() >= 10000) {
      drops_.Drop("task", sender, "more than 10000 tasks pending");
      continue;
    }
    pending_.push_back(Pending{t, Clock::now(), sender});
  }
}

void WorkerApp::ProcessPending() {
  busy_ = !pending_.empty();
  in_flight_ = static_cast<std::int32_t>(pending_.size());
  std::deque<Pending> waiting;
  while (!pending_.empty()) {
    Pending p = std::move(pending_.front());
    pending_.pop_front();
    const msg::TaskMsg& t = p.task;
    if (!intake_->has_job()) {
      if (Seconds(Clock::now() - p.received) > options_.missing_inputs_timeout_s) {
        drops_.Drop("task", p.sender, "no job announced for task " + std::to_string(t.task_id()));
      } else {
        waiting.push_back(std::move(p));
      }
      continue;
    }
    const idl::ValidationResult v =
        idl::ValidateTaskMsg(t, intake_->content().Context(), options_.worker_id);
    if (!v) {
      drops_.Drop("task", p.sender, v.reason);
      continue;
    }
    if (!intake_->InputsReady(t.step())) {
      if (Seconds(Clock::now() - p.received) > options_.missing_inputs_timeout_s) {
        result_writer_->Write(idl::ToErrorResultMsg(t, options_.worker_id,
                                                    idl::kResultMissingInputs,
                                                    "phi_{k+1} or R(k+1) not received in time", 0.0));
      } else {
        waiting.push_back(std::move(p));
      }
      continue;
    }
    const auto t0 = Clock::now();
    const Eigen::Matrix3Xd states = idl::FromTaskMsg(t);
    Eigen::VectorXd targets(states.cols());
    std::vector<Input> argmin;
    std::vector<TargetStatus> status;
    const int n = intake_->steps();
    try {
      ComputeBellmanTargets(intake_->model(), *intake_->reach(), intake_->content().mode,
                            t.step(), states, t.step() + 1 < n ? &intake_->latest() : nullptr,
                            options_.threads,
                            targets, &argmin, &status);
    } catch (const std::exception& e) {
      result_writer_->Write(idl::ToErrorResultMsg(t, options_.worker_id, idl::kResultComputeError,
                                                  e.what(), Seconds(Clock::now() - t0)));
      continue;
    }
    if (!result_writer_->Write(idl::ToResultMsg(t, options_.worker_id, targets, argmin, status,
                                                Seconds(Clock::now() - t0)))) {
      log_->error("could not write the result of task {}", t.task_id());
    }
    ++tasks_done_;
    last_task_at_ = Clock::now();
    in_flight_ = static_cast<std::int32_t>(pending_.size() + waiting.size());
  }
  pending_ = std::move(waiting);
  busy_ = !pending_.empty();
  in_flight_ = static_cast<std::int32_t>(pending_.size());
}

void WorkerApp::PublishStatus(const char* state) {
  msg::WorkerStatusMsg s;
  s.worker_id(options_.worker_id);
  s.threads(options_.threads);
  s.state(state);
  s.in_flight(in_flight_.load());
  s.tasks_done(tasks_done_.load());
  std::lock_guard<std::mutex> lock(status_mutex_);
  s.job_id(status_job_id_);
  status_writer_->Write(s);
}

}  // namespace powerflex::worker
