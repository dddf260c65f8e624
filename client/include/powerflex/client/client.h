#pragma once
// The training service's client commands of the `powerflex` tool (they speak DDS, the rest of
// the tool does not): `powerflex submit` sends a job to a service (powerflex-coordinator
// --service) on the job_request topic and, with --wait, follows its progress and checks the
// models it receives; `powerflex jobs` lists the jobs a service reports on job_progress, and
// cancels one with --cancel.

#include <CLI/CLI.hpp>

#include <optional>
#include <string>

#include "powerflex/dds/node.h"
#include "powerflex/runtime/cli.h"
#include "powerflex/runtime/console.h"

namespace powerflex::client {

struct SubmitArgs {
  dds::NodeOptions node;
  std::string log_level = "warn";
  std::string config_path;  ///< empty: the built-in defaults
  std::string cycle_path;
  std::optional<double> from_s, to_s;
  std::optional<int> vehicle;
  std::optional<double> resample_dt_s;
  std::string mode = "flexible";
  std::string job_id;
  std::string data_dir;     ///< the engine data (default: bundled)
  bool wait = false;
  double connect_timeout_s = 30.0;  ///< for a service to take the request
  double timeout_s = 3600.0;        ///< --wait: for the job to end
  runtime::OutputOptions output;
};
struct JobsArgs {
  dds::NodeOptions node;
  std::string log_level = "warn";
  std::string cancel;        ///< a job to cancel
  double listen_s = 2.0;     ///< how long to gather the service's reports, once matched
  double connect_timeout_s = 30.0;  ///< to find a service; --cancel: for it to answer
  runtime::OutputOptions output;
};

/// The subcommands and their options.
CLI::App* AddSubmitCommand(CLI::App& cli, SubmitArgs* args);
CLI::App* AddJobsCommand(CLI::App& cli, JobsArgs* args);

/// Exit codes: 0 submitted (with --wait: trained), 1 the job failed or was cancelled, or no
/// service took the request in time, 2 bad input or the service refused the job (the message
/// says why).
int RunSubmit(const SubmitArgs& args, runtime::Reporter* reporter);
/// Prints one line per job (or one JSON event per job with --json); 0, or 1 when no service
/// answers, or --cancel names a job the service does not report cancelled (unknown, or ended
/// already).
int RunJobs(const JobsArgs& args, runtime::Reporter* reporter);

}  // namespace powerflex::client
