// runtime::SuspensionWatch with a clock of the test's own: steady ticks are no suspension, one
// jump longer than the threshold is reported once with its length.

#include "powerflex/runtime/suspension.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "test_util.h"

namespace powerflex::runtime {
namespace {

using Clock = SuspensionWatch::Clock;

// Advances 0.25 s per reading; by `jump_s` more on the first reading after Jump().
class FakeClock {
 public:
  Clock::time_point Now() {
    std::lock_guard<std::mutex> lock(mu_);
    t_ += std::chrono::milliseconds(250);
    if (jump_s_ > 0.0) {
      t_ += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(jump_s_));
      jump_s_ = 0.0;
    }
    ++readings_;
    return t_;
  }
  void Jump(double s) {
    std::lock_guard<std::mutex> lock(mu_);
    jump_s_ = s;
  }
  int readings() {
    std::lock_guard<std::mutex> lock(mu_);
    return readings_;
  }

 private:
  std::mutex mu_;
  Clock::time_point t_{};
  double jump_s_ = 0.0;
  int readings_ = 0;
};

TEST(SuspensionWatchTest, ReportsAGapLongerThanTheThresholdOnceWithItsLength) {
  FakeClock clock;
  std::mutex mu;
  std::vector<double> gaps;
  SuspensionWatch watch(
      5.0,
      [&](double gap_s) {
        std::lock_guard<std::mutex> lock(mu);
        gaps.push_back(gap_s);
      },
      0.001, [&] { return clock.Now(); });
  // Hundreds of steady readings (0.25 s apart, below the 5 s threshold): nothing.
  ASSERT_TRUE(test::WaitFor([&] { return clock.readings() > 200; }, 30));
  {
    std::lock_guard<std::mutex> lock(mu);
    EXPECT_TRUE(gaps.empty());
  }
  clock.Jump(4.7);  // 4.95 s between two readings: still below
  const int after_small = clock.readings();
  ASSERT_TRUE(test::WaitFor([&] { return clock.readings() > after_small + 50; }, 30));
  {
    std::lock_guard<std::mutex> lock(mu);
    EXPECT_TRUE(gaps.empty());
  }
  clock.Jump(30.0);  // 30.25 s between two readings
  ASSERT_TRUE(test::WaitFor([&] {
    std::lock_guard<std::mutex> lock(mu);
    return !gaps.empty();
  }, 30));
  clock.Jump(30.0);  // a second one is not reported: the watch has ended
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::lock_guard<std::mutex> lock(mu);
  ASSERT_EQ(gaps.size(), 1u);
  EXPECT_DOUBLE_EQ(gaps[0], 30.25);
}

TEST(SuspensionWatchTest, RefusesThresholdsAndTicksOutOfRange) {
  auto nothing = [](double) {};
  EXPECT_THROW(SuspensionWatch(0.0, nothing), std::invalid_argument);
  EXPECT_THROW(SuspensionWatch(-1.0, nothing), std::invalid_argument);
  EXPECT_THROW(SuspensionWatch(1.0, nothing, 0.0), std::invalid_argument);
  EXPECT_THROW(SuspensionWatch(1.0, nothing, 1.0), std::invalid_argument);
  EXPECT_THROW(SuspensionWatch(1.0, {}), std::invalid_argument);
  SuspensionWatch fine(1.0, nothing, 0.5);  // and it stops at once when destroyed
}

}  // namespace
}  // namespace powerflex::runtime
