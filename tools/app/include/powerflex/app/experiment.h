#pragma once
// `powerflex experiment`: the paper's Table 1 on our data. For each window: kappa is fitted
// once (fixed-demand DP, see fuel_compensation.h) and used for all four runs: flexible ADP,
// fixed ADP, flexible DP (the optimum), fixed DP.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "powerflex/app/solve.h"

namespace powerflex::app {

/// One drive-cycle window of the experiment.
struct ExperimentWindow {
  std::string label;         ///< e.g. "NGSIM I-80 lane 1, leader"
  std::string file;          ///< file name inside the data directory
  std::optional<int> vehicle;
  std::optional<double> resample_dt_s;
  std::optional<double> from_s;
  std::optional<double> to_s;
};

/// The documented default windows: both NGSIM platoon leaders (whole files, resampled to 1 s),
/// UDDS 190-250 s and the real-world highway trace 710-770 s (the windows of highest wheel
/// energy, so the engine has to run; see docs/results.md).
std::vector<ExperimentWindow> DefaultExperimentWindows();

struct ExperimentOptions {
  ProblemConfig config;
  std::string data_dir;
  std::string out_dir;
  int threads = 0;
  std::vector<ExperimentWindow> windows;
};

/// Runs everything, writes out_dir/<window>/<mode>-<method>/ outputs, out_dir/results.json and
/// out_dir/results.md, and returns the Markdown table.
std::string RunExperiment(const ExperimentOptions& options, const ProgressSink& progress);

/// The Markdown table for a set of result rows (see results.json).
std::string FormatExperimentTable(const nlohmann::json& results);

/// The directory name of a window: its label in lower case, every run of other characters
/// than letters and digits one '-' ("UDDS 190-250 s" -> "udds-190-250-s").
std::string WindowSlug(const std::string& label);

}  // namespace powerflex::app
