#include "powerflex/runtime/suspension.h"

#include <stdexcept>
#include <string>

namespace powerflex::runtime {

SuspensionWatch::SuspensionWatch(double threshold_s, std::function<void(double)> on_suspended,
                                 double tick_s, std::function<Clock::time_point()> now)
    : threshold_s_(threshold_s),
      tick_s_(tick_s),
      on_suspended_(std::move(on_suspended)),
      now_(std::move(now)) {
  if (!(threshold_s_ > 0.0) || !(tick_s_ > 0.0) || !(tick_s_ < threshold_s_)) {
    throw std::invalid_argument("SuspensionWatch: threshold " + std::to_string(threshold_s_) +
                                " s and tick " + std::to_string(tick_s_) +
                                " s must be > 0, the tick below the threshold");
  }
  if (!on_suspended_ || !now_) throw std::invalid_argument("SuspensionWatch: no handler or clock");
  thread_ = std::thread([this] { Loop(); });
}

SuspensionWatch::~SuspensionWatch() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void SuspensionWatch::Loop() {
  const auto tick = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(tick_s_));
  Clock::time_point last = now_();
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    cv_.wait_for(lock, tick, [this] { return stop_; });
    if (stop_) break;
    const Clock::time_point t = now_();
    const double gap_s = std::chrono::duration<double>(t - last).count();
    last = t;
    if (gap_s > threshold_s_) {
      lock.unlock();
      on_suspended_(gap_s);
      return;  // once
    }
  }
}

}  // namespace powerflex::runtime
