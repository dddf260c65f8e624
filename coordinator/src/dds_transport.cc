#include "powerflex/coordinator/dds_transport.h"

#include <iterator>

namespace powerflex::coordinator {
namespace {

template <std::size_t N>
std::string Str(const eprosima::fastrtps::fixed_string<N>& s) {
  return std::string(s.c_str());
}

}  // namespace

DdsTransport::DdsTransport(dds::Node* node, const idl::JobContext& job, const AdpOptions& adp,
                           std::shared_ptr<spdlog::logger> log, double lease_s)
    : DdsTransport(node, std::move(log), lease_s) {
  AddJob(job, adp);
}

void DdsTransport::AddJob(const idl::JobContext& job, const AdpOptions& adp) {
  jobs_.insert_or_assign(
      job.job_id,
      Job{job, AdpModelSet(job.mode, job.steps, adp.clamp_nonnegative, adp.target_log_scale_g)});
  std::unique_ptr<dds::Writer<msg::ModelMsg>>& w = model_writers_[job.job_id];
  // In the job's writer group (ServiceApp moves it to the served partition when it ends).
  if (w == nullptr) {
    w = node_->MakeWriter<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic, {}, job.job_id);
  }
}

void DdsTransport::RetireJob(const std::string& job_id) {
  RemoveJob(job_id);
  auto it = model_writers_.find(job_id);
  if (it == model_writers_.end()) return;
  if (!node_->DeleteWriter(std::move(it->second))) {
    log_->error("could not delete the model writer of job {}", job_id);
  }
  model_writers_.erase(it);
}

void DdsTransport::RemoveJob(const std::string& job_id) {
  jobs_.erase(job_id);
  for (auto it = issued_.begin(); it != issued_.end();) {
    it = it->first.first == job_id ? issued_.erase(it) : std::next(it);
  }
}

DdsTransport::DdsTransport(dds::Node* node, std::shared_ptr<spdlog::logger> log, double lease_s)
    : node_(node), log_(std::move(log)), lease_s_(lease_s), drops_(log_) {
  task_writer_ = node_->MakeWriter<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic);
  result_reader_ = node_->MakeReader<msg::ResultMsg, msg::ResultMsgPubSubType>(idl::kResultTopic);
  status_reader_ = node_->MakeReader<msg::WorkerStatusMsg, msg::WorkerStatusMsgPubSubType>(
      idl::kWorkerStatusTopic);
}

void DdsTransport::Send(const service::TaskAssignment& t) {
  const auto attempt = static_cast<std::uint32_t>(t.attempt);
  msg::TaskMsg m =
      t.kind == service::TaskKind::kFit
          ? idl::ToFitTaskMsg(t.job_id, t.step, t.task_id, attempt, t.worker_id, t.member,
                              t.states, t.targets, t.status)
          : idl::ToTaskMsg(t.job_id, t.step, t.task_id, attempt, t.worker_id, t.first_sample,
                           t.states);
  if (!task_writer_->Write(m)) log_->error("could not write task {}", t.task_id);
  // What a result is checked against: the header and count, not the bulk.
  m.states().clear();
  m.targets().clear();
  m.sample_status().clear();
  issued_[{t.job_id, t.task_id}] = std::move(m);
}

std::vector<service::TaskOutcome> DdsTransport::Wait(service::Duration timeout) {
  node_->Wait(std::chrono::duration_cast<std::chrono::milliseconds>(timeout));
  PollStatus();
  std::vector<service::TaskOutcome> out;
  msg::ResultMsg m;
  std::string sender;
  while (result_reader_->Take(&m, &sender)) {
    const std::string job_id = Str(m.job_id());
    auto job = jobs_.find(job_id);
    if (job == jobs_.end()) {
      drops_.Drop("result", sender,
                  "ResultMsg.job_id: '" + job_id.substr(0, 64) + "' is no job being trained here");
      continue;
    }
    auto it = issued_.find({job_id, m.task_id()});
    if (it == issued_.end()) {
      drops_.Drop("result", sender, "task " + std::to_string(m.task_id()) + " was never issued");
      continue;
    }
    const idl::ValidationResult v = idl::ValidateResultMsg(m, job->second.context, it->second);
    if (!v) {
      drops_.Drop("result", sender, v.reason);
      continue;
    }
    service::TaskOutcome o;
    o.job_id = Str(m.job_id());
    o.step = m.step();
    o.task_id = m.task_id();
    o.attempt = static_cast<int>(m.attempt());
    o.worker_id = Str(m.worker_id());
    o.first_sample = static_cast<int>(m.first_sample());
    o.compute_s = m.compute_s();
    (m.kind() == idl::kTaskFit ? fit_compute_s_ : compute_s_) += m.compute_s();
    o.status_code = m.status();
    o.kind = m.kind() == idl::kTaskFit ? service::TaskKind::kFit : service::TaskKind::kTargets;
    o.member = m.member();
    if (m.status() == idl::kResultOk && o.kind == service::TaskKind::kFit) {
      idl::FitResult r = idl::FromFitResultMsg(m);
      o.params = std::move(r.params);
      o.fit = r.fit;
    } else if (m.status() == idl::kResultOk) {
      idl::TaskResult r = idl::FromResultMsg(m);
      o.targets = std::move(r.targets);
      o.argmin = std::move(r.argmin);
      o.status = std::move(r.sample_status);
    } else {
      o.error = m.error_message();
    }
    out.push_back(std::move(o));
  }
  return out;
}

void DdsTransport::DrainResults() {
  msg::ResultMsg m;
  while (result_reader_->Take(&m)) {
  }
}

void DdsTransport::PollStatus() {
  msg::WorkerStatusMsg s;
  std::string sender;
  const auto now = std::chrono::steady_clock::now();
  while (status_reader_->Take(&s, &sender)) {
    const idl::ValidationResult v = idl::ValidateWorkerStatusMsg(s);
    if (!v) {
      drops_.Drop("worker_status", sender, v.reason);
      continue;
    }
    const std::string id = Str(s.worker_id());
    service::WorkerInfo& w = workers_[id];
    if (w.id.empty()) log_->info("worker {} joined ({} thread(s))", id, s.threads());
    w.id = id;
    w.threads = s.threads();
    w.in_flight = s.in_flight();
    w.state = Str(s.state());
    w.last_seen = now;
  }
  for (auto it = workers_.begin(); it != workers_.end();) {
    const double age = std::chrono::duration<double>(now - it->second.last_seen).count();
    if (age > lease_s_ || it->second.state == idl::kWorkerStopping) {
      log_->warn("worker {} lost ({})", it->first,
                 age > lease_s_ ? "no heartbeat for " + std::to_string(age) + " s" : "stopping");
      lost_.push_back(it->first);
      confirmed_.erase(it->first);
      it = workers_.erase(it);
    } else {
      ++it;
    }
  }
}

std::vector<service::WorkerInfo> DdsTransport::LiveWorkers() {
  PollStatus();
  // Tasks are VOLATILE: a task written before the worker's filtered reader has matched our
  // writer would be lost. A worker seen through its heartbeat becomes assignable only once
  // our task writer has matched as many readers as there are known workers (each worker has
  // one), and stays assignable after that.
  const int matched = task_writer_->Matched();
  if (matched >= static_cast<int>(workers_.size())) {
    for (const auto& [id, w] : workers_) confirmed_.insert(id);
  }
  std::vector<service::WorkerInfo> live;
  for (const auto& [id, w] : workers_) {
    if (confirmed_.count(id) != 0) live.push_back(w);
  }
  return live;
}

std::vector<std::string> DdsTransport::TakeLostWorkers() {
  PollStatus();
  std::vector<std::string> lost;
  lost.swap(lost_);
  return lost;
}

void DdsTransport::Publish(const std::string& job_id, int step, std::uint64_t version,
                           const Mlp& net, const FitSummary& fit) {
  Job& job = jobs_.at(job_id);  // only jobs added publish
  job.staging.Set(step, net, fit);
  if (on_publish_) on_publish_(job_id, step, net, fit);
  if (!model_writers_.at(job_id)->Write(
          idl::ToModelMsg(job_id, job.staging, step, version, job.context.config_digest))) {
    log_->error("could not write model {} of job {}", step, job_id);
  }
}

}  // namespace powerflex::coordinator
