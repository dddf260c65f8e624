#include "powerflex/client/client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <spdlog/sinks/null_sink.h>

#include "powerflex/core/fuel_compensation.h"
#include "powerflex/dds/cli.h"
#include "powerflex/dds/log.h"
#include "powerflex/idl/conversion.h"
#include "powerflex/idl/powerflexPubSubTypes.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/io/model_set_io.h"
#include "powerflex/runtime/log.h"
#include "powerflex/runtime/signals.h"
#include "powerflex/service/job_intake.h"

namespace powerflex::client {
namespace {

using Clock = std::chrono::steady_clock;

// How long a refusal must stand before `powerflex submit` takes it as the answer (RunSubmit).
constexpr double kRefusalGraceS = 3.0;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::uint64_t RandomRequestId() {
  std::random_device rd;
  const std::uint64_t id = (static_cast<std::uint64_t>(rd()) << 32) ^ rd();
  return id == 0 ? 1 : id;
}

bool Terminal(const std::string& state) {
  return state == idl::kJobDone || state == idl::kJobFailed || state == idl::kJobCancelled ||
         state == idl::kJobRefused;
}

std::string ProgressLine(const msg::JobProgressMsg& p) {
  std::ostringstream os;
  const int total = p.steps_total();
  const int done = std::clamp(total - p.step(), 0, total);
  os << p.state().to_string() << ", " << done << "/" << total << " steps";
  if (p.state().to_string() == idl::kJobTraining) {
    os << ", " << p.workers() << (p.workers() == 1 ? " worker" : " workers");
    if (std::isfinite(p.eta_s())) os << ", ~" << std::llround(p.eta_s()) << " s left";
  }
  if (p.message().size() != 0) os << ": " << p.message().to_string();
  return os.str();
}

void AddClientNodeOptions(CLI::App* app, dds::NodeOptions* node, std::string* log_level,
                          runtime::OutputOptions* output) {
  dds::AddNodeOptions(*app, node, log_level);
  runtime::AddOutputOptions(*app, output);
}

}  // namespace

CLI::App* AddSubmitCommand(CLI::App& cli, SubmitArgs* a) {
  CLI::App* s = cli.add_subcommand(
      "submit", "Send a job to the training service (powerflex-coordinator --service)");
  s->add_option("--config", a->config_path, "Config file (TOML); default: built-in defaults")
      ->check(CLI::ExistingFile);
  s->add_option("--cycle", a->cycle_path, "Drive cycle CSV")->required()->check(CLI::ExistingFile);
  s->add_option("--from", a->from_s, "Window start, s");
  s->add_option("--to", a->to_s, "Window end, s");
  s->add_option("--vehicle", a->vehicle, "Vehicle column k of an NGSIM platoon file");
  s->add_option("--resample-dt", a->resample_dt_s, "Resample the cycle to this step, s");
  s->add_option("--mode", a->mode, "Demand mode")
      ->check(CLI::IsMember({"fixed", "flexible"}))
      ->capture_default_str();
  s->add_option("--job", a->job_id, "Job id (default: <cycle>-<mode>)");
  s->add_option("--data-dir", a->data_dir, "Directory of the engine data (default: bundled)");
  s->add_flag("--wait", a->wait,
              "Follow the job until it ends: progress, then its summary (model_digest of the "
              "models received)");
  s->add_option("--connect-timeout", a->connect_timeout_s,
                "Seconds for a service to take the request")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  s->add_option("--timeout", a->timeout_s, "--wait: seconds for the job to end")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  AddClientNodeOptions(s, &a->node, &a->log_level, &a->output);
  s->footer(runtime::ExitCodesFooter(
      "; 1 also: the job failed or was cancelled, or no service took the request; 2 also: the "
      "service refused the job (the reason is printed)" +
      std::string(runtime::kExitSuspendedFooter)));
  return s;
}

CLI::App* AddJobsCommand(CLI::App& cli, JobsArgs* a) {
  CLI::App* j = cli.add_subcommand("jobs", "The training service's jobs: state, progress, ETA");
  j->add_option("--cancel", a->cancel, "Cancel this job");
  j->add_option("--listen", a->listen_s,
                 "Seconds to gather the service's reports once a service is found")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  j->add_option("--connect-timeout", a->connect_timeout_s,
                "Seconds to find a service, and (--cancel) for it to report the job cancelled")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  AddClientNodeOptions(j, &a->node, &a->log_level, &a->output);
  j->footer(runtime::ExitCodesFooter(runtime::kExitSuspendedFooter));
  return j;
}

int RunSubmit(const SubmitArgs& a, runtime::Reporter* rep) {
  const ProblemConfig loaded = a.config_path.empty() ? ProblemConfig{} : io::LoadConfigToml(a.config_path);
  ProblemConfig config = loaded;
  io::CycleLoadOptions copt;
  copt.vehicle = a.vehicle;
  copt.resample_dt_s = a.resample_dt_s;
  DriveCycle cycle = io::LoadDriveCycleCsv(a.cycle_path, copt);
  if (a.from_s || a.to_s) {
    cycle = cycle.Segment(a.from_s.value_or(0.0), a.to_s.value_or(cycle.Steps() * cycle.time_step_s));
  }
  const EngineMapData engine =
      io::LoadBundledEngine(a.data_dir.empty() ? io::DefaultDataDir() : a.data_dir);
  const Mode mode = a.mode == "fixed" ? Mode::kFixed : Mode::kFlexible;
  if (config.fuel_comp.in_objective && !config.fuel_comp.kappa_g_per_unit_soc) {
    // As the coordinator and `powerflex solve`: kappa is part of the objective, fitted here
    // once and sent with the job.
    const ResolvedKappa k = ResolveKappa(config, engine, cycle, std::nullopt, 1, [&] {
      rep->Note("fitting kappa with fixed-demand DP");
    });
    if (k.source != "fitted") {
      throw std::invalid_argument("fuel_comp.in_objective = true: kappa could not be fitted on "
                                  "this window; set fuel_comp.kappa_g_per_unit_soc");
    }
    config.fuel_comp.kappa_g_per_unit_soc = k.kappa_g_per_unit_soc;
  }
  // Checks a service would make, here first (VehicleModel checks the config and the cycle).
  const VehicleModel model(config, engine, cycle);
  const std::string job_id = a.job_id.empty() ? idl::DefaultJobId(cycle.name, a.mode) : a.job_id;
  if (!idl::IsValidId(job_id)) {
    throw std::invalid_argument("--job '" + job_id + "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  const std::uint64_t request_id = RandomRequestId();
  const msg::JobRequestMsg request =
      idl::ToSubmitRequest(request_id, "powerflex-submit", job_id, config, cycle, engine, mode);

  dds::PrepareServiceProcess();
  dds::NodeOptions node_options = a.node;
  node_options.name = "powerflex-client";
  node_options.read_served = a.wait;  // the models of a job that ended are in the served partition
  dds::Node node(node_options);
  auto writer = node.MakeWriter<msg::JobRequestMsg, msg::JobRequestMsgPubSubType>(idl::kJobRequestTopic);
  auto progress =
      node.MakeReader<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  std::unique_ptr<dds::Reader<msg::ModelMsg>> models;
  if (a.wait) models = node.MakeReader<msg::ModelMsg, msg::ModelMsgPubSubType>(idl::kModelTopic);
  // A service must be there to take it: the request is durable only while this writer lives.
  const auto t0 = Clock::now();
  while (writer->Matched() == 0) {
    if (Since(t0) > a.connect_timeout_s || runtime::StopRequested()) {
      rep->Error("powerflex submit",
                 "no training service on domain " + std::to_string(a.node.domain_id) +
                     ", prefix '" + a.node.topic_prefix + "' within " +
                     std::to_string(static_cast<int>(a.connect_timeout_s)) +
                     " s (start powerflex-coordinator --service)",
                 runtime::kExitFailure);
      return runtime::kExitFailure;
    }
    node.Wait(std::chrono::milliseconds(100));
  }
  if (!writer->Write(request)) throw std::runtime_error("could not write the job request");
  writer->raw()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
      static_cast<std::int32_t>(a.connect_timeout_s), 0));
  rep->Note("submitted job " + job_id + " (" + ToString(mode) + " demand, " +
            std::to_string(model.steps()) + " steps on " + cycle.name + ")");
  rep->Event("submitted", {{"job_id", job_id}, {"request_id", request_id}, {"steps", model.steps()}});

  // Follows the job: its progress, and (with --wait) its models, checked as a controller does.
  auto log = std::make_shared<spdlog::logger>("client", std::make_shared<spdlog::sinks::null_sink_mt>());
  runtime::DropCounter drops(log);
  service::JobIntakeOptions io_opt;
  io_opt.job_id = job_id;
  service::JobIntake intake(io_opt, &drops, log);
  idl::QueueInbox<msg::JobSpec> own_job;
  own_job.Push(request.job(), "self");
  intake.Poll({&own_job, nullptr, nullptr});
  std::string state;
  std::string last_line;
  msg::JobProgressMsg last;
  bool refused_seen = false;  // the newest state is a refusal, since refused_since
  Clock::time_point refused_since;
  const auto t_wait = Clock::now();
  // Without --wait: until the service has taken it (queued, or its first answer).
  while (!runtime::StopRequested()) {
    msg::JobProgressMsg p;
    std::string sender;
    while (progress->Take(&p, &sender)) {
      if (p.job_id().to_string() != job_id) continue;
      if (!idl::ValidateJobProgressMsg(p, job_id)) continue;
      last = p;
      state = p.state().to_string();
      const std::string line = ProgressLine(p);
      if (line != last_line) {
        last_line = line;
        const int total = p.steps_total();
        rep->Progress(runtime::ProgressEvent{"job " + job_id, std::clamp(total - p.step(), 0, total),
                                             std::max(1, total), line});
      }
    }
    if (models != nullptr) intake.Poll({nullptr, nullptr, models.get()});
    if (state == idl::kJobRefused) {
      // A refusal may answer an earlier request of this job id (job_progress is durable, and
      // arrives as soon as it matches, before the service has taken this request): it stands
      // once no newer state has come for kRefusalGraceS.
      if (!refused_seen) refused_since = Clock::now();
      refused_seen = true;
      if (Since(refused_since) >= kRefusalGraceS) break;
    } else {
      refused_seen = false;
      if (!a.wait && !state.empty()) break;
      if (a.wait && Terminal(state) &&
          (state != idl::kJobDone || intake.latest().Complete())) {
        break;
      }
    }
    if (Since(t_wait) > (a.wait ? a.timeout_s : a.connect_timeout_s)) {
      rep->Error("powerflex submit",
                 "job " + job_id + ": no " + (a.wait ? "end" : "answer") + " within " +
                     std::to_string(static_cast<int>(a.wait ? a.timeout_s : a.connect_timeout_s)) +
                     " s (last state: " + (state.empty() ? "none" : state) + ")",
                 runtime::kExitFailure);
      return runtime::kExitFailure;
    }
    node.Wait(std::chrono::milliseconds(100));
  }
  if (state == idl::kJobRefused) {
    rep->Error("powerflex submit", "job " + job_id + " refused: " + last.message().to_string(),
               runtime::kExitUsage);
    return runtime::kExitUsage;
  }
  nlohmann::json summary{{"job_id", job_id}, {"state", state}, {"steps", model.steps()}};
  if (last.message().size() != 0) summary["message"] = last.message().to_string();
  int rc = runtime::kExitOk;
  if (a.wait) {
    if (state == idl::kJobDone) {
      summary["model_digest"] = io::ModelSetDigest(intake.latest());
    } else {
      rc = runtime::kExitFailure;
    }
    summary["wait_s"] = Since(t_wait);
  }
  if (rep->human()) {
    rep->Note("job " + job_id + ": " + state +
              (summary.contains("model_digest") ? ", model_digest " + summary["model_digest"].get<std::string>()
                                                : std::string()));
  }
  rep->Summary(summary, rc);
  return rc;
}

int RunJobs(const JobsArgs& a, runtime::Reporter* rep) {
  if (!a.cancel.empty() && !idl::IsValidId(a.cancel)) {
    throw std::invalid_argument("--cancel '" + a.cancel + "' must be 1-64 characters of [A-Za-z0-9._-]");
  }
  dds::PrepareServiceProcess();
  dds::NodeOptions node_options = a.node;
  node_options.name = "powerflex-client";
  dds::Node node(node_options);
  auto progress =
      node.MakeReader<msg::JobProgressMsg, msg::JobProgressMsgPubSubType>(idl::kJobProgressTopic);
  std::unique_ptr<dds::Writer<msg::JobRequestMsg>> writer;
  if (!a.cancel.empty()) {
    writer = node.MakeWriter<msg::JobRequestMsg, msg::JobRequestMsgPubSubType>(idl::kJobRequestTopic);
  }
  const std::string where = "on domain " + std::to_string(a.node.domain_id) + ", prefix '" +
                            a.node.topic_prefix + "'";
  std::map<std::string, msg::JobProgressMsg> jobs;
  const auto take = [&] {
    msg::JobProgressMsg p;
    std::string sender;
    while (progress->Take(&p, &sender)) {
      if (!idl::ValidateJobProgressMsg(p, "")) continue;
      jobs[p.job_id().to_string()] = p;
    }
  };
  // A service first (its progress writer, and its request reader to cancel): the reports are
  // durable, so they arrive once matched, however long discovery took on a loaded machine.
  const auto t0 = Clock::now();
  while (progress->Matched() == 0 || (writer != nullptr && writer->Matched() == 0)) {
    if (Since(t0) > a.connect_timeout_s || runtime::StopRequested()) {
      rep->Error("powerflex jobs",
                 "no training service " + where + " within " +
                     std::to_string(static_cast<int>(a.connect_timeout_s)) +
                     " s (start powerflex-coordinator --service)",
                 runtime::kExitFailure);
      return runtime::kExitFailure;
    }
    node.Wait(std::chrono::milliseconds(100));
  }
  const auto t_matched = Clock::now();
  while (Since(t_matched) < a.listen_s && !runtime::StopRequested()) {
    take();
    node.Wait(std::chrono::milliseconds(100));
  }
  take();
  if (!a.cancel.empty()) {
    // Cancelled only when the service says so: the job's next report is terminal. A job that
    // had ended already is left as it is, and said so.
    const auto known = jobs.find(a.cancel);
    if (known != jobs.end() && Terminal(known->second.state().to_string())) {
      rep->Error("powerflex jobs",
                 "job " + a.cancel + " has already ended (" + known->second.state().to_string() +
                     "); nothing to cancel",
                 runtime::kExitFailure);
      return runtime::kExitFailure;
    }
    writer->Write(idl::ToCancelRequest(RandomRequestId(), "powerflex-jobs", a.cancel));
    writer->raw()->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(
        static_cast<std::int32_t>(a.connect_timeout_s), 0));
    rep->Note("cancel of job " + a.cancel + " sent");
    const auto t_sent = Clock::now();
    std::string state;
    while (!runtime::StopRequested()) {
      take();
      const auto it = jobs.find(a.cancel);
      if (it != jobs.end()) state = it->second.state().to_string();
      if (Terminal(state) || Since(t_sent) > a.connect_timeout_s) break;
      node.Wait(std::chrono::milliseconds(100));
    }
    if (state != idl::kJobCancelled) {
      rep->Error("powerflex jobs",
                 state.empty() ? "no service " + where + " reports a job " + a.cancel
                               : "job " + a.cancel + " was not cancelled: its state is " + state,
                 runtime::kExitFailure);
      return runtime::kExitFailure;
    }
    rep->Note("job " + a.cancel + " cancelled");
  }
  for (const auto& [id, p] : jobs) {
    const int total = p.steps_total();
    rep->Event("job", {{"job_id", id},
                       {"state", p.state().to_string()},
                       {"steps_done", std::clamp(total - p.step(), 0, total)},
                       {"steps_total", total},
                       {"workers", p.workers()},
                       {"eta_s", std::isfinite(p.eta_s()) ? nlohmann::json(p.eta_s()) : nlohmann::json()},
                       {"message", p.message().to_string()}});
    if (!rep->json()) {
      std::ostringstream os;
      os << std::left << std::setw(32) << id << " " << ProgressLine(p);
      runtime::Console::Get().Out(os.str());
    }
  }
  if (!rep->json() && jobs.empty()) runtime::Console::Get().Out("no jobs reported");
  rep->Summary({{"jobs", jobs.size()}}, runtime::kExitOk);
  return runtime::kExitOk;
}

}  // namespace powerflex::client
