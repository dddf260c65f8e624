// powerflex-coordinator: trains a job's ADP models with the workers on the DDS domain.
//
//   powerflex-coordinator --cycle FILE [--config FILE] [--from S --to S] [--vehicle K]
//       [--resample-dt S] [--mode fixed|flexible] [--job ID] --job-dir DIR [--domain D]
//       [--prefix P] [--qos FILE] [--task-size N] [--model-version V] [--exit-when-done]
//       [--max-samples-per-step N] [--max-tasks-per-step N] [--max-params N] [--max-steps N]
//       [--health-file PATH] [--quiet] [--json] [--log-level L] [--options FILE]
//
// Restarted on the same --job-dir, it resumes from the checkpoints steps/phi_k.json.
//
// Exit codes: 0 done (or stopped after finishing), 2 bad options or input, 1 failure, 75
// suspended for longer than its DDS peers wait (runtime::kExitSuspended: start it again).

#include <CLI/CLI.hpp>

#include <iostream>

#include "powerflex/runtime/cli.h"
#include "powerflex/dds/cli.h"
#include "powerflex/runtime/health.h"
#include "powerflex/dds/log.h"

#include "powerflex/core/fuel_compensation.h"
#include "powerflex/coordinator/coordinator_app.h"
#include "powerflex/coordinator/service_app.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/runtime/process.h"

int main(int argc, char** argv) {
  using namespace powerflex;
  coordinator::CoordinatorOptions o;
  std::string config_path, cycle_path, mode = "flexible", data_dir;
  std::optional<double> from_s, to_s, resample;
  std::optional<int> vehicle;
  int task_size = o.scheduler.task_size;
  CLI::App cli{"powerflex-coordinator: distributed ADP training over DDS"};
  cli.set_version_flag("--version", std::string("powerflex-coordinator ") + POWERFLEX_VERSION_STRING);
  cli.add_option("--config", config_path, "Config file (TOML)")->check(CLI::ExistingFile);
  cli.add_option("--cycle", cycle_path, "Drive cycle CSV (the one job; not with --service)")->check(CLI::ExistingFile);
  cli.add_option("--from", from_s, "Window start, s");
  cli.add_option("--to", to_s, "Window end, s");
  cli.add_option("--vehicle", vehicle, "Vehicle column of an NGSIM platoon file");
  cli.add_option("--resample-dt", resample, "Resample the cycle to this step, s");
  cli.add_option("--mode", mode, "Demand mode")->check(CLI::IsMember({"fixed", "flexible"}))->capture_default_str();
  cli.add_option("--job", o.job_id, "Job id (default: <cycle>-<mode>)");
  cli.add_option("--job-dir,--out", o.job_dir,
                 "Job directory (checkpoints, summary.json, model_set.json, fits.csv)");
  bool service_mode = false;
  coordinator::ServiceOptions so;
  cli.add_flag("--service", service_mode,
               "Run as the long-running training service: jobs come from the job_request topic "
               "(powerflex submit), several at once over the workers, their directories under "
               "--state-dir");
  cli.add_option("--state-dir", so.state_dir, "--service: where each job's directory is (jobs/<id>/)");
  cli.add_option("--max-running", so.max_running, "--service: jobs trained at once")
      ->check(CLI::Range(1, 1000))->capture_default_str();
  cli.add_option("--max-queued", so.max_queued, "--service: jobs waiting to start; more are refused")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  cli.add_option("--retain-finished", so.retain_finished,
                 "--service: jobs ended (done, failed or cancelled) whose inputs and models stay "
                 "served to late joiners, the ones that ended last; an older job is served "
                 "again when submitted again")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  powerflex::dds::AddNodeOptions(cli, &o.node, &o.log_level);
  cli.add_option("--data-dir", data_dir, "Directory of the engine data (default: bundled)");
  cli.add_option("--threads", o.threads, "Threads for R(k) and, with --fit-on coordinator, the fits (the models do not depend on it; with workers on the same cores set OMP_WAIT_POLICY=passive)")->check(CLI::Range(1, 256))->capture_default_str();
  cli.add_option("--task-size", task_size, "States per task")->check(CLI::Range(1, 100000))->capture_default_str();
  cli.add_option("--model-version", o.model_version, "Version of the published models")->check(CLI::PositiveNumber)->capture_default_str();
  double deadline_s = 30.0;
  cli.add_option("--task-deadline", deadline_s, "Seconds before an unanswered task is re-assigned")
      ->check(CLI::PositiveNumber)->capture_default_str();
  cli.add_option("--worker-lease", o.worker_lease_s, "Seconds without heartbeat before a worker is lost")->capture_default_str();
  cli.add_option("--max-samples-per-step", o.limits.max_samples_per_step,
                 "Refuse a job with more samples per step")->capture_default_str();
  cli.add_option("--max-tasks-per-step", o.limits.max_tasks_per_step,
                 "Refuse a job with more tasks per step")->capture_default_str();
  cli.add_option("--max-params", o.limits.max_params,
                 "Refuse a job whose networks have more parameters")->capture_default_str();
  cli.add_option("--max-steps", o.limits.max_steps, "Refuse a job with more steps")->capture_default_str();
  std::string fit_on = "workers";
  cli.add_option("--fit-on", fit_on,
                 "Who fits each step: workers (one task per ensemble member) or coordinator "
                 "(the models are the same bits either way)")
      ->check(CLI::IsMember({"workers", "coordinator"}))->capture_default_str();
  cli.add_flag("--exit-when-done", o.exit_when_done, "Exit after writing the job directory");
  powerflex::runtime::ProcessOptions p;
  powerflex::runtime::AddProcessOptions(cli, &p);
  cli.footer(runtime::ExitCodesFooter(runtime::kExitSuspendedFooter));
  if (const int rc = runtime::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  o.log_level = p.EffectiveLogLevel(o.log_level);
  runtime::Reporter reporter(p.output.Mode(), "coordinator");
  o.reporter = &reporter;
  return runtime::RunMain("powerflex-coordinator", reporter, [&] {
    if (service_mode) {
      if (!cycle_path.empty() || !o.job_dir.empty() || !config_path.empty()) {
        throw std::invalid_argument(
            "--service takes its jobs from the job_request topic: no --cycle, --config or "
            "--job-dir (use --state-dir)");
      }
      so.node = o.node;
      so.threads = o.threads;
      so.scheduler = o.scheduler;
      so.scheduler.task_size = task_size;
      so.scheduler.task_deadline = std::chrono::duration_cast<powerflex::service::Duration>(
          std::chrono::duration<double>(deadline_s));
      so.limits = o.limits;
      so.worker_lease_s = o.worker_lease_s;
      so.log_level = o.log_level;
      so.reporter = &reporter;
      powerflex::runtime::HealthFile health(p.health_file, "coordinator", "service");
      so.health = &health;
      powerflex::dds::PrepareServiceProcess();
      coordinator::ServiceApp app(so);
      return app.Run();
    }
    if (cycle_path.empty()) throw std::invalid_argument("--cycle is required (or --service)");
    if (o.job_dir.empty()) throw std::invalid_argument("--job-dir is required (or --service)");
    o.config = config_path.empty() ? ProblemConfig{} : io::LoadConfigToml(config_path);
    io::CycleLoadOptions copt;
    copt.vehicle = vehicle;
    copt.resample_dt_s = resample;
    o.cycle = io::LoadDriveCycleCsv(cycle_path, copt);
    if (from_s || to_s) {
      o.cycle = o.cycle.Segment(from_s.value_or(0.0), to_s.value_or(o.cycle.Steps() * o.cycle.time_step_s));
    }
    o.engine = io::LoadBundledEngine(data_dir.empty() ? io::DefaultDataDir() : data_dir);
    o.mode = mode == "fixed" ? Mode::kFixed : Mode::kFlexible;
    if (o.config.fuel_comp.in_objective && !o.config.fuel_comp.kappa_g_per_unit_soc) {
      // kappa is part of this objective: fitted here, once, and sent with the job, so that
      // workers and controllers solve the same problem (as `powerflex solve` does).
      const ResolvedKappa k =
          ResolveKappa(o.config, o.engine, o.cycle, std::nullopt, o.threads, [&] {
            reporter.Progress({"kappa", 0, 0, "fitting kappa with fixed-demand DP"});
          });
      if (k.source != "fitted") {
        throw std::invalid_argument(
            "fuel_comp.in_objective = true: kappa could not be fitted on this window; set "
            "fuel_comp.kappa_g_per_unit_soc");
      }
      o.config.fuel_comp.kappa_g_per_unit_soc = k.kappa_g_per_unit_soc;
    }
    o.scheduler.task_size = task_size;
    o.fits_on_workers = fit_on == "workers";
    o.scheduler.task_deadline = std::chrono::duration_cast<powerflex::service::Duration>(
        std::chrono::duration<double>(deadline_s));
    if (o.job_id.empty()) {
      o.job_id = idl::DefaultJobId(o.cycle.name, mode);
    }
    powerflex::runtime::HealthFile health(p.health_file, "coordinator", o.job_id);
    o.health = &health;
    powerflex::dds::PrepareServiceProcess();
    coordinator::CoordinatorApp app(o);
    return app.Run();  // ~HealthFile writes "stopped"
  });
}
