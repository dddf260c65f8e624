// powerflex: command-line tool. `powerflex solve ...` runs one method on one drive-cycle
// window and writes trajectory.csv and summary.json; `powerflex plot RUN_DIR... [--out DIR]`
// draws the paper's figures from run directories (tools/plot/powerflex_plot.py, which it
// execs with its arguments unchanged).
//
// Exit codes: 0 done (feasible), 2 bad usage or input (message names what and where),
// 3 done but infeasible (no admissible control sequence reaches the terminal set),
// 1 any other failure. --quiet: errors only; --json: one JSON object per line on stdout
// (powerflex/runtime/console.h); --options FILE: options from TOML ([solve], [experiment]).
// `powerflex experiment --suite FILE [--quick] [--resume] [--gate]` runs the benchmark suite
// (powerflex/app/suite.h) and, with --gate, exits 4 when a quality-gate criterion fails.

#ifdef POWERFLEX_WITH_CLIENT
#include "powerflex/client/client.h"
#endif
#include <CLI/CLI.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "powerflex/runtime/cli.h"
#include "powerflex/app/experiment.h"
#include "powerflex/app/solve.h"
#include "powerflex/app/suite.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/process.h"
#include "powerflex/io/errors.h"
#include "powerflex/io/suite_loader.h"

namespace {

struct SolveArgs {
  std::string config_path;
  std::string cycle_path;
  std::optional<double> from_s;
  std::optional<double> to_s;
  std::optional<int> vehicle;
  std::optional<double> resample_dt_s;
  std::string mode = "flexible";
  std::string method = "dp";
  std::string out_dir;
  std::string data_dir;
  int threads = 0;
  powerflex::runtime::OutputOptions output;
};

powerflex::app::ProgressSink SinkFor(powerflex::runtime::Reporter* reporter) {
  if (reporter->mode() == powerflex::runtime::OutputMode::kQuiet) return {};
  return [reporter](const powerflex::runtime::ProgressEvent& e) { reporter->Progress(e); };
}

int RunSolveCommand(const SolveArgs& a, powerflex::runtime::Reporter* reporter) {
  using namespace powerflex;
  app::SolveInputs in;
  in.config = a.config_path.empty() ? ProblemConfig{} : io::LoadConfigToml(a.config_path);
  io::CycleLoadOptions copt;
  copt.vehicle = a.vehicle;
  copt.resample_dt_s = a.resample_dt_s;
  DriveCycle cycle = io::LoadDriveCycleCsv(a.cycle_path, copt);
  if (a.from_s || a.to_s) {
    cycle = cycle.Segment(a.from_s.value_or(0.0),
                          a.to_s.value_or(cycle.Steps() * cycle.time_step_s));
  }
  in.cycle = cycle;
  in.engine = io::LoadBundledEngine(a.data_dir.empty() ? io::DefaultDataDir() : a.data_dir);
  in.mode = a.mode == "fixed" ? Mode::kFixed : Mode::kFlexible;
  in.method = a.method == "adp"    ? app::Method::kAdp
              : a.method == "ecms" ? app::Method::kEcms
                                   : app::Method::kDp;
  in.threads = a.threads;
  const app::SolveOutput out = app::Solve(in, SinkFor(reporter));
  io::WriteRunOutputs(a.out_dir, out);
  const int rc = out.rollout.feasible ? runtime::kExitOk : runtime::kExitInfeasible;
  nlohmann::json summary = out.summary;
  summary["out"] = a.out_dir;
  reporter->Summary(summary, rc);
  if (reporter->human()) {
    std::cout << io::FormatResultsTable({out.summary}) << std::flush;
    reporter->Note("wrote " + a.out_dir + "/trajectory.csv and summary.json");
  }
  return rc;
}

struct ExperimentArgs {
  std::string config_path;
  std::string out_dir;  // default: out/experiment, with --suite out/suite
  std::string data_dir;
  int threads = 0;
  std::string suite_path;
  bool quick = false;
  bool resume = false;
  bool gate = false;
  std::optional<int> seeds;
  powerflex::runtime::OutputOptions output;
};

std::string FindPlotScript();

// Draws the suite's figures with the plot script in a child process (its stdout goes to our
// stderr, so --json stdout stays JSON only). Never a failure: a missing python3, script or
// matplotlib is a note.
void PlotSuite(const std::string& out_dir, powerflex::runtime::Reporter* reporter) {
  const std::string script = FindPlotScript();
  if (script.empty()) {
    reporter->Note("note: no figures: powerflex_plot.py not found (set POWERFLEX_PLOT_SCRIPT)");
    return;
  }
  const char* env_python = std::getenv("POWERFLEX_PYTHON");
  const std::string python =
      env_python != nullptr && *env_python != '\0' ? env_python : "/usr/bin/python3";
  if (::access(python.c_str(), X_OK) != 0) {
    reporter->Note("note: no figures: " + python + " not found (set POWERFLEX_PYTHON)");
    return;
  }
  const std::string plots = out_dir + "/plots";
  std::vector<std::string> argv_s{python, script, "--suite", out_dir, "--out", plots, "--quiet"};
  std::vector<char*> argv_c;
  for (std::string& arg : argv_s) argv_c.push_back(arg.data());
  argv_c.push_back(nullptr);
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    reporter->Note(std::string("note: no figures: fork failed: ") + std::strerror(errno));
    return;
  }
  if (pid == 0) {
    ::dup2(STDERR_FILENO, STDOUT_FILENO);
    ::execv(python.c_str(), argv_c.data());
    ::_exit(127);
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    reporter->Note("figures: " + plots + "/suite_fuel.png, suite_spread.png (and .svg)");
  } else {
    reporter->Note("note: no figures (" + python + " " + script +
                   " failed, see above; missing matplotlib: apt-get install python3-matplotlib)");
  }
}

int RunSuiteCommand(const ExperimentArgs& a, powerflex::runtime::Reporter* reporter) {
  using namespace powerflex;
  app::SuiteOptions opt;
  opt.spec = io::LoadSuiteToml(a.suite_path);
  opt.config = a.config_path.empty() ? ProblemConfig{} : io::LoadConfigToml(a.config_path);
  opt.config_source = a.config_path.empty() ? "built-in defaults" : a.config_path;
  opt.data_dir = a.data_dir.empty() ? io::DefaultDataDir() : a.data_dir;
  opt.out_dir = a.out_dir.empty() ? "out/suite" : a.out_dir;
  opt.threads = a.threads;
  opt.quick = a.quick;
  opt.resume = a.resume;
  opt.seeds = a.seeds;
  const app::SuiteResult result = app::RunSuite(
      opt, SinkFor(reporter), [reporter](const std::string& line) { reporter->Note(line); });
  const bool failed_gate = a.gate && !result.gate.AllPass();
  const int rc = failed_gate ? app::kExitGateFailed : runtime::kExitOk;
  // The plot script writes to stderr: end the status line first.
  if (reporter->mode() == runtime::OutputMode::kTerminal) runtime::Console::Get().EndStatus();
  PlotSuite(opt.out_dir, reporter);
  reporter->Summary({{"out", opt.out_dir},
                     {"results_md", opt.out_dir + "/results.md"},
                     {"results_json", opt.out_dir + "/results.json"},
                     {"runs", result.runs},
                     {"resumed", result.resumed},
                     {"gate_passed", result.gate.passed},
                     {"gate_evaluated", result.gate.evaluated},
                     {"gate_all_pass", result.gate.AllPass()}},
                    rc);
  if (reporter->human()) {
    std::cout << result.markdown << std::flush;
    reporter->Note("wrote " + opt.out_dir + "/results.md and results.json; quality gate: " +
                   std::to_string(result.gate.passed) + " of " +
                   std::to_string(result.gate.evaluated) + " criteria pass" +
                   (failed_gate ? " (exit 4, --gate)" : ""));
  }
  return rc;
}

int RunExperimentCommand(const ExperimentArgs& a, powerflex::runtime::Reporter* reporter) {
  using namespace powerflex;
  if (!a.suite_path.empty()) return RunSuiteCommand(a, reporter);
  app::ExperimentOptions opt;
  opt.config = a.config_path.empty() ? ProblemConfig{} : io::LoadConfigToml(a.config_path);
  opt.data_dir = a.data_dir.empty() ? io::DefaultDataDir() : a.data_dir;
  opt.out_dir = a.out_dir.empty() ? "out/experiment" : a.out_dir;
  opt.threads = a.threads;
  opt.windows = app::DefaultExperimentWindows();
  const std::string table = app::RunExperiment(opt, SinkFor(reporter));
  reporter->Summary({{"out", opt.out_dir}, {"results_md", opt.out_dir + "/results.md"},
                     {"results_json", opt.out_dir + "/results.json"}},
                    runtime::kExitOk);
  if (reporter->human()) {
    std::cout << table << std::flush;
    reporter->Note("wrote " + opt.out_dir + "/results.md and results.json");
  }
  return runtime::kExitOk;
}

// The plot script: $POWERFLEX_PLOT_SCRIPT, else next to this binary, else the installed share
// directory, else the source tree. Empty when none exists.
std::string FindPlotScript() {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("POWERFLEX_PLOT_SCRIPT"); env != nullptr && *env != '\0') {
    return env;
  }
  std::vector<fs::path> candidates;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    candidates.push_back(exe.parent_path() / "powerflex_plot.py");
    candidates.push_back(exe.parent_path().parent_path() /
                         "share/powerflex/plot/powerflex_plot.py");
  }
  candidates.emplace_back(POWERFLEX_INSTALL_PLOT_SCRIPT);
  candidates.emplace_back(POWERFLEX_SOURCE_PLOT_SCRIPT);
  for (const fs::path& p : candidates) {
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return {};
}

// Replaces this process with `python3 powerflex_plot.py args...`; returns only on failure.
int ExecPlot(const std::vector<std::string>& args) {
  const std::string script = FindPlotScript();
  if (script.empty()) {
    std::cerr << "powerflex plot: cannot find powerflex_plot.py (looked next to the binary, in "
              << POWERFLEX_INSTALL_PLOT_SCRIPT << " and " << POWERFLEX_SOURCE_PLOT_SCRIPT
              << "; set POWERFLEX_PLOT_SCRIPT)\n";
    return 1;
  }
  // Debian's interpreter by default: python3-matplotlib is installed for it.
  const char* env_python = std::getenv("POWERFLEX_PYTHON");
  const std::string python =
      env_python != nullptr && *env_python != '\0' ? env_python : "/usr/bin/python3";
  std::vector<std::string> argv_s{python, script};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv_c;
  for (std::string& a : argv_s) argv_c.push_back(a.data());
  argv_c.push_back(nullptr);
  ::execv(python.c_str(), argv_c.data());
  std::cerr << "powerflex plot: cannot run " << python << " " << script << ": "
            << std::strerror(errno) << " (set POWERFLEX_PYTHON)\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  namespace app = powerflex::app;
  namespace runtime = powerflex::runtime;
  CLI::App cli{"powerflex: energy management of autonomous hybrids with flexible power demand"};
  cli.set_version_flag("--version", std::string("powerflex ") + POWERFLEX_VERSION_STRING);
  cli.require_subcommand(1);
  // Options of the subcommands also from a file: [solve] / [experiment] sections.
  runtime::AddOptionsFile(cli);
  cli.footer(runtime::ExitCodesFooter(
      ", 3 done but infeasible (solve), 4 a quality-gate criterion failed (experiment --suite "
      "--gate)"));
  SolveArgs a;
  CLI::App* solve = cli.add_subcommand("solve", "Run one method on one drive-cycle window");
  solve->add_option("--config", a.config_path, "Config file (TOML); default: built-in defaults")
      ->check(CLI::ExistingFile);
  solve->add_option("--cycle", a.cycle_path, "Drive cycle CSV (time_s,speed_mps or NGSIM)")
      ->required()
      ->check(CLI::ExistingFile);
  solve->add_option("--from", a.from_s, "Window start, s");
  solve->add_option("--to", a.to_s, "Window end, s");
  solve->add_option("--vehicle", a.vehicle, "Vehicle column k of an NGSIM platoon file");
  solve->add_option("--resample-dt", a.resample_dt_s, "Resample the cycle to this step, s");
  solve->add_option("--mode", a.mode, "Demand mode")->check(CLI::IsMember({"fixed", "flexible"}));
  solve->add_option("--method", a.method,
                    "Method: dp (exact grid DP), adp (the paper's ADP), ecms (charge-sustaining "
                    "ECMS, lambda by bisection to end at the initial SoC; --mode fixed only)")
      ->check(CLI::IsMember({"dp", "adp", "ecms"}));
  solve->add_option("--out", a.out_dir, "Output directory")->required();
  solve->add_option("--data-dir", a.data_dir, "Directory of the engine data (default: bundled)");
  solve->add_option("--threads", a.threads, "OpenMP threads (0: all cores)")
      ->check(CLI::NonNegativeNumber);
  runtime::AddOutputOptions(*solve, &a.output);
  solve->footer(runtime::ExitCodesFooter(", 3 done but infeasible (no admissible control sequence "
                                     "reaches the terminal set)"));
  ExperimentArgs ex;
  CLI::App* experiment = cli.add_subcommand(
      "experiment",
      "The paper's Table 1 on the bundled data (ADP and DP, fixed and flexible); with --suite "
      "the benchmark suite and its quality gate");
  experiment->add_option("--config", ex.config_path, "Config file (TOML)")->check(CLI::ExistingFile);
  experiment->add_option("--out", ex.out_dir,
                         "Output directory (default: out/experiment, with --suite out/suite)");
  experiment->add_option("--data-dir", ex.data_dir, "Directory of the bundled data");
  experiment->add_option("--threads", ex.threads, "OpenMP threads (0: all cores)")
      ->check(CLI::NonNegativeNumber);
  CLI::Option* suite_opt =
      experiment
          ->add_option("--suite", ex.suite_path,
                       "Run the benchmark suite of this file (configs/suite.toml): every window "
                       "with DP, ADP for every seed and ECMS, results.md with the quality gate")
          ->check(CLI::ExistingFile);
  experiment->add_flag("--quick", ex.quick, "Only the suite's quick windows, with quick_seeds")
      ->needs(suite_opt);
  experiment
      ->add_flag("--resume", ex.resume,
                 "Skip runs whose summary.json in --out has the same config (as far as the "
                 "method reads it: DP and ECMS ignore [adp]), cycle, seed, mode and method "
                 "(kappa.json: the same whole config)")
      ->needs(suite_opt);
  experiment
      ->add_flag("--gate", ex.gate, "Exit 4 when a quality-gate criterion fails (see results.md)")
      ->needs(suite_opt);
  experiment->add_option("--seeds", ex.seeds, "Use only the first N seeds of the suite's list")
      ->check(CLI::PositiveNumber)
      ->needs(suite_opt);
  runtime::AddOutputOptions(*experiment, &ex.output);
  experiment->footer(runtime::ExitCodesFooter(
      ", 4 the suite completed but a quality-gate criterion failed (--suite --gate)"));
  // Everything after `plot` goes to the script unparsed (its own --help lists the options).
  CLI::App* plot = cli.add_subcommand(
      "plot", "Figures (PNG, SVG) from run directories: plot RUN_DIR... [--out DIR]");
  plot->set_help_flag();
  plot->allow_extras();
  plot->prefix_command();
#ifdef POWERFLEX_WITH_CLIENT
  powerflex::client::SubmitArgs submit_args;
  CLI::App* submit = powerflex::client::AddSubmitCommand(cli, &submit_args);
  powerflex::client::JobsArgs jobs_args;
  CLI::App* jobs = powerflex::client::AddJobsCommand(cli, &jobs_args);
#endif
  if (const int rc = runtime::ParseCommandLine(cli, argc, argv); rc >= 0) return rc;
  const runtime::OutputOptions* output = *solve ? &a.output : &ex.output;
  std::string role = *solve ? "solve" : "experiment";
#ifdef POWERFLEX_WITH_CLIENT
  if (*submit) {
    output = &submit_args.output;
    role = "submit";
  }
  if (*jobs) {
    output = &jobs_args.output;
    role = "jobs";
  }
#endif
  runtime::Reporter reporter(output->Mode(), role);
  return runtime::RunMain("powerflex", reporter, [&] {
#ifdef POWERFLEX_WITH_CLIENT
    if (*submit) return powerflex::client::RunSubmit(submit_args, &reporter);
    if (*jobs) return powerflex::client::RunJobs(jobs_args, &reporter);
#endif
    if (*solve) return RunSolveCommand(a, &reporter);
    if (*experiment) return RunExperimentCommand(ex, &reporter);
    if (*plot) return ExecPlot(plot->remaining());
    return runtime::kExitOk;
  });
}
