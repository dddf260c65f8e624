#include "powerflex/coordinator/coordinator_app.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <thread>

#include "powerflex/app/solve.h"
#include "powerflex/coordinator/dds_transport.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/dds/log.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/model_set_io.h"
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

}  // namespace

int RunCoordinator(const CoordinatorOptions& opt) {
  auto log = dds::MakeLogger("coordinator", opt.job_id, opt.log_level);
  if (!idl::IsValidId(opt.job_id)) {
    throw std::invalid_argument("--job '" + opt.job_id +
                                "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  const auto t0 = Clock::now();
  const VehicleModel model(opt.config, opt.engine, opt.cycle);
  const int n = model.steps();
  log->info("job {}: {} demand, {} steps of {} s on {}, h = {} samples per step", opt.job_id,
            ToString(opt.mode), n, model.dt_s(), opt.cycle.name, opt.config.adp.samples_per_step);
  const ReachableSets reach = ReachableSets::Compute(model, opt.mode, opt.threads);
  log->info("reachable sets R({})..R(0) computed in {:.1f} s", n, Since(t0));

  dds::NodeOptions node_options = opt.node;
  node_options.name = "coordinator-" + opt.job_id;
  dds::Node node(node_options);
  auto job_writer = node.MakeWriter<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
  auto reach_writer = node.MakeWriter<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
  auto progress_writer =
      node.MakeWriter<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  if (!job_writer->Write(idl::ToJobSpec(opt.job_id, 1, opt.config, opt.cycle, opt.engine, opt.mode))) {
    throw std::runtime_error("could not publish the job");
  }
  for (int k = 0; k <= n; ++k) {
    if (!reach_writer->Write(idl::ToReachLayerMsg(opt.job_id, reach, k))) {
      throw std::runtime_error("could not publish R(" + std::to_string(k) + ")");
    }
  }
  idl::JobContext job{opt.job_id, n, opt.mode, io::ConfigDigest(opt.config)};
  DdsTransport transport(&node, job, opt.config.adp, log, opt.worker_lease_s);

  service::DistributedTrainingOptions dopt;
  dopt.job_id = opt.job_id;
  dopt.model_version = opt.model_version;
  dopt.scheduler = opt.scheduler;
  service::ServiceTransport st{&transport, &transport, &transport, &transport};
  const service::SteadyClock clock;
  const auto t_train = Clock::now();
  double last_rmse = std::numeric_limits<double>::quiet_NaN();
  auto last_line = Clock::now() - std::chrono::seconds(10);
  int steps_done = 0;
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
    p.eta_s(steps_done > 0 ? elapsed * (n - steps_done) / steps_done
                           : std::numeric_limits<double>::quiet_NaN());
    p.state(state);
    progress_writer->Write(p);
  };
  service::DistributedCallbacks cb;
  cb.should_stop = [&] { return dds::Stopping(); };
  cb.on_poll = [&](const service::StepProgress& p) {
    if (p.waiting_for_workers && !waiting_said) {
      log->warn("no live worker: waiting for one to join (step {})", p.step);
      waiting_said = true;
    }
    if (!p.waiting_for_workers) waiting_said = false;
    if (Since(last_line) < 1.0) return;
    last_line = Clock::now();
    publish_progress(p.step, static_cast<std::uint64_t>(p.tasks_done),
                     static_cast<std::uint64_t>(p.tasks_total), static_cast<int>(p.workers.size()),
                     idl::kJobTraining);
    if (!opt.quiet) {
      const double elapsed = Since(t_train);
      std::ostringstream os;
      os << p.Describe() << " (" << steps_done << "/" << n << " steps done)";
      if (steps_done > 0) {
        os << ", ~" << std::fixed << std::setprecision(0)
           << elapsed * (n - steps_done) / steps_done << " s left";
      }
      if (std::isfinite(last_rmse)) os << ", last fit rmse " << std::setprecision(3) << last_rmse << " g";
      log->info("{}", os.str());
    }
  };
  // Each finished step goes to the job directory as it is done: steps/phi_<k>.json and a line
  // of fits.csv; R(k) sizes go to reach.csv now.
  std::filesystem::create_directories(opt.job_dir + "/steps");
  const std::string config_digest = io::ConfigDigest(opt.config);
  const std::string cycle_digest = io::CycleDigest(opt.cycle);
  {
    std::vector<ReachReport> sizes;
    for (int k = 0; k <= n; ++k) sizes.push_back(reach.Report(k));
    WriteText(opt.job_dir + "/reach.csv", app::ReachCsv(sizes));
  }
  std::ofstream fits_progress(opt.job_dir + "/fits.csv");
  fits_progress << app::FitsCsvHeader() << std::flush;
  AdpModelSet staged(opt.mode, n, opt.config.adp.clamp_nonnegative,
                     opt.config.adp.target_log_scale_g);
  cb.on_step = [&](const AdpStepReport& r, int) {
    ++steps_done;
    last_rmse = r.fit.train_rmse;
    fits_progress << app::FitsCsvRow(r) << std::flush;
  };
  std::function<void(int, const Mlp&, const FitSummary&)> on_model =
      [&](int k, const Mlp& net, const FitSummary& fit) {
        staged.Set(k, net, fit);
        io::SaveModelStepJson(opt.job_dir + "/steps/phi_" + std::to_string(k) + ".json", staged, k,
                              config_digest, cycle_digest);
      };
  transport.set_on_publish(on_model);
  std::vector<AdpStepReport> reports;
  AdpModelSet set;
  try {
    set = service::RunDistributedTraining(model, reach, opt.mode, dopt, st, clock, &reports, cb);
  } catch (const std::exception& e) {
    publish_progress(-1, 0, 0, 0, idl::kJobFailed);
    throw;
  }
  if (!set.Complete()) {
    log->warn("stopped before the job finished ({} of {} steps trained)", steps_done, n);
    return 1;
  }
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
  s["wall_s"] = Since(t0);
  s["peak_rss_bytes"] = app::PeakRssBytes();
  WriteText(opt.job_dir + "/summary.json", s.dump(2) + "\n");
  log->info("job {} trained in {:.1f} s ({:.1f} s waiting on targets, {:.1f} s fitting); "
            "model_digest {}; wrote {}", opt.job_id, train_s, targets_s, fit_s,
            s["model_digest"].get<std::string>(), opt.job_dir);
  if (opt.exit_when_done) return 0;
  log->info("serving the models until stopped (SIGINT/SIGTERM)");
  while (!dds::Stopping()) {
    node.Wait(std::chrono::milliseconds(200));
    transport.LiveWorkers();  // keeps the worker table fresh for the log
    transport.DrainResults();
  }
  return 0;
}

}  // namespace powerflex::coordinator
