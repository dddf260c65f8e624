#pragma once
// The vehicle and powertrain model, paper Eqs. (1)-(19), as DESIGN.md section 1 sets out,
// discretised with the Euler rule of Eq. (24).

#include <array>
#include <memory>
#include <vector>

#include "powerflex/core/config.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/engine_map.h"

namespace powerflex {

/// X = [dx, dv, SoC] (m, m/s, fraction), Eq. (20).
struct State {
  double dx_m = 0.0;
  double dv_mps = 0.0;
  double soc = 0.6;
};

/// U = [w_e, dT_d] (rad/s, N*m at the wheel), Eq. (22). w_e = 0 is engine off.
struct Input {
  double w_e_rad_s = 0.0;
  double dT_Nm = 0.0;
};

/// Why an input is not admissible at a state. The first failing check is reported.
enum class Infeasibility {
  kNone = 0,
  kEngineSpeedGap,      ///< 0 < w_e < map minimum, or above the map maximum
  kInputBox,            ///< w_e or dT_d outside the input box
  kBatteryPowerLimit,   ///< P_batt > V^2 / (4R): Eq. (10) has no real solution
  kStateBox,            ///< next state outside the state box (incl. v + dv < 0 if forbidden)
};
const char* ToString(Infeasibility reason);

/// The upper-level plan at one step, Eq. (1): speed, acceleration and wheel torque.
struct PlanPoint {
  double v_mps = 0.0;      ///< v(k)
  double a_mps2 = 0.0;     ///< (v(k+1) - v(k)) / dt
  double T_d_Nm = 0.0;     ///< r * (m a + 0.5 rho Cd Af v^2 + mu_R m g)
};

/// The plan for a whole cycle: N points, one per control step.
std::vector<PlanPoint> MakePlan(const DriveCycle& cycle, const VehicleParams& vehicle);

/// Everything the powertrain does in one step for a given (state, input).
struct PowertrainPoint {
  double v_actual_mps = 0.0;  ///< v + dv (DESIGN.md: the powertrain sees the actual speed)
  double T_d_actual_Nm = 0.0; ///< T_d + dT_d
  double w_d_rad_s = 0.0;     ///< v_actual / r
  double w_r_rad_s = 0.0;     ///< ring = motor speed, k_c w_d, Eq. (2)
  double w_g_rad_s = 0.0;     ///< generator (sun) speed, Eq. (3)
  double T_e_Nm = 0.0;        ///< engine torque, Eq. (13) (0 when off)
  double T_r_Nm = 0.0;        ///< ring torque, Eq. (6)
  double T_g_Nm = 0.0;        ///< generator torque, Eq. (5)
  double T_m_Nm = 0.0;        ///< motor torque, Eq. (7)
  double P_e_W = 0.0;         ///< engine mechanical power T_e w_e
  double P_m_W = 0.0;         ///< motor electrical power (positive: drawn from battery)
  double P_g_W = 0.0;         ///< generator electrical power (positive: drawn)
  double P_batt_W = 0.0;      ///< P_m + P_g, Eq. (8) (positive: discharging)
  double fuel_rate_g_s = 0.0; ///< Eq. (12)
};

/// Result of one plant step.
struct StepResult {
  Infeasibility infeasibility = Infeasibility::kNone;
  State next;            ///< valid when feasible (also filled when only the state box fails)
  double fuel_g = 0.0;   ///< dt * fuel rate
  PowertrainPoint pt;
  bool feasible() const { return infeasibility == Infeasibility::kNone; }
};

/// The model of one vehicle on one cycle: parameters, engine map, plan. Immutable and
/// thread-safe after construction.
class VehicleModel {
 public:
  /// `config` must be valid (checked: throws std::invalid_argument with the message).
  VehicleModel(const ProblemConfig& config, const EngineMapData& engine_data,
               const DriveCycle& cycle);

  const ProblemConfig& config() const { return config_; }
  const VehicleParams& vehicle() const { return config_.vehicle; }
  const ProblemBounds& bounds() const { return config_.bounds; }
  const EngineMap& engine() const { return *engine_; }
  const std::vector<PlanPoint>& plan() const { return plan_; }
  const DriveCycle& cycle() const { return cycle_; }
  double dt_s() const { return config_.time_step_s; }
  /// Number of control steps N.
  int steps() const { return static_cast<int>(plan_.size()); }

  /// The input grid: w_e values (0 first, then the in-map values; grid points in the engine
  /// speed gap are dropped since they are never feasible) and dT_d values.
  const std::vector<double>& engine_speed_grid() const { return w_e_grid_; }
  const std::vector<double>& torque_deviation_grid() const { return dT_grid_; }

  /// The powertrain operating point at step k (Eqs. (2)-(9), (12), (13)). Does not check
  /// feasibility beyond what is needed to compute it; fuel is 0 when the engine is off.
  PowertrainPoint Powertrain(int k, double dv_mps, const Input& u) const;

  /// Eq. (9) as the paper writes it, with the sign exponents k_m, k_g taken from the signs of
  /// the per-machine mechanical powers. Equal to Powertrain().P_batt_W when both machines'
  /// signs match the pattern (tests check this); kept for that comparison only.
  double BatteryPowerEq9_W(int k, double dv_mps, const Input& u) const;

  /// Eq. (10): dSoC/dt for a battery power (requires P <= V^2/(4R)).
  double SocRate_per_s(double P_batt_W) const;

  /// Eq. (19): d(dv)/dt.
  double DvRate_mps2(int k, double dv_mps, double dT_Nm) const;

  /// One Euler step of Eq. (24) with all feasibility checks.
  StepResult Step(int k, const State& x, const Input& u) const;

  /// (dx, dv) after one step, Eqs. (18)-(19): independent of SoC and w_e.
  void StepFlexible(int k, double dx_m, double dv_mps, double dT_Nm, double* dx_next,
                    double* dv_next) const;

  /// SoC change over one step (dt * Eq. (10)) and fuel, given v-deviation and input; returns
  /// kNone, kEngineSpeedGap or kBatteryPowerLimit.
  Infeasibility SocDeltaAndFuel(int k, double dv_mps, const Input& u, double* dsoc,
                                double* fuel_g) const;

  /// The lowest dv allowed at step k: max(bounds.dv lo, -v(k)) when reversing is forbidden.
  double MinDv(int k) const;
  /// The same for the state after the final step (k = N uses v(N)).
  bool InStateBox(int k, const State& x) const;

 private:
  ProblemConfig config_;
  DriveCycle cycle_;
  std::shared_ptr<const EngineMap> engine_;
  std::vector<PlanPoint> plan_;
  std::vector<double> w_e_grid_;
  std::vector<double> dT_grid_;
};

/// A uniform grid lo, lo + step, ..., up to hi (hi included when within 1e-9 of a point).
std::vector<double> UniformGrid(double lo, double hi, double step);

}  // namespace powerflex
