// powerflex-controller: runs Algorithm 2 with a job's trained models received over DDS.
//
//   powerflex-controller --job ID --out DIR [--domain D] [--prefix P] [--qos FILE]
//       [--step-period S] [--timeout S]
//
// Exit codes: 0 done (feasible), 3 done but infeasible, 2 bad options, 1 failure or timeout,
// 130 stopped by SIGINT/SIGTERM before finishing.

#include <CLI/CLI.hpp>

#include "powerflex/dds/cli.h"
#include <iostream>

#include "powerflex/controller/controller_app.h"

int main(int argc, char** argv) {
  powerflex::controller::ControllerOptions o;
  CLI::App cli{"powerflex-controller: Algorithm 2 with models from the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-controller ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--job", o.job_id, "Job id")->required();
  cli.add_option("--out", o.out_dir, "Output directory (trajectory.csv, summary.json)")->required();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--step-period", o.step_period_s, "Wall-clock seconds per control step")->check(CLI::NonNegativeNumber)->capture_default_str();
  cli.add_option("--timeout", o.wait_timeout_s, "Give up waiting for the models after S s (0: never)")->check(CLI::NonNegativeNumber)->capture_default_str();
  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e) == 0 ? 0 : 2;
  }
  try {
    powerflex::dds::InstallSignalHandlers();
    return powerflex::controller::RunController(o);
  } catch (const std::invalid_argument& e) {
    std::cerr << "powerflex-controller: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "powerflex-controller: " << e.what() << "\n";
    return 1;
  }
}
