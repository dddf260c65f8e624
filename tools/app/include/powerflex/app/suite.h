#pragma once
// `powerflex experiment --suite FILE`: the benchmark suite and quality gate of the trained
// controller (configs/suite.toml; the file format is io/suite_loader.h).
//
// For each window: kappa is fitted once (fixed-demand DP, fuel_compensation.h) and used for
// every run; then, as the suite's `methods` say, fixed and flexible DP (the optimum of the
// discretised problem), fixed ECMS, and fixed and flexible ADP for every seed (adp.seed).
// Outputs in the out directory:
//   <window-slug>/kappa.json                          the kappa fit (reused by --resume)
//   <window-slug>/<mode>-<method>[-seed<N>]/          io::WriteRunOutputs of each run
//   results.json   every run's summary, the kappa fits, per-window aggregates, the gate
//   results.md     the aggregate table and the quality-gate table
// results.json and results.md are rewritten after every window (marked partial until the
// last), so a long run can be read while it goes on.

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "powerflex/app/solve.h"
#include "powerflex/core/config.h"
#include "powerflex/io/suite_loader.h"

namespace powerflex::app {

/// Exit code of `powerflex experiment --suite ... --gate` when a gate criterion fails.
inline constexpr int kExitGateFailed = 4;

/// Fuel_comp of one method and demand mode in one window over its runs (the seeds for ADP).
struct FuelStats {
  int runs = 0;         ///< runs aggregated
  int feasible = 0;     ///< runs that met the terminal set; only these enter mean/min/max
  double mean_g = 0.0;  ///< mean Fuel_comp, g (NaN when feasible == 0; so are the next four)
  double min_g = 0.0;
  double max_g = 0.0;
  double spread_g = 0.0;          ///< max - min, g
  double spread_percent = 0.0;    ///< 100 spread / mean (NaN when the mean is 0)
  bool terminal_met_all = false;  ///< runs > 0 and every run met the terminal set
};

/// True if the run reached the terminal set: "feasible" is true and terminal_dx_m,
/// terminal_dv_mps, terminal_soc (fields of summary.json) lie in the terminal box of `bounds`
/// (1e-9 slack). A summary without these fields has not.
bool TerminalSetMet(const nlohmann::json& summary, const ProblemBounds& bounds);

/// Mean, min, max and spread of fuel_comp_g over the summaries that met the terminal set.
FuelStats AggregateFuel(const std::vector<nlohmann::json>& summaries, const ProblemBounds& bounds);

/// The gate's tolerances. "P % or G g" means max(P % of the reference, G g).
struct GateOptions {
  /// Flexible ADP <= fixed ADP + max(this % of fixed ADP, flex_vs_fixed_g), seed by seed.
  double flex_vs_fixed_percent = 0.5;
  double flex_vs_fixed_g = 0.05;
  /// |flexible ADP - flexible DP| <= max(this % of DP, flex_adp_vs_dp_g), every seed.
  double flex_adp_vs_dp_percent = 3.0;
  double flex_adp_vs_dp_g = 0.1;
  /// |suite mean of flexible ADP - suite mean of flexible DP| <= this % of the DP mean.
  double flex_adp_vs_dp_suite_percent = 1.0;
  /// |fixed ADP - fixed DP| <= this % of DP, every seed.
  double fixed_adp_vs_dp_percent = 1.0;
  /// ADP seed spread (max - min) <= max(this % of the mean, spread_g), each demand mode.
  double spread_percent = 1.0;
  double spread_g = 0.05;
};

/// What the gate needs of one window. Per-seed vectors are parallel to `seeds`; an empty
/// optional is a run that is missing or did not meet the terminal set.
struct GateWindowInput {
  std::string label;
  std::vector<std::uint64_t> seeds;
  std::vector<std::optional<double>> adp_fixed_g;
  std::vector<std::optional<double>> adp_flexible_g;
  bool has_adp = false;  ///< the suite ran ADP
  bool has_dp = false;   ///< the suite ran DP
  std::optional<double> dp_fixed_g;
  std::optional<double> dp_flexible_g;
  int runs = 0;               ///< every run of the window (all methods)
  int runs_terminal_met = 0;  ///< of which met the terminal set
};

/// The gate criteria, in the order of the quality-gate table.
inline constexpr const char* kGateFlexLeFixed = "flexible_adp_le_fixed_adp";
inline constexpr const char* kGateFlexAdpVsDp = "flexible_adp_vs_dp";
inline constexpr const char* kGateFixedAdpVsDp = "fixed_adp_vs_dp";
inline constexpr const char* kGateSpreadFixed = "seed_spread_fixed_adp";
inline constexpr const char* kGateSpreadFlexible = "seed_spread_flexible_adp";
inline constexpr const char* kGateTerminal = "terminal_set_met";
inline constexpr const char* kGateSuiteMean = "flexible_adp_vs_dp_suite_mean";

/// One criterion on one window (or, for kGateSuiteMean, on the whole suite: window "suite").
struct GateCheck {
  std::string window;
  std::string criterion;
  bool evaluated = false;  ///< false: not applicable (method not run, a single seed)
  bool pass = false;
  /// tolerance - measured at the worst seed, g (>= 0 passes; the terminal criterion: met
  /// runs - all runs). NaN when a value is missing.
  double margin_g = 0.0;
  std::string detail;  ///< the measured values, e.g. "worst seed 3: 48.24 g vs 52.21 g + 0.26 g"
};

struct GateReport {
  std::vector<GateCheck> checks;
  int evaluated = 0;
  int passed = 0;
  bool AllPass() const { return passed == evaluated; }
};

/// Evaluates every criterion of GateOptions on every window, then the suite mean (over the
/// windows, each window's mean over seeds; it fails if a window lacks a flexible ADP or DP
/// value). A criterion that needs a missing or non-terminal run fails.
GateReport EvaluateGate(const std::vector<GateWindowInput>& windows,
                        const GateOptions& options = {});

/// Rebuilds the gate input of every window from a results.json object (see RunSuite).
std::vector<GateWindowInput> GateInputsFromResults(const nlohmann::json& results);

/// The gate report as JSON ({"checks": [...], "evaluated", "passed", "all_pass"}).
nlohmann::json GateToJson(const GateReport& report);

/// results.md from a results.json object: the aggregate table, the quality-gate table (the
/// gate evaluated with `options` on GateInputsFromResults) and the summary line.
std::string FormatSuiteMarkdown(const nlohmann::json& results, const GateOptions& options = {});

struct SuiteOptions {
  io::SuiteSpec spec;
  ProblemConfig config;       ///< the problem (adp.seed is set per run)
  std::string config_source;  ///< for the record ("built-in defaults" or the path)
  std::string data_dir;
  std::string out_dir;
  int threads = 0;           ///< ParallelFor convention: <= 0 all cores
  bool quick = false;        ///< only the quick windows, with quick_seeds
  bool resume = false;       ///< skip runs whose summary.json matches (RunSuite)
  std::optional<int> seeds;  ///< use only the first N seeds of the selected list
  GateOptions gate;
};

struct SuiteResult {
  nlohmann::json results;  ///< what results.json holds
  std::string markdown;    ///< what results.md holds
  GateReport gate;
  int runs = 0;     ///< runs in the suite
  int resumed = 0;  ///< of which were taken from an earlier run (--resume)
};

/// A window of the suite with its cycle loaded and cut.
struct PreparedWindow {
  io::SuiteWindowSpec spec;
  std::string slug;  ///< directory name, from the label
  DriveCycle cycle;
};

/// The windows selected by options.quick, each cycle loaded and cut, every problem checked
/// before any run starts: a missing data file, a bad vehicle column, a window outside the
/// cycle or two labels with one directory name is an io::LoadError naming the suite file,
/// the window and the key. Also checks that every method of the suite is available.
std::vector<PreparedWindow> PrepareSuiteWindows(const SuiteOptions& options);

/// The seeds the run uses (seeds or quick_seeds, cut by options.seeds; std::invalid_argument
/// when N is not in 1..size).
std::vector<std::uint64_t> SelectedSeeds(const SuiteOptions& options);

/// Runs the suite (see the file comment). --resume: a run is skipped when its directory
/// holds a summary.json with the same config digest (adp.seed and kappa included), cycle
/// digest, mode and method as this run would have; kappa.json is reused when its config and
/// cycle digests match. `progress`: one phase "suite", done/total in thousandths of the
/// estimated work, the message "run i of n: window, method, mode, seed". `note`: one line
/// per finished run (human output), may be empty.
SuiteResult RunSuite(const SuiteOptions& options, const ProgressSink& progress,
                     const std::function<void(const std::string&)>& note);

}  // namespace powerflex::app
