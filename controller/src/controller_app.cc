#include "powerflex/controller/controller_app.h"

#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <thread>

#include "powerflex/core/adp.h"
#include "powerflex/dds/job_readers.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/log.h"
#include "powerflex/runtime/process.h"
#include "powerflex/runtime/signals.h"
#include "powerflex/service/job_intake.h"
#include "session_base.h"

namespace powerflex::controller {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

class Session : SessionBase {
 public:
  explicit Session(const ControllerOptions& o)
      : SessionBase(o.job_id, o.log_level, o.reporter, o.health), opt_(o) {
    if (!idl::IsValidId(opt_.job_id)) {
      throw std::invalid_argument("--job '" + opt_.job_id +
                                  "' must be 1-64 characters of [A-Za-z0-9._-]");
    }
    service::JobIntakeOptions intake;
    intake.job_id = opt_.job_id;
    intake.follow_epochs = false;  // the job is fixed for this controller
    intake.keep_versions = true;   // it drives with a complete version
    intake_ = std::make_unique<service::JobIntake>(intake, &drops_, log_);
    dds::NodeOptions no = opt_.node;
    no.name = "powerflex-controller";  // sent in clear in discovery: no job id
    no.log = log_;
    no.read_served = true;  // its job may have ended: the service serves it from there
    node_ = std::make_unique<dds::Node>(no);
    inputs_ = dds::MakeJobInputReaders(*node_);
  }

  int Run() {
    const auto t0 = Clock::now();
    log_->info("waiting for job {} on domain {}, prefix '{}'", opt_.job_id, opt_.node.domain_id,
               opt_.node.topic_prefix);
    // Phase 1: every step's model of some version, and every reachable set.
    Health("waiting_for_models", false);
    while (!Ready()) {
      if (runtime::StopRequested()) return Stopped();
      if (opt_.wait_timeout_s > 0.0 && Since(t0) > opt_.wait_timeout_s) {
        log_->error("timed out after {:.0f} s waiting for the models of job {}", Since(t0), opt_.job_id);
        rep_.Event("error", {{"exit_code", 1}, {"message", "timed out waiting for the models"}});
        return 1;
      }
      node_->Wait(std::chrono::milliseconds(100));
      Poll();
      Beat();
      rep_.Progress(runtime::ProgressEvent{
          "waiting_for_models", intake_->most_version_steps(), std::max(intake_->steps(), 0),
          std::string(intake_->has_job() ? "job known" : "job not yet announced") + ", " +
              std::to_string(intake_->reach_count()) + " reachable sets; writers matched: " +
              std::to_string(inputs_.job->Matched()) + " job, " +
              std::to_string(inputs_.model->Matched()) + " model"});
    }
    // Phase 2: Algorithm 2, stepping the plant; newer complete versions swap in between
    // decisions.
    std::uint64_t active_version = intake_->newest_complete_version();
    std::shared_ptr<AdpModelSet> active = Snapshot(active_version);
    log_->info("running Algorithm 2 with model version {}", active_version);
    Health("driving", true);
    const idl::JobContent& job = intake_->content();
    const Mode mode = job.mode;
    const VehicleModel& model = intake_->model();
    const ReachableSets& reach = *intake_->reach();
    const int steps = intake_->steps();
    std::vector<std::uint64_t> versions_used;
    bool stopped = false;
    // The same decision rule as `powerflex solve`, but for the fixed-demand safeguard: it
    // needs the fixed-demand job's models, which this controller does not subscribe to. It
    // drives without it and says so.
    const ClosedLoopOptions loop = ClosedLoopOptionsFrom(job.config);
    const bool no_fortify = mode == Mode::kFlexible && job.config.adp.fortify_with_fixed_demand;
    if (no_fortify) {
      log_->warn(
          "adp.fortify_with_fixed_demand is set, but the DDS controller has only this job's "
          "models: driving without the fixed-demand safeguard (`powerflex solve` applies it)");
    }
    const RolloutResult ro = powerflex::RunClosedLoop(
        model, reach, mode, InitialState(job.config, mode),
        [&](int k) -> const CostToGo* {
          if (k > 0 && opt_.step_period_s > 0.0) {
            std::this_thread::sleep_for(std::chrono::duration<double>(opt_.step_period_s));
          }
          if (runtime::StopRequested()) {
            stopped = true;
            return nullptr;
          }
          Beat();
          rep_.Progress(runtime::ProgressEvent{"driving", k, steps,
                                           "model version " + std::to_string(active_version)});
          Poll();
          if (intake_->newest_complete_version() > active_version) {
            // Between decisions, never within one.
            active_version = intake_->newest_complete_version();
            active = Snapshot(active_version);
            log_->info("switched to model version {} at step {}", active_version, k);
          }
          versions_used.push_back(active_version);
          return active.get();
        },
        loop);
    if (stopped) return Stopped();
    rep_.Progress(runtime::ProgressEvent{"driving", steps, steps, "done"});

    nlohmann::json info;
    if (no_fortify) {
      info["fortify"] = {{"base_given", false}, {"note", "not in the DDS controller"}};
    }
    info["model_digest"] = io::ModelSetDigest(*active);
    info["model_version"] = active_version;
    info["model_versions_used"] = versions_used;
    info["job_id"] = opt_.job_id;
    io::RunOutputs out;
    out.rollout = ro;
    // As `powerflex solve --method adp` (whose method digest for ADP is the config's).
    const io::RunIdentity run{mode, "adp", io::ConfigDigest(job.config)};
    const ResolvedKappa kappa =
        ResolveKappa(job.config, job.engine, job.cycle, std::nullopt, 1);
    out.summary = io::BuildRunSummary(job.config, job.cycle, run, model, reach, ro,
                                      active->MemoryBytes(), info, kappa);
    out.summary["peak_rss_bytes"] = runtime::PeakRssBytes();
    out.summary["wall_s"] = Since(t0);
    out.summary["dropped_messages"] = drops_.total();
    out.summary["dropped_by_topic"] = drops_.by_topic();
    io::WriteRunOutputs(opt_.out_dir, out);
    log_->info("done: fuel {:.2f} g, fuel_comp {:.2f} g, SoC_N {:.4f}, feasible {}; wrote {}",
               ro.fuel_g, out.summary.value("fuel_comp_g", 0.0), ro.terminal.soc, ro.feasible,
               opt_.out_dir);
    Health("done", true);
    const int rc = ro.feasible ? 0 : 3;
    nlohmann::json js = out.summary;
    js["out"] = opt_.out_dir;
    rep_.Summary(js, rc);
    if (rep_.human()) std::cout << io::FormatResultsTable({out.summary}) << std::flush;
    return rc;
  }

 private:

  bool Ready() const {
    return intake_->ReachComplete() && intake_->newest_complete_version() > 0;
  }

  std::shared_ptr<AdpModelSet> Snapshot(std::uint64_t version) {
    return std::make_shared<AdpModelSet>(*intake_->version(version));
  }

  void Poll() { intake_->Poll({inputs_.job.get(), inputs_.reach.get(), inputs_.model.get()}); }

  ControllerOptions opt_;
  std::unique_ptr<dds::Node> node_;
  dds::JobInputReaders inputs_;
  std::unique_ptr<service::JobIntake> intake_;
};

}  // namespace

int RunController(const ControllerOptions& options) {
  Session s(options);
  return s.Run();
}

}  // namespace powerflex::controller
