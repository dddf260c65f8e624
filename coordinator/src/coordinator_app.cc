#include "powerflex/coordinator/coordinator_app.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <random>
#include <thread>

#include "powerflex/coordinator/dds_transport.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/job_directory.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/console.h"
#include "powerflex/runtime/log.h"
#include "powerflex/runtime/process.h"
#include "powerflex/runtime/signals.h"
#include "powerflex/service/training_loop.h"

namespace powerflex::coordinator {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

CoordinatorApp::CoordinatorApp(const CoordinatorOptions& options)
    : opt_(options),
      log_(runtime::MakeLogger("coordinator", options.job_id, options.log_level)),
      no_output_(runtime::OutputMode::kQuiet, "coordinator"),
      rep_(options.reporter != nullptr ? *options.reporter : no_output_) {
  // Plain progress lines go to the log (time, role and id in each line).
  rep_.set_plain_sink([log = log_](const std::string& line) { log->info("{}", line); });
  if (!idl::IsValidId(opt_.job_id)) {
    throw std::invalid_argument("--job '" + opt_.job_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  model_ = std::make_unique<VehicleModel>(opt_.config, opt_.engine, opt_.cycle);
  const int n = model_->steps();
  // Refused before anything starts when the job exceeds a configured bound.
  if (const idl::ValidationResult v =
          idl::CheckJobWithinLimits(opt_.config, n, opt_.scheduler.task_size, opt_.limits);
      !v) {
    throw std::invalid_argument("job " + opt_.job_id + " refused: " + v.reason);
  }
  if (const std::string why = service::InProcessOnlyOption(opt_.config); !why.empty()) {
    throw std::invalid_argument("job " + opt_.job_id + " refused: " + why);
  }
}

CoordinatorApp::~CoordinatorApp() = default;

void CoordinatorApp::Stop() {
  stop_.store(true);
  std::lock_guard<std::mutex> lock(node_mu_);
  if (node_ != nullptr) node_->Stop();
}

bool CoordinatorApp::Stopping() const { return stop_.load() || runtime::StopRequested(); }

void CoordinatorApp::Health(const char* state, bool ready) {
  if (opt_.health != nullptr) opt_.health->Set(state, ready);
}

void CoordinatorApp::Beat() {
  if (opt_.health != nullptr) opt_.health->Beat();
}

int CoordinatorApp::Run() {
  t0_ = Clock::now();
  const int n = model_->steps();
  log_->info("job {}: {} demand, {} steps of {} s on {}, h = {} samples per step", opt_.job_id,
             ToString(opt_.mode), n, model_->dt_s(), opt_.cycle.name,
             opt_.config.adp.samples_per_step);
  Health("reachable_sets", false);
  const ReachableSets reach =
      ReachableSets::Compute(*model_, opt_.mode, opt_.threads, [&](int k, int total) {
        Beat();
        rep_.Progress(runtime::ProgressEvent{"reachable_sets", total - k, total, ""});
      });
  log_->info("reachable sets R({})..R(0) computed in {:.1f} s", n, Since(t0_));

  dds::NodeOptions node_options = opt_.node;
  // The participant name goes out unencrypted in discovery even with DDS Security: no job id.
  node_options.name = "powerflex-coordinator";
  node_options.log = log_;
  {
    std::lock_guard<std::mutex> lock(node_mu_);
    node_ = std::make_unique<dds::Node>(node_options);
    if (stop_.load()) node_->Stop();
  }
  Announce(reach);
  // The job is out: the coordinator is doing its work from here on.
  Health("training", true);
  const idl::JobContext job{opt_.job_id, n, opt_.mode, io::ConfigDigest(opt_.config)};
  DdsTransport transport(node_.get(), job, opt_.config.adp, log_, opt_.worker_lease_s);
  const int rc = Train(reach, &transport);
  if (rc != 0 || opt_.exit_when_done) return rc;
  Serve(&transport);
  return 0;
}

void CoordinatorApp::Announce(const ReachableSets& reach) {
  const int n = model_->steps();
  auto job_writer = node_->MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto reach_writer =
      node_->MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  progress_writer_ =
      node_->MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  // A new epoch per start (ms since 1970): workers holding this job from an earlier run of a
  // different config replace it, those holding the same content keep what they have.
  const auto epoch = static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(
          std::chrono::system_clock::now().time_since_epoch()).count());
  if (!job_writer->Write(
          idl::ToJobSpec(opt_.job_id, epoch, opt_.config, opt_.cycle, opt_.engine, opt_.mode))) {
    throw std::runtime_error("could not publish the job");
  }
  for (int k = 0; k <= n; ++k) {
    if (!reach_writer->Write(idl::ToReachLayerMsg(opt_.job_id, reach, k))) {
      throw std::runtime_error("could not publish R(" + std::to_string(k) + ")");
    }
  }
  // The writers stay alive with the node: their samples are TRANSIENT_LOCAL.
  job_writer_ = std::move(job_writer);
  reach_writer_ = std::move(reach_writer);
}

void CoordinatorApp::PublishProgress(int step, std::uint64_t done, std::uint64_t total,
                                     int workers, const char* state) {
  const int n = model_->steps();
  msg::JobProgressMsg p;
  p.job_id(opt_.job_id);
  p.step(step);
  p.steps_total(n);
  p.tasks_done(done);
  p.tasks_total(total);
  p.workers(workers);
  p.last_fit_rmse(last_rmse_);
  p.eta_s(runtime::EtaSeconds(Since(t_train_), steps_done_, n - resumed_steps_ - steps_done_));
  p.state(state);
  progress_writer_->Write(p);
}

int CoordinatorApp::Train(const ReachableSets& reach, DdsTransport* transport) {
  const int n = model_->steps();
  service::DistributedTrainingOptions dopt;
  dopt.job_id = opt_.job_id;
  dopt.model_version = opt_.model_version;
  dopt.scheduler = opt_.scheduler;
  dopt.fit_threads = opt_.threads;
  dopt.fits_on_workers = opt_.fits_on_workers;
  {
    // Task ids unique across coordinators and restarts: a random upper half.
    std::random_device rd;
    dopt.scheduler.first_task_id = (static_cast<std::uint64_t>(rd() & 0x7fffffffu) << 32) + 1;
  }
  service::ServiceTransport st{transport, transport, transport, transport};
  const service::SteadyClock clock;
  t_train_ = Clock::now();
  auto last_line = Clock::now() - std::chrono::seconds(10);
  bool waiting_said = false;
  service::DistributedCallbacks cb;
  cb.should_stop = [&] { return Stopping(); };
  service::SchedulerCounters counters;
  cb.on_poll = [&](const service::StepProgress& p) {
    counters = p.counters;
    Health(p.waiting_for_workers ? "waiting_for_workers" : "training", true);
    if (p.waiting_for_workers && !waiting_said) {
      log_->warn("no live worker: waiting for one to join (step {})", p.step);
      waiting_said = true;
    }
    if (!p.waiting_for_workers) waiting_said = false;
    if (Since(last_line) < 1.0) return;  // the progress message: once a second
    last_line = Clock::now();
    PublishProgress(p.step, static_cast<std::uint64_t>(p.tasks_done),
                    static_cast<std::uint64_t>(p.tasks_total), static_cast<int>(p.workers.size()),
                    idl::kJobTraining);
    std::ostringstream os;
    os << p.Describe();
    if (std::isfinite(last_rmse_)) {
      os << ", last fit rmse " << std::setprecision(3) << last_rmse_ << " g";
    }
    rep_.Progress(runtime::ProgressEvent{"training", resumed_steps_ + steps_done_, n, os.str()});
  };
  // Each finished step goes to the job directory as it is done: its checkpoint and a line of
  // fits.csv; R(k) sizes go to reach.csv now.
  const std::string config_digest = io::ConfigDigest(opt_.config);
  const std::string cycle_digest = io::CycleDigest(opt_.cycle);
  io::JobDirectory dir(opt_.job_dir, config_digest, cycle_digest);
  {
    std::vector<ReachReport> sizes;
    for (int k = 0; k <= n; ++k) sizes.push_back(reach.Report(k));
    dir.WriteReach(sizes);
  }
  AdpModelSet staged(opt_.mode, n, opt_.config.adp.clamp_nonnegative,
                     opt_.config.adp.target_log_scale_g);
  // Resume: the finished steps N-1 .. k+1 from their checkpoints; a torn or corrupted one is
  // set aside (never loaded) and its step retrained with everything below it.
  const io::ResumedSteps resumed = dir.LoadCheckpoints(&staged);
  for (const io::RefusedCheckpoint& c : resumed.refused) {
    log_->warn("checkpoint refused, step {} will be retrained: {}", c.step, c.why);
  }
  resumed_steps_ = resumed.steps;
  if (resumed.steps > 0) {
    log_->info("resuming job {}: {} of {} steps finished in {}/steps, training from step {}",
               opt_.job_id, resumed.steps, n, opt_.job_dir, n - 1 - resumed.steps);
  }
  dir.OpenFits(staged);
  cb.on_step = [&](const AdpStepReport& r, int) {
    Beat();
    ++steps_done_;
    last_rmse_ = r.fit.train_rmse;
    dir.AppendFit(r);
  };
  transport->set_on_publish([&](const std::string&, int k, const Mlp& net, const FitSummary& fit) {
    if (k >= n - resumed.steps) return;  // republished from its checkpoint: already on disk
    staged.Set(k, net, fit);
    dir.SaveCheckpoint(staged, k);
  });
  std::vector<AdpStepReport> reports;
  AdpModelSet set;
  try {
    set = service::RunDistributedTraining(*model_, reach, opt_.mode, dopt, st, clock, &reports,
                                          cb, resumed.steps > 0 ? &staged : nullptr);
  } catch (const std::exception& e) {
    PublishProgress(-1, 0, 0, 0, idl::kJobFailed);
    throw;
  }
  transport->set_on_publish({});
  if (!set.Complete()) {
    log_->warn("stopped before the job finished ({} of {} steps trained)", steps_done_, n);
    rep_.Event("error", {{"exit_code", 1}, {"message", "stopped before the job finished"}});
    return 1;
  }
  rep_.Progress(runtime::ProgressEvent{"training", n, n, "done"});
  const double train_s = Since(t_train_);
  PublishProgress(0, 0, 0, static_cast<int>(transport->LiveWorkers().size()), idl::kJobDone);

  // The job directory: the same model set and digest as `powerflex solve --method adp`.
  dir.CloseFits();
  dir.WriteModelSet(set);
  double targets_s = 0.0;
  double fit_s = 0.0;
  for (const AdpStepReport& r : reports) {
    targets_s += r.targets_s;
    fit_s += r.fit_s;
  }
  nlohmann::json s;
  s["job_id"] = opt_.job_id;
  s["mode"] = ToString(opt_.mode);
  s["method"] = "adp";
  s["cycle"] = opt_.cycle.name;
  s["steps"] = n;
  s["dt_s"] = model_->dt_s();
  s["model_digest"] = io::ModelSetDigest(set);
  s["model_version"] = opt_.model_version;
  s["config_digest"] = config_digest;
  s["cycle_digest"] = cycle_digest;
  s["adp_samples_per_step"] = opt_.config.adp.samples_per_step;
  s["value_memory_bytes"] = set.MemoryBytes();
  s["train_wall_s"] = train_s;
  s["targets_wait_s"] = targets_s;   // waiting on the workers (dispatch, compute, transport)
  s["fit_s"] = fit_s;                // the fits: on the workers, or the coordinator's own
  s["fits_on"] = opt_.fits_on_workers ? "workers" : "coordinator";
  s["workers_compute_s"] = transport->workers_compute_s();  // targets, summed over workers and tasks
  s["workers_fit_compute_s"] = transport->workers_fit_compute_s();  // fits, the same
  s["workers_seen"] = transport->LiveWorkers().size();
  s["dropped_messages"] = transport->dropped();
  s["dropped_by_topic"] = transport->drops().by_topic();
  s["scheduler"] = {{"tasks_sent", counters.tasks_sent},
                    {"results_accepted", counters.results_accepted},
                    {"older_attempts_accepted", counters.older_attempts_accepted},
                    {"duplicates", counters.duplicates},
                    {"stale", counters.stale},
                    {"mismatched", counters.mismatched},
                    {"error_results", counters.error_results},
                    {"reassigned_lost", counters.reassigned_lost},
                    {"reassigned_deadline", counters.reassigned_deadline}};
  s["wall_s"] = Since(t0_);
  s["peak_rss_bytes"] = runtime::PeakRssBytes();
  dir.WriteSummary(s);
  log_->info("job {} trained in {:.1f} s ({:.1f} s waiting on targets, {:.1f} s fitting); "
             "model_digest {}; wrote {}", opt_.job_id, train_s, targets_s, fit_s,
             s["model_digest"].get<std::string>(), opt_.job_dir);
  nlohmann::json js = s;
  js["job_dir"] = opt_.job_dir;
  rep_.Summary(js, 0);
  return 0;
}

void CoordinatorApp::Serve(DdsTransport* transport) {
  Health("serving", true);
  log_->info("serving the models until stopped (SIGINT/SIGTERM)");
  while (!Stopping()) {
    Beat();
    node_->Wait(std::chrono::milliseconds(200));
    transport->LiveWorkers();  // keeps the worker table fresh for the log
    transport->DrainResults();
  }
}

}  // namespace powerflex::coordinator
