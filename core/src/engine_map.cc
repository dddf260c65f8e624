#include "powerflex/core/engine_map.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace powerflex {
namespace internal {
namespace {

bool StrictlyIncreasing(const std::vector<double>& v) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    if (!(v[i] > v[i - 1])) return false;
  }
  return true;
}

bool AllFinite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// Index i with grid[i] <= x <= grid[i+1]; x must be inside [front, back].
std::size_t Bracket(const std::vector<double>& grid, double x) {
  auto it = std::upper_bound(grid.begin(), grid.end(), x);
  std::size_t i = static_cast<std::size_t>(it - grid.begin());
  if (i == 0) return 0;
  return std::min(i - 1, grid.size() - 2);
}

double Interp1(const std::vector<double>& xs, const std::vector<double>& ys, double x) {
  const std::size_t i = Bracket(xs, x);
  const double t = (x - xs[i]) / (xs[i + 1] - xs[i]);
  return ys[i] + t * (ys[i + 1] - ys[i]);
}

}  // namespace
}  // namespace internal

void EngineMapData::Validate() const {
  auto fail = [](const std::string& what) {
    throw std::invalid_argument("engine map: " + what);
  };
  if (speed_rad_s.size() < 2) fail("needs at least 2 speeds");
  if (torque_Nm.size() < 2) fail("needs at least 2 torques");
  if (!internal::StrictlyIncreasing(speed_rad_s)) fail("speeds must be strictly increasing");
  if (!internal::StrictlyIncreasing(torque_Nm)) fail("torques must be strictly increasing");
  if (fuel_g_s.size() != speed_rad_s.size() * torque_Nm.size()) {
    fail("fuel grid has " + std::to_string(fuel_g_s.size()) + " values, expected " +
         std::to_string(speed_rad_s.size() * torque_Nm.size()));
  }
  if (!internal::AllFinite(speed_rad_s) || !internal::AllFinite(torque_Nm) ||
      !internal::AllFinite(fuel_g_s)) {
    fail("non-finite value in the fuel grid");
  }
  if (speed_rad_s.front() <= 0.0) fail("speeds must be > 0");
  for (double f : fuel_g_s) {
    if (f < 0.0) fail("fuel rates must be >= 0");
  }
  if (full_load_speed_rad_s.size() < 2 ||
      full_load_speed_rad_s.size() != full_load_torque_Nm.size()) {
    fail("full-load curve needs >= 2 points and one torque per speed");
  }
  if (!internal::StrictlyIncreasing(full_load_speed_rad_s)) {
    fail("full-load speeds must be strictly increasing");
  }
  if (!internal::AllFinite(full_load_speed_rad_s) || !internal::AllFinite(full_load_torque_Nm)) {
    fail("non-finite value in the full-load curve");
  }
  for (double t : full_load_torque_Nm) {
    if (t <= 0.0) fail("full-load torques must be > 0");
  }
  if (full_load_speed_rad_s.front() > speed_rad_s.front() + 1e-9 ||
      full_load_speed_rad_s.back() < speed_rad_s.back() - 1e-9) {
    fail("full-load curve must cover the map's speed range");
  }
}

// Eq. (13).
double OptimalTorqueLine_Nm(double w_e_rad_s) {
  const double w = w_e_rad_s;
  return 60.0 * std::atan(w / 70.0) - 0.00018 * w * w + 0.14 * w;
}

double EngineMap::AutomaticScale(const EngineMapData& data) {
  data.Validate();
  const double lo = data.speed_rad_s.front();
  const double hi = data.speed_rad_s.back();
  double worst = 0.0;
  auto check = [&](double w) {
    const double full = internal::Interp1(data.full_load_speed_rad_s, data.full_load_torque_Nm, w);
    worst = std::max(worst, OptimalTorqueLine_Nm(w) / full);
  };
  const int n = static_cast<int>(std::ceil((hi - lo) / 0.01));
  for (int i = 0; i <= n; ++i) check(std::min(hi, lo + 0.01 * i));
  for (double w : data.full_load_speed_rad_s) {
    if (w >= lo && w <= hi) check(w);
  }
  // The line may touch the scaled curve, never exceed it: round the factor up slightly.
  return worst * (1.0 + 1e-12);
}

EngineMap::EngineMap(const EngineMapData& data, const EngineOptions& options) {
  data.Validate();
  scale_ = options.torque_scale > 0.0 ? options.torque_scale : AutomaticScale(data);
  speed_ = data.speed_rad_s;
  const std::size_t ns = data.speed_rad_s.size();
  const std::size_t nt = data.torque_Nm.size();
  raw_masked_ = data.fuel_g_s;
  for (std::size_t i = 0; i < ns; ++i) {
    const double full = internal::Interp1(data.full_load_speed_rad_s, data.full_load_torque_Nm,
                                          data.speed_rad_s[i]);
    // Feasible torque indices are those at or below the full-load torque.
    std::size_t feasible = 0;
    while (feasible < nt && data.torque_Nm[feasible] <= full + 1e-9) ++feasible;
    if (feasible < 2) {
      std::ostringstream os;
      os << "engine map: fewer than two feasible torques at speed " << data.speed_rad_s[i]
         << " rad/s (full load " << full << " N*m)";
      throw std::invalid_argument(os.str());
    }
    const double t1 = data.torque_Nm[feasible - 2];
    const double t2 = data.torque_Nm[feasible - 1];
    const double f1 = data.fuel_g_s[i * nt + feasible - 2];
    const double f2 = data.fuel_g_s[i * nt + feasible - 1];
    const double slope = (f2 - f1) / (t2 - t1);
    for (std::size_t j = feasible; j < nt; ++j) {
      raw_masked_[i * nt + j] = f2 + slope * (data.torque_Nm[j] - t2);
    }
  }
  torque_.resize(nt);
  for (std::size_t j = 0; j < nt; ++j) torque_[j] = scale_ * data.torque_Nm[j];
  fuel_.resize(raw_masked_.size());
  for (std::size_t i = 0; i < raw_masked_.size(); ++i) fuel_[i] = scale_ * raw_masked_[i];
  fl_speed_ = data.full_load_speed_rad_s;
  fl_torque_.resize(data.full_load_torque_Nm.size());
  for (std::size_t i = 0; i < fl_torque_.size(); ++i) {
    fl_torque_[i] = scale_ * data.full_load_torque_Nm[i];
  }
}

double EngineMap::FullLoadTorque_Nm(double w_e_rad_s) const {
  return internal::Interp1(fl_speed_, fl_torque_, w_e_rad_s);
}

double EngineMap::OperatingTorque_Nm(double w_e_rad_s) const {
  return std::min(OptimalTorqueLine_Nm(w_e_rad_s), FullLoadTorque_Nm(w_e_rad_s));
}

EngineQuery EngineMap::FuelRate_g_s(double w, double T, double* fuel_g_s) const {
  if (!(w >= speed_.front() && w <= speed_.back())) return EngineQuery::kSpeedOutOfRange;
  if (!(T >= torque_.front() && T <= torque_.back())) return EngineQuery::kTorqueOutOfRange;
  const std::size_t i = internal::Bracket(speed_, w);
  const std::size_t j = internal::Bracket(torque_, T);
  const std::size_t nt = torque_.size();
  const double s = (w - speed_[i]) / (speed_[i + 1] - speed_[i]);
  const double t = (T - torque_[j]) / (torque_[j + 1] - torque_[j]);
  const double f00 = fuel_[i * nt + j];
  const double f01 = fuel_[i * nt + j + 1];
  const double f10 = fuel_[(i + 1) * nt + j];
  const double f11 = fuel_[(i + 1) * nt + j + 1];
  *fuel_g_s = (1 - s) * ((1 - t) * f00 + t * f01) + s * ((1 - t) * f10 + t * f11);
  return EngineQuery::kOk;
}

double EngineMap::MaskedRawFuel_g_s(std::size_t speed_index, std::size_t torque_index) const {
  return raw_masked_.at(speed_index * torque_.size() + torque_index);
}

}  // namespace powerflex
