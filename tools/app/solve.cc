#include "powerflex/app/solve.h"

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
#include "powerflex/io/run_outputs.h"
#include "powerflex/runtime/process.h"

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

ResolvedKappa ResolveKappa(const SolveInputs& in, const ProgressSink& progress) {
  return powerflex::ResolveKappa(in.config, in.engine, in.cycle, in.kappa_g_per_unit_soc,
                                 in.threads, [&] {
                                   if (progress) {
                                     progress(ProgressEvent{"kappa", 0, 0,
                                                            "fitting kappa with fixed-demand DP"});
                                   }
                                 });
}

io::RunIdentity RunIdentityOf(const SolveInputs& in) {
  return io::RunIdentity{in.mode, ToString(in.method), MethodConfigDigest(in.config, in.method)};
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

  const ResolvedKappa resolved = kappa ? *kappa : ResolveKappa(in, progress);
  out.summary = io::BuildRunSummary(in.config, in.cycle, RunIdentityOf(in), model, reach,
                                    out.rollout, value_memory, method_info, resolved);
  out.summary["peak_rss_bytes"] = runtime::PeakRssBytes();
  out.summary["wall_s"] = SecondsSince(t0);
  return out;
}

}  // namespace powerflex::app
