// The engine map: scaling keeps BSFC, masking of non-physical points, bilinear reads inside
// the grid only, and the automatic scale puts Eq. (13) under the full-load curve.

#include "powerflex/core/engine_map.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;

TEST(EngineMapTest, OptimalTorqueLineByHand) {
  // Eq. (13) at 100 rad/s: 60 atan(100/70) - 1.8 + 14 = 60 * 0.96007 + 12.2.
  EXPECT_NEAR(OptimalTorqueLine_Nm(100.0), 60.0 * std::atan(100.0 / 70.0) + 12.2, 1e-12);
  EXPECT_NEAR(OptimalTorqueLine_Nm(100.0), 69.8043, 1e-3);
  EXPECT_EQ(OptimalTorqueLine_Nm(0.0), 0.0);
}

TEST(EngineMapTest, AutomaticScaleIsTheSmallestThatFits) {
  const EngineMapData& d = PriusEngine();
  const double s = EngineMap::AutomaticScale(d);
  // data/PROVENANCE.md: about 1.10 (the line is 94.8 vs 88.4 N*m at 200 rad/s).
  EXPECT_GT(s, 1.05);
  EXPECT_LT(s, 1.15);
  const EngineMap map(d, EngineOptions{});
  EXPECT_DOUBLE_EQ(map.scale(), s);
  // Under the scaled curve everywhere on a lattice, and touching it somewhere (smallest).
  double worst = 0.0;
  for (double w = map.min_speed_rad_s(); w <= map.max_speed_rad_s(); w += 0.5) {
    const double ratio = OptimalTorqueLine_Nm(w) / map.FullLoadTorque_Nm(w);
    EXPECT_LE(ratio, 1.0 + 1e-12) << "w " << w;
    worst = std::max(worst, ratio);
    EXPECT_DOUBLE_EQ(map.OperatingTorque_Nm(w), OptimalTorqueLine_Nm(w));
  }
  EXPECT_GT(worst, 0.999);
}

TEST(EngineMapTest, MasksPointsAboveFullLoadByExtrapolation) {
  const EngineMap map(PriusEngine(), EngineOptions{1.0});
  // At 1000 rpm the full-load torque is 77.292 N*m; grid torques 85.02, 93.43, 101.97 are above
  // it and hold flat copies 0.5279 g/s in the source. The two highest feasible points are
  // (67.9356, 0.4808) and (76.4784, 0.5279): slope 0.0471 / 8.5428 g/s per N*m.
  EXPECT_DOUBLE_EQ(map.MaskedRawFuel_g_s(0, 8), 0.5279);  // feasible, unchanged
  EXPECT_NEAR(map.MaskedRawFuel_g_s(0, 9), 0.5279 + 0.0471 / 8.5428 * (85.0212 - 76.4784), 1e-12);
  EXPECT_NEAR(map.MaskedRawFuel_g_s(0, 9), 0.5750, 1e-4);
  EXPECT_NEAR(map.MaskedRawFuel_g_s(0, 10), 0.5279 + 0.0471 / 8.5428 * 16.95, 1e-12);
  // At 4000 rpm every point is under the curve: nothing changes.
  const EngineMapData& d = PriusEngine();
  const std::size_t nt = d.torque_Nm.size();
  const std::size_t last = d.speed_rad_s.size() - 1;
  for (std::size_t j = 0; j < nt; ++j) {
    EXPECT_DOUBLE_EQ(map.MaskedRawFuel_g_s(last, j), d.fuel_g_s[last * nt + j]);
  }
}

// ADVISOR-style scaling multiplies torque and fuel by s: BSFC = fuel / (T w) is unchanged,
// at grid nodes and between them (bilinear weights are invariant under axis scaling).
TEST(EngineMapTest, ScalingKeepsBsfc) {
  const EngineMap raw(PriusEngine(), EngineOptions{1.0});
  const EngineMap scaled(PriusEngine(), EngineOptions{1.3});
  int checked = 0;
  for (double w = 110.0; w <= 418.0; w += 17.3) {
    for (double T = 10.0; T <= 101.0; T += 7.1) {
      double f_raw = 0.0;
      double f_scaled = 0.0;
      ASSERT_EQ(raw.FuelRate_g_s(w, T, &f_raw), EngineQuery::kOk);
      ASSERT_EQ(scaled.FuelRate_g_s(w, 1.3 * T, &f_scaled), EngineQuery::kOk);
      const double bsfc_raw = f_raw / (T * w);
      const double bsfc_scaled = f_scaled / (1.3 * T * w);
      EXPECT_NEAR(bsfc_scaled, bsfc_raw, 1e-12 * bsfc_raw);
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(EngineMapTest, BilinearAgainstHandInterpolation) {
  const EngineMap map(PriusEngine(), EngineOptions{1.0});
  const EngineMapData& d = PriusEngine();
  const std::size_t nt = d.torque_Nm.size();
  // Midpoint of the cell between speeds 2 and 3 and torques 4 and 5: the mean of 4 corners.
  const double w = 0.5 * (d.speed_rad_s[2] + d.speed_rad_s[3]);
  const double T = 0.5 * (d.torque_Nm[4] + d.torque_Nm[5]);
  const double expected = 0.25 * (map.MaskedRawFuel_g_s(2, 4) + map.MaskedRawFuel_g_s(2, 5) +
                                  map.MaskedRawFuel_g_s(3, 4) + map.MaskedRawFuel_g_s(3, 5));
  double f = 0.0;
  ASSERT_EQ(map.FuelRate_g_s(w, T, &f), EngineQuery::kOk);
  EXPECT_NEAR(f, expected, 1e-15);
  // At a node it is the node value.
  ASSERT_EQ(map.FuelRate_g_s(d.speed_rad_s[5], d.torque_Nm[3], &f), EngineQuery::kOk);
  EXPECT_DOUBLE_EQ(f, d.fuel_g_s[5 * nt + 3]);
}

TEST(EngineMapTest, NeverReadsOutsideTheGrid) {
  const EngineMap map(PriusEngine(), EngineOptions{});
  double f = -1.0;
  EXPECT_EQ(map.FuelRate_g_s(100.0, 50.0, &f), EngineQuery::kSpeedOutOfRange);
  EXPECT_EQ(map.FuelRate_g_s(420.0, 50.0, &f), EngineQuery::kSpeedOutOfRange);
  EXPECT_EQ(map.FuelRate_g_s(200.0, 5.0, &f), EngineQuery::kTorqueOutOfRange);
  EXPECT_EQ(map.FuelRate_g_s(200.0, 200.0, &f), EngineQuery::kTorqueOutOfRange);
  EXPECT_EQ(map.FuelRate_g_s(std::nan(""), 50.0, &f), EngineQuery::kSpeedOutOfRange);
  EXPECT_EQ(f, -1.0);
}

TEST(EngineMapTest, ClipsToFullLoadWithASmallScale) {
  // With scale 1 the line is above the curve for w > ~145 rad/s: the operating torque is
  // clipped to the full-load torque there.
  const EngineMap map(PriusEngine(), EngineOptions{1.0});
  EXPECT_NEAR(map.OperatingTorque_Nm(400.0), map.FullLoadTorque_Nm(400.0), 1e-12);
  EXPECT_LT(map.OperatingTorque_Nm(400.0), OptimalTorqueLine_Nm(400.0));
  EXPECT_DOUBLE_EQ(map.OperatingTorque_Nm(110.0), OptimalTorqueLine_Nm(110.0));
}

TEST(EngineMapDataTest, ValidateNamesTheProblem) {
  EngineMapData d = PriusEngine();
  d.torque_Nm[3] = d.torque_Nm[2];
  try {
    d.Validate();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("torques must be strictly increasing"), std::string::npos);
  }
  EngineMapData e = PriusEngine();
  e.fuel_g_s.pop_back();
  EXPECT_THROW(e.Validate(), std::invalid_argument);
}

}  // namespace
}  // namespace powerflex
