#include "powerflex/controller/online_app.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <future>
#include <iomanip>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <thread>

#include "powerflex/core/adp.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/idl/request.h"
#include "powerflex/io/atomic_file.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/cli.h"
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

// The nearest-rank percentile q in [0, 1] of `v` (empty: NaN).
double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size(), std::max<std::size_t>(rank, 1)) - 1];
}

nlohmann::json NumberOrNull(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); }

// One renewal's job, from its submission to the drive's use of it.
struct Horizon {
  HorizonPlan plan;
  std::string job_id;
  std::shared_ptr<const VehicleModel> model;
  std::future<std::shared_ptr<const ReachableSets>> reach;
  std::unique_ptr<service::JobIntake> intake;
  idl::QueueInbox<msg::ModelMsg> models;
  double submitted_s = 0.0;  ///< wall seconds since the drive's start
  double complete_s = -1.0;  ///< when every step of it had arrived (-1: never)
  int complete_step = -1;    ///< the first drive step that could use it
  std::string service_state; ///< as job_progress last said
  bool offered = false;
};

class OnlineSession : SessionBase {
 public:
  explicit OnlineSession(const OnlineControllerOptions& o)
      : SessionBase(o.job_prefix, o.log_level, o.reporter, o.health), opt_(o) {
    std::string why;
    if (!opt_.online.IsValid(&why)) throw std::invalid_argument(why);
    if (!(opt_.time_scale > 0.0 && opt_.time_scale <= 1000.0)) {
      throw std::invalid_argument("--time-scale " + std::to_string(opt_.time_scale) +
                                  ": must be in (0, 1000]");
    }
    // The longest horizon id: "<prefix>-h<count - 1>".
    const std::string last_id =
        opt_.job_prefix + "-h" + std::to_string(HorizonCount(opt_.road.Steps(), opt_.online) - 1);
    if (!idl::IsValidId(last_id)) {
      throw std::invalid_argument("--job-prefix '" + opt_.job_prefix + "': job ids such as '" +
                                  last_id + "' must be 1-64 characters of [A-Za-z0-9._-]");
    }
  }

  int Run() {
    const auto t_start = Clock::now();
    ProblemConfig config = opt_.config;
    // kappa: one value for every horizon and for the drive's Fuel_comp, the config's or
    // fitted once on the road (the vehicle's calibration, as offline runs fit it).
    const ResolvedKappa kappa = ResolveKappa(config, opt_.engine, opt_.road, std::nullopt,
                                             opt_.threads, [&] {
      rep_.Note("fitting kappa on " + opt_.road.name + " with fixed-demand DP");
    });
    if (config.fuel_comp.in_objective && !config.fuel_comp.kappa_g_per_unit_soc) {
      if (kappa.source != "fitted") {
        throw std::invalid_argument("fuel_comp.in_objective = true: kappa could not be fitted "
                                    "on the road; set fuel_comp.kappa_g_per_unit_soc");
      }
      config.fuel_comp.kappa_g_per_unit_soc = kappa.kappa_g_per_unit_soc;
    }
    const VehicleModel road(config, opt_.engine, opt_.road);
    const int n = road.steps();
    const int count = HorizonCount(n, opt_.online);
    const double dt = road.dt_s();
    const double renew_s = opt_.online.renew_steps * dt;

    dds::NodeOptions no = opt_.node;
    no.name = "powerflex-controller";
    no.log = log_;
    no.read_served = true;  // a horizon's job ends before its models all arrive here
    dds::Node node(no);
    auto writer = node.MakeWriter<msg::JobRequestMsg, msg::JobRequestMsgPubSubType>(idl::kJobRequestTopic);
    auto progress =
        node.MakeReader<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
    auto model_reader = node.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
    Health("waiting_for_service", false);
    log_->info("online drive of {} ({} steps): {} horizons of {} s renewed every {} s, clock x{}, "
               "jobs {}-h0 ..; waiting for a training service on domain {}, prefix '{}'",
               opt_.road.name, n, count, opt_.online.horizon_steps * dt, renew_s, opt_.time_scale,
               opt_.job_prefix, opt_.node.domain_id, opt_.node.topic_prefix);
    // A service is there once its request reader and its progress writer are matched (its
    // model writers come and go with its jobs, and what they publish is durable).
    while (writer->Matched() == 0 || progress->Matched() == 0) {
      if (runtime::StopRequested()) return Stopped();
      if (Since(t_start) > opt_.connect_timeout_s) {
        rep_.Error("powerflex-controller",
                   "no training service on domain " + std::to_string(opt_.node.domain_id) +
                       ", prefix '" + opt_.node.topic_prefix + "' within " +
                       std::to_string(static_cast<int>(opt_.connect_timeout_s)) +
                       " s (start powerflex-coordinator --service)",
                   runtime::kExitFailure);
        return runtime::kExitFailure;
      }
      node.Wait(std::chrono::milliseconds(100));
    }

    ClosedLoopOptions loop = ClosedLoopOptionsFrom(config);
    loop.threads = opt_.threads;
    OnlineDrive drive(road, opt_.mode, InitialState(config, opt_.mode), loop,
                      config.fuel_comp.kappa_g_per_unit_soc.value_or(kappa.kappa_g_per_unit_soc));
    std::vector<std::unique_ptr<Horizon>> horizons;
    std::random_device rd;
    const auto t0 = Clock::now();
    Health("driving", true);
    int overruns = 0;
    std::vector<double> decision_ms;
    while (!drive.done()) {
      const int t = drive.t();
      if (runtime::StopRequested()) return Stopped();
      // A renewal: the next horizon's plan goes to the service now.
      if (t % opt_.online.renew_steps == 0 && static_cast<int>(horizons.size()) < count) {
        Submit(static_cast<int>(horizons.size()), config, writer.get(), &horizons, &rd, t0);
      }
      Receive(progress.get(), model_reader.get(), &horizons, t0, t, &drive);
      const auto td = Clock::now();
      const OnlineStep& s = drive.Step();
      decision_ms.push_back(1e3 * Since(td));
      Beat();
      if (s.horizon < 0 && (t == 0 || drive.steps()[static_cast<std::size_t>(t) - 1].horizon >= 0)) {
        log_->info("step {}: on the fallback ({})", t, ToString(s.source));
      }
      rep_.Progress(runtime::ProgressEvent{
          "driving", drive.t(), n,
          s.horizon >= 0 ? "horizon " + std::to_string(s.horizon) : "fallback"});
      // The clock: step t + 1 starts (t + 1) dt / scale after the start.
      const auto next = t0 + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double>((t + 1) * dt / opt_.time_scale));
      if (Clock::now() > next) {
        ++overruns;
      } else {
        while (Clock::now() < next && !runtime::StopRequested()) {
          node.Wait(std::min(std::chrono::duration_cast<std::chrono::milliseconds>(next - Clock::now()) +
                                 std::chrono::milliseconds(1),
                             std::chrono::milliseconds(50)));
          Receive(progress.get(), model_reader.get(), &horizons, t0, t + 1, &drive);
        }
      }
    }
    const double drive_wall_s = Since(t0);
    Health("done", true);
    return Report(config, kappa, road, drive, horizons, decision_ms, overruns, drive_wall_s,
                  Since(t_start));
  }

 private:
  void Submit(int index, const ProblemConfig& config, dds::Writer<msg::JobRequestMsg>* writer,
              std::vector<std::unique_ptr<Horizon>>* horizons, std::random_device* rd,
              Clock::time_point t0) {
    auto h = std::make_unique<Horizon>();
    h->plan = PlanHorizon(opt_.road, opt_.online, index);
    h->job_id = opt_.job_prefix + "-h" + std::to_string(index);
    const ProblemConfig job_config =
        HorizonConfig(config, h->plan, opt_.road.Steps(), opt_.horizon_end);
    auto model = std::make_shared<const VehicleModel>(job_config, opt_.engine, h->plan.plan);
    h->model = model;
    const Mode mode = opt_.mode;
    const int threads = opt_.threads;
    h->reach = std::async(std::launch::async, [model, mode, threads] {
      return std::shared_ptr<const ReachableSets>(
          std::make_shared<ReachableSets>(ReachableSets::Compute(*model, mode, threads)));
    });
    std::uint64_t request_id = (static_cast<std::uint64_t>((*rd)()) << 32) ^ (*rd)();
    if (request_id == 0) request_id = 1;
    const msg::JobRequestMsg request = idl::ToSubmitRequest(
        request_id, "powerflex-controller", h->job_id, job_config, h->plan.plan, opt_.engine,
        opt_.mode);
    service::JobIntakeOptions io;
    io.job_id = h->job_id;
    h->intake = std::make_unique<service::JobIntake>(io, &drops_, log_);
    idl::QueueInbox<msg::JobSpec> own;
    own.Push(request.job(), "self");
    h->intake->Poll({&own, nullptr, nullptr});
    if (!writer->Write(request)) {
      log_->error("could not write the request of job {}", h->job_id);
    }
    h->submitted_s = Since(t0);
    log_->info("horizon {} submitted as job {}: steps {}-{}", index, h->job_id, h->plan.start,
               h->plan.start + h->plan.plan.Steps());
    by_id_[h->job_id] = h.get();
    horizons->push_back(std::move(h));
  }

  // Routes this controller's jobs' models to their intakes, notes the service's word on them,
  // and offers every set that is complete (and its R(k) computed) to the drive.
  void Receive(dds::Reader<msg::JobProgressMsg>* progress, dds::Reader<msg::ModelMsg>* models,
               std::vector<std::unique_ptr<Horizon>>* horizons, Clock::time_point t0,
               int next_step, OnlineDrive* drive) {
    msg::ModelMsg m;
    std::string sender;
    while (models->Take(&m, &sender)) {
      const auto it = by_id_.find(m.job_id().to_string());
      if (it != by_id_.end() && !it->second->offered) it->second->models.Push(m, sender);
    }
    msg::JobProgressMsg p;
    while (progress->Take(&p, &sender)) {
      const auto it = by_id_.find(p.job_id().to_string());
      if (it == by_id_.end() || !idl::ValidateJobProgressMsg(p, it->first)) continue;
      const std::string state = p.state().to_string();
      if (state != it->second->service_state &&
          (state == idl::kJobRefused || state == idl::kJobFailed || state == idl::kJobCancelled)) {
        log_->error("job {} {}: {} (its steps are driven by other horizons or the fallback)",
                    it->first, state, p.message().to_string());
      }
      it->second->service_state = state;
    }
    for (auto& h : *horizons) {
      if (h->offered) continue;
      h->intake->Poll({nullptr, nullptr, &h->models});
      if (!h->intake->latest().Complete()) continue;
      if (h->reach.wait_for(std::chrono::seconds(0)) != std::future_status::ready) continue;
      HorizonModels set;
      set.index = h->plan.index;
      set.start = h->plan.start;
      set.model = h->model;
      set.reach = h->reach.get();
      set.phi = std::make_shared<const AdpModelSet>(h->intake->latest());
      drive->Offer(std::move(set));
      h->offered = true;
      h->complete_s = Since(t0);
      h->complete_step = next_step;
      log_->info("horizon {} complete after {:.2f} s: used from step {}", h->plan.index,
                 h->complete_s - h->submitted_s, next_step);
    }
  }

  int Report(const ProblemConfig& config, const ResolvedKappa& kappa, const VehicleModel& road,
             const OnlineDrive& drive, const std::vector<std::unique_ptr<Horizon>>& horizons,
             const std::vector<double>& decision_ms, int overruns, double drive_wall_s,
             double wall_s) {
    const RolloutResult& ro = drive.result();
    const double dt = road.dt_s();
    const double renew_s = opt_.online.renew_steps * dt;
    std::vector<double> latency;
    int first_set_step = -1;
    for (const auto& h : horizons) {
      if (h->complete_s >= 0.0) latency.push_back(h->complete_s - h->submitted_s);
      if (h->plan.index == 0) first_set_step = h->complete_step;
    }
    int fallback_after_first = 0;
    for (const OnlineStep& s : drive.steps()) {
      if (s.horizon < 0 && first_set_step >= 0 && s.t >= first_set_step) ++fallback_after_first;
    }
    const ResolvedKappa used{config.fuel_comp.kappa_g_per_unit_soc.value_or(kappa.kappa_g_per_unit_soc),
                             kappa.source};
    const io::RunIdentity run{opt_.mode, "online", io::ConfigDigest(config)};
    nlohmann::json s = io::BuildDriveSummary(config, opt_.road, run, ro, used);
    const int driven = static_cast<int>(drive.steps().size());
    s["horizon_s"] = opt_.online.horizon_steps * dt;
    s["renew_s"] = renew_s;
    s["time_scale"] = opt_.time_scale;
    s["plan_noise"] = opt_.online.plan_noise;
    s["plan_seed"] = opt_.online.plan_seed;
    s["horizon_end"] = ToString(opt_.horizon_end);
    s["job_prefix"] = opt_.job_prefix;
    s["horizons"] = static_cast<int>(horizons.size());
    s["horizons_complete"] = static_cast<int>(latency.size());
    s["fallback_steps"] = drive.fallback_steps();
    s["fallback_share"] = driven > 0 ? static_cast<double>(drive.fallback_steps()) / driven : 0.0;
    s["fallback_steps_after_first_set"] = fallback_after_first;
    s["first_set_step"] = first_set_step;
    nlohmann::json by_reason;
    for (int i = 0; i < kOnlineSourceCount; ++i) {
      const auto src = static_cast<OnlineSource>(i);
      if (src != OnlineSource::kModels) by_reason[ToString(src)] = drive.count(src);
    }
    s["fallback_by_reason"] = by_reason;
    s["time_to_model_p50_s"] = NumberOrNull(Percentile(latency, 0.5));
    s["time_to_model_p99_s"] = NumberOrNull(Percentile(latency, 0.99));
    s["time_to_model_max_s"] = NumberOrNull(Percentile(latency, 1.0));
    // Training time against T on the clock driven: < 1 keeps up (real time at time_scale 1).
    s["realtime_margin"] = NumberOrNull(Percentile(latency, 1.0) * opt_.time_scale / renew_s);
    s["decision_p50_ms"] = NumberOrNull(Percentile(decision_ms, 0.5));
    s["decision_p99_ms"] = NumberOrNull(Percentile(decision_ms, 0.99));
    s["clock_overrun_steps"] = overruns;
    s["drive_wall_s"] = drive_wall_s;
    s["wall_s"] = wall_s;
    s["peak_rss_bytes"] = runtime::PeakRssBytes();
    s["dropped_messages"] = drops_.total();
    s["dropped_by_topic"] = drops_.by_topic();

    std::filesystem::create_directories(opt_.out_dir);
    io::WriteTrajectoryCsv(opt_.out_dir + "/trajectory.csv", ro);
    std::ostringstream hc;
    hc << "horizon,job_id,start_step,steps,submitted_s,complete_s,time_to_model_s,first_step,"
          "steps_driven,service_state\n"
       << std::setprecision(10);
    for (const auto& h : horizons) {
      hc << h->plan.index << ',' << h->job_id << ',' << h->plan.start << ','
         << h->plan.plan.Steps() << ',' << h->submitted_s << ',' << h->complete_s << ','
         << (h->complete_s >= 0.0 ? h->complete_s - h->submitted_s : -1.0) << ','
         << h->complete_step << ',' << drive.steps_on(h->plan.index) << ','
         << (h->service_state.empty() ? "unknown" : h->service_state) << '\n';
    }
    io::WriteFileAtomically(opt_.out_dir + "/horizons.csv", hc.str(), io::Durability::kDurable);
    std::ostringstream sc;
    sc << "t_s,horizon,source\n";
    for (const OnlineStep& st : drive.steps()) {
      sc << st.t * dt << ',' << st.horizon << ',' << ToString(st.source) << '\n';
    }
    io::WriteFileAtomically(opt_.out_dir + "/steps.csv", sc.str(), io::Durability::kDurable);
    io::WriteFileAtomically(opt_.out_dir + "/summary.json", s.dump(2) + "\n",
                            io::Durability::kDurable);
    log_->info("done: fuel {:.2f} g, fuel_comp {:.2f} g, SoC_N {:.4f}, feasible {}; {} of {} "
               "steps on the fallback; time to a set p50 {:.2f} s, p99 {:.2f} s; wrote {}",
               ro.fuel_g, s.value("fuel_comp_g", 0.0), ro.terminal.soc, ro.feasible,
               drive.fallback_steps(), driven, Percentile(latency, 0.5), Percentile(latency, 0.99),
               opt_.out_dir);
    const int rc = ro.feasible ? runtime::kExitOk : 3;
    nlohmann::json js = s;
    js["out"] = opt_.out_dir;
    rep_.Summary(js, rc);
    if (rep_.human()) std::cout << io::FormatResultsTable({s}) << std::flush;
    return rc;
  }


  OnlineControllerOptions opt_;
  std::map<std::string, Horizon*> by_id_;  ///< the horizons submitted, by job id (not owned)
};

}  // namespace

int RunOnlineController(const OnlineControllerOptions& options) {
  OnlineSession s(options);
  return s.Run();
}

}  // namespace powerflex::controller
