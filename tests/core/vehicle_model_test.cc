// The vehicle model against hand calculations from the paper's equations.

#include "powerflex/core/vehicle_model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_util.h"

namespace powerflex {
namespace {

using test::MakeCycle;
using test::PriusEngine;

// A cycle whose step 0 is at 10 m/s accelerating at 0.5 m/s^2.
VehicleModel CruiseModel(const ProblemConfig& config = ProblemConfig{}) {
  return VehicleModel(config, PriusEngine(), MakeCycle({10.0, 10.5, 10.5}));
}

TEST(PlanTest, WheelTorqueByHand) {
  const VehicleModel model = CruiseModel();
  ASSERT_EQ(model.steps(), 2);
  const PlanPoint& p = model.plan()[0];
  // Eq. (1): a = (10.5 - 10) / 1 = 0.5 m/s^2.
  EXPECT_DOUBLE_EQ(p.a_mps2, 0.5);
  // T_d = r (m a + 0.5 rho Cd Af v^2 + mu_R m g)
  //     = 0.28 (1350*0.5 + 0.5*1.225*0.3*2.2*100 + 0.007*1350*9.81)
  //     = 0.28 (675 + 40.425 + 92.7045) = 0.28 * 808.1295 = 226.27626 N*m.
  EXPECT_NEAR(p.T_d_Nm, 226.27626, 1e-9);
  // Step 1: a = 0, v = 10.5: T_d = 0.28 (0 + 0.5*1.225*0.3*2.2*110.25 + 92.7045).
  EXPECT_NEAR(model.plan()[1].T_d_Nm, 0.28 * (44.5685625 + 92.7045), 1e-9);
}

TEST(PowertrainTest, KinematicsAndTorquesByHand) {
  const VehicleModel model = CruiseModel();
  const Input u{200.0, 20.0};
  const PowertrainPoint pt = model.Powertrain(0, 0.5, u);
  // Actual vehicle (DESIGN.md): v~ = 10.5 m/s, T~_d = 226.27626 + 20 N*m.
  EXPECT_DOUBLE_EQ(pt.v_actual_mps, 10.5);
  EXPECT_NEAR(pt.T_d_actual_Nm, 246.27626, 1e-9);
  // w_d = 10.5 / 0.28 = 37.5 rad/s; w_r = w_m = 3.9 * 37.5 = 146.25 rad/s, Eq. (2).
  EXPECT_NEAR(pt.w_d_rad_s, 37.5, 1e-12);
  EXPECT_NEAR(pt.w_r_rad_s, 146.25, 1e-12);
  // Eq. (3): w_g = ((0.03 + 0.078) * 200 - 0.078 * 146.25) / 0.03 = (21.6 - 11.4075) / 0.03.
  EXPECT_NEAR(pt.w_g_rad_s, 339.75, 1e-9);
  // Eq. (13): 60 atan(200/70) - 0.00018*200^2 + 0.14*200 = 60 atan(2.857142...) - 7.2 + 28.
  const double te = 60.0 * std::atan(200.0 / 70.0) - 7.2 + 28.0;
  EXPECT_NEAR(te, 94.8473, 1e-4);  // 60 * 1.2341215 = 74.0473
  EXPECT_NEAR(pt.T_e_Nm, te, 1e-12);
  // Eqs. (5)-(7): T_g = -(0.03/0.108) T_e, T_r = (0.078/0.108) T_e, T_m = T~_d/3.9 - T_r.
  EXPECT_NEAR(pt.T_g_Nm, -te * 0.03 / 0.108, 1e-12);
  EXPECT_NEAR(pt.T_r_Nm, te * 0.078 / 0.108, 1e-12);
  EXPECT_NEAR(pt.T_m_Nm, 246.27626 / 3.9 - te * 0.078 / 0.108, 1e-9);
  // Eq. (8) per machine. Here T_m = 63.15 - 68.50 < 0 with w_m > 0: the motor generates,
  // P_m = 0.9 p_m; T_g < 0 with w_g > 0: the generator generates too, P_g = 0.9 p_g.
  const double pm = (246.27626 / 3.9 - te * 0.078 / 0.108) * 146.25;
  const double pg = (-te * 0.03 / 0.108) * 339.75;
  ASSERT_LT(pm, 0.0);
  ASSERT_LT(pg, 0.0);
  EXPECT_NEAR(pt.P_m_W, pm * 0.9, 1e-6);
  EXPECT_NEAR(pt.P_g_W, pg * 0.9, 1e-6);
  EXPECT_NEAR(pt.P_batt_W, pm * 0.9 + pg * 0.9, 1e-6);
  // At w_e = 110 rad/s: T_e = 60 atan(11/7) - 2.178 + 15.4, T_r = 0.7222 T_e = 53.06 N*m, so
  // T_m = 63.15 - 53.06 > 0: the motor motors, P_m = p_m / 0.9; w_g = (11.88 - 11.4075)/0.03
  // = 15.75 rad/s > 0 with T_g < 0: generating.
  const double te110 = 60.0 * std::atan(110.0 / 70.0) - 0.00018 * 12100.0 + 15.4;
  const PowertrainPoint p110 = model.Powertrain(0, 0.5, Input{110.0, 20.0});
  EXPECT_NEAR(p110.w_g_rad_s, 15.75, 1e-9);
  const double pm110 = (246.27626 / 3.9 - te110 * 0.078 / 0.108) * 146.25;
  const double pg110 = (-te110 * 0.03 / 0.108) * 15.75;
  ASSERT_GT(pm110, 0.0);
  ASSERT_LT(pg110, 0.0);
  EXPECT_NEAR(p110.P_batt_W, pm110 / 0.9 + pg110 * 0.9, 1e-6);
  EXPECT_NEAR(pt.P_e_W, te * 200.0, 1e-9);
}

TEST(PowertrainTest, EngineOffHasNoFuelAndNoEngineTorque) {
  const VehicleModel model = CruiseModel();
  const PowertrainPoint pt = model.Powertrain(0, 0.0, Input{0.0, 0.0});
  EXPECT_EQ(pt.T_e_Nm, 0.0);
  EXPECT_EQ(pt.fuel_rate_g_s, 0.0);
  EXPECT_EQ(pt.T_g_Nm, 0.0);
  // All wheel power from the motor: P_batt = T_d w_d / mu_m.
  EXPECT_NEAR(pt.P_batt_W, 226.27626 * (10.0 / 0.28) / 0.9, 1e-6);
}

// The powertrain's energy balance: engine + battery = wheel + machine losses, where a
// motoring machine loses p (1/mu - 1) and a generating one |p| (1 - mu).
TEST(PowertrainTest, EnergyBalanceOverManyOperatingPoints) {
  const VehicleModel model = CruiseModel();
  int checked = 0;
  for (double w : model.engine_speed_grid()) {
    for (double dT : {-150.0, -40.0, 0.0, 70.0, 150.0}) {
      for (double dv : {-2.0, 0.0, 1.5}) {
        const PowertrainPoint pt = model.Powertrain(0, dv, Input{w, dT});
        const double pm = pt.T_m_Nm * pt.w_r_rad_s;
        const double pg = pt.T_g_Nm * pt.w_g_rad_s;
        auto loss = [](double p, double mu) { return p > 0 ? p * (1 / mu - 1) : -p * (1 - mu); };
        const double wheel = pt.T_d_actual_Nm * pt.w_d_rad_s;
        const double lhs = pt.P_e_W + pt.P_batt_W;
        const double rhs = wheel + loss(pm, 0.9) + loss(pg, 0.9);
        EXPECT_NEAR(lhs, rhs, 1e-9 * (1.0 + std::abs(wheel))) << "w " << w << " dT " << dT;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 400);
}

// Eq. (9) with the exponents from each machine's sign equals the per-machine sum.
TEST(PowertrainTest, Eq9AgreesWithPerMachinePower) {
  const VehicleModel model = CruiseModel();
  for (double w : {0.0, 110.0, 200.0, 300.0, 410.0}) {
    for (double dT : {-150.0, 0.0, 150.0}) {
      const Input u{w, dT};
      EXPECT_NEAR(model.BatteryPowerEq9_W(0, 0.3, u), model.Powertrain(0, 0.3, u).P_batt_W,
                  1e-8);
    }
  }
}

TEST(BatteryTest, SocRateByHand) {
  const VehicleModel model = CruiseModel();
  // Eq. (10) with P = 10 kW: -(202 - sqrt(202^2 - 4*0.45*10000)) / (2*0.45*23400).
  const double expected = -(202.0 - std::sqrt(40804.0 - 18000.0)) / 21060.0;
  EXPECT_NEAR(model.SocRate_per_s(10000.0), expected, 1e-15);
  EXPECT_NEAR(expected, -2.4215e-3, 1e-6);  // 202 - 151.0099 = 50.990 / 21060
  EXPECT_EQ(model.SocRate_per_s(0.0), 0.0);
  EXPECT_GT(model.SocRate_per_s(-5000.0), 0.0);  // charging raises SoC
  // The limit V^2 / (4R) = 40804 / 1.8 = 22668.9 W.
  EXPECT_NEAR(model.vehicle().MaxBatteryPower_W(), 40804.0 / 1.8, 1e-9);
}

TEST(StepTest, EulerStepByHand) {
  const VehicleModel model = CruiseModel();
  const State x{0.2, 0.5, 0.6};
  const Input u{200.0, 20.0};
  const StepResult r = model.Step(0, x, u);
  ASSERT_TRUE(r.feasible()) << ToString(r.infeasibility);
  // Eq. (18): dx' = 0.2 + 1 * 0.5.
  EXPECT_NEAR(r.next.dx_m, 0.7, 1e-15);
  // Eq. (19): dv' = 0.5 + (-0.5*1.225*0.3*2.2*0.5*(20 + 0.5) + 20/0.28) / 1350.
  const double dv_rate = (-0.40425 * 0.5 * 20.5 + 20.0 / 0.28) / 1350.0;
  EXPECT_NEAR(r.next.dv_mps, 0.5 + dv_rate, 1e-15);
  EXPECT_NEAR(r.next.soc, 0.6 + model.SocRate_per_s(r.pt.P_batt_W), 1e-15);
  double f = 0.0;
  ASSERT_EQ(model.engine().FuelRate_g_s(200.0, r.pt.T_e_Nm, &f), EngineQuery::kOk);
  EXPECT_DOUBLE_EQ(r.fuel_g, f);
}

TEST(StepTest, InfeasibilityReasons) {
  // 20 m/s, accelerating at 3 m/s^2: T_d = 0.28 (4050 + 161.7 + 92.7045) = 1205.2 N*m, so the
  // wheel wants about 86 kW; engine off this exceeds the 22.7 kW battery limit.
  const VehicleModel fast(ProblemConfig{}, PriusEngine(), MakeCycle({20.0, 23.0}));
  EXPECT_EQ(fast.Step(0, State{0, 0, 0.6}, Input{0.0, 0.0}).infeasibility,
            Infeasibility::kBatteryPowerLimit);
  const VehicleModel model = CruiseModel();
  // 50 rad/s lies between off and the map's 104.7 rad/s minimum.
  EXPECT_EQ(model.Step(0, State{0, 0, 0.6}, Input{50.0, 0.0}).infeasibility,
            Infeasibility::kEngineSpeedGap);
  EXPECT_EQ(model.Step(0, State{0, 0, 0.6}, Input{0.0, 151.0}).infeasibility,
            Infeasibility::kInputBox);
  EXPECT_EQ(model.Step(0, State{0, 0, 0.6}, Input{460.0, 0.0}).infeasibility,
            Infeasibility::kInputBox);
  // dx = 3.4 with dv = 0.5 leaves the dx box [-3.5, 3.5].
  EXPECT_EQ(model.Step(0, State{3.4, 0.5, 0.6}, Input{0.0, 0.0}).infeasibility,
            Infeasibility::kStateBox);
}

TEST(StepTest, ReversingIsForbiddenByDefault) {
  const VehicleModel stop(ProblemConfig{}, PriusEngine(), MakeCycle({0.0, 0.0, 0.0}));
  EXPECT_EQ(stop.MinDv(0), 0.0);
  // Braking from dv = 0 at standstill would make v + dv < 0.
  EXPECT_EQ(stop.Step(0, State{0, 0, 0.6}, Input{0.0, -50.0}).infeasibility,
            Infeasibility::kStateBox);
  ProblemConfig allow;
  allow.bounds.forbid_reverse = false;
  const VehicleModel lax(allow, PriusEngine(), MakeCycle({0.0, 0.0, 0.0}));
  EXPECT_EQ(lax.MinDv(0), -2.5);
  EXPECT_TRUE(lax.Step(0, State{0, 0, 0.6}, Input{0.0, -50.0}).feasible());
}

TEST(InputGridTest, EngineGridSkipsTheSpeedGap) {
  const VehicleModel model = CruiseModel();
  const std::vector<double>& w = model.engine_speed_grid();
  // 0 (off), then 110 .. 410 rad/s inside the map's 104.7 .. 418.9 rad/s: 1 + 31 values.
  ASSERT_EQ(w.size(), 32u);
  EXPECT_EQ(w.front(), 0.0);
  EXPECT_DOUBLE_EQ(w[1], 110.0);
  EXPECT_DOUBLE_EQ(w.back(), 410.0);
  EXPECT_EQ(model.torque_deviation_grid().size(), 31u);
}

TEST(VehicleModelTest, RejectsMismatchedTimeStep) {
  try {
    VehicleModel(ProblemConfig{}, PriusEngine(), MakeCycle({1.0, 2.0}, 0.1));
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("time step"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace powerflex
