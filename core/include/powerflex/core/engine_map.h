#pragma once
// The engine: optimal-torque line Eq. (13) and the fuel-rate map gamma(w_e, T_e) of
// Eq. (12), scaled ADVISOR-style (torque axis and fuel rate times one factor, so BSFC is
// unchanged) so that the line lies under the scaled full-load curve.

#include <optional>
#include <string>
#include <vector>

#include "powerflex/core/config.h"

namespace powerflex {

/// Raw engine data as measured (before scaling): a full rectangular fuel-rate grid and the
/// full-load curve. Loaded by powerflex::io from data/fc_prius_jpn_*.csv.
struct EngineMapData {
  std::vector<double> speed_rad_s;     ///< strictly increasing, >= 2 values
  std::vector<double> torque_Nm;       ///< strictly increasing, >= 2 values
  std::vector<double> fuel_g_s;        ///< speed-major: fuel_g_s[i * torque.size() + j]
  std::vector<double> full_load_speed_rad_s;  ///< strictly increasing, covers speed_rad_s
  std::vector<double> full_load_torque_Nm;    ///< > 0

  /// Throws std::invalid_argument naming the field and the problem.
  void Validate() const;
};

/// Eq. (13): the optimal engine torque on the efficiency line, N*m (w in rad/s).
double OptimalTorqueLine_Nm(double w_e_rad_s);

/// Why a map query has no answer.
enum class EngineQuery { kOk, kSpeedOutOfRange, kTorqueOutOfRange };

class EngineMap {
 public:
  /// Builds the scaled, masked map. Grid points above the (unscaled) full-load curve are not
  /// physical in the source (flat copies); they are replaced by linear extrapolation in
  /// torque from the two highest feasible points at the same speed (fuel rate is close to
  /// affine in torque at fixed speed, the Willans line). Then torque axis and fuel are
  /// scaled by `scale` (options.torque_scale, or the automatic factor when it is 0).
  EngineMap(const EngineMapData& data, const EngineOptions& options);

  double scale() const { return scale_; }
  double min_speed_rad_s() const { return speed_.front(); }
  double max_speed_rad_s() const { return speed_.back(); }

  /// Scaled full-load torque at w (linear interpolation), w inside the speed range.
  double FullLoadTorque_Nm(double w_e_rad_s) const;

  /// Engine torque actually produced at w_e > 0: Eq. (13) clipped to the scaled full-load
  /// curve (a no-op with the automatic scale).
  double OperatingTorque_Nm(double w_e_rad_s) const;

  /// Bilinear interpolation of the scaled map; never reads outside the grid.
  EngineQuery FuelRate_g_s(double w_e_rad_s, double torque_Nm, double* fuel_g_s) const;

  /// The smallest scale that puts Eq. (13) under the scaled full-load curve over the map's
  /// speed range (checked on a 0.01 rad/s lattice and at every curve knot).
  static double AutomaticScale(const EngineMapData& data);

  /// The masked, unscaled grid value (for tests of the masking).
  double MaskedRawFuel_g_s(std::size_t speed_index, std::size_t torque_index) const;

 private:
  double scale_ = 1.0;
  std::vector<double> speed_;       // rad/s
  std::vector<double> torque_;      // scaled N*m
  std::vector<double> fuel_;        // scaled g/s, speed-major
  std::vector<double> raw_masked_;  // unscaled, masked
  std::vector<double> fl_speed_;
  std::vector<double> fl_torque_;   // scaled
};

}  // namespace powerflex
