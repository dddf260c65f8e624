#include "powerflex/app/solve.h"

#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "powerflex/core/adp.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/fuel_compensation.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"
#include "powerflex/io/config_loader.h"
#include "powerflex/io/digest.h"
#include "powerflex/io/engine_data_loader.h"
#include "powerflex/io/model_set_io.h"

namespace powerflex::app {
namespace {

// The exact tail of a run in `mode`: from in.exact_tails when given (*shared: it was solved by
// an earlier run), else solved here.
std::shared_ptr<const DpValueFunction> ExactTailOf(const SolveInputs& in,
                                                   const VehicleModel& model,
                                                   const ReachableSets& reach, Mode mode,
                                                   const DpProgress& progress, bool* shared) {
  *shared = false;
  auto solve = [&] { return SolveExactTail(model, reach, mode, in.threads, progress); };
  if (!in.exact_tails || in.config.adp.exact_tail_steps == 0) return solve();
  ProblemConfig unseeded = in.config;
  unseeded.adp.seed = 0;
  const std::string key = std::string(ToString(mode)) + "/" + io::ConfigDigest(unseeded) + "/" +
                          io::CycleDigest(in.cycle);
  return in.exact_tails->GetOrSolve(key, solve, shared);
}

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Reports a backward pass (steps counted down from end-1) as steps done of `total`; end = N,
// or total for a pass down to 0.
class StepProgress {
 public:
  StepProgress(const ProgressSink& sink, std::string phase, int total, int end = -1)
      : sink_(sink), phase_(std::move(phase)), total_(total), end_(end < 0 ? total : end) {}
  void Update(int step) {
    if (sink_) sink_(ProgressEvent{phase_, end_ - step, total_, "step " + std::to_string(step)});
  }

 private:
  const ProgressSink& sink_;
  std::string phase_;
  int total_;
  int end_;
};

// A closed loop's progress (ClosedLoopOptions::progress): steps applied of N, as `phase`.
std::function<void(int, int)> LoopProgress(const ProgressSink& sink, const std::string& phase) {
  if (!sink) return {};
  return [&sink, phase](int done, int total) {
    sink(ProgressEvent{phase, done, total, "step " + std::to_string(done - 1) + " applied"});
  };
}

// The fortified rollout's base (AdpOptions::fortify_with_fixed_demand): the fixed-demand
// models of the same config and seed (the bits a fixed-demand solve trains), their closed
// loop with the same decision rule, and its inputs into `base`. Returns what the summary
// records of it.
nlohmann::json FixedDemandBase(const SolveInputs& in, const VehicleModel& model,
                               const ProgressSink& progress, const ClosedLoopOptions& loop,
                               std::vector<Input>* base) {
  const int n = model.steps();
  StepProgress reach_progress(progress, "fixed_base_reachable_sets", n);
  const ReachableSets reach = ReachableSets::Compute(
      model, Mode::kFixed, in.threads, [&](int k, int) { reach_progress.Update(k); });
  StepProgress adp_progress(progress, "fixed_base_adp", n);
  bool tail_shared = false;
  const AdpModelSet set = TrainAdpWithTail(
      model, reach, Mode::kFixed, in.threads,
      ExactTailOf(in, model, reach, Mode::kFixed, {}, &tail_shared), nullptr,
      [&](const AdpStepReport& r, int) { adp_progress.Update(r.step); });
  ClosedLoopOptions base_loop = loop;
  base_loop.progress = LoopProgress(progress, "fixed_base_rollout");
  const RolloutResult run = RunClosedLoop(model, reach, Mode::kFixed,
                                          InitialState(in.config, Mode::kFixed), set, base_loop);
  *base = run.feasible ? AppliedInputs(run, n) : std::vector<Input>{};
  nlohmann::json j;
  j["base"] = "fixed-demand ADP, same config and seed";
  j["base_model_digest"] = io::ModelSetDigest(set);
  if (in.exact_tails) j["base_exact_tail_shared"] = tail_shared;
  j["base_run_feasible"] = run.feasible;
  if (!run.feasible) j["base_run_reason"] = run.reason;
  j["base_fuel_g"] = run.fuel_g;
  j["base_terminal_soc"] = run.terminal.soc;
  return j;
}

}  // namespace

std::string MethodConfigDigest(const ProblemConfig& config, Method method) {
  if (method == Method::kAdp) return io::ConfigDigest(config);
  ProblemConfig c = config;
  c.adp = AdpOptions{};
  return io::ConfigDigest(c);
}

ExactTailCache::Tail ExactTailCache::GetOrSolve(const std::string& key,
                                                const std::function<Tail()>& solve,
                                                bool* reused) {
  if (const auto it = tails_.find(key); it != tails_.end()) {
    *reused = true;
    return it->second;
  }
  *reused = false;
  Tail tail = solve();
  tails_.emplace(key, tail);
  return tail;
}

const char* ToString(Method method) {
  switch (method) {
    case Method::kDp:
      return "dp";
    case Method::kAdp:
      return "adp";
    case Method::kEcms:
      return "ecms";
  }
  return "?";
}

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

SolveOutput Solve(const SolveInputs& given, const ProgressSink& progress) {
  const auto t0 = Clock::now();
  // fuel_comp.in_objective puts kappa into psi: resolve it before anything is solved, and
  // solve the problem with it written into the config (so its digest names it).
  std::optional<ResolvedKappa> kappa;
  std::optional<SolveInputs> with_kappa;
  if (given.config.fuel_comp.in_objective && !given.config.fuel_comp.kappa_g_per_unit_soc) {
    kappa = ResolveKappa(given, progress);
    if (kappa->source != "given" && kappa->source != "fitted") {
      throw std::runtime_error(
          "fuel_comp.in_objective = true: kappa could not be fitted on this window; set "
          "fuel_comp.kappa_g_per_unit_soc");
    }
    with_kappa = given;
    with_kappa->config.fuel_comp.kappa_g_per_unit_soc = kappa->kappa_g_per_unit_soc;
  }
  const SolveInputs& in = with_kappa ? *with_kappa : given;
  if (in.method == Method::kEcms) {
    if (in.mode != Mode::kFixed) {
      throw std::invalid_argument(
          "method ecms needs fixed demand (--mode fixed): this ECMS chooses the engine speed "
          "only, with no torque-deviation input; flexible demand is solved by dp or adp");
    }
    std::string error;
    if (!in.ecms.IsValid(&error)) throw std::invalid_argument(error);
  }
  const VehicleModel model(in.config, in.engine, in.cycle);
  const int n = model.steps();
  if (progress) {
    std::ostringstream os;
    os << "solve: " << ToString(in.mode) << " " << ToString(in.method) << " on " << in.cycle.name
       << ", " << n << " steps of " << model.dt_s() << " s, engine map scale "
       << std::setprecision(4) << model.engine().scale();
    progress(ProgressEvent{"solve", 0, 0, os.str()});
  }
  StepProgress reach_progress(progress, "reachable_sets", n);
  const ReachableSets reach = ReachableSets::Compute(
      model, in.mode, in.threads, [&](int k, int) { reach_progress.Update(k); });
  SolveOutput out;
  out.reach_reports.reserve(static_cast<std::size_t>(n) + 1);
  for (int k = 0; k <= n; ++k) out.reach_reports.push_back(reach.Report(k));
  std::size_t value_memory = 0;
  nlohmann::json method_info;
  if (in.method == Method::kDp) {
    DpSolveReport dp_report;
    StepProgress dp_progress(progress, "dp", n);
    const DpValueFunction values = SolveDp(model, reach, in.mode, in.threads, &dp_report,
                                           [&](int k, int) { dp_progress.Update(k); });
    ClosedLoopOptions loop;
    loop.rollout_candidates = in.config.dp.rollout_candidates;
    loop.threads = in.threads;
    loop.progress = LoopProgress(progress, "dp_rollout");
    out.rollout =
        RunClosedLoop(model, reach, in.mode, InitialState(in.config, in.mode), values, loop);
    value_memory = dp_report.value_memory_bytes;
    method_info["dp_nodes_per_step"] = dp_report.nodes_per_step;
    method_info["dp_reachable_nodes_without_value"] = dp_report.reachable_nodes_without_value;
  } else if (in.method == Method::kEcms) {
    const int max_it = in.ecms.max_iterations;
    const EcmsResult ecms = SolveEcms(
        model, reach, InitialState(in.config, in.mode), in.ecms, [&](const EcmsIteration& it) {
          if (!progress) return;
          std::ostringstream os;
          os << "lambda " << std::setprecision(6) << it.lambda_g_per_unit_soc
             << " g/unit SoC: final SoC " << it.final_soc << ", fuel " << it.fuel_g
             << " g, bracket [" << it.bracket_lo << ", " << it.bracket_hi << "]";
          progress(ProgressEvent{"ecms", it.iteration, max_it, os.str()});
        });
    if (progress) {
      progress(ProgressEvent{"ecms", ecms.iterations, max_it,
                             ecms.target_met ? ecms.BriefReport()
                                             : "target SoC not met: " + ecms.BriefReport()});
    }
    out.rollout = ecms.rollout;
    value_memory = sizeof(double);  // lambda is the whole policy
    nlohmann::json e;
    e["lambda_g_per_unit_soc"] = ecms.lambda_g_per_unit_soc;
    e["iterations"] = ecms.iterations;
    e["rollouts"] = ecms.rollouts;
    e["target_soc"] = ecms.target_soc;
    e["soc_tolerance"] = in.ecms.soc_tolerance;
    e["final_soc"] = ecms.final_soc;
    e["target_met"] = ecms.target_met;
    e["non_monotone"] = ecms.non_monotone;
    e["lambda_bracket"] = {in.ecms.lambda_min_g_per_unit_soc, in.ecms.lambda_max_g_per_unit_soc};
    if (!ecms.note.empty()) e["note"] = ecms.note;
    method_info["ecms"] = e;
  } else {
    const int tail_steps = n - ExactTailStart(in.config.adp, n);
    StepProgress tail_progress(progress, "exact_tail", tail_steps, n);
    bool tail_shared = false;
    const std::shared_ptr<const DpValueFunction> tail = ExactTailOf(
        in, model, reach, in.mode, [&](int k, int) { tail_progress.Update(k); }, &tail_shared);
    if (tail_shared && progress && tail_steps > 0) {
      // Solved by an earlier run of the same window: say so instead of skipping the phase.
      progress(ProgressEvent{"exact_tail", tail_steps, tail_steps, "shared with an earlier run"});
    }
    if (in.exact_tails) method_info["exact_tail_shared"] = tail_shared;
    AdpModelSet set = TrainAdpWithTail(
        model, reach, in.mode, in.threads, tail, &out.adp_reports,
        [&](const AdpStepReport& r, int total) {
          if (!progress) return;
          std::ostringstream os;
          os << "step " << r.step << ", " << r.samples << " samples (" << r.dropped
             << " dropped), fit " << ToString(r.fit.termination) << " after "
             << r.fit.iterations << " it, rmse " << std::setprecision(3) << r.fit.train_rmse
             << " g (held out " << r.fit.holdout_rmse << " g)"
             << (r.warm_start_only ? "; exact tail: warm start only" : "");
          progress(ProgressEvent{"adp", total - r.step, total, os.str()});
        });
    ClosedLoopOptions loop = ClosedLoopOptionsFrom(in.config);
    loop.threads = in.threads;
    if (in.mode == Mode::kFlexible && in.config.adp.fortify_with_fixed_demand) {
      method_info["fortify"] = FixedDemandBase(in, model, progress, loop, &loop.base_inputs);
    }
    loop.progress = LoopProgress(progress, "rollout");
    out.rollout =
        RunClosedLoop(model, reach, in.mode, InitialState(in.config, in.mode), set, loop);
    if (out.rollout.fortify.base_given) {
      const FortifyReport& f = out.rollout.fortify;
      nlohmann::json& j = method_info["fortify"];
      j["base_feasible"] = f.base_feasible;
      if (!f.base_feasible) j["base_reason"] = f.base_reason;
      j["steps_kept"] = f.steps_kept;
      j["steps_on_base"] = f.steps_on_base;
      if (progress) {
        progress(ProgressEvent{
            "fortify", 0, 0,
            f.base_feasible
                ? "fixed-demand run kept on " + std::to_string(f.steps_on_base) + " of " +
                      std::to_string(n) + " steps (tentative trajectory kept on " +
                      std::to_string(f.steps_kept) + ")"
                : "fixed-demand base not used: " + f.base_reason});
      }
    }
    value_memory = set.MemoryBytes();
    double hold = 0.0;
    double train = 0.0;
    int dropped = 0;
    int hold_n = 0;
    // Means over the models in use: the last pass's steps (focus_passes), the networks only
    // (an exact tail is not fitted).
    const int fitted = set.tail_start();
    for (const AdpStepReport& r : out.adp_reports) {
      if (r.pass != out.adp_reports.back().pass) continue;
      train += r.fit.train_rmse / fitted;
      if (std::isfinite(r.fit.holdout_rmse)) {
        hold += r.fit.holdout_rmse;
        ++hold_n;
      }
      dropped += r.dropped;
    }
    method_info["model_digest"] = io::ModelSetDigest(set);
    method_info["adp_samples_per_step"] = in.config.adp.samples_per_step;
    method_info["adp_dropped_samples"] = dropped;
    method_info["adp_mean_train_rmse_g"] = fitted > 0 ? train : -1.0;
    method_info["adp_mean_holdout_rmse_g"] = hold_n > 0 ? hold / hold_n : -1.0;
    out.model_set = std::make_shared<AdpModelSet>(std::move(set));
  }

  out.summary = BuildSummary(in, model, reach, out.rollout, value_memory, method_info, progress,
                             kappa ? &*kappa : nullptr);
  out.summary["wall_s"] = SecondsSince(t0);
  return out;
}

ResolvedKappa ResolveKappa(const SolveInputs& in, const ProgressSink& progress) {
  if (in.config.fuel_comp.kappa_g_per_unit_soc) {
    return ResolvedKappa{*in.config.fuel_comp.kappa_g_per_unit_soc, "config"};
  }
  if (in.kappa_g_per_unit_soc) return ResolvedKappa{*in.kappa_g_per_unit_soc, "given"};
  if (progress) progress(ProgressEvent{"kappa", 0, 0, "fitting kappa with fixed-demand DP"});
  const KappaFit fit =
      FitKappa(in.config, in.engine, in.cycle, DefaultKappaTargets(in.config), 0.002, in.threads);
  if (!fit.ok) return ResolvedKappa{0.0, "unavailable (fit failed)"};
  return ResolvedKappa{fit.kappa_g_per_unit_soc, "fitted"};
}

nlohmann::json BuildSummary(const SolveInputs& in, const VehicleModel& model,
                            const ReachableSets& reach, const RolloutResult& ro,
                            std::size_t value_memory, const nlohmann::json& method_info,
                            const ProgressSink& progress, const ResolvedKappa* resolved) {
  const int n = model.steps();
  const ReachReport r0 = reach.Report(0);
  // Eq. (37).
  const ResolvedKappa k = resolved != nullptr ? *resolved : ResolveKappa(in, progress);
  const double kappa = k.kappa_g_per_unit_soc;
  const std::string& kappa_source = k.source;

  const State x0 = InitialState(in.config, in.mode);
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
  s["value_memory_bytes"] = value_memory;
  for (auto it = method_info.begin(); it != method_info.end(); ++it) s[it.key()] = it.value();
  s["reach_r0_cells"] = r0.cells;
  s["reach_r0_area_m_mps"] = r0.area_m_mps;
  s["reach_r0_soc"] = {r0.soc_min, r0.soc_max};
  s["engine_torque_scale"] = model.engine().scale();
  s["config_digest"] = io::ConfigDigest(in.config);
  s["method_config_digest"] = MethodConfigDigest(in.config, in.method);
  s["cycle_digest"] = io::CycleDigest(in.cycle);
  s["peak_rss_bytes"] = PeakRssBytes();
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

void WriteSolveOutputs(const std::string& dir, const SolveOutput& output) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error(dir + ": cannot create directory: " + ec.message());
  WriteTrajectoryCsv(dir + "/trajectory.csv", output.rollout);
  auto write = [](const std::string& path, const std::string& text) {
    std::ofstream f(path);
    if (!f) throw std::runtime_error(path + ": cannot open for writing");
    f << text;
    if (!f) throw std::runtime_error(path + ": write failed");
  };
  write(dir + "/reach.csv", ReachCsv(output.reach_reports));
  if (!output.adp_reports.empty()) {
    std::string fits = FitsCsvHeader();
    for (auto it = output.adp_reports.rbegin(); it != output.adp_reports.rend(); ++it) {
      fits += FitsCsvRow(*it);
    }
    write(dir + "/fits.csv", fits);
  }
  if (output.model_set) {
    io::SaveModelSetJson(dir + "/model_set.json", *output.model_set,
                         output.summary.value("config_digest", ""),
                         output.summary.value("cycle_digest", ""));
  }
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
