// powerflex-controller: runs Algorithm 2 with a job's trained models received over DDS, or
// (--online) drives a whole cycle with receding-horizon jobs it submits to the training
// service as it drives.
//
//   powerflex-controller --job ID --out DIR [--domain D] [--prefix P] [--qos FILE]
//       [--step-period S] [--timeout S] [--health-file PATH] [--quiet] [--json]
//       [--log-level L] [--options FILE]
//   powerflex-controller --online --out DIR [--cycle FILE] [--from S --to S] [--config FILE]
//       [--mode M] [--horizon S] [--renew S] [--time-scale X] [--plan-noise F]
//       [--plan-seed N] [--job-prefix P] [--threads N] [--connect-timeout S] [DDS options]
//
// Exit codes: 0 done (feasible), 3 done but infeasible, 2 bad options, 1 failure or timeout,
// 130 stopped by SIGINT/SIGTERM before finishing, 75 suspended for longer than its DDS peers
// wait (runtime::kExitSuspended: start it again).

#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>
#include <optional>
#include <random>
#include <sstream>

#include "powerflex/controller/controller_app.h"
#include "powerflex/controller/online_app.h"
#include "powerflex/dds/cli.h"
#include "powerflex/dds/log.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/runtime/cli.h"
#include "powerflex/runtime/health.h"
#include "powerflex/runtime/process.h"

namespace {

struct OnlineArgs {
  bool online = false;
  std::string cycle_path;   // default: the bundled UDDS
  std::optional<double> from_s, to_s;
  std::string config_path;  // default: the built-in defaults
  std::string data_dir;
  std::string mode = "flexible";
  double horizon_s = 60.0;
  double renew_s = 20.0;
};

// Seconds as a whole number of steps of dt, or a usage error naming the option.
int Steps(const std::string& option, double seconds, double dt) {
  const double steps = seconds / dt;
  if (!(steps >= 1.0) || std::abs(steps - std::round(steps)) > 1e-9) {
    std::ostringstream os;
    os << option << " " << seconds << ": must be a positive whole number of time steps (dt = "
       << dt << " s)";
    throw std::invalid_argument(os.str());
  }
  return static_cast<int>(std::round(steps));
}

}  // namespace

int main(int argc, char** argv) {
  namespace runtime = powerflex::runtime;
  namespace io = powerflex::io;
  powerflex::controller::ControllerOptions o;
  powerflex::controller::OnlineControllerOptions on;
  OnlineArgs a;
  CLI::App cli{"powerflex-controller: Algorithm 2 with models from the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-controller ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--job", o.job_id, "Job id (not with --online)");
  cli.add_option("--out", o.out_dir, "Output directory (trajectory.csv, summary.json)")->required();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--step-period", o.step_period_s, "Wall-clock seconds per control step")->check(CLI::NonNegativeNumber)->capture_default_str();
  cli.add_option("--timeout", o.wait_timeout_s, "Give up waiting for the models after S s (0: never)")->check(CLI::NonNegativeNumber)->capture_default_str();
  auto* online = cli.add_flag("--online", a.online,
                              "Drive a whole cycle with receding-horizon jobs submitted to the "
                              "training service as it drives (docs/user-guide.md, \"Online\")");
  const auto only_online = [&](CLI::Option* opt) { return opt->needs(online); };
  only_online(cli.add_option("--cycle", a.cycle_path, "--online: the road (default: the bundled UDDS)")->check(CLI::ExistingFile));
  only_online(cli.add_option("--from", a.from_s, "--online: the road's window start, s"));
  only_online(cli.add_option("--to", a.to_s, "--online: the road's window end, s"));
  only_online(cli.add_option("--config", a.config_path, "--online: the jobs' config (default: built-in defaults)")->check(CLI::ExistingFile));
  only_online(cli.add_option("--data-dir", a.data_dir, "--online: the engine data (default: bundled)"));
  only_online(cli.add_option("--mode", a.mode, "--online: demand mode")
                  ->check(CLI::IsMember({"fixed", "flexible"}))->capture_default_str());
  only_online(cli.add_option("--horizon", a.horizon_s, "--online: plan horizon H, s")->capture_default_str());
  only_online(cli.add_option("--renew", a.renew_s, "--online: a new horizon every T s")->capture_default_str());
  only_online(cli.add_option("--time-scale", on.time_scale, "--online: drive seconds per wall second (1: real time)")
                  ->check(CLI::Range(1e-3, 1000.0))->capture_default_str());
  only_online(cli.add_option("--plan-noise", on.online.plan_noise,
                             "--online: std of each plan's relative speed error H s ahead (0.1: 10 %; 0: the recorded speed)")
                  ->check(CLI::Range(0.0, 1.0))->capture_default_str());
  std::string horizon_end = "value";
  only_online(cli.add_option("--horizon-end", horizon_end,
                             "--online: an intermediate horizon's terminal cost: value (only the "
                             "charge it leaves, at kappa) or drive-penalty (the drive's psi)")
                  ->check(CLI::IsMember({"value", "drive-penalty"}))->capture_default_str());
  only_online(cli.add_option("--plan-seed", on.online.plan_seed, "--online: seed of the plans' errors")->capture_default_str());
  only_online(cli.add_option("--job-prefix", on.job_prefix, "--online: horizon r is job PREFIX-hr (default: online-<random>)"));
  only_online(cli.add_option("--threads", on.threads, "--online: threads of the decisions and R(k)")
                  ->check(CLI::Range(1, 1024))->capture_default_str());
  only_online(cli.add_option("--connect-timeout", on.connect_timeout_s, "--online: seconds for a training service to be there")
                  ->check(CLI::PositiveNumber)->capture_default_str());
  powerflex::runtime::ProcessOptions p;
  powerflex::runtime::AddProcessOptions(cli, &p);
  cli.footer(runtime::ExitCodesFooter(", 3 done but infeasible, 130 stopped by SIGINT/SIGTERM "
                                      "before finishing" +
                                      std::string(runtime::kExitSuspendedFooter)));
  if (const int rc = runtime::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  o.log_level = p.EffectiveLogLevel(o.log_level);
  runtime::Reporter reporter(p.output.Mode(), "controller");
  o.reporter = &reporter;
  return runtime::RunMain("powerflex-controller", reporter, [&] {
    if (!a.online && o.job_id.empty()) throw std::invalid_argument("--job is required (or --online)");
    if (a.online && !o.job_id.empty()) throw std::invalid_argument("--job: not with --online (see --job-prefix)");
    if (a.online) {
      on.node = o.node;
      on.log_level = o.log_level;
      on.out_dir = o.out_dir;
      on.reporter = &reporter;
      const std::string data = a.data_dir.empty() ? io::DefaultDataDir() : a.data_dir;
      on.config = a.config_path.empty() ? powerflex::ProblemConfig{} : io::LoadConfigToml(a.config_path);
      on.road = io::LoadDriveCycleCsv(a.cycle_path.empty() ? data + "/cycle_udds.csv" : a.cycle_path);
      if (a.from_s || a.to_s) {
        on.road = on.road.Segment(a.from_s.value_or(0.0),
                                  a.to_s.value_or(on.road.Steps() * on.road.time_step_s));
      }
      on.engine = io::LoadBundledEngine(data);
      on.mode = a.mode == "fixed" ? powerflex::Mode::kFixed : powerflex::Mode::kFlexible;
      on.horizon_end = horizon_end == "value" ? powerflex::HorizonEnd::kValue
                                              : powerflex::HorizonEnd::kDrivePenalty;
      on.online.horizon_steps = Steps("--horizon", a.horizon_s, on.config.time_step_s);
      on.online.renew_steps = Steps("--renew", a.renew_s, on.config.time_step_s);
      if (on.job_prefix.empty()) {
        std::random_device rd;
        std::ostringstream id;
        id << "online-" << std::hex << (rd() & 0xffffffu);
        on.job_prefix = id.str();
      }
      powerflex::runtime::HealthFile health(p.health_file, "controller", on.job_prefix);
      on.health = &health;
      powerflex::dds::PrepareServiceProcess();
      return powerflex::controller::RunOnlineController(on);
    }
    powerflex::runtime::HealthFile health(p.health_file, "controller", o.job_id);
    o.health = &health;
    powerflex::dds::PrepareServiceProcess();
    return powerflex::controller::RunController(o);  // ~HealthFile writes "stopped"
  });
}
