#include "powerflex/core/vehicle_model.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "powerflex/core/check.h"

namespace powerflex {

const char* ToString(Infeasibility reason) {
  switch (reason) {
    case Infeasibility::kNone: return "feasible";
    case Infeasibility::kEngineSpeedGap: return "engine speed outside the map (and not off)";
    case Infeasibility::kInputBox: return "input outside the input box";
    case Infeasibility::kBatteryPowerLimit: return "battery power above V^2/(4R)";
    case Infeasibility::kStateBox: return "next state outside the state box";
  }
  return "unknown";
}

std::vector<double> UniformGrid(double lo, double hi, double step) {
  PF_CHECK(step > 0.0 && hi >= lo);
  std::vector<double> grid;
  const double n = std::floor((hi - lo) / step + 1e-9);
  const int count = static_cast<int>(n) + 1;
  grid.reserve(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) grid.push_back(lo + step * i);
  return grid;
}

// Eq. (1): the planned acceleration and wheel torque from the speed plan.
std::vector<PlanPoint> MakePlan(const DriveCycle& cycle, const VehicleParams& p) {
  std::vector<PlanPoint> plan;
  const int n = cycle.Steps();
  if (n < 1) throw std::invalid_argument("drive cycle '" + cycle.name + "' has fewer than 2 samples");
  plan.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const double v = cycle.speed_mps[static_cast<std::size_t>(k)];
    const double v1 = cycle.speed_mps[static_cast<std::size_t>(k) + 1];
    PlanPoint& pt = plan[static_cast<std::size_t>(k)];
    pt.v_mps = v;
    pt.a_mps2 = (v1 - v) / cycle.time_step_s;
    const double drag = 0.5 * p.air_density_kg_m3 * p.drag_coeff * p.frontal_area_m2 * v * v;
    const double rolling = p.rolling_coeff * p.mass_kg * p.gravity_m_s2;
    pt.T_d_Nm = p.wheel_radius_m * (p.mass_kg * pt.a_mps2 + drag + rolling);
  }
  return plan;
}

VehicleModel::VehicleModel(const ProblemConfig& config, const EngineMapData& engine_data,
                           const DriveCycle& cycle)
    : config_(config), cycle_(cycle) {
  std::string error;
  if (!config_.IsValid(&error)) throw std::invalid_argument(error);
  if (std::abs(cycle.time_step_s - config.time_step_s) > 1e-9 * config.time_step_s) {
    throw std::invalid_argument("drive cycle '" + cycle.name + "' has time step " +
                                std::to_string(cycle.time_step_s) + " s but time_step_s = " +
                                std::to_string(config.time_step_s) +
                                " s (resample the cycle explicitly)");
  }
  if (config_.fuel_comp.in_objective) {
    if (!config_.fuel_comp.kappa_g_per_unit_soc) {
      throw std::invalid_argument(
          "fuel_comp.in_objective = true needs kappa: set fuel_comp.kappa_g_per_unit_soc "
          "(`powerflex solve`, the suite and the coordinator fit it first when it is unset)");
    }
    config_.bounds.final_soc_value_g_per_unit_soc = *config_.fuel_comp.kappa_g_per_unit_soc;
  }
  engine_ = std::make_shared<const EngineMap>(engine_data, config.engine);
  plan_ = MakePlan(cycle, config.vehicle);
  const ProblemBounds& b = config.bounds;
  for (double w : UniformGrid(b.w_e_rad_s.lo, b.w_e_rad_s.hi, config.input_grid.w_e_step_rad_s)) {
    if (w == 0.0 || (w >= engine_->min_speed_rad_s() && w <= engine_->max_speed_rad_s())) {
      w_e_grid_.push_back(w);
    }
  }
  dT_grid_ = UniformGrid(b.dT_Nm.lo, b.dT_Nm.hi, config.input_grid.dT_step_Nm);
  // Make sure 0 (the fixed-demand input) is on the dT grid exactly when it is in the box.
  for (double& t : dT_grid_) {
    if (std::abs(t) < 1e-9) t = 0.0;
  }
}

PowertrainPoint VehicleModel::Powertrain(int k, double dv_mps, const Input& u) const {
  const VehicleParams& p = config_.vehicle;
  const PlanPoint& plan = plan_[static_cast<std::size_t>(k)];
  PowertrainPoint pt;
  pt.v_actual_mps = plan.v_mps + dv_mps;
  pt.T_d_actual_Nm = plan.T_d_Nm + u.dT_Nm;
  pt.w_d_rad_s = pt.v_actual_mps / p.wheel_radius_m;
  pt.w_r_rad_s = p.final_drive_ratio * pt.w_d_rad_s;                     // Eq. (2): w_m = w_r
  const double rs = p.sun_radius_m;
  const double rr = p.ring_radius_m;
  pt.w_g_rad_s = ((rs + rr) * u.w_e_rad_s - rr * pt.w_r_rad_s) / rs;    // Eq. (3)
  pt.T_e_Nm = u.w_e_rad_s > 0.0 ? engine_->OperatingTorque_Nm(u.w_e_rad_s) : 0.0;  // Eq. (13)
  pt.T_g_Nm = -(rs / (rs + rr)) * pt.T_e_Nm;                              // Eq. (5)
  pt.T_r_Nm = (rr / (rs + rr)) * pt.T_e_Nm;                               // Eq. (6)
  pt.T_m_Nm = pt.T_d_actual_Nm / p.final_drive_ratio - pt.T_r_Nm;         // Eq. (7)
  pt.P_e_W = pt.T_e_Nm * u.w_e_rad_s;
  // Eq. (8): electrical power per machine from the sign of its own mechanical power.
  const double pm = pt.T_m_Nm * pt.w_r_rad_s;
  const double pg = pt.T_g_Nm * pt.w_g_rad_s;
  pt.P_m_W = pm > 0.0 ? pm / p.motor_eff : pm * p.motor_eff;
  pt.P_g_W = pg > 0.0 ? pg / p.generator_eff : pg * p.generator_eff;
  pt.P_batt_W = pt.P_m_W + pt.P_g_W;
  pt.fuel_rate_g_s = 0.0;
  if (u.w_e_rad_s > 0.0) {
    double f = 0.0;
    if (engine_->FuelRate_g_s(u.w_e_rad_s, pt.T_e_Nm, &f) == EngineQuery::kOk) {
      pt.fuel_rate_g_s = f;  // Eq. (12)
    } else {
      pt.fuel_rate_g_s = std::numeric_limits<double>::quiet_NaN();
    }
  }
  return pt;
}

// Eq. (9), exponents k_m, k_g = -1 when the machine motors (mechanical power > 0), else 1.
double VehicleModel::BatteryPowerEq9_W(int k, double dv_mps, const Input& u) const {
  const VehicleParams& p = config_.vehicle;
  const PowertrainPoint pt = Powertrain(k, dv_mps, u);
  const double pm = pt.T_m_Nm * pt.w_r_rad_s;
  const double pg = pt.T_g_Nm * pt.w_g_rad_s;
  const double mu_m = pm > 0.0 ? 1.0 / p.motor_eff : p.motor_eff;      // mu_m^{k_m}
  const double mu_g = pg > 0.0 ? 1.0 / p.generator_eff : p.generator_eff;  // mu_g^{k_g}
  const double rr = p.ring_radius_m;
  const double rs = p.sun_radius_m;
  return mu_m * pt.T_d_actual_Nm * pt.w_d_rad_s - mu_g * pt.T_e_Nm * u.w_e_rad_s -
         p.final_drive_ratio * rr * (mu_m - mu_g) / (p.wheel_radius_m * (rs + rr)) * pt.T_e_Nm *
             pt.v_actual_mps;
}

// Eq. (10).
double VehicleModel::SocRate_per_s(double P_batt_W) const {
  const VehicleParams& p = config_.vehicle;
  const double V = p.battery_voltage_V;
  const double R = p.battery_resistance_ohm;
  const double disc = V * V - 4.0 * R * P_batt_W;
  PF_CHECK(disc >= 0.0);
  return -(V - std::sqrt(disc)) / (2.0 * R * p.battery_capacity_As);
}

// Eq. (19).
double VehicleModel::DvRate_mps2(int k, double dv_mps, double dT_Nm) const {
  const VehicleParams& p = config_.vehicle;
  const double v = plan_[static_cast<std::size_t>(k)].v_mps;
  return (-0.5 * p.air_density_kg_m3 * p.drag_coeff * p.frontal_area_m2 * dv_mps *
              (2.0 * v + dv_mps) +
          dT_Nm / p.wheel_radius_m) /
         p.mass_kg;
}

void VehicleModel::StepFlexible(int k, double dx_m, double dv_mps, double dT_Nm,
                                double* dx_next, double* dv_next) const {
  const double dt = config_.time_step_s;
  *dx_next = dx_m + dt * dv_mps;                          // Eqs. (18), (24)
  *dv_next = dv_mps + dt * DvRate_mps2(k, dv_mps, dT_Nm); // Eqs. (19), (24)
}

Infeasibility VehicleModel::SocDeltaAndFuel(int k, double dv_mps, const Input& u, double* dsoc,
                                            double* fuel_g) const {
  if (u.w_e_rad_s != 0.0 &&
      !(u.w_e_rad_s >= engine_->min_speed_rad_s() && u.w_e_rad_s <= engine_->max_speed_rad_s())) {
    return Infeasibility::kEngineSpeedGap;
  }
  const PowertrainPoint pt = Powertrain(k, dv_mps, u);
  if (std::isnan(pt.fuel_rate_g_s)) return Infeasibility::kEngineSpeedGap;
  if (!(pt.P_batt_W <= config_.vehicle.MaxBatteryPower_W())) {
    return Infeasibility::kBatteryPowerLimit;
  }
  *dsoc = config_.time_step_s * SocRate_per_s(pt.P_batt_W);
  *fuel_g = config_.time_step_s * pt.fuel_rate_g_s;
  return Infeasibility::kNone;
}

double VehicleModel::MinDv(int k) const {
  const double lo = config_.bounds.dv_mps.lo;
  if (!config_.bounds.forbid_reverse) return lo;
  return std::max(lo, -cycle_.speed_mps[static_cast<std::size_t>(k)]);
}

bool VehicleModel::InStateBox(int k, const State& x) const {
  const ProblemBounds& b = config_.bounds;
  return b.dx_m.Contains(x.dx_m) && x.dv_mps >= MinDv(k) && x.dv_mps <= b.dv_mps.hi &&
         b.soc.Contains(x.soc);
}

StepResult VehicleModel::Step(int k, const State& x, const Input& u) const {
  PF_CHECK(k >= 0 && k < steps());
  StepResult r;
  const ProblemBounds& b = config_.bounds;
  if (!b.w_e_rad_s.Contains(u.w_e_rad_s) || !b.dT_Nm.Contains(u.dT_Nm)) {
    r.infeasibility = Infeasibility::kInputBox;
    return r;
  }
  if (u.w_e_rad_s != 0.0 &&
      !(u.w_e_rad_s >= engine_->min_speed_rad_s() && u.w_e_rad_s <= engine_->max_speed_rad_s())) {
    r.infeasibility = Infeasibility::kEngineSpeedGap;
    return r;
  }
  r.pt = Powertrain(k, x.dv_mps, u);
  if (std::isnan(r.pt.fuel_rate_g_s)) {
    r.infeasibility = Infeasibility::kEngineSpeedGap;
    return r;
  }
  if (!(r.pt.P_batt_W <= config_.vehicle.MaxBatteryPower_W())) {
    r.infeasibility = Infeasibility::kBatteryPowerLimit;
    return r;
  }
  const double dt = config_.time_step_s;
  StepFlexible(k, x.dx_m, x.dv_mps, u.dT_Nm, &r.next.dx_m, &r.next.dv_mps);
  r.next.soc = x.soc + dt * SocRate_per_s(r.pt.P_batt_W);  // Eqs. (10), (24)
  r.fuel_g = dt * r.pt.fuel_rate_g_s;                        // Eq. (12)
  if (!InStateBox(k + 1, r.next)) r.infeasibility = Infeasibility::kStateBox;
  return r;
}

}  // namespace powerflex
