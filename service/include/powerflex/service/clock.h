#pragma once
// The time source of the service logic. The scheduler and the training loop read time only
// through a Clock, so tests drive deadlines with a ManualClock instead of sleeping.

#include <chrono>
#include <mutex>

namespace powerflex::service {

using TimePoint = std::chrono::steady_clock::time_point;
using Duration = std::chrono::steady_clock::duration;

class Clock {
 public:
  virtual ~Clock() = default;
  /// Monotonic; thread-safe.
  virtual TimePoint Now() const = 0;
};

/// std::chrono::steady_clock.
class SteadyClock final : public Clock {
 public:
  TimePoint Now() const override { return std::chrono::steady_clock::now(); }
};

/// A clock that moves only when told to (tests, the in-memory transport). Thread-safe.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(TimePoint start = TimePoint{}) : now_(start) {}
  TimePoint Now() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return now_;
  }
  /// Moves time forward by `d` (a negative d is ignored: the clock is monotonic).
  void Advance(Duration d) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (d > Duration::zero()) now_ += d;
  }

 private:
  mutable std::mutex mutex_;
  TimePoint now_;
};

}  // namespace powerflex::service
