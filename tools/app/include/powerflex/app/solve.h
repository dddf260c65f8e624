#pragma once
// `powerflex solve`: one method on one cycle window, with the outputs scripts rely on.
// Shared by the CLI and the experiment runner; the outputs' format is io/run_outputs.h.

#include <functional>
#include <map>
#include <optional>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include <memory>
#include <vector>

#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/ecms.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/engine_map.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/console.h"

namespace powerflex::app {

using runtime::ProgressEvent;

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

/// Progress reports go here, unthrottled (runtime::Reporter throttles); empty = quiet.
using ProgressSink = std::function<void(const ProgressEvent& event)>;

/// What Solve returns (io::WriteRunOutputs writes it).
using SolveOutput = io::RunOutputs;

/// Runs the method and builds the summary (does not write files). Throws
/// std::invalid_argument for kEcms with flexible demand or invalid inputs.ecms, before any work.
SolveOutput Solve(const SolveInputs& inputs, const ProgressSink& progress = {});

/// kappa of Eq. (37) for a run (powerflex::ResolveKappa of the inputs: the config's, else
/// SolveInputs::kappa_g_per_unit_soc, else fitted here, with a "kappa" progress event first).
ResolvedKappa ResolveKappa(const SolveInputs& inputs, const ProgressSink& progress = {});

/// The run identity of summary.json for the inputs' mode and method.
io::RunIdentity RunIdentityOf(const SolveInputs& inputs);

}  // namespace powerflex::app
