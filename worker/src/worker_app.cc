#include "powerflex/worker/worker_app.h"

#include <stdexcept>
#include <thread>

#include "powerflex/runtime/signals.h"

namespace powerflex::worker {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

template <std::size_t N>
std::string Str(const eprosima::fastrtps::fixed_string<N>& s) {
  return std::string(s.c_str());
}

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
    PollJob();
    PollReach();
    PollModels();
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

void WorkerApp::PollJob() {
  msg::JobSpec spec;
  std::string sender;
  while (job_reader_->Take(&spec, &sender)) {
    const std::string expected = options_.job_id;
    const std::uint64_t held = job_ && job_->content.job_id == Str(spec.job_id()) ? job_->content.epoch : 0;
    if (job_ && job_->content.job_id == Str(spec.job_id()) && spec.epoch() == job_->content.epoch) {
      continue;  // re-delivery of the job we have
    }
    idl::JobContent content;
    const idl::ValidationResult v = idl::ValidateJobSpec(spec, expected, held, {}, &content);
    if (!v) {
      drops_.Drop("job", sender, v.reason);
      continue;
    }
    if (job_ && job_->content.job_id == content.job_id &&
        job_->content.config_digest == content.config_digest &&
        job_->content.cycle_digest == content.cycle_digest && job_->content.mode == content.mode &&
        job_->content.engine.speed_rad_s == content.engine.speed_rad_s &&
        job_->content.engine.torque_Nm == content.engine.torque_Nm &&
        job_->content.engine.fuel_g_s == content.engine.fuel_g_s &&
        job_->content.engine.full_load_speed_rad_s == content.engine.full_load_speed_rad_s &&
        job_->content.engine.full_load_torque_Nm == content.engine.full_load_torque_Nm) {
      // The same job from a restarted coordinator: what we hold (R(k), phi_k) stays valid.
      log_->info("job {} re-announced (epoch {}), same content: keeping its inputs",
                 content.job_id, content.epoch);
      job_->content.epoch = content.epoch;
      continue;
    }
    Job job;
    job.content = std::move(content);
    job.model = std::make_unique<VehicleModel>(job.content.config, job.content.engine,
                                               job.content.cycle);
    const int n = job.model->steps();
    // The grid comes with the first layer; until then a placeholder of the right mode.
    job.have_reach.assign(static_cast<std::size_t>(n) + 1, false);
    job.models = std::make_unique<AdpModelSet>(job.content.mode, n,
                                               job.content.config.adp.clamp_nonnegative,
                                               job.content.config.adp.target_log_scale_g);
    job.versions.assign(static_cast<std::size_t>(n), 0);
    log_->info("job {} (epoch {}): {} {} steps on {}", job.content.job_id, job.content.epoch,
               ToString(job.content.mode), n, job.content.cycle.name);
    job_ = std::move(job);
    std::lock_guard<std::mutex> lock(status_mutex_);
    status_job_id_ = job_->content.job_id;
  }
}

void WorkerApp::PollReach() {
  msg::ReachLayerMsg taken;
  std::string from;
  while (reach_reader_->Take(&taken, &from)) {
    // Layers may arrive before the job (another topic): keep them until it is known.
    if (early_reach_.size() >= kMaxEarly) {
      drops_.Drop("reach", from, "too many layers before the job");
      continue;
    }
    early_reach_.push_back({taken, from});
  }
  if (!job_) return;
  while (!early_reach_.empty()) {
    const msg::ReachLayerMsg m = std::move(early_reach_.front().first);
    const std::string sender = std::move(early_reach_.front().second);
    early_reach_.pop_front();
    const ReachGrid* grid = job_->reach ? &job_->reach->grid() : nullptr;
    const idl::ValidationResult v =
        idl::ValidateReachLayerMsg(m, job_->content.Context(), {}, grid);
    if (!v) {
      drops_.Drop("reach", sender, v.reason);
      continue;
    }
    idl::ReachLayerStep layer = idl::FromReachLayerMsg(m);
    if (!job_->reach) {
      job_->reach = std::make_unique<ReachableSets>(
          ReachableSets::Empty(job_->content.mode, layer.grid, job_->model->steps()));
    }
    job_->reach->SetLayer(layer.step, std::move(layer.layer));
    job_->have_reach[static_cast<std::size_t>(layer.step)] = true;
  }
}

void WorkerApp::PollModels() {
  msg::ModelMsg taken;
  std::string from;
  while (model_reader_->Take(&taken, &from)) {
    if (early_models_.size() >= kMaxEarly) {
      drops_.Drop("model", from, "too many models before the job");
      continue;
    }
    early_models_.push_back({taken, from});
  }
  if (!job_) return;
  while (!early_models_.empty()) {
    const msg::ModelMsg m = std::move(early_models_.front().first);
    const std::string sender = std::move(early_models_.front().second);
    early_models_.pop_front();
    const int k = m.step();
    const std::uint64_t held =
        k >= 0 && k < job_->model->steps() ? job_->versions[static_cast<std::size_t>(k)] : 0;
    const idl::ValidationResult v = idl::ValidateModelMsg(m, job_->content.Context(), held);
    if (!v) {
      drops_.Drop("model", sender, v.reason);
      continue;
    }
    idl::ApplyModelMsg(m, job_->models.get());
    job_->versions[static_cast<std::size_t>(k)] = m.version();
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

bool WorkerApp::InputsReady(int step) const {
  if (!job_ || !job_->reach) return false;
  const int n = job_->model->steps();
  if (!job_->have_reach[static_cast<std::size_t>(step) + 1]) return false;
  return step + 1 == n || job_->models->Has(step + 1);
}

void WorkerApp::ProcessPending() {
  busy_ = !pending_.empty();
  in_flight_ = static_cast<std::int32_t>(pending_.size());
  std::deque<Pending> waiting;
  while (!pending_.empty()) {
    Pending p = std::move(pending_.front());
    pending_.pop_front();
    const msg::TaskMsg& t = p.task;
    if (!job_) {
      if (Seconds(Clock::now() - p.received) > options_.missing_inputs_timeout_s) {
        drops_.Drop("task", p.sender, "no job announced for task " + std::to_string(t.task_id()));
      } else {
        waiting.push_back(std::move(p));
      }
      continue;
    }
    const idl::ValidationResult v =
        idl::ValidateTaskMsg(t, job_->content.Context(), options_.worker_id);
    if (!v) {
      drops_.Drop("task", p.sender, v.reason);
      continue;
    }
    if (!InputsReady(t.step())) {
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
    const int n = job_->model->steps();
    try {
      ComputeBellmanTargets(*job_->model, *job_->reach, job_->content.mode, t.step(), states,
                            t.step() + 1 < n ? job_->models.get() : nullptr, options_.threads,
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
