#pragma once
// `powerflex solve`: one method on one cycle window, with the outputs scripts rely on.
// Shared by the CLI, the experiment runner and (later) the service's controller.

#include <functional>
#include <map>
#include <optional>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include <memory>
#include <vector>

#include "powerflex/app/progress.h"
#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/ecms.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex::app {

/// kDp: exact grid DP; kAdp: the paper's ADP; kEcms: charge-sustaining ECMS (core/ecms.h),
/// fixed demand only.
enum class Method { kDp, kAdp, kEcms };
/// "dp", "adp", "ecms".
const char* ToString(Method method);

/// The digest of what a method's result depends on (summary.json's "method_config_digest"):
/// io::ConfigDigest of the config, with the [adp] section at its defaults for kDp and kEcms,
/// which read none of it. So `--resume` keeps a suite's DP and ECMS runs across a change of
/// ADP settings.
std::string MethodConfigDigest(const ProblemConfig& config, Method method);

/// Exact tails (SolveExactTail, AdpOptions::exact_tail_steps) shared by the ADP runs of one
/// window: a tail depends on the config, the cycle and the mode but not on adp.seed, so the
/// suite's seeds of a window solve it once (the models are the same bits). Keyed by the mode
/// and the digests of the cycle and of the config with adp.seed cleared, so a run of another
/// problem solves its own. Holds the tails until destroyed (the flexible tail of M steps
/// takes M x about 7.5 MB at the default grid). Not thread-safe.
class ExactTailCache {
 public:
  using Tail = std::shared_ptr<const DpValueFunction>;
  /// The tail under `key`, else solve() kept under it. *reused: whether it was kept before.
  Tail GetOrSolve(const std::string& key, const std::function<Tail()>& solve, bool* reused);
  std::size_t size() const { return tails_.size(); }

 private:
  std::map<std::string, Tail> tails_;
};

/// Everything a solve needs, already loaded.
struct SolveInputs {
  ProblemConfig config;
  DriveCycle cycle;          ///< already cut to the window
  EngineMapData engine;
  Mode mode = Mode::kFlexible;
  Method method = Method::kDp;
  int threads = 0;           ///< ParallelFor convention: <= 0 all cores
  EcmsOptions ecms;          ///< kEcms only: the lambda bisection
  /// kappa to use when the config has none (e.g. fitted once by the experiment); unset and
  /// absent from the config: fitted here with FitKappa.
  std::optional<double> kappa_g_per_unit_soc;
  /// kAdp only: exact tails shared with other runs (ExactTailCache); null: solved here.
  std::shared_ptr<ExactTailCache> exact_tails;
};

/// Progress reports go here, unthrottled (app::Reporter throttles); empty = quiet.
using ProgressSink = std::function<void(const ProgressEvent& event)>;

struct SolveOutput {
  RolloutResult rollout;
  std::vector<ReachReport> reach_reports;     ///< k = 0 .. N
  std::vector<AdpStepReport> adp_reports;     ///< ADP only, k = N-1 .. 0
  std::shared_ptr<AdpModelSet> model_set;     ///< ADP only
  nlohmann::json summary;   ///< the summary.json object
};

/// Runs the method and builds the summary (does not write files). Throws
/// std::invalid_argument for kEcms with flexible demand or invalid inputs.ecms, before any work.
SolveOutput Solve(const SolveInputs& inputs, const ProgressSink& progress = {});

/// kappa of Eq. (37) for a run and where it came from: "config", "given"
/// (SolveInputs::kappa_g_per_unit_soc), "fitted" (FitKappa with fixed-demand DP, here) or
/// "unavailable (fit failed)" (then 0).
struct ResolvedKappa {
  double kappa_g_per_unit_soc = 0.0;
  std::string source;
};
ResolvedKappa ResolveKappa(const SolveInputs& inputs, const ProgressSink& progress = {});

/// The summary.json object of a finished run (kappa: `kappa` when given, else as
/// ResolveKappa resolves it). wall_s is left to the caller.
nlohmann::json BuildSummary(const SolveInputs& inputs, const VehicleModel& model,
                            const ReachableSets& reach, const RolloutResult& rollout,
                            std::size_t value_memory_bytes, const nlohmann::json& method_info,
                            const ProgressSink& progress = {},
                            const ResolvedKappa* kappa = nullptr);

/// Writes trajectory.csv and summary.json into dir (created if needed). Throws
/// std::runtime_error naming the path on failure.
void WriteSolveOutputs(const std::string& dir, const SolveOutput& output);

/// Writes trajectory.csv for a rollout (columns: t_s, v_mps, dx_m, dv_mps, soc, w_e_rad_s,
/// T_e_Nm, P_e_W, P_batt_W, dT_Nm, fuel_cum_g).
void WriteTrajectoryCsv(const std::string& path, const RolloutResult& rollout);

/// fits.csv: the header line and one row per ADP step (with '\n').
std::string FitsCsvHeader();
std::string FitsCsvRow(const AdpStepReport& report);
/// reach.csv: R(k) size per step, k = 0 .. N.
std::string ReachCsv(const std::vector<ReachReport>& reports);

/// Loads the bundled engine data from a data directory.
EngineMapData LoadBundledEngine(const std::string& data_dir);

/// The data directory: $POWERFLEX_DATA_DIR, else the installed share dir, else the source
/// tree's data/ (compiled in).
std::string DefaultDataDir();

/// Peak resident set size of this process, bytes.
long long PeakRssBytes();

/// The paper's Table 1 columns for a set of summaries, as aligned text.
std::string FormatResultsTable(const std::vector<nlohmann::json>& summaries);

}  // namespace powerflex::app
