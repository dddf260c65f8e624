#pragma once
// Fuel compensation, Eq. (37): Fuel_comp = Fuel_act - kappa * (SoC_N - SoC_0).
//
// kappa (g per unit SoC) is fitted once per vehicle, config and cycle window and then used for
// every method and mode compared (DESIGN.md section 3): fixed-demand DP is run with the
// terminal SoC window forced to narrow bands around several targets; kappa is the slope of the
// least-squares line of fuel against final SoC over those runs.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"

namespace powerflex {

/// Eq. (37).
inline double CompensatedFuel_g(double fuel_g, double kappa_g_per_unit_soc, double soc_final,
                                double soc_initial) {
  return fuel_g - kappa_g_per_unit_soc * (soc_final - soc_initial);
}

struct KappaFit {
  bool ok = false;
  double kappa_g_per_unit_soc = 0.0;
  std::vector<double> final_soc;  ///< one per feasible run
  std::vector<double> fuel_g;
  double r_squared = 0.0;
};

/// Least-squares slope of y on x (at least two distinct x; else ok = false).
KappaFit FitLine(const std::vector<double>& x, const std::vector<double>& y);

/// Runs fixed-demand DP with terminal SoC bands [t - half_width, t + half_width] (zero cost
/// inside) for each target t and fits the line. Targets must lie inside the SoC box.
KappaFit FitKappa(const ProblemConfig& config, const EngineMapData& engine,
                  const DriveCycle& cycle, const std::vector<double>& soc_targets,
                  double half_width = 0.002, int threads = 1);

/// The default targets: SoC_0 - 0.02 .. SoC_0 + 0.02 in steps of 0.01 (clipped to the box).
std::vector<double> DefaultKappaTargets(const ProblemConfig& config);

/// kappa of Eq. (37) for a run and where it came from: "config"
/// (fuel_comp.kappa_g_per_unit_soc), "given", "fitted" (FitKappa with the default targets,
/// here) or "unavailable (fit failed)" (then 0).
struct ResolvedKappa {
  double kappa_g_per_unit_soc = 0.0;
  std::string source;
};
/// The config's kappa, else `given`, else fitted on the cycle (before_fit is called first:
/// the fit solves fixed-demand DP five times).
ResolvedKappa ResolveKappa(const ProblemConfig& config, const EngineMapData& engine,
                           const DriveCycle& cycle, std::optional<double> given, int threads,
                           const std::function<void()>& before_fit = {});

}  // namespace powerflex
