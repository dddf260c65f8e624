#include "powerflex/io/run_outputs.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "powerflex/io/atomic_file.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/model_set_io.h"

namespace powerflex::io {

nlohmann::json BuildDriveSummary(const ProblemConfig& config, const DriveCycle& cycle,
                                 const RunIdentity& run, const RolloutResult& ro,
                                 const ResolvedKappa& k) {
  const double kappa = k.kappa_g_per_unit_soc;  // Eq. (37)
  const State x0 = InitialState(config, run.mode);
  nlohmann::json s;
  s["mode"] = ToString(run.mode);
  s["method"] = run.method;
  s["cycle"] = cycle.name;
  s["steps"] = cycle.Steps();
  s["dt_s"] = config.time_step_s;
  s["initial_soc"] = x0.soc;
  s["terminal_dx_m"] = ro.terminal.dx_m;
  s["terminal_dv_mps"] = ro.terminal.dv_mps;
  s["terminal_soc"] = ro.terminal.soc;
  s["terminal_penalty_g"] = std::isfinite(ro.terminal_penalty_g) ? ro.terminal_penalty_g : -1.0;
  s["fuel_g"] = ro.fuel_g;
  s["fuel_comp_g"] = CompensatedFuel_g(ro.fuel_g, kappa, ro.terminal.soc, x0.soc);
  s["kappa_g_per_unit_soc"] = kappa;
  s["kappa_source"] = k.source;
  s["feasible"] = ro.feasible;
  if (!ro.feasible) s["reason"] = ro.reason;
  s["config_digest"] = ConfigDigest(config);
  s["method_config_digest"] = run.method_config_digest;
  s["cycle_digest"] = CycleDigest(cycle);
  return s;
}

nlohmann::json BuildRunSummary(const ProblemConfig& config, const DriveCycle& cycle,
                               const RunIdentity& run, const VehicleModel& model,
                               const ReachableSets& reach, const RolloutResult& ro,
                               std::size_t value_memory, const nlohmann::json& method_info,
                               const ResolvedKappa& k) {
  nlohmann::json s = BuildDriveSummary(config, cycle, run, ro, k);
  const ReachReport r0 = reach.Report(0);
  s["value_memory_bytes"] = value_memory;
  for (auto it = method_info.begin(); it != method_info.end(); ++it) s[it.key()] = it.value();
  s["reach_r0_cells"] = r0.cells;
  s["reach_r0_area_m_mps"] = r0.area_m_mps;
  s["reach_r0_soc"] = {r0.soc_min, r0.soc_max};
  s["engine_torque_scale"] = model.engine().scale();
  return s;
}

void WriteTrajectoryCsv(const std::string& path, const RolloutResult& ro) {
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  f << "t_s,v_mps,dx_m,dv_mps,soc,w_e_rad_s,T_e_Nm,P_e_W,P_batt_W,dT_Nm,fuel_cum_g\n";
  f << std::setprecision(10);
  for (const TrajectoryPoint& p : ro.trajectory) {
    f << p.t_s << ',' << p.v_mps << ',' << p.x.dx_m << ',' << p.x.dv_mps << ',' << p.x.soc << ','
      << p.u.w_e_rad_s << ',' << p.T_e_Nm << ',' << p.P_e_W << ',' << p.P_batt_W << ','
      << p.u.dT_Nm << ',' << p.fuel_cum_g << '\n';
  }
  if (!f) throw std::runtime_error(path + ": write failed");
}

std::string FitsCsvHeader() {
  return "step,samples,dropped,iterations,termination,train_rmse_g,holdout_rmse_g,"
         "effective_params,target_min_g,target_mean_g,target_max_g,targets_s,fit_s\n";
}

std::string FitsCsvRow(const AdpStepReport& r) {
  std::ostringstream f;
  f << std::setprecision(10) << r.step << ',' << r.samples << ',' << r.dropped << ','
    << r.fit.iterations << ',' << ToString(r.fit.termination) << ',' << r.fit.train_rmse << ','
    << r.fit.holdout_rmse << ',' << r.fit.effective_params << ',' << r.target_min << ','
    << r.target_mean << ',' << r.target_max << ',' << r.targets_s << ',' << r.fit_s << '\n';
  return f.str();
}

std::string ReachCsv(const std::vector<ReachReport>& reports) {
  std::ostringstream f;
  f << "step,cells,area_m_mps,mean_soc_width,volume,soc_min,soc_max\n" << std::setprecision(10);
  for (const ReachReport& r : reports) {
    f << r.step << ',' << r.cells << ',' << r.area_m_mps << ',' << r.mean_soc_width << ','
      << r.volume << ',' << r.soc_min << ',' << r.soc_max << '\n';
  }
  return f.str();
}

void WriteRunOutputs(const std::string& dir, const RunOutputs& output) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error(dir + ": cannot create directory: " + ec.message());
  WriteTrajectoryCsv(dir + "/trajectory.csv", output.rollout);
  WriteFileAtomically(dir + "/reach.csv", ReachCsv(output.reach_reports));
  if (!output.adp_reports.empty()) {
    std::string fits = FitsCsvHeader();
    for (auto it = output.adp_reports.rbegin(); it != output.adp_reports.rend(); ++it) {
      fits += FitsCsvRow(*it);
    }
    WriteFileAtomically(dir + "/fits.csv", fits);
  }
  if (output.model_set) {
    SaveModelSetJson(dir + "/model_set.json", *output.model_set,
                     output.summary.value("config_digest", ""),
                     output.summary.value("cycle_digest", ""));
  }
  // Last, and whole: a run directory with a summary is a finished run (the suite's --resume).
  WriteFileAtomically(dir + "/summary.json", output.summary.dump(2) + "\n");
}

std::string FormatResultsTable(const std::vector<nlohmann::json>& rows) {
  std::ostringstream os;
  os << std::left << std::setw(28) << "cycle" << std::setw(10) << "mode" << std::setw(7)
     << "method" << std::right << std::setw(10) << "dx_N (m)" << std::setw(12) << "dv_N (m/s)"
     << std::setw(11) << "SoC_N (%)" << std::setw(11) << "fuel (g)" << std::setw(15)
     << "fuel_comp (g)" << std::setw(9) << "wall (s)" << "\n";
  for (const nlohmann::json& s : rows) {
    const bool flexible = s.value("mode", "") == "flexible";
    os << std::left << std::setw(28) << s.value("cycle", "?") << std::setw(10)
       << s.value("mode", "?") << std::setw(7) << s.value("method", "?") << std::right
       << std::fixed;
    if (!s.value("feasible", false)) {
      os << "  infeasible: " << s.value("reason", "") << "\n";
      continue;
    }
    if (flexible) {
      os << std::setw(10) << std::setprecision(2) << s.value("terminal_dx_m", 0.0)
         << std::setw(12) << std::setprecision(2) << s.value("terminal_dv_mps", 0.0);
    } else {
      os << std::setw(10) << "-" << std::setw(12) << "-";
    }
    os << std::setw(11) << std::setprecision(2) << 100.0 * s.value("terminal_soc", 0.0)
       << std::setw(11) << std::setprecision(2) << s.value("fuel_g", 0.0) << std::setw(15)
       << std::setprecision(2) << s.value("fuel_comp_g", 0.0) << std::setw(9)
       << std::setprecision(1) << s.value("wall_s", 0.0) << "\n";
  }
  return os.str();
}

}  // namespace powerflex::io
