#include "powerflex/app/experiment.h"

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "powerflex/core/fuel_compensation.h"
#include "powerflex/io/cycle_loader.h"
#include "powerflex/io/data_dir.h"
#include "powerflex/io/run_outputs.h"

namespace powerflex::app {
namespace {

std::string Fixed(double v, int digits) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << v;
  return os.str();
}

// Relative change in %, or "n/a" when the reference is too small to make a ratio meaningful.
std::string Percent(double value, double reference) {
  if (!(std::abs(reference) >= 0.5)) return "n/a";
  return Fixed(100.0 * (value - reference) / reference, 1);
}

}  // namespace

std::string WindowSlug(const std::string& label) {
  std::string out;
  for (char c : label) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!out.empty() && out.back() != '-') {
      out += '-';
    }
  }
  while (!out.empty() && out.back() == '-') out.pop_back();
  return out;
}

std::vector<ExperimentWindow> DefaultExperimentWindows() {
  return {
      {"NGSIM I-80 lane 1, leader", "ngsim_i80_platoon_lane1.csv", 0, 1.0, std::nullopt,
       std::nullopt},
      {"NGSIM I-80 lane 3, leader", "ngsim_i80_platoon_lane3.csv", 0, 1.0, std::nullopt,
       std::nullopt},
      {"UDDS 190-250 s", "cycle_udds.csv", std::nullopt, std::nullopt, 190.0, 250.0},
      {"Real-world highway 710-770 s", "realworld_cmap_highway_4108468_1_20070625.csv",
       std::nullopt, std::nullopt, 710.0, 770.0},
  };
}

std::string RunExperiment(const ExperimentOptions& opt, const ProgressSink& progress) {
  const EngineMapData engine = io::LoadBundledEngine(opt.data_dir);
  nlohmann::json results;
  results["windows"] = nlohmann::json::array();
  int runs_done = 0;
  for (const ExperimentWindow& w : opt.windows) {
    io::CycleLoadOptions copt;
    copt.vehicle = w.vehicle;
    copt.resample_dt_s = w.resample_dt_s;
    DriveCycle cycle = io::LoadDriveCycleCsv(opt.data_dir + "/" + w.file, copt);
    if (w.from_s || w.to_s) {
      cycle = cycle.Segment(w.from_s.value_or(0.0),
                            w.to_s.value_or(cycle.Steps() * cycle.time_step_s));
    }
    const int runs_total = 4 * static_cast<int>(opt.windows.size());
    if (progress) {
      progress(ProgressEvent{"experiment", runs_done, runs_total,
                             w.label + " (" + std::to_string(cycle.Steps()) + " steps)"});
    }
    // kappa once per window, the same for every method and mode (DESIGN.md section 3).
    double kappa = 0.0;
    std::string kappa_source = "config";
    nlohmann::json kappa_fit;
    if (opt.config.fuel_comp.kappa_g_per_unit_soc) {
      kappa = *opt.config.fuel_comp.kappa_g_per_unit_soc;
    } else {
      const KappaFit fit =
          FitKappa(opt.config, engine, cycle, DefaultKappaTargets(opt.config), 0.002, opt.threads);
      kappa = fit.ok ? fit.kappa_g_per_unit_soc : 0.0;
      kappa_source = fit.ok ? "fitted" : "fit failed";
      kappa_fit["final_soc"] = fit.final_soc;
      kappa_fit["fuel_g"] = fit.fuel_g;
      kappa_fit["r_squared"] = fit.r_squared;
    }
    nlohmann::json entry;
    entry["label"] = w.label;
    entry["cycle"] = cycle.name;
    entry["steps"] = cycle.Steps();
    entry["kappa_g_per_unit_soc"] = kappa;
    entry["kappa_source"] = kappa_source;
    if (!kappa_fit.is_null()) entry["kappa_fit"] = kappa_fit;
    const std::string dir = opt.out_dir + "/" + WindowSlug(w.label);
    for (Method method : {Method::kAdp, Method::kDp}) {
      for (Mode mode : {Mode::kFlexible, Mode::kFixed}) {
        SolveInputs in;
        in.config = opt.config;
        in.config.fuel_comp.kappa_g_per_unit_soc = kappa;
        in.cycle = cycle;
        in.engine = engine;
        in.mode = mode;
        in.method = method;
        in.threads = opt.threads;
        const std::string name = std::string(ToString(mode)) + "-" + ToString(method);
        if (progress) {
          progress(ProgressEvent{"experiment", runs_done, runs_total, w.label + ": " + name});
        }
        SolveOutput out = Solve(in, {});
        out.summary["kappa_source"] = kappa_source;
        io::WriteRunOutputs(dir + "/" + name, out);
        entry["runs"][name] = out.summary;
        ++runs_done;
      }
    }
    results["windows"].push_back(entry);
    if (progress) {
      progress(ProgressEvent{"experiment", runs_done, runs_total, w.label + " done"});
    }
  }
  results["paper"] = {{"flexible", {{"terminal_dx_m", -0.20}, {"terminal_dv_mps", -0.14},
                                    {"terminal_soc", 0.5945}, {"fuel_comp_g", 10.81}}},
                      {"fixed", {{"terminal_soc", 0.6017}, {"fuel_comp_g", 12.59}}},
                      {"improvement_percent", 14.1}};
  std::filesystem::create_directories(opt.out_dir);
  const std::string table = FormatExperimentTable(results);
  {
    std::ofstream f(opt.out_dir + "/results.json");
    if (!f) throw std::runtime_error(opt.out_dir + "/results.json: cannot open for writing");
    f << results.dump(2) << '\n';
  }
  {
    std::ofstream f(opt.out_dir + "/results.md");
    if (!f) throw std::runtime_error(opt.out_dir + "/results.md: cannot open for writing");
    f << table;
  }
  return table;
}

std::string FormatExperimentTable(const nlohmann::json& results) {
  std::ostringstream os;
  os << "| Window | Method | Demand | Terminal dx (m) | Terminal dv (m/s) | Terminal SoC (%) | "
        "Fuel (g) | Fuel_comp (g) | Flexible vs fixed (%) | ADP vs DP (%) |\n"
     << "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const nlohmann::json& w : results.at("windows")) {
    const nlohmann::json& runs = w.at("runs");
    auto comp = [&](const std::string& name) { return runs.at(name).value("fuel_comp_g", 0.0); };
    for (const char* method : {"adp", "dp"}) {
      for (const char* mode : {"flexible", "fixed"}) {
        const std::string name = std::string(mode) + "-" + method;
        if (!runs.contains(name)) continue;
        const nlohmann::json& s = runs.at(name);
        const bool flex = std::string(mode) == "flexible";
        os << "| " << w.value("label", "") << " (" << w.value("steps", 0) << " s) | "
           << (std::string(method) == "adp" ? "ADP" : "DP") << " | " << mode << " | ";
        if (!s.value("feasible", false)) {
          os << "infeasible: " << s.value("reason", "") << " | | | | | | |\n";
          continue;
        }
        os << (flex ? Fixed(s.value("terminal_dx_m", 0.0), 2) : "-") << " | "
           << (flex ? Fixed(s.value("terminal_dv_mps", 0.0), 2) : "-") << " | "
           << Fixed(100.0 * s.value("terminal_soc", 0.0), 2) << " | "
           << Fixed(s.value("fuel_g", 0.0), 2) << " | " << Fixed(s.value("fuel_comp_g", 0.0), 2)
           << " | ";
        const std::string other = std::string(flex ? "fixed" : "flexible") + "-" + method;
        // Improvement of flexible over fixed: (fixed - flexible) / fixed.
        if (flex && runs.contains(other)) {
          os << (std::abs(comp(other)) >= 0.5
                     ? Fixed(100.0 * (comp(other) - comp(name)) / comp(other), 1)
                     : "n/a");
        }
        os << " | ";
        const std::string dp = std::string(mode) + "-dp";
        os << (std::string(method) == "adp" && runs.contains(dp) ? Percent(comp(name), comp(dp))
                                                                : "")
           << " |\n";
      }
    }
  }
  if (results.contains("paper")) {
    const nlohmann::json& p = results.at("paper");
    os << "| Paper, Table 1 (I-35 vehicle, its own map) | ADP | flexible | "
       << Fixed(p["flexible"].value("terminal_dx_m", 0.0), 2) << " | "
       << Fixed(p["flexible"].value("terminal_dv_mps", 0.0), 2) << " | "
       << Fixed(100 * p["flexible"].value("terminal_soc", 0.0), 2) << " | - | "
       << Fixed(p["flexible"].value("fuel_comp_g", 0.0), 2) << " | "
       << Fixed(p.value("improvement_percent", 0.0), 1) << " | |\n"
       << "| Paper, Table 1 | ADP | fixed | - | - | "
       << Fixed(100 * p["fixed"].value("terminal_soc", 0.0), 2) << " | - | "
       << Fixed(p["fixed"].value("fuel_comp_g", 0.0), 2) << " | | |\n";
  }
  return os.str();
}

}  // namespace powerflex::app
