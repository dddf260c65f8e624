#include "powerflex/core/drive_cycle.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>

namespace powerflex {
namespace {

std::string FormatSeconds(double x) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), x);
  return std::string(buf, result.ptr);
}

}  // namespace

DriveCycle DriveCycle::Segment(double from_s, double to_s) const {
  const double end_s = static_cast<double>(Steps()) * time_step_s;
  const std::string what = "DriveCycle::Segment(from_s = " + FormatSeconds(from_s) +
                           ", to_s = " + FormatSeconds(to_s) + ") on '" + name + "' (0.." +
                           FormatSeconds(end_s) + " s, dt " + FormatSeconds(time_step_s) + " s): ";
  if (!std::isfinite(from_s) || !std::isfinite(to_s)) {
    throw std::invalid_argument(what + "bounds must be finite");
  }
  if (from_s > to_s) throw std::invalid_argument(what + "window is inverted");
  if (speed_mps.empty() || !(time_step_s > 0.0)) {
    throw std::invalid_argument(what + "the cycle has no samples");
  }
  // Sample times k*dt carry rounding error; a bound within 1e-9 dt of a sample includes it.
  const double tol = 1e-9;
  if (from_s < -tol * time_step_s || to_s > end_s + tol * time_step_s) {
    throw std::invalid_argument(what + "window is outside the cycle");
  }
  const double first = std::ceil(from_s / time_step_s - tol);
  const double last = std::floor(to_s / time_step_s + tol);
  if (last - first < 1.0) {
    throw std::invalid_argument(what + "window holds fewer than 2 samples (one step)");
  }
  const auto k0 = static_cast<std::size_t>(std::max(first, 0.0));
  const auto k1 = static_cast<std::size_t>(last);
  DriveCycle out;
  out.name = name + "[" + FormatSeconds(from_s) + "-" + FormatSeconds(to_s) + "s]";
  out.time_step_s = time_step_s;
  out.speed_mps.assign(speed_mps.begin() + static_cast<std::ptrdiff_t>(k0),
                       speed_mps.begin() + static_cast<std::ptrdiff_t>(k1) + 1);
  return out;
}

}  // namespace powerflex
