#include "powerflex/controller/controller_app.h"

#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <thread>

#include "powerflex/app/solve.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/dds/log.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/model_set_io.h"

namespace powerflex::controller {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The models of one version as they arrive.
struct VersionSet {
  std::unique_ptr<AdpModelSet> set;
  int count = 0;
};

class Session {
 public:
  explicit Session(const ControllerOptions& o)
      : opt_(o),
        log_(dds::MakeLogger("controller", o.job_id, o.log_level)),
        drops_(log_),
        no_output_(app::OutputMode::kQuiet, "controller"),
        rep_(o.reporter != nullptr ? *o.reporter : no_output_) {
    rep_.set_plain_sink([log = log_](const std::string& line) { log->info("{}", line); });
    if (!idl::IsValidId(opt_.job_id)) {
      throw std::invalid_argument("--job '" + opt_.job_id +
                                  "' must be 1-64 characters of [A-Za-z0-9._-]");
    }
    dds::NodeOptions no = opt_.node;
    no.name = "powerflex-controller";  // sent in clear in discovery: no job id
    node_ = std::make_unique<dds::Node>(no);
    job_reader_ = node_->MakeReader<msg::JobSpec, msg::JobSpecPubSubType>(idl::kJobTopic);
    reach_reader_ = node_->MakeReader<msg::ReachLayerMsg, msg::ReachLayerMsgPubSubType>(idl::kReachTopic);
    model_reader_ = node_->MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  }

  int Run() {
    const auto t0 = Clock::now();
    log_->info("waiting for job {} on domain {}, prefix '{}'", opt_.job_id, opt_.node.domain_id,
               opt_.node.topic_prefix);
    // Phase 1: every step's model of some version, and every reachable set.
    Health("waiting_for_models", false);
    while (!Ready()) {
      if (dds::Stopping()) return Stopped();
      if (opt_.wait_timeout_s > 0.0 && Since(t0) > opt_.wait_timeout_s) {
        log_->error("timed out after {:.0f} s waiting for the models of job {}", Since(t0), opt_.job_id);
        rep_.Event("error", {{"exit_code", 1}, {"message", "timed out waiting for the models"}});
        return 1;
      }
      node_->Wait(std::chrono::milliseconds(100));
      Poll();
      Beat();
      int best_count = 0;
      for (const auto& [version, vs] : versions_) best_count = std::max(best_count, vs.count);
      rep_.Progress(app::ProgressEvent{
          "waiting_for_models", best_count, std::max(steps_, 0),
          std::string(job_ ? "job known" : "job not yet announced") + ", " +
              std::to_string(reach_count_) + " reachable sets"});
    }
    // Phase 2: Algorithm 2, stepping the plant; newer complete versions swap in between
    // decisions.
    std::uint64_t active_version = best_version_;
    std::shared_ptr<AdpModelSet> active = Snapshot(active_version);
    log_->info("running Algorithm 2 with model version {}", active_version);
    Health("driving", true);
    const Mode mode = job_->mode;
    const VehicleModel& model = *model_;
    std::vector<std::uint64_t> versions_used;
    bool stopped = false;
    // The same decision rule as `powerflex solve`, but for the fixed-demand safeguard: it
    // needs the fixed-demand job's models, which this controller does not subscribe to. It
    // drives without it and says so.
    const ClosedLoopOptions loop = ClosedLoopOptionsFrom(job_->config);
    const bool no_fortify = mode == Mode::kFlexible && job_->config.adp.fortify_with_fixed_demand;
    if (no_fortify) {
      log_->warn(
          "adp.fortify_with_fixed_demand is set, but the DDS controller has only this job's "
          "models: driving without the fixed-demand safeguard (`powerflex solve` applies it)");
    }
    const RolloutResult ro = powerflex::RunClosedLoop(
        model, *reach_, mode, InitialState(job_->config, mode),
        [&](int k) -> const CostToGo* {
          if (k > 0 && opt_.step_period_s > 0.0) {
            std::this_thread::sleep_for(std::chrono::duration<double>(opt_.step_period_s));
          }
          if (dds::Stopping()) {
            stopped = true;
            return nullptr;
          }
          Beat();
          rep_.Progress(app::ProgressEvent{"driving", k, steps_,
                                           "model version " + std::to_string(active_version)});
          Poll();
          if (best_version_ > active_version) {  // between decisions, never within one
            active_version = best_version_;
            active = Snapshot(active_version);
            log_->info("switched to model version {} at step {}", active_version, k);
          }
          versions_used.push_back(active_version);
          return active.get();
        },
        loop);
    if (stopped) return Stopped();
    rep_.Progress(app::ProgressEvent{"driving", steps_, steps_, "done"});

    app::SolveInputs in;
    in.config = job_->config;
    in.cycle = job_->cycle;
    in.engine = job_->engine;
    in.mode = mode;
    in.method = app::Method::kAdp;
    in.threads = 1;
    nlohmann::json info;
    if (no_fortify) {
      info["fortify"] = {{"base_given", false}, {"note", "not in the DDS controller"}};
    }
    info["model_digest"] = io::ModelSetDigest(*active);
    info["model_version"] = active_version;
    info["model_versions_used"] = versions_used;
    info["job_id"] = opt_.job_id;
    app::SolveOutput out;
    out.rollout = ro;
    out.summary = app::BuildSummary(in, model, *reach_, ro, active->MemoryBytes(), info);
    out.summary["wall_s"] = Since(t0);
    out.summary["dropped_messages"] = drops_.total();
    out.summary["dropped_by_topic"] = drops_.by_topic();
    app::WriteSolveOutputs(opt_.out_dir, out);
    log_->info("done: fuel {:.2f} g, fuel_comp {:.2f} g, SoC_N {:.4f}, feasible {}; wrote {}",
               ro.fuel_g, out.summary.value("fuel_comp_g", 0.0), ro.terminal.soc, ro.feasible,
               opt_.out_dir);
    Health("done", true);
    const int rc = ro.feasible ? 0 : 3;
    nlohmann::json js = out.summary;
    js["out"] = opt_.out_dir;
    rep_.Summary(js, rc);
    if (rep_.human()) std::cout << app::FormatResultsTable({out.summary}) << std::flush;
    return rc;
  }

 private:
  void Health(const char* state, bool ready) {
    if (opt_.health != nullptr) opt_.health->Set(state, ready);
  }
  void Beat() {
    if (opt_.health != nullptr) opt_.health->Beat();
  }
  int Stopped() {
    rep_.Event("error", {{"exit_code", 130}, {"message", "stopped by a signal before finishing"}});
    return 130;
  }

  bool Ready() const {
    return job_ && reach_count_ == steps_ + 1 && best_version_ > 0;
  }

  std::shared_ptr<AdpModelSet> Snapshot(std::uint64_t version) {
    return std::make_shared<AdpModelSet>(*versions_[version].set);
  }

  void Poll() {
    msg::JobSpec spec;
    std::string sender;
    while (job_reader_->Take(&spec, &sender)) {
      if (job_) continue;  // the job is fixed for this controller
      idl::JobContent content;
      const idl::ValidationResult v = idl::ValidateJobSpec(spec, opt_.job_id, 0, {}, &content);
      if (!v) {
        drops_.Drop("job", sender, v.reason);
        continue;
      }
      job_ = std::move(content);
      model_ = std::make_unique<VehicleModel>(job_->config, job_->engine, job_->cycle);
      steps_ = model_->steps();
      have_reach_.assign(static_cast<std::size_t>(steps_) + 1, false);
      log_->info("job {}: {} demand, {} steps on {}", opt_.job_id, ToString(job_->mode), steps_,
                 job_->cycle.name);
    }
    msg::ReachLayerMsg r;
    while (reach_reader_->Take(&r, &sender)) early_reach_.push_back({r, sender});
    msg::ModelMsg m;
    while (model_reader_->Take(&m, &sender)) early_models_.push_back({m, sender});
    if (!job_) return;
    const idl::JobContext ctx = job_->Context();
    for (auto& [layer_msg, from] : early_reach_) {
      const ReachGrid* grid = reach_ ? &reach_->grid() : nullptr;
      const idl::ValidationResult v = idl::ValidateReachLayerMsg(layer_msg, ctx, {}, grid);
      if (!v) {
        drops_.Drop("reach", from, v.reason);
        continue;
      }
      idl::ReachLayerStep layer = idl::FromReachLayerMsg(layer_msg);
      if (!reach_) {
        reach_ = std::make_unique<ReachableSets>(ReachableSets::Empty(job_->mode, layer.grid, steps_));
      }
      reach_->SetLayer(layer.step, std::move(layer.layer));
      if (!have_reach_[static_cast<std::size_t>(layer.step)]) {
        have_reach_[static_cast<std::size_t>(layer.step)] = true;
        ++reach_count_;
      }
    }
    early_reach_.clear();
    for (auto& [model_msg, from] : early_models_) {
      // Versions are independent sets here, so each is validated against "none held".
      const idl::ValidationResult v = idl::ValidateModelMsg(model_msg, ctx, 0);
      if (!v) {
        drops_.Drop("model", from, v.reason);
        continue;
      }
      const std::uint64_t version = model_msg.version();
      VersionSet& vs = versions_[version];
      if (!vs.set) {
        vs.set = std::make_unique<AdpModelSet>(idl::MakeModelSet(model_msg));
      }
      const bool had = vs.set->Has(model_msg.step());
      idl::ApplyModelMsg(model_msg, vs.set.get());
      if (!had) ++vs.count;
      if (vs.count == steps_ && version > best_version_) {
        best_version_ = version;
        log_->info("model version {} complete ({} steps)", version, steps_);
      }
    }
    early_models_.clear();
  }

  ControllerOptions opt_;
  std::shared_ptr<spdlog::logger> log_;
  dds::DropCounter drops_;
  app::Reporter no_output_;
  app::Reporter& rep_;
  std::unique_ptr<dds::Node> node_;
  std::unique_ptr<dds::Reader<msg::JobSpec>> job_reader_;
  std::unique_ptr<dds::Reader<msg::ReachLayerMsg>> reach_reader_;
  std::unique_ptr<dds::Reader<msg::ModelMsg>> model_reader_;
  std::optional<idl::JobContent> job_;
  std::unique_ptr<VehicleModel> model_;
  std::unique_ptr<ReachableSets> reach_;
  std::vector<bool> have_reach_;
  int reach_count_ = 0;
  int steps_ = -1;
  std::map<std::uint64_t, VersionSet> versions_;
  std::uint64_t best_version_ = 0;
  std::vector<std::pair<msg::ReachLayerMsg, std::string>> early_reach_;
  std::vector<std::pair<msg::ModelMsg, std::string>> early_models_;
};

}  // namespace

int RunController(const ControllerOptions& options) {
  Session s(options);
  return s.Run();
}

}  // namespace powerflex::controller
