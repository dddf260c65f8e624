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

#include "powerflex/runtime/cli.h"
#include "powerflex/dds/cli.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/log.h"
#include "powerflex/runtime/process.h"

#include "powerflex/controller/controller_app.h"

int main(int argc, char** argv) {
  namespace runtime = powerflex::runtime;
  powerflex::controller::ControllerOptions o;
  CLI::App cli{"powerflex-controller: Algorithm 2 with models from the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-controller ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--job", o.job_id, "Job id")->required();
  cli.add_option("--out", o.out_dir, "Output directory (trajectory.csv, summary.json)")->required();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--step-period", o.step_period_s, "Wall-clock seconds per control step")->check(CLI::NonNegativeNumber)->capture_default_str();
  cli.add_option("--timeout", o.wait_timeout_s, "Give up waiting for the models after S s (0: never)")->check(CLI::NonNegativeNumber)->capture_default_str();
  powerflex::runtime::ProcessOptions p;
  powerflex::runtime::AddProcessOptions(cli, &p);
  cli.footer(runtime::ExitCodesFooter(", 3 done but infeasible, 130 stopped by SIGINT/SIGTERM "
                                  "before finishing"));
  if (const int rc = runtime::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  o.log_level = p.EffectiveLogLevel(o.log_level);
  runtime::Reporter reporter(p.output.Mode(), "controller");
  o.reporter = &reporter;
  return runtime::RunMain("powerflex-controller", reporter, [&] {
    powerflex::runtime::HealthFile health(p.health_file, "controller", o.job_id);
    o.health = &health;
    powerflex::dds::PrepareServiceProcess();
    return powerflex::controller::RunController(o);  // ~HealthFile writes "stopped"
  });
}
