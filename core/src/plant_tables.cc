#include "powerflex/core/plant_tables.h"

#include <cmath>
#include <cstddef>

#include "powerflex/core/check.h"

namespace powerflex {
namespace internal {

// Every expression below is the one of VehicleModel::Powertrain / SocDeltaAndFuel /
// SocRate_per_s, with the same operands in the same order (only hoisted out of the loops
// where it does not depend on the loop variable), so the results are the same doubles.
PlantTables MakePlantTables(const VehicleModel& model, Mode mode, int k) {
  PlantTables t;
  const VehicleParams& p = model.vehicle();
  const EngineMap& engine = model.engine();
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  const double dt = model.dt_s();
  t.w_e = model.engine_speed_grid();
  for (double w : t.w_e) {
    const double T_e = w > 0.0 ? engine.OperatingTorque_Nm(w) : 0.0;  // Eq. (13)
    t.T_g.push_back(-(rs / (rs + rr)) * T_e);                         // Eq. (5)
    t.T_r.push_back((rr / (rs + rr)) * T_e);                          // Eq. (6)
    bool ok = w == 0.0 || (w >= engine.min_speed_rad_s() && w <= engine.max_speed_rad_s());
    double rate = 0.0;
    if (ok && w > 0.0) {
      double f = 0.0;
      if (engine.FuelRate_g_s(w, T_e, &f) == EngineQuery::kOk) {
        rate = f;  // Eq. (12)
      } else {
        ok = false;
      }
    }
    t.fuel_g.push_back(dt * rate);
    t.ok.push_back(ok ? 1 : 0);
  }
  if (mode == Mode::kFlexible) {
    t.dT = model.torque_deviation_grid();
  } else {
    t.dT = {0.0};
  }
  (void)k;
  return t;
}

void AppendCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                      const PlantTables& tables, const State& x, std::vector<int>* input_index,
                      std::vector<double>* fuel_g, std::vector<double>* next_dx,
                      std::vector<double>* next_dv, std::vector<double>* next_soc) {
  const VehicleParams& p = model.vehicle();
  const PlanPoint& plan = model.plan()[static_cast<std::size_t>(k)];
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  const double kc = p.final_drive_ratio;
  const double V = p.battery_voltage_V;
  const double R = p.battery_resistance_ohm;
  const double VV = V * V;
  const double R4 = 4.0 * R;
  const double R2Q = 2.0 * R * p.battery_capacity_As;
  const double p_max = p.MaxBatteryPower_W();
  const double dt = model.dt_s();
  const std::size_t nw = tables.w_e.size();

  const double v_actual = plan.v_mps + x.dv_mps;
  const double w_d = v_actual / p.wheel_radius_m;
  const double w_r = kc * w_d;  // Eq. (2)
  // Generator electrical power per w_e (Eqs. (3), (8)); independent of dT_d.
  double P_g[128];
  PF_CHECK(nw <= 128);
  for (std::size_t j = 0; j < nw; ++j) {
    const double w_g = ((rs + rr) * tables.w_e[j] - rr * w_r) / rs;  // Eq. (3)
    const double pg = tables.T_g[j] * w_g;
    P_g[j] = pg > 0.0 ? pg / p.generator_eff : pg * p.generator_eff;
  }
  for (std::size_t t = 0; t < tables.dT.size(); ++t) {
    const double dT = tables.dT[t];
    double dx1 = 0.0;
    double dv1 = 0.0;
    if (mode == Mode::kFlexible) model.StepFlexible(k, x.dx_m, x.dv_mps, dT, &dx1, &dv1);
    double lo = 0.0;
    double hi = 0.0;
    if (!reach.SocInterval(k + 1, dx1, dv1, &lo, &hi)) continue;  // X' outside R(k+1)
    const double tm0 = (plan.T_d_Nm + dT) / kc;
    for (std::size_t j = 0; j < nw; ++j) {
      if (!tables.ok[j]) continue;
      const double T_m = tm0 - tables.T_r[j];  // Eq. (7)
      const double pm = T_m * w_r;
      const double P_m = pm > 0.0 ? pm / p.motor_eff : pm * p.motor_eff;  // Eq. (8)
      const double P = P_m + P_g[j];
      if (!(P <= p_max)) continue;                              // Eq. (10) solvable
      const double rate = -(V - std::sqrt(VV - R4 * P)) / R2Q;  // Eq. (10)
      const double soc1 = x.soc + dt * rate;                    // Eq. (24)
      if (!(soc1 >= lo && soc1 <= hi)) continue;
      input_index->push_back(static_cast<int>(t * nw + j));
      fuel_g->push_back(tables.fuel_g[j]);
      next_dx->push_back(dx1);
      next_dv->push_back(dv1);
      next_soc->push_back(soc1);
    }
  }
}

}  // namespace internal
}  // namespace powerflex
