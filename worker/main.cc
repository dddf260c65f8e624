// powerflex-worker: computes Bellman targets for a coordinator over DDS.
//
//   powerflex-worker --id ID [--threads N] [--domain D] [--prefix P] [--qos FILE] [--job JOB]
//       [--health-file PATH] [--quiet] [--json] [--log-level L] [--options FILE]
//
// Exit codes: 0 stopped by SIGINT/SIGTERM, 2 bad options, 1 a failure (message on stderr),
// 75 suspended for longer than its DDS peers wait (runtime::kExitSuspended: start it again).

#include <unistd.h>

#include <CLI/CLI.hpp>

#include <iostream>

#include "powerflex/runtime/cli.h"
#include "powerflex/dds/cli.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/log.h"
#include "powerflex/runtime/process.h"

#include "powerflex/worker/worker_app.h"

int main(int argc, char** argv) {
  namespace runtime = powerflex::runtime;
  powerflex::worker::WorkerOptions o;
  o.worker_id = "w" + std::to_string(getpid());
  CLI::App cli{"powerflex-worker: Bellman targets for the powerflex coordinator"};
  cli.set_version_flag("--version", std::string("powerflex-worker ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--id", o.worker_id, "Worker id, unique per domain and prefix")->capture_default_str();
  cli.add_option("--threads", o.threads, "OpenMP threads")->check(CLI::Range(1, 256))->capture_default_str();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--job", o.job_id, "Serve only this job id (default: every job announced)");
  cli.add_option("--cache-jobs", o.cache_max_jobs, "Jobs whose inputs are held at most (the least recently used idle one is evicted for a new one, once that is validated)")->check(CLI::Range(1, 100000))->capture_default_str();
  std::size_t cache_mib = o.cache_max_bytes >> 20;
  cli.add_option("--cache-mib", cache_mib, "Memory for the jobs' inputs (R(k), networks), MiB")->check(CLI::Range(1, 1 << 24))->capture_default_str();
  powerflex::runtime::ProcessOptions p;
  powerflex::runtime::AddProcessOptions(cli, &p);
  cli.footer(runtime::ExitCodesFooter(std::string(runtime::kExitSuspendedFooter) +
                                      "; stopped by SIGINT/SIGTERM is 0"));
  if (const int rc = runtime::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  o.cache_max_bytes = cache_mib << 20;
  o.log_level = p.EffectiveLogLevel(o.log_level);
  runtime::Reporter reporter(p.output.Mode(), "worker");
  o.reporter = &reporter;
  return runtime::RunMain("powerflex-worker", reporter, [&] {
    powerflex::runtime::HealthFile health(p.health_file, "worker", o.worker_id);
    o.health = &health;
    powerflex::dds::PrepareServiceProcess();
    powerflex::worker::WorkerApp worker(o);
    worker.Run();
    return runtime::kExitOk;  // ~HealthFile writes "stopped"
  });
}
