#pragma once
// A watch for this process having been suspended: SIGSTOP, a frozen VM or container, a
// machine too loaded to run it. A thread wakes every tick on the steady clock; when two
// wake-ups are further apart than the threshold, it calls the handler once, with the gap.
//
// Why (docs/fastdds.md, "A peer dropped on one side only stays cut off"): a process silent for
// longer than its DDS lease may have been dropped by its peers while it still counts them as
// matched, and Fast DDS 2.9.1 can then leave the two cut off for good. dds::Node exits the
// process when it was suspended that long (kExitSuspended), so that its supervisor starts it
// afresh, as after a crash.

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace powerflex::runtime {

class SuspensionWatch {
 public:
  using Clock = std::chrono::steady_clock;
  /// Starts the thread. threshold_s and tick_s > 0 and tick_s < threshold_s, else
  /// std::invalid_argument. `now` is the clock (tests give their own).
  SuspensionWatch(double threshold_s, std::function<void(double gap_s)> on_suspended,
                  double tick_s = 0.25, std::function<Clock::time_point()> now = Clock::now);
  /// Stops and joins the thread (a handler running then finishes first).
  ~SuspensionWatch();
  SuspensionWatch(const SuspensionWatch&) = delete;
  SuspensionWatch& operator=(const SuspensionWatch&) = delete;

 private:
  void Loop();

  const double threshold_s_;
  const double tick_s_;
  const std::function<void(double)> on_suspended_;
  const std::function<Clock::time_point()> now_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace powerflex::runtime
