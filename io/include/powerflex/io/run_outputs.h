#pragma once
// The outputs of one run, as `powerflex solve`, the experiment, the coordinator and the
// controller write them: summary.json (BuildRunSummary), trajectory.csv, reach.csv, fits.csv,
// model_set.json (WriteRunOutputs), and the results table (the paper's Table 1 columns).

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "powerflex/core/adp.h"
#include "powerflex/core/config.h"
#include "powerflex/core/controller.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex::io {

/// What a run produced.
struct RunOutputs {
  RolloutResult rollout;
  std::vector<ReachReport> reach_reports;  ///< k = 0 .. N
  std::vector<AdpStepReport> adp_reports;  ///< ADP only, k = N-1 .. 0
  std::shared_ptr<AdpModelSet> model_set;  ///< ADP only
  nlohmann::json summary;                  ///< the summary.json object
};

/// Which run a summary describes.
struct RunIdentity {
  Mode mode = Mode::kFlexible;
  std::string method;                ///< "dp", "adp", "ecms"
  std::string method_config_digest;  ///< the digest of what the method's result depends on
};

/// What every summary.json of a drive has: mode, method, cycle, steps, the terminal state and
/// penalty, fuel and Fuel_comp by Eq. (37) with `kappa`, feasibility, the digests.
nlohmann::json BuildDriveSummary(const ProblemConfig& config, const DriveCycle& cycle,
                                 const RunIdentity& run, const RolloutResult& rollout,
                                 const ResolvedKappa& kappa);

/// The summary.json object of a finished run (BuildDriveSummary and the method's), Fuel_comp by Eq. (37) with `kappa`. Leaves
/// wall_s and peak_rss_bytes to the caller (the process knows them).
nlohmann::json BuildRunSummary(const ProblemConfig& config, const DriveCycle& cycle,
                               const RunIdentity& run, const VehicleModel& model,
                               const ReachableSets& reach, const RolloutResult& rollout,
                               std::size_t value_memory_bytes, const nlohmann::json& method_info,
                               const ResolvedKappa& kappa);

/// Writes trajectory.csv, reach.csv, fits.csv (ADP), model_set.json (ADP) and summary.json
/// into dir (created if needed). Throws std::runtime_error naming the path on failure.
void WriteRunOutputs(const std::string& dir, const RunOutputs& output);

/// Writes trajectory.csv for a rollout (columns: t_s, v_mps, dx_m, dv_mps, soc, w_e_rad_s,
/// T_e_Nm, P_e_W, P_batt_W, dT_Nm, fuel_cum_g).
void WriteTrajectoryCsv(const std::string& path, const RolloutResult& rollout);

/// fits.csv: the header line and one row per ADP step (with '\n').
std::string FitsCsvHeader();
std::string FitsCsvRow(const AdpStepReport& report);
/// reach.csv: R(k) size per step, k = 0 .. N.
std::string ReachCsv(const std::vector<ReachReport>& reports);

/// The paper's Table 1 columns for a set of summaries, as aligned text.
std::string FormatResultsTable(const std::vector<nlohmann::json>& summaries);

}  // namespace powerflex::io
