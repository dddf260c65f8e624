// powerflex-worker: computes Bellman targets for a coordinator over DDS.
//
//   powerflex-worker --id ID [--threads N] [--domain D] [--prefix P] [--qos FILE] [--job JOB]
//
// Exit codes: 0 stopped by SIGINT/SIGTERM, 2 bad options, 1 a failure (message on stderr).

#include <unistd.h>

#include <CLI/CLI.hpp>

#include "powerflex/dds/cli.h"
#include <iostream>

#include "powerflex/worker/worker_app.h"

int main(int argc, char** argv) {
  powerflex::worker::WorkerOptions o;
  o.worker_id = "w" + std::to_string(getpid());
  CLI::App cli{"powerflex-worker: Bellman targets for the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-worker ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--id", o.worker_id, "Worker id, unique per domain and prefix")->capture_default_str();
  cli.add_option("--threads", o.threads, "OpenMP threads")->check(CLI::Range(1, 256))->capture_default_str();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--job", o.job_id, "Serve only this job id");
  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e) == 0 ? 0 : 2;
  }
  try {
    powerflex::dds::InstallSignalHandlers();
    powerflex::worker::WorkerApp app(o);
    app.Run();
    return 0;
  } catch (const std::invalid_argument& e) {
    std::cerr << "powerflex-worker: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "powerflex-worker: " << e.what() << "\n";
    return 1;
  }
}
