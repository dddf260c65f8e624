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
  service::JobCacheOptions cache;
  cache.only_job = options_.job_id;  // empty: any job
  cache.max_jobs = options_.cache_max_jobs;
  cache.max_bytes = options_.cache_max_bytes;
  cache_ = std::make_unique<service::JobCache>(cache, &drops_, log_);
  service::TaskProcessorOptions tasks;
  tasks.worker_id = options_.worker_id;
  tasks.threads = options_.threads;
  tasks.missing_inputs_timeout_s = options_.missing_inputs_timeout_s;
  processor_ = std::make_unique<service::TaskProcessor>(tasks, &clock_, &drops_, log_);
  options_.node.name = "worker-" + options_.worker_id;
  options_.node.log = log_;
  node_ = std::make_unique<dds::Node>(options_.node);
  // Every reader takes its samples as they arrive (dds::Delivery::kOnArrival): under a flood
  // of large samples, a reader that waits for the next poll keeps one PREALLOCATED slot
  // resident per sample held (issue 16, docs/fastdds.md "Memory").
  constexpr dds::Delivery kOnArrival = dds::Delivery::kOnArrival;
  inputs_ = dds::MakeJobInputReaders(*node_);
  // A job's end (its progress) frees its inputs here (service::JobCache). Permissions made
  // before issue 16's worker grant (deploy/security/make-pki.sh) refuse this reader: the worker
  // then goes on, and frees a job's inputs only once its writers are gone.
  try {
    progress_reader_ = node_->MakeReader<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(
        idl::kJobProgressTopic, "", kOnArrival);
  } catch (const std::runtime_error& e) {
    log_->warn("{}: a job's inputs are kept until its writers are gone (with DDS Security, "
               "make the permissions again with deploy/security/make-pki.sh)", e.what());
  }
  // No content filter: Fast DDS 2.9.1 evaluates the SQL filter on its receive thread by
  // decoding each sample into dynamic types, which under the hostile peer's flood of 128 KiB
  // tasks cost this worker several MB and enough time to lose datagrams (measured,
  // docs/fastdds.md "Memory"). The writer does not filter either (dds::Node::MakeWriter), so
  // the same tasks arrive; TaskProcessor::Take ignores those addressed to other workers.
  task_reader_ = node_->MakeReader<msg::TaskMsg, msg::TaskMsgPubSubType>(idl::kTaskTopic, "",
                                                                         kOnArrival);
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
    ProcessTasks();
    ReportStatus(false);
  }
  {
    std::lock_guard<std::mutex> lock(heartbeat_mutex_);
    heartbeat_stop_ = true;
  }
  heartbeat_cv_.notify_all();
  heartbeat.join();
  PublishStatus(idl::kWorkerStopping);
  // The last status event, whatever the second-long spacing of the others held back: a job of
  // a few tens of milliseconds between two of them was otherwise never reported (cli_output).
  ReportStatus(true);
  log_->info("stopping: {} tasks done ({} fits), {} messages dropped ({}); jobs held {}, "
             "retired {}, evicted {}", tasks_done_.load(), processor_->fits_done(), drops_.total(),
             drops_.Describe(), cache_->jobs(), cache_->retirements(), cache_->evictions());
  if (options_.reporter != nullptr) {
    options_.reporter->Summary({{"id", options_.worker_id},
                                {"tasks_done", tasks_done_.load()},
                                {"fits_done", processor_->fits_done()},
                                {"dropped_messages", drops_.total()},
                                {"jobs_held", cache_->jobs()},
                                {"jobs_retired", cache_->retirements()},
                                {"jobs_evicted", cache_->evictions()},
                                {"dropped_by_topic", drops_.by_topic()}},
                               0);
  }
}

void WorkerApp::PollInputs() {
  const std::vector<std::string> announced =
      cache_->Poll({inputs_.job.get(), inputs_.reach.get(), inputs_.model.get(),
                    progress_reader_.get()});
  if (!announced.empty()) {
    std::lock_guard<std::mutex> lock(status_mutex_);
    if (status_job_id_.empty()) status_job_id_ = announced.back();
  }
}

void WorkerApp::ProcessTasks() {
  processor_->Take(*task_reader_);
  busy_ = processor_->held() > 0;
  in_flight_ = static_cast<std::int32_t>(processor_->held());
  // Jobs with tasks held are never evicted from the cache.
  cache_->SetBusy(processor_->held_jobs());
  processor_->Process(
      [this](const std::string& job_id) { return cache_->Find(job_id); }, *result_writer_,
      [this](const std::string& job_id, std::size_t held) {
        tasks_done_ = processor_->done();
        last_task_at_ = Clock::now();
        in_flight_ = static_cast<std::int32_t>(held);
        cache_->Touch(job_id);
        {
          std::lock_guard<std::mutex> lock(status_mutex_);
          status_job_id_ = job_id;  // the job last worked on
        }
        // The inputs between two tasks too, not only between two rounds of them: what the
        // readers hold waits at most one task (issue 16, docs/fastdds.md "Memory"). Safe here:
        // Process looks each task's job up again, and a job with tasks held is never evicted.
        PollInputs();
      });
  busy_ = processor_->held() > 0;
  in_flight_ = static_cast<std::int32_t>(processor_->held());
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
