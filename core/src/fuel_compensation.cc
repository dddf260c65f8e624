#include "powerflex/core/fuel_compensation.h"

#include <algorithm>
#include <cmath>

#include "powerflex/core/controller.h"
#include "powerflex/core/dp.h"
#include "powerflex/core/reachable_set.h"

namespace powerflex {

KappaFit FitLine(const std::vector<double>& x, const std::vector<double>& y) {
  KappaFit fit;
  const std::size_t n = std::min(x.size(), y.size());
  fit.final_soc.assign(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(n));
  fit.fuel_g.assign(y.begin(), y.begin() + static_cast<std::ptrdiff_t>(n));
  if (n < 2) return fit;
  double mx = 0.0;
  double my = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    mx += x[i];
    my += y[i];
  }
  mx /= static_cast<double>(n);
  my /= static_cast<double>(n);
  double sxx = 0.0;
  double sxy = 0.0;
  double syy = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    sxx += (x[i] - mx) * (x[i] - mx);
    sxy += (x[i] - mx) * (y[i] - my);
    syy += (y[i] - my) * (y[i] - my);
  }
  if (!(sxx > 1e-18)) return fit;
  fit.ok = true;
  fit.kappa_g_per_unit_soc = sxy / sxx;
  fit.r_squared = syy > 0.0 ? (sxy * sxy) / (sxx * syy) : 1.0;
  return fit;
}

std::vector<double> DefaultKappaTargets(const ProblemConfig& config) {
  std::vector<double> t;
  const double s0 = config.initial_state[2];
  for (int i = -2; i <= 2; ++i) {
    const double v = s0 + 0.01 * i;
    if (v > config.bounds.soc.lo + 0.003 && v < config.bounds.soc.hi - 0.003) t.push_back(v);
  }
  return t;
}

KappaFit FitKappa(const ProblemConfig& config, const EngineMapData& engine,
                  const DriveCycle& cycle, const std::vector<double>& soc_targets,
                  double half_width, int threads) {
  std::vector<double> xs;
  std::vector<double> ys;
  for (double target : soc_targets) {
    ProblemConfig c = config;
    c.fuel_comp.in_objective = false;  // kappa is fitted on the paper's objective
    c.bounds.terminal_soc = Interval{target - half_width, target + half_width};
    c.bounds.zero_cost_soc = c.bounds.terminal_soc;
    std::string error;
    if (!c.IsValid(&error)) continue;
    const VehicleModel model(c, engine, cycle);
    const ReachableSets reach = ReachableSets::Compute(model, Mode::kFixed, threads);
    DpSolveReport report;
    const DpValueFunction values = SolveDp(model, reach, Mode::kFixed, threads, &report);
    const RolloutResult run =
        RunClosedLoop(model, reach, Mode::kFixed, InitialState(c, Mode::kFixed), values);
    if (!run.feasible) continue;
    xs.push_back(run.terminal.soc);
    ys.push_back(run.fuel_g);
  }
  return FitLine(xs, ys);
}

ResolvedKappa ResolveKappa(const ProblemConfig& config, const EngineMapData& engine,
                           const DriveCycle& cycle, std::optional<double> given, int threads,
                           const std::function<void()>& before_fit) {
  if (config.fuel_comp.kappa_g_per_unit_soc) {
    return ResolvedKappa{*config.fuel_comp.kappa_g_per_unit_soc, "config"};
  }
  if (given) return ResolvedKappa{*given, "given"};
  if (before_fit) before_fit();
  const KappaFit fit =
      FitKappa(config, engine, cycle, DefaultKappaTargets(config), 0.002, threads);
  if (!fit.ok) return ResolvedKappa{0.0, "unavailable (fit failed)"};
  return ResolvedKappa{fit.kappa_g_per_unit_soc, "fitted"};
}

}  // namespace powerflex
