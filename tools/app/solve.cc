#include "powerflex/app/solve.h"

#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/dp.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/engine_data_loader.h"

namespace powerflex::app {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Throttled "phase: step i/N, eta" lines for backward passes (steps counted down).
class StepProgress {
 public:
  StepProgress(const ProgressSink& sink, std::string phase, int total)
      : sink_(sink), phase_(std::move(phase)), total_(total), start_(Clock::now()),
        last_(start_) {}
  void Update(int step) {
    if (!sink_) return;
    const int done = total_ - step;
    const auto now = Clock::now();
    if (done < total_ && std::chrono::duration<double>(now - last_).count() < 1.0) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = done > 0 ? elapsed * (total_ - done) / done : 0.0;
    std::ostringstream os;
    os << phase_ << ": step " << step << " (" << done << "/" << total_ << " done), "
       << std::fixed << std::setprecision(1) << elapsed << " s elapsed, ~" << eta << " s left";
    sink_(os.str());
  }

 private:
  const ProgressSink& sink_;
  std::string phase_;
  int total_;
  Clock::time_point start_;
  Clock::time_point last_;
};

}  // namespace

const char* ToString(Method method) { return method == Method::kDp ? "dp" : "adp"; }

long long PeakRssBytes() {
  struct rusage usage {};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<long long>(usage.ru_maxrss) * 1024LL;
}

std::string DefaultDataDir() {
  if (const char* env = std::getenv("POWERFLEX_DATA_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  if (std::filesystem::exists(std::filesystem::path(POWERFLEX_INSTALL_DATA_DIR) /
                              "fc_prius_jpn_fuel_map.csv")) {
    return POWERFLEX_INSTALL_DATA_DIR;
  }
  return POWERFLEX_SOURCE_DATA_DIR;
}

EngineMapData LoadBundledEngine(const std::string& data_dir) {
  return io::LoadEngineMapData(data_dir + "/fc_prius_jpn_fuel_map.csv",
                               data_dir + "/fc_prius_jpn_max_torque.csv");
}

SolveOutput Solve(const SolveInputs& in, const ProgressSink& progress) {
  const auto t0 = Clock::now();
  if (in.method != Method::kDp) {
    throw std::invalid_argument("method 'adp' is not available in this build");
  }
  const VehicleModel model(in.config, in.engine, in.cycle);
  const int n = model.steps();
  if (progress) {
    std::ostringstream os;
    os << "solve: " << ToString(in.mode) << " " << ToString(in.method) << " on " << in.cycle.name
       << ", " << n << " steps of " << model.dt_s() << " s, engine map scale "
       << std::setprecision(4) << model.engine().scale();
    progress(os.str());
  }
  StepProgress reach_progress(progress, "reachable sets", n);
  const ReachableSets reach = ReachableSets::Compute(
      model, in.mode, in.threads, [&](int k, int) { reach_progress.Update(k); });
  const ReachReport r0 = reach.Report(0);

  SolveOutput out;
  DpSolveReport dp_report;
  StepProgress dp_progress(progress, "dp", n);
  const DpValueFunction values = SolveDp(model, reach, in.mode, in.threads, &dp_report,
                                         [&](int k, int) { dp_progress.Update(k); });
  out.rollout = RunController(model, reach, in.mode, InitialState(in.config, in.mode), values);

  // Eq. (37).
  double kappa = 0.0;
  std::string kappa_source;
  if (in.config.fuel_comp.kappa_g_per_unit_soc) {
    kappa = *in.config.fuel_comp.kappa_g_per_unit_soc;
    kappa_source = "config";
  } else if (in.kappa_g_per_unit_soc) {
    kappa = *in.kappa_g_per_unit_soc;
    kappa_source = "given";
  } else {
    if (progress) progress("fuel compensation: fitting kappa with fixed-demand DP");
    const KappaFit fit = FitKappa(in.config, in.engine, in.cycle,
                                  DefaultKappaTargets(in.config), 0.002, in.threads);
    kappa = fit.ok ? fit.kappa_g_per_unit_soc : 0.0;
    kappa_source = fit.ok ? "fitted" : "unavailable (fit failed)";
  }

  const State x0 = InitialState(in.config, in.mode);
  const RolloutResult& ro = out.rollout;
  nlohmann::json s;
  s["mode"] = ToString(in.mode);
  s["method"] = ToString(in.method);
  s["cycle"] = in.cycle.name;
  s["steps"] = n;
  s["dt_s"] = model.dt_s();
  s["initial_soc"] = x0.soc;
  s["terminal_dx_m"] = ro.terminal.dx_m;
  s["terminal_dv_mps"] = ro.terminal.dv_mps;
  s["terminal_soc"] = ro.terminal.soc;
  s["terminal_penalty_g"] = std::isfinite(ro.terminal_penalty_g) ? ro.terminal_penalty_g : -1.0;
  s["fuel_g"] = ro.fuel_g;
  s["fuel_comp_g"] = CompensatedFuel_g(ro.fuel_g, kappa, ro.terminal.soc, x0.soc);
  s["kappa_g_per_unit_soc"] = kappa;
  s["kappa_source"] = kappa_source;
  s["feasible"] = ro.feasible;
  if (!ro.feasible) s["reason"] = ro.reason;
  s["value_memory_bytes"] = dp_report.value_memory_bytes;
  s["dp_nodes_per_step"] = dp_report.nodes_per_step;
  s["dp_reachable_nodes_without_value"] = dp_report.reachable_nodes_without_value;
  s["reach_r0_cells"] = r0.cells;
  s["reach_r0_area_m_mps"] = r0.area_m_mps;
  s["reach_r0_soc"] = {r0.soc_min, r0.soc_max};
  s["engine_torque_scale"] = model.engine().scale();
  s["config_digest"] = io::ConfigDigest(in.config);
  s["cycle_digest"] = io::CycleDigest(in.cycle);
  s["wall_s"] = SecondsSince(t0);
  s["peak_rss_bytes"] = PeakRssBytes();
  out.summary = s;
  return out;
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

void WriteSolveOutputs(const std::string& dir, const SolveOutput& output) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error(dir + ": cannot create directory: " + ec.message());
  WriteTrajectoryCsv(dir + "/trajectory.csv", output.rollout);
  const std::string path = dir + "/summary.json";
  std::ofstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  f << output.summary.dump(2) << '\n';
  if (!f) throw std::runtime_error(path + ": write failed");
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

}  // namespace powerflex::app
