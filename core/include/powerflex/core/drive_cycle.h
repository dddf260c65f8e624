#pragma once
// A drive cycle: the upper-level controller's speed plan v(k), uniformly sampled.

#include <string>
#include <vector>

namespace powerflex {

struct DriveCycle {
  std::string name;                 ///< for reports (usually the file stem)
  double time_step_s = 1.0;         ///< uniform sample time of speed_mps
  std::vector<double> speed_mps;    ///< v(0..N), N + 1 samples, each finite and >= 0

  /// Number of control steps N (one less than the number of samples).
  int Steps() const { return speed_mps.empty() ? 0 : static_cast<int>(speed_mps.size()) - 1; }

  /// The samples with from_s <= t <= to_s (t = k * time_step_s). Throws std::invalid_argument
  /// naming the bounds when the window is empty, inverted or outside the cycle.
  DriveCycle Segment(double from_s, double to_s) const;
};

}  // namespace powerflex
