#include "powerflex/coordinator/coordinator_app.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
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
#include "powerflex/io/atomic_file.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/errors.h"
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

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  f << text;
  if (!f) throw std::runtime_error(path + ": write failed");
}

std::string CheckpointPath(const std::string& job_dir, int k) {
  return job_dir + "/steps/phi_" + std::to_string(k) + ".json";
}

}  // namespace

int LoadCheckpoints(const std::string& job_dir, const std::string& config_digest,
                    const std::string& cycle_digest, AdpModelSet* set, spdlog::logger& log) {
  namespace fs = std::filesystem;
  const int n = set->steps();
  int k = n - 1;
  for (; k >= 0; --k) {
    const std::string path = CheckpointPath(job_dir, k);
    if (!fs::exists(path)) break;
    try {
      io::LoadModelStepJson(path, config_digest, cycle_digest, k, set);
    } catch (const io::LoadError& e) {
      log.warn("checkpoint refused, step {} will be retrained: {}", k, e.what());
      std::error_code ec;
      fs::rename(path, path + ".corrupt", ec);
      break;
    }
  }
  // Checkpoints below the first gap were made from a phi_{k+1} that is no longer on disk:
  // they are retrained (and come out the same, the training being deterministic).
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(job_dir + "/steps", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".tmp") == 0) {
      fs::remove(entry.path(), ec);  // a write that a crash interrupted
    }
  }
  for (int j = k - 1; j >= 0; --j) {
    if (fs::exists(CheckpointPath(job_dir, j))) fs::remove(CheckpointPath(job_dir, j), ec);
  }
  return n - 1 - k;
}

std::ofstream OpenFitsCsv(const std::string& path, const AdpModelSet& resumed) {
  // Keep the rows of the resumed steps (whole lines only: a crash may have torn the last).
  std::vector<std::string> keep;
  {
    std::ifstream in(path);
    std::string line;
    bool header = true;
    while (in && std::getline(in, line)) {
      if (header) {
        header = false;
        continue;
      }
      if (in.eof()) break;  // no newline: torn
      const std::size_t comma = line.find(',');
      if (comma == std::string::npos) continue;
      try {
        const int k = std::stoi(line.substr(0, comma));
        if (k >= 0 && k < resumed.steps() && resumed.Has(k)) keep.push_back(line);
      } catch (const std::exception&) {
      }
    }
  }
  std::ofstream out(path, std::ios::trunc);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << io::FitsCsvHeader();
  for (const std::string& l : keep) out << l << '\n';
  out << std::flush;
  return out;
}

int RunCoordinator(const CoordinatorOptions& opt) {
  auto log = runtime::MakeLogger("coordinator", opt.job_id, opt.log_level);
  runtime::Reporter no_output(runtime::OutputMode::kQuiet, "coordinator");
  runtime::Reporter& rep = opt.reporter != nullptr ? *opt.reporter : no_output;
  // Plain progress lines go to the log (time, role and id in each line).
  rep.set_plain_sink([log](const std::string& line) { log->info("{}", line); });
  auto health = [&](const char* state, bool ready) {
    if (opt.health != nullptr) opt.health->Set(state, ready);
  };
  auto beat = [&] {
    if (opt.health != nullptr) opt.health->Beat();
  };
  if (!idl::IsValidId(opt.job_id)) {
    throw std::invalid_argument("--job '" + opt.job_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  const auto t0 = Clock::now();
  const VehicleModel model(opt.config, opt.engine, opt.cycle);
  const int n = model.steps();
  // Refused before anything starts when the job exceeds a configured bound.
  if (const idl::ValidationResult v =
          idl::CheckJobWithinLimits(opt.config, n, opt.scheduler.task_size, opt.limits);
      !v) {
    throw std::invalid_argument("job " + opt.job_id + " refused: " + v.reason);
  }
  if (const std::string why = service::InProcessOnlyOption(opt.config); !why.empty()) {
    throw std::invalid_argument("job " + opt.job_id + " refused: " + why);
  }
  log->info("job {}: {} demand, {} steps of {} s on {}, h = {} samples per step", opt.job_id,
            ToString(opt.mode), n, model.dt_s(), opt.cycle.name, opt.config.adp.samples_per_step);
  health("reachable_sets", false);
  const ReachableSets reach =
      ReachableSets::Compute(model, opt.mode, opt.threads, [&](int k, int total) {
        beat();
        rep.Progress(runtime::ProgressEvent{"reachable_sets", total - k, total, ""});
      });
  log->info("reachable sets R({})..R(0) computed in {:.1f} s", n, Since(t0));

  dds::NodeOptions node_options = opt.node;
  // The participant name goes out unencrypted in discovery even with DDS Security: no job id.
  node_options.name = "powerflex-coordinator";
  dds::Node node(node_options);
  auto job_writer = node.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto reach_writer = node.MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  auto progress_writer =
      node.MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  // A new epoch per start (ms since 1970): workers holding this job from an earlier run of a
  // different config replace it, those holding the same content keep what they have.
  const auto epoch = static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(
          std::chrono::system_clock::now().time_since_epoch()).count());
  if (!job_writer->Write(idl::ToJobSpec(opt.job_id, epoch, opt.config, opt.cycle, opt.engine, opt.mode))) {
    throw std::runtime_error("could not publish the job");
  }
  for (int k = 0; k <= n; ++k) {
    if (!reach_writer->Write(idl::ToReachLayerMsg(opt.job_id, reach, k))) {
      throw std::runtime_error("could not publish R(" + std::to_string(k) + ")");
    }
  }
  // The job is out: the coordinator is doing its work from here on.
  health("training", true);
  idl::JobContext job{opt.job_id, n, opt.mode, io::ConfigDigest(opt.config)};
  DdsTransport transport(&node, job, opt.config.adp, log, opt.worker_lease_s);

  service::DistributedTrainingOptions dopt;
  dopt.job_id = opt.job_id;
  dopt.model_version = opt.model_version;
  dopt.scheduler = opt.scheduler;
  dopt.fit_threads = opt.threads;
  {
    // Task ids unique across coordinators and restarts: a random upper half.
    std::random_device rd;
    dopt.scheduler.first_task_id = (static_cast<std::uint64_t>(rd() & 0x7fffffffu) << 32) + 1;
  }
  service::ServiceTransport st{&transport, &transport, &transport, &transport};
  const service::SteadyClock clock;
  const auto t_train = Clock::now();
  double last_rmse = std::numeric_limits<double>::quiet_NaN();
  auto last_line = Clock::now() - std::chrono::seconds(10);
  int steps_done = 0;
  int resumed_steps = 0;
  bool waiting_said = false;
  auto publish_progress = [&](int step, std::uint64_t done, std::uint64_t total, int workers,
                              const char* state) {
    msg::JobProgressMsg p;
    p.job_id(opt.job_id);
    p.step(step);
    p.steps_total(n);
    p.tasks_done(done);
    p.tasks_total(total);
    p.workers(workers);
    p.last_fit_rmse(last_rmse);
    const double elapsed = Since(t_train);
    p.eta_s(runtime::EtaSeconds(elapsed, steps_done, n - resumed_steps - steps_done));
    p.state(state);
    progress_writer->Write(p);
  };
  service::DistributedCallbacks cb;
  cb.should_stop = [&] { return runtime::StopRequested(); };
  service::SchedulerCounters counters;
  cb.on_poll = [&](const service::StepProgress& p) {
    counters = p.counters;
    health(p.waiting_for_workers ? "waiting_for_workers" : "training", true);
    if (p.waiting_for_workers && !waiting_said) {
      log->warn("no live worker: waiting for one to join (step {})", p.step);
      waiting_said = true;
    }
    if (!p.waiting_for_workers) waiting_said = false;
    if (Since(last_line) < 1.0) return;  // the progress message: once a second
    last_line = Clock::now();
    publish_progress(p.step, static_cast<std::uint64_t>(p.tasks_done),
                     static_cast<std::uint64_t>(p.tasks_total), static_cast<int>(p.workers.size()),
                     idl::kJobTraining);
    std::ostringstream os;
    os << p.Describe();
    if (std::isfinite(last_rmse)) {
      os << ", last fit rmse " << std::setprecision(3) << last_rmse << " g";
    }
    rep.Progress(runtime::ProgressEvent{"training", resumed_steps + steps_done, n, os.str()});
  };
  // Each finished step goes to the job directory as it is done: steps/phi_<k>.json and a line
  // of fits.csv; R(k) sizes go to reach.csv now.
  std::filesystem::create_directories(opt.job_dir + "/steps");
  const std::string config_digest = io::ConfigDigest(opt.config);
  const std::string cycle_digest = io::CycleDigest(opt.cycle);
  {
    std::vector<ReachReport> sizes;
    for (int k = 0; k <= n; ++k) sizes.push_back(reach.Report(k));
    WriteText(opt.job_dir + "/reach.csv", io::ReachCsv(sizes));
  }
  AdpModelSet staged(opt.mode, n, opt.config.adp.clamp_nonnegative,
                     opt.config.adp.target_log_scale_g);
  // Resume: the finished steps N-1 .. k+1 from their checkpoints; a torn or corrupted one is
  // set aside (never loaded) and its step retrained with everything below it.
  const int resumed = LoadCheckpoints(opt.job_dir, config_digest, cycle_digest, &staged, *log);
  resumed_steps = resumed;
  if (resumed > 0) {
    log->info("resuming job {}: {} of {} steps finished in {}/steps, training from step {}",
              opt.job_id, resumed, n, opt.job_dir, n - 1 - resumed);
  }
  std::ofstream fits_progress = OpenFitsCsv(opt.job_dir + "/fits.csv", staged);
  cb.on_step = [&](const AdpStepReport& r, int) {
    beat();
    ++steps_done;
    last_rmse = r.fit.train_rmse;
    fits_progress << io::FitsCsvRow(r) << std::flush;
  };
  std::function<void(int, const Mlp&, const FitSummary&)> on_model =
      [&](int k, const Mlp& net, const FitSummary& fit) {
        if (k >= n - resumed) return;  // republished from its checkpoint: already on disk
        staged.Set(k, net, fit);
        io::SaveModelStepJson(opt.job_dir + "/steps/phi_" + std::to_string(k) + ".json", staged, k,
                              config_digest, cycle_digest);
      };
  transport.set_on_publish(on_model);
  std::vector<AdpStepReport> reports;
  AdpModelSet set;
  try {
    set = service::RunDistributedTraining(model, reach, opt.mode, dopt, st, clock, &reports, cb,
                                          resumed > 0 ? &staged : nullptr);
  } catch (const std::exception& e) {
    publish_progress(-1, 0, 0, 0, idl::kJobFailed);
    throw;
  }
  if (!set.Complete()) {
    log->warn("stopped before the job finished ({} of {} steps trained)", steps_done, n);
    rep.Event("error", {{"exit_code", 1}, {"message", "stopped before the job finished"}});
    return 1;
  }
  rep.Progress(runtime::ProgressEvent{"training", n, n, "done"});
  const double train_s = Since(t_train);
  publish_progress(0, 0, 0, static_cast<int>(transport.LiveWorkers().size()), idl::kJobDone);

  // The job directory: the same model set and digest as `powerflex solve --method adp`.
  fits_progress.close();
  io::SaveModelSetJson(opt.job_dir + "/model_set.json", set, config_digest, cycle_digest);
  double targets_s = 0.0;
  double fit_s = 0.0;
  for (const AdpStepReport& r : reports) {
    targets_s += r.targets_s;
    fit_s += r.fit_s;
  }
  nlohmann::json s;
  s["job_id"] = opt.job_id;
  s["mode"] = ToString(opt.mode);
  s["method"] = "adp";
  s["cycle"] = opt.cycle.name;
  s["steps"] = n;
  s["dt_s"] = model.dt_s();
  s["model_digest"] = io::ModelSetDigest(set);
  s["model_version"] = opt.model_version;
  s["config_digest"] = config_digest;
  s["cycle_digest"] = cycle_digest;
  s["adp_samples_per_step"] = opt.config.adp.samples_per_step;
  s["value_memory_bytes"] = set.MemoryBytes();
  s["train_wall_s"] = train_s;
  s["targets_wait_s"] = targets_s;   // waiting on the workers (dispatch, compute, transport)
  s["fit_s"] = fit_s;                // the coordinator's own fitting (the workers wait on it)
  s["workers_compute_s"] = transport.workers_compute_s();  // summed over workers and tasks
  s["workers_seen"] = transport.LiveWorkers().size();
  s["dropped_messages"] = transport.dropped();
  s["dropped_by_topic"] = transport.drops().by_topic();
  s["scheduler"] = {{"tasks_sent", counters.tasks_sent},
                    {"results_accepted", counters.results_accepted},
                    {"older_attempts_accepted", counters.older_attempts_accepted},
                    {"duplicates", counters.duplicates},
                    {"stale", counters.stale},
                    {"mismatched", counters.mismatched},
                    {"error_results", counters.error_results},
                    {"reassigned_lost", counters.reassigned_lost},
                    {"reassigned_deadline", counters.reassigned_deadline}};
  s["wall_s"] = Since(t0);
  s["peak_rss_bytes"] = runtime::PeakRssBytes();
  WriteText(opt.job_dir + "/summary.json", s.dump(2) + "\n");
  log->info("job {} trained in {:.1f} s ({:.1f} s waiting on targets, {:.1f} s fitting); "
            "model_digest {}; wrote {}", opt.job_id, train_s, targets_s, fit_s,
            s["model_digest"].get<std::string>(), opt.job_dir);
  nlohmann::json js = s;
  js["job_dir"] = opt.job_dir;
  rep.Summary(js, 0);
  if (opt.exit_when_done) return 0;
  health("serving", true);
  log->info("serving the models until stopped (SIGINT/SIGTERM)");
  while (!runtime::StopRequested()) {
    beat();
    node.Wait(std::chrono::milliseconds(200));
    transport.LiveWorkers();  // keeps the worker table fresh for the log
    transport.DrainResults();
  }
  return 0;
}

}  // namespace powerflex::coordinator
