// DriveCycle::Segment (core/src/drive_cycle.cc).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "powerflex/core/drive_cycle.h"

namespace powerflex {
namespace {

using ::testing::HasSubstr;

// v(k) = k, k = 0..10, dt = 1 s.
DriveCycle Ramp(double dt) {
  DriveCycle c;
  c.name = "ramp";
  c.time_step_s = dt;
  for (int k = 0; k <= 10; ++k) c.speed_mps.push_back(static_cast<double>(k));
  return c;
}

std::string SegmentError(const DriveCycle& c, double from_s, double to_s) {
  try {
    c.Segment(from_s, to_s);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "no std::invalid_argument for [" << from_s << ", " << to_s << "]";
  return "";
}

TEST(DriveCycleSegmentTest, InclusiveBounds) {
  const DriveCycle s = Ramp(1.0).Segment(2.0, 5.0);
  EXPECT_EQ(s.speed_mps, (std::vector<double>{2, 3, 4, 5}));
  EXPECT_EQ(s.time_step_s, 1.0);
  EXPECT_EQ(s.Steps(), 3);
  EXPECT_EQ(s.name, "ramp[2-5s]");
}

TEST(DriveCycleSegmentTest, WholeCycle) {
  const DriveCycle c = Ramp(1.0);
  const DriveCycle s = c.Segment(0.0, 10.0);
  EXPECT_EQ(s.speed_mps, c.speed_mps);
  EXPECT_EQ(s.name, "ramp[0-10s]");
}

TEST(DriveCycleSegmentTest, FractionalBoundsTakeTheSamplesInside) {
  const DriveCycle s = Ramp(1.0).Segment(1.5, 4.2);
  EXPECT_EQ(s.speed_mps, (std::vector<double>{2, 3, 4}));
  EXPECT_EQ(s.name, "ramp[1.5-4.2s]");
}

TEST(DriveCycleSegmentTest, TenthSecondStepToleratesRounding) {
  // 0.3 / 0.1 = 2.9999999999999996 in binary: sample 3 (t = 0.3 s) must still be included.
  const DriveCycle s = Ramp(0.1).Segment(0.3, 0.6);
  EXPECT_EQ(s.speed_mps, (std::vector<double>{3, 4, 5, 6}));
  EXPECT_EQ(s.time_step_s, 0.1);
  const DriveCycle all = Ramp(0.1).Segment(0.0, 1.0);
  EXPECT_EQ(all.speed_mps.size(), 11u);
}

TEST(DriveCycleSegmentTest, InvertedWindowThrows) {
  const std::string msg = SegmentError(Ramp(1.0), 5.0, 2.0);
  EXPECT_THAT(msg, HasSubstr("from_s = 5"));
  EXPECT_THAT(msg, HasSubstr("to_s = 2"));
  EXPECT_THAT(msg, HasSubstr("inverted"));
}

TEST(DriveCycleSegmentTest, OutsideTheCycleThrows) {
  EXPECT_THAT(SegmentError(Ramp(1.0), -1.0, 3.0), HasSubstr("outside the cycle"));
  const std::string msg = SegmentError(Ramp(1.0), 8.0, 11.0);
  EXPECT_THAT(msg, HasSubstr("to_s = 11"));
  EXPECT_THAT(msg, HasSubstr("outside the cycle"));
  EXPECT_THAT(msg, HasSubstr("0..10 s"));
}

TEST(DriveCycleSegmentTest, EmptyOrSingleSampleWindowThrows) {
  EXPECT_THAT(SegmentError(Ramp(1.0), 1.2, 1.8), HasSubstr("fewer than 2 samples"));
  EXPECT_THAT(SegmentError(Ramp(1.0), 3.0, 3.0), HasSubstr("fewer than 2 samples"));
}

TEST(DriveCycleSegmentTest, NonFiniteBoundsThrow) {
  EXPECT_THAT(SegmentError(Ramp(1.0), 0.0, std::numeric_limits<double>::quiet_NaN()),
              HasSubstr("finite"));
}

}  // namespace
}  // namespace powerflex
