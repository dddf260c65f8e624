#include "powerflex/coordinator/service_app.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "powerflex/coordinator/dds_transport.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/idl/wire.h"
#include "powerflex/io/atomic_file.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/job_directory.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/runtime/log.h"
#include "powerflex/runtime/process.h"
#include "powerflex/runtime/signals.h"
#include "powerflex/service/job_training.h"
#include "powerflex/service/training_pool.h"

namespace powerflex::coordinator {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The submitted JobSpec as its CDR bytes (the wire format), and back.
std::string EncodeJobSpec(const msg::JobSpec& spec) {
  msg::JobSpecPubSubType type;
  msg::JobSpec copy = spec;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&copy)());
  if (!type.serialize(&copy, &payload)) throw std::runtime_error("could not encode the job");
  return std::string(reinterpret_cast<const char*>(payload.data), payload.length);
}

bool DecodeJobSpec(const std::string& bytes, msg::JobSpec* spec) {
  idl::WireType<msg::JobSpecPubSubType> type;  // a torn or foreign file: false, not a throw
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<std::uint32_t>(bytes.size()));
  std::copy(bytes.begin(), bytes.end(), payload.data);
  payload.length = static_cast<std::uint32_t>(bytes.size());
  return type.deserialize(&payload, spec);
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

idl::Limits WireLimits(const idl::Limits& service) {
  idl::Limits w;
  w.max_states_per_task = std::max(w.max_states_per_task, service.max_states_per_task);
  w.max_samples_per_step = std::max(w.max_samples_per_step, service.max_samples_per_step);
  w.max_hidden_layers = std::max(w.max_hidden_layers, service.max_hidden_layers);
  w.max_layer_width = std::max(w.max_layer_width, service.max_layer_width);
  w.max_params = std::max(w.max_params, service.max_params);
  w.max_cells = std::max(w.max_cells, service.max_cells);
  w.max_steps = std::max(w.max_steps, service.max_steps);
  w.max_map_points = std::max(w.max_map_points, service.max_map_points);
  w.max_config_bytes = std::max(w.max_config_bytes, service.max_config_bytes);
  w.max_threads = std::max(w.max_threads, service.max_threads);
  w.max_tasks_per_step = std::max(w.max_tasks_per_step, service.max_tasks_per_step);
  w.max_ensemble_members = std::max(w.max_ensemble_members, service.max_ensemble_members);
  return w;
}

bool SameJob(const idl::JobContent& a, const idl::JobContent& b) {
  return a.config_digest == b.config_digest && a.cycle_digest == b.cycle_digest &&
         a.mode == b.mode && a.engine.fuel_g_s == b.engine.fuel_g_s &&
         a.engine.speed_rad_s == b.engine.speed_rad_s && a.engine.torque_Nm == b.engine.torque_Nm;
}

std::string RetiredMessage(int retain) {
  return "retired (its models are no longer served: the service serves the " +
         std::to_string(retain) + " jobs that ended last); submit it again to have them served";
}

}  // namespace

// One job of the service.
struct ServiceApp::Job {
  std::string id;
  std::uint64_t order = 0;
  idl::JobContent content;
  msg::JobSpec spec;  // as submitted (epoch replaced at each announcement); empty once retired
  std::set<std::uint64_t> request_ids;  // the requests taken for it (the requests file)
  std::string state = idl::kJobQueued;
  std::string message;
  fs::path dir_path;
  std::unique_ptr<VehicleModel> model;
  std::unique_ptr<ReachableSets> reach;
  std::unique_ptr<io::JobDirectory> dir;
  std::unique_ptr<AdpModelSet> staged;  // for checkpoints
  int resumed = 0;
  std::vector<AdpStepReport> reports;
  double last_rmse = std::numeric_limits<double>::quiet_NaN();
  service::StepProgress last;
  Clock::time_point t_start{};
  Clock::time_point last_published{};
  // Its inputs on the wire while it is served (from Start until retired); its models are on
  // the transport's writer of the job.
  std::unique_ptr<dds::Writer<msg::JobSpec>> job_writer;
  std::unique_ptr<dds::Writer<msg::ReachLayerMsg>> reach_writer;
  bool served = false;
  std::uint64_t ended = 0;  // when it ended, in ServiceApp::next_end_'s order; 0 while not
  bool terminal() const {
    return state == idl::kJobDone || state == idl::kJobFailed || state == idl::kJobCancelled;
  }
};

struct ServiceApp::Pool {
  service::SteadyClock clock;
  std::unique_ptr<service::TrainingPool> pool;
};

ServiceApp::ServiceApp(const ServiceOptions& options)
    : opt_(options),
      log_(runtime::MakeLogger("coordinator", "service", options.log_level)),
      no_output_(runtime::OutputMode::kQuiet, "coordinator"),
      rep_(options.reporter != nullptr ? *options.reporter : no_output_) {
  rep_.set_plain_sink([log = log_](const std::string& line) { log->info("{}", line); });
  if (opt_.state_dir.empty()) throw std::invalid_argument("--state-dir must be given");
  if (opt_.max_running < 1 || opt_.max_running > 1000) {
    throw std::invalid_argument("--max-running " + std::to_string(opt_.max_running) +
                                " outside [1, 1000]");
  }
  if (opt_.max_queued < 0 || opt_.max_queued > 100000) {
    throw std::invalid_argument("--max-queued " + std::to_string(opt_.max_queued) +
                                " outside [0, 100000]");
  }
  if (opt_.retain_finished < 0 || opt_.retain_finished > 100000) {
    throw std::invalid_argument("--retain-finished " + std::to_string(opt_.retain_finished) +
                                " outside [0, 100000]");
  }
  std::string error;
  if (!opt_.limits.IsValid(&error)) throw std::invalid_argument(error);
  if (!opt_.scheduler.IsValid(&error)) throw std::invalid_argument(error);
}

ServiceApp::~ServiceApp() = default;

void ServiceApp::Stop() {
  stop_.store(true);
  std::lock_guard<std::mutex> lock(node_mu_);
  if (node_ != nullptr) node_->Stop();
}

bool ServiceApp::Stopping() const { return stop_.load() || runtime::StopRequested(); }

int ServiceApp::Running() const {
  int n = 0;
  for (const auto& [id, j] : jobs_) {
    if (j->state == idl::kJobStarting || j->state == idl::kJobTraining) ++n;
  }
  return n;
}

int ServiceApp::Queued() const {
  int n = 0;
  for (const auto& [id, j] : jobs_) n += j->state == idl::kJobQueued ? 1 : 0;
  return n;
}

int ServiceApp::Run() {
  if (opt_.health != nullptr) opt_.health->Set("starting", false);
  fs::create_directories(fs::path(opt_.state_dir) / "jobs");
  dds::NodeOptions node_options = opt_.node;
  node_options.name = "powerflex-coordinator";
  node_options.log = log_;
  {
    std::lock_guard<std::mutex> lock(node_mu_);
    node_ = std::make_unique<dds::Node>(node_options);
    if (stop_.load()) node_->Stop();
  }
  progress_writer_ =
      node_->MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  request_reader_ =
      node_->MakeReader<msg::JobRequestMsg, msg::JobRequestMsgPubSubType>(idl::kJobRequestTopic);
  transport_ = std::make_unique<DdsTransport>(node_.get(), log_, opt_.worker_lease_s);
  pool_ = std::make_unique<Pool>();
  pool_->pool = std::make_unique<service::TrainingPool>(
      service::PoolTransport{transport_.get(), transport_.get(), transport_.get()},
      std::chrono::milliseconds(100));
  transport_->set_on_publish(
      [this](const std::string& job_id, int k, const Mlp& net, const FitSummary& fit) {
        auto it = jobs_.find(job_id);
        if (it == jobs_.end() || it->second->dir == nullptr) return;
        Job& job = *it->second;
        if (k >= job.model->steps() - job.resumed) return;  // from its checkpoint: on disk
        job.staged->Set(k, net, fit);
        job.dir->SaveCheckpoint(*job.staged, k);
      });
  Recover();
  log_->info("service up: state in {}, at most {} jobs at once and {} queued, the {} that ended "
             "last served; domain {}, prefix '{}'", opt_.state_dir, opt_.max_running,
             opt_.max_queued, opt_.retain_finished, opt_.node.domain_id, opt_.node.topic_prefix);
  if (opt_.health != nullptr) opt_.health->Set("serving", true);
  while (!Stopping()) {
    if (opt_.health != nullptr) opt_.health->Beat();
    TakeRequests();
    StartQueued();
    for (const service::PoolEvent& e : pool_->pool->Poll()) {
      Job* job = jobs_.at(e.job_id).get();
      if (e.failed) {
        Fail(job, e.failure);
      } else {
        Finish(job);
      }
    }
    for (const auto& [id, j] : jobs_) {
      if (j->state == idl::kJobTraining) Publish(*j, false);
    }
  }
  std::int64_t tasks = 0;
  int served = 0;
  for (const auto& [id, j] : jobs_) {
    tasks += j->last.counters.tasks_sent;
    served += j->served ? 1 : 0;
  }
  log_->info("service stopping: {} jobs known, {} training, {} served; {} tasks sent, {} messages "
             "dropped ({}), cpu {:.3f} s, peak rss {} bytes", jobs_.size(), Running(), served,
             tasks, transport_->dropped(), transport_->drops().Describe(), runtime::CpuSeconds(),
             runtime::PeakRssBytes());
  return 0;
}

void ServiceApp::Recover() {
  // Every job of the state directory, in submission order (the order file's number).
  std::vector<std::pair<std::uint64_t, fs::path>> found;
  for (const fs::directory_entry& e : fs::directory_iterator(fs::path(opt_.state_dir) / "jobs")) {
    const fs::path request = e.path() / "request.cdr";
    if (!e.is_directory() || !fs::exists(request)) continue;
    std::uint64_t order = 0;
    std::ifstream(e.path() / "order") >> order;
    found.emplace_back(order, e.path());
  }
  std::sort(found.begin(), found.end());
  // The finished jobs submitted last are served again; older ones are retired at once.
  int finished_left = 0;
  for (const auto& [order, path] : found) {
    finished_left += fs::exists(path / "summary.json") && !fs::exists(path / "cancelled") ? 1 : 0;
  }
  for (const auto& [order, path] : found) {
    msg::JobSpec spec;
    idl::JobContent content;
    idl::ValidationResult v;
    if (!DecodeJobSpec(ReadAll(path / "request.cdr"), &spec)) {
      v = idl::ValidationResult::Fail("request.cdr is not a JobSpec");
    } else {
      v = idl::ValidateJobSpec(spec, path.filename().string(), 0, opt_.limits, &content);
    }
    if (!v) {
      log_->error("{}: not taken up again: {}", path.string(), v.reason);
      continue;
    }
    auto job = std::make_unique<Job>();
    job->id = content.job_id;
    job->order = order;
    job->spec = spec;
    job->content = std::move(content);
    job->dir_path = path;
    {
      std::ifstream ids(path / "requests");
      for (std::uint64_t id = 0; ids >> id;) job->request_ids.insert(id);
    }
    next_order_ = std::max(next_order_, order + 1);
    const bool finished = fs::exists(path / "summary.json");
    if (fs::exists(path / "cancelled")) {
      job->state = idl::kJobCancelled;
      job->ended = next_end_++;
    } else if (finished && finished_left-- > opt_.retain_finished) {
      job->state = idl::kJobDone;
      job->ended = next_end_++;
      job->spec = msg::JobSpec();
      job->message = RetiredMessage(opt_.retain_finished);
      log_->info("job {} not served again: {} finished jobs were submitted after it "
                 "(--retain-finished {})", job->id, finished_left, opt_.retain_finished);
    } else {
      log_->info("job {} taken up again from {}", job->id, path.string());
    }
    Publish(*job, true);
    jobs_.emplace(job->id, std::move(job));
  }
}

void ServiceApp::TakeRequests() {
  msg::JobRequestMsg m;
  std::string sender;
  while (request_reader_->Take(&m, &sender)) {
    idl::JobRequest request;
    // What any receiver takes (the wire's bounds, or the service's when larger); the
    // service's own bounds on a job are checked on submit, naming the bound.
    const idl::ValidationResult v = idl::ValidateJobRequestMsg(m, WireLimits(opt_.limits), &request);
    if (!v) {
      transport_->Drop("job_request", sender, v.reason);
      const std::string id = m.job_id().to_string();
      if (idl::IsValidId(id) && jobs_.count(id) == 0) PublishRefusal(id, 0, v.reason);
      continue;
    }
    if (request.action == idl::kRequestCancel) {
      Cancel(request.job_id, sender);
    } else {
      Submit(request, m.job(), sender);
    }
  }
}

void ServiceApp::Submit(const idl::JobRequest& request, const msg::JobSpec& spec,
                        const std::string& sender) {
  const std::string& id = request.job_id;
  const int steps = request.job.steps;
  auto it = jobs_.find(id);
  if (it != jobs_.end()) {
    Job& known = *it->second;
    if (SameJob(known.content, request.job)) {
      // A re-delivery (the topic is durable: the same request id) or a second submit of a job
      // being served: nothing to do. A new submit of a retired job serves it again, from its
      // checkpoints (its models the same bits).
      if (known.served || known.state != idl::kJobDone ||
          known.request_ids.count(request.request_id) != 0) {
        return;
      }
      AddRequestId(&known, request.request_id);
      known.state = idl::kJobQueued;
      known.message.clear();
      known.ended = 0;
      log_->info("job {} queued to be served again (from {})", id,
                 request.requester.empty() ? sender : request.requester);
      Publish(known, true);
      return;
    }
    // The refusal goes out on the job's key, then the job's own state again (job_progress keeps
    // one sample per job): a submitter that still sees only the job's state follows a job
    // whose models its own JobSpec refuses (their config digest differs), so it never reports
    // them as its own.
    PublishRefusal(id, steps, "job " + id + " exists with another config, cycle or mode (state " +
                                  it->second->state + "); submit under a new id");
    Publish(*it->second, true);
    log_->warn("refused job {} from {}: it exists with other content", id, sender);
    return;
  }
  std::string why;
  if (Running() + Queued() >= opt_.max_running + opt_.max_queued) {
    why = "service full: " + std::to_string(Running()) + " jobs running (--max-running " +
          std::to_string(opt_.max_running) + ") and " + std::to_string(Queued()) +
          " queued (--max-queued " + std::to_string(opt_.max_queued) + ")";
  } else if (const idl::ValidationResult v = idl::CheckJobWithinLimits(
                 request.job.config, steps, opt_.scheduler.task_size, opt_.limits);
             !v) {
    why = v.reason;
  } else if (const std::string only = service::InProcessOnlyOption(request.job.config);
             !only.empty()) {
    why = only;
  } else {
    try {
      VehicleModel check(request.job.config, request.job.engine, request.job.cycle);
    } catch (const std::exception& e) {
      why = e.what();
    }
  }
  if (!why.empty()) {
    log_->warn("refused job {} from {}: {}", id, request.requester.empty() ? sender : request.requester,
               why);
    PublishRefusal(id, steps, why);
    return;
  }
  auto job = std::make_unique<Job>();
  job->id = id;
  job->order = next_order_++;
  job->spec = spec;
  job->content = request.job;
  job->dir_path = fs::path(opt_.state_dir) / "jobs" / id;
  fs::create_directories(job->dir_path);
  io::WriteFileAtomically((job->dir_path / "order").string(), std::to_string(job->order) + "\n",
                          io::Durability::kDurable);
  AddRequestId(job.get(), request.request_id);
  // The request last: a directory with request.cdr is a job to take up after a restart.
  io::WriteFileAtomically((job->dir_path / "request.cdr").string(), EncodeJobSpec(spec),
                          io::Durability::kDurable);
  log_->info("job {} queued ({} demand, {} steps on {}; from {})", id,
             ToString(job->content.mode), steps, job->content.cycle.name,
             request.requester.empty() ? sender : request.requester);
  Publish(*job, true);
  jobs_.emplace(id, std::move(job));
}

void ServiceApp::Cancel(const std::string& job_id, const std::string& sender) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end() || it->second->terminal()) return;
  Job& job = *it->second;
  if (pool_->pool->Remove(job_id) != nullptr) transport_->RemoveJob(job_id);
  if (job.dir != nullptr) job.dir->CloseFits();
  job.state = idl::kJobCancelled;
  io::WriteFileAtomically((job.dir_path / "cancelled").string(), sender + "\n",
                          io::Durability::kDurable);
  log_->info("job {} cancelled (by {})", job_id, sender);
  Ended(&job);
}

void ServiceApp::StartQueued() {
  while (Running() < opt_.max_running && !Stopping()) {
    Job* next = nullptr;
    for (const auto& [id, j] : jobs_) {
      if (j->state == idl::kJobQueued && (next == nullptr || j->order < next->order)) {
        next = j.get();
      }
    }
    if (next == nullptr) return;
    try {
      Start(next);
    } catch (const std::exception& e) {
      Fail(next, e.what());
    }
  }
}

void ServiceApp::Start(Job* job) {
  job->state = idl::kJobStarting;
  job->t_start = Clock::now();
  Publish(*job, true);
  const idl::JobContent& c = job->content;
  if (job->spec.job_id().to_string().empty() &&
      !DecodeJobSpec(ReadAll(job->dir_path / "request.cdr"), &job->spec)) {
    throw std::runtime_error((job->dir_path / "request.cdr").string() +
                             " is not a JobSpec any more");
  }
  job->model = std::make_unique<VehicleModel>(c.config, c.engine, c.cycle);
  const int n = job->model->steps();
  job->reach = std::make_unique<ReachableSets>(
      ReachableSets::Compute(*job->model, c.mode, opt_.threads, [&](int, int) {
        if (opt_.health != nullptr) opt_.health->Beat();
      }));
  job->dir = std::make_unique<io::JobDirectory>(job->dir_path.string(), c.config_digest,
                                                c.cycle_digest);
  {
    std::vector<ReachReport> sizes;
    for (int k = 0; k <= n; ++k) sizes.push_back(job->reach->Report(k));
    job->dir->WriteReach(sizes);
  }
  job->staged = std::make_unique<AdpModelSet>(c.mode, n, c.config.adp.clamp_nonnegative,
                                              c.config.adp.target_log_scale_g);
  const io::ResumedSteps resumed = job->dir->LoadCheckpoints(job->staged.get());
  for (const io::RefusedCheckpoint& r : resumed.refused) {
    log_->warn("job {}: checkpoint refused, step {} will be retrained: {}", job->id, r.step, r.why);
  }
  job->resumed = resumed.steps;
  // The job and its sets out (TRANSIENT_LOCAL: late joiners get them); a new epoch per start.
  msg::JobSpec spec = job->spec;
  spec.epoch(static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                            std::chrono::system_clock::now().time_since_epoch())
                                            .count()));
  if (job->job_writer == nullptr) {
    // Every step from its checkpoints (a finished job served again, after a restart or a new
    // submit): no worker needs it, so its writers are in the served partition from the start
    // and no worker ever receives it. Before, each restart of the service made every worker
    // take up and drop every job it served again (the chaos soak, issue 16).
    if (resumed.steps == n) {
      if (node_->MoveGroup(job->id, idl::kServedPartition)) {
        log_->info("job {}: every step from its checkpoints: its writers are made in partition "
                   "'{}', for controllers and clients only", job->id, idl::kServedPartition);
      } else {
        log_->error("job {}: could not make its writers in partition '{}': workers receive it",
                    job->id, idl::kServedPartition);
      }
    }
    // In the job's writer group (with its model writer, DdsTransport::AddJob): they move to
    // the served partition together when it ends (Ended).
    job->job_writer =
        node_->MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic, {}, job->id);
    job->reach_writer = node_->MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(
        idl::kReachTopic, {}, job->id);
  }
  job->served = true;
  if (!job->job_writer->Write(spec)) throw std::runtime_error("could not publish the job");
  for (int k = 0; k <= n; ++k) {
    if (!job->reach_writer->Write(idl::ToReachLayerMsg(job->id, *job->reach, k))) {
      throw std::runtime_error("could not publish R(" + std::to_string(k) + ")");
    }
  }
  job->dir->OpenFits(*job->staged);
  service::DistributedTrainingOptions dopt;
  dopt.job_id = job->id;
  dopt.scheduler = opt_.scheduler;
  {
    std::random_device rd;
    dopt.scheduler.first_task_id = (static_cast<std::uint64_t>(rd() & 0x7fffffffu) << 32) + 1;
  }
  transport_->AddJob(c.Context(), c.config.adp);
  auto on_step = [job](const AdpStepReport& r, int) {
    job->last_rmse = r.fit.train_rmse;
    job->dir->AppendFit(r);
  };
  auto training = std::make_unique<service::JobTraining>(
      *job->model, *job->reach, c.mode, dopt, transport_.get(), pool_->clock, &job->reports,
      on_step, resumed.steps > 0 ? job->staged.get() : nullptr);
  log_->info("job {} started: {} demand, {} steps on {}{}", job->id, ToString(c.mode), n,
             c.cycle.name,
             resumed.steps > 0 ? ", " + std::to_string(resumed.steps) + " steps from checkpoints"
                               : std::string());
  pool_->pool->Add(std::move(training),
                   [job](const service::StepProgress& p) { job->last = p; });
  job->state = idl::kJobTraining;
  Publish(*job, true);
}

void ServiceApp::Finish(Job* job) {
  const service::JobTraining* training = pool_->pool->Find(job->id);
  const AdpModelSet set = training->set();
  const service::SchedulerCounters counters = training->scheduler().Progress().counters;
  pool_->pool->Remove(job->id);
  transport_->RemoveJob(job->id);
  job->dir->CloseFits();
  const fs::path summary = job->dir_path / "summary.json";
  if (!fs::exists(summary)) {
    job->dir->WriteModelSet(set);
    double targets_s = 0.0;
    double fit_s = 0.0;
    for (const AdpStepReport& r : job->reports) {
      targets_s += r.targets_s;
      fit_s += r.fit_s;
    }
    const service::SchedulerCounters& c = counters;
    nlohmann::json s;
    s["job_id"] = job->id;
    s["mode"] = ToString(job->content.mode);
    s["method"] = "adp";
    s["cycle"] = job->content.cycle.name;
    s["steps"] = job->model->steps();
    s["dt_s"] = job->model->dt_s();
    s["model_digest"] = io::ModelSetDigest(set);
    s["model_version"] = 1;
    s["config_digest"] = job->content.config_digest;
    s["cycle_digest"] = job->content.cycle_digest;
    s["adp_samples_per_step"] = job->content.config.adp.samples_per_step;
    s["value_memory_bytes"] = set.MemoryBytes();
    s["train_wall_s"] = Since(job->t_start);
    s["targets_wait_s"] = targets_s;
    s["fit_s"] = fit_s;
    s["fits_on"] = "workers";
    s["resumed_steps"] = job->resumed;
    s["scheduler"] = {{"tasks_sent", c.tasks_sent},
                      {"results_accepted", c.results_accepted},
                      {"duplicates", c.duplicates},
                      {"stale", c.stale},
                      {"mismatched", c.mismatched},
                      {"error_results", c.error_results},
                      {"reassigned_lost", c.reassigned_lost},
                      {"reassigned_deadline", c.reassigned_deadline}};
    job->dir->WriteSummary(s);
    log_->info("job {} trained in {:.1f} s; model_digest {}; wrote {}", job->id,
               Since(job->t_start), s["model_digest"].get<std::string>(), job->dir_path.string());
  } else {
    log_->info("job {} served again from its checkpoints (it had finished before)", job->id);
  }
  job->state = idl::kJobDone;
  Ended(job);
}

void ServiceApp::Fail(Job* job, const std::string& why) {
  pool_->pool->Remove(job->id);
  transport_->RemoveJob(job->id);
  if (job->dir != nullptr) job->dir->CloseFits();
  job->state = idl::kJobFailed;
  job->message = why;
  log_->error("job {} failed: {}", job->id, why);
  Ended(job);
}

void ServiceApp::Ended(Job* job) {
  // Its writers leave the default partition for the served one: the controllers and clients
  // keep them (they read both), the workers unmatch them, and a worker that joins from now on
  // never receives the job's inputs (idl::kServedPartition).
  if (job->served && !node_->MoveGroup(job->id, idl::kServedPartition)) {
    log_->error("job {}: could not move its writers to partition '{}'; workers that join "
                "still receive it", job->id, idl::kServedPartition);
  }
  job->ended = next_end_++;
  Publish(*job, true);
  Retain();
}

void ServiceApp::Retain() {
  std::vector<Job*> ended;
  for (const auto& [id, j] : jobs_) {
    if (j->served && j->terminal()) ended.push_back(j.get());
  }
  if (ended.size() <= static_cast<std::size_t>(opt_.retain_finished)) return;
  std::sort(ended.begin(), ended.end(),
            [](const Job* a, const Job* b) { return a->ended > b->ended; });
  for (std::size_t i = static_cast<std::size_t>(opt_.retain_finished); i < ended.size(); ++i) {
    Retire(ended[i]);
  }
}

void ServiceApp::Retire(Job* job) {
  // Its writers go: every reader unmatches them, and nothing keeps the job's samples for late
  // joiners any more (a worker dropped the job when it ended: service::JobCache).
  bool deleted = node_->DeleteWriter(std::move(job->job_writer));
  deleted = node_->DeleteWriter(std::move(job->reach_writer)) && deleted;
  if (!deleted) log_->error("job {}: could not delete its writers", job->id);
  transport_->RetireJob(job->id);
  job->served = false;
  // What it held in memory, too; its content stays (a new submit is compared with it) and its
  // JobSpec is read again from request.cdr if it is served again.
  job->model.reset();
  job->reach.reset();
  job->staged.reset();
  job->dir.reset();
  job->reports = {};
  job->spec = msg::JobSpec();
  if (job->state == idl::kJobDone) {
    job->message = RetiredMessage(opt_.retain_finished);
    Publish(*job, true);
  }
  log_->info("job {} retired: its inputs and models are no longer served (--retain-finished {})",
             job->id, opt_.retain_finished);
}

void ServiceApp::AddRequestId(Job* job, std::uint64_t request_id) {
  job->request_ids.insert(request_id);
  std::string text;
  for (std::uint64_t id : job->request_ids) text += std::to_string(id) + "\n";
  io::WriteFileAtomically((job->dir_path / "requests").string(), text, io::Durability::kDurable);
}

void ServiceApp::Publish(Job& job, bool force) {
  if (!force && Since(job.last_published) < 1.0) return;
  job.last_published = Clock::now();
  const int n = job.content.steps;
  msg::JobProgressMsg p;
  p.job_id(job.id);
  p.steps_total(n);
  const service::JobTraining* training =
      job.state == idl::kJobTraining ? pool_->pool->Find(job.id) : nullptr;
  const int done = job.state == idl::kJobDone ? n : training != nullptr ? training->steps_trained() : 0;
  p.step(std::clamp(n - done, 0, n));
  if (training != nullptr) {
    p.tasks_done(static_cast<std::uint64_t>(job.last.tasks_done));
    p.tasks_total(static_cast<std::uint64_t>(std::max(job.last.tasks_done, job.last.tasks_total)));
    p.workers(static_cast<std::int32_t>(job.last.workers.size()));
    p.eta_s(runtime::EtaSeconds(Since(job.t_start), done - job.resumed, n - done));
  } else {
    p.eta_s(std::numeric_limits<double>::quiet_NaN());
  }
  p.last_fit_rmse(job.last_rmse);
  p.state(job.state);
  p.message(job.message.substr(0, 256));
  progress_writer_->Write(p);
}

void ServiceApp::PublishRefusal(const std::string& job_id, int steps, const std::string& why) {
  msg::JobProgressMsg p;
  p.job_id(job_id);
  p.steps_total(std::clamp(steps, 0, static_cast<int>(opt_.limits.max_steps)));
  p.step(p.steps_total());
  p.last_fit_rmse(std::numeric_limits<double>::quiet_NaN());
  p.eta_s(std::numeric_limits<double>::quiet_NaN());
  p.state(idl::kJobRefused);
  p.message(why.substr(0, 256));
  progress_writer_->Write(p);
}

}  // namespace powerflex::coordinator
