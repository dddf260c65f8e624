// powerflex-controller: runs Algorithm 2 with a job's trained models received over DDS.
//
//   powerflex-controller --job ID --out DIR [--domain D] [--prefix P] [--qos FILE]
//       [--step-period S] [--timeout S] [--health-file PATH] [--quiet] [--json]
//       [--log-level L] [--options FILE]
//
// Exit codes: 0 done (feasible), 3 done but infeasible, 2 bad options, 1 failure or timeout,
// 130 stopped by SIGINT/SIGTERM before finishing.

#include <CLI/CLI.hpp>

#include <iostream>

#include "powerflex/app/cli_common.h"
#include "powerflex/dds/cli.h"
#include "powerflex/dds/health.h"
#include "powerflex/dds/log.h"

#include "powerflex/controller/controller_app.h"

int main(int argc, char** argv) {
  namespace app = powerflex::app;
  powerflex::controller::ControllerOptions o;
  CLI::App cli{"powerflex-controller: Algorithm 2 with models from the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-controller ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--job", o.job_id, "Job id")->required();
  cli.add_option("--out", o.out_dir, "Output directory (trajectory.csv, summary.json)")->required();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--step-period", o.step_period_s, "Wall-clock seconds per control step")->check(CLI::NonNegativeNumber)->capture_default_str();
  cli.add_option("--timeout", o.wait_timeout_s, "Give up waiting for the models after S s (0: never)")->check(CLI::NonNegativeNumber)->capture_default_str();
  powerflex::dds::ProcessOptions p;
  powerflex::dds::AddProcessOptions(cli, &p);
  cli.footer(app::ExitCodesFooter(", 3 done but infeasible, 130 stopped by SIGINT/SIGTERM "
                                  "before finishing"));
  if (const int rc = app::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  o.log_level = p.EffectiveLogLevel(o.log_level);
  app::Reporter reporter(p.output.Mode(), "controller");
  o.reporter = &reporter;
  try {
    powerflex::dds::HealthFile health(p.health_file, "controller", o.job_id);
    o.health = &health;
    powerflex::dds::RouteFastDdsLogToStderr();  // stdout: results and --json only
    powerflex::dds::InstallSignalHandlers();
    return powerflex::controller::RunController(o);  // ~HealthFile writes "stopped"
  } catch (const std::invalid_argument& e) {
    reporter.Error("powerflex-controller", e.what(), app::kExitUsage);
    return app::kExitUsage;
  } catch (const std::exception& e) {
    reporter.Error("powerflex-controller", e.what(), app::kExitFailure);
    return app::kExitFailure;
  }
}
