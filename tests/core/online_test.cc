// The receding-horizon drive (online.h): the horizons' count and plans by hand, the plans'
// prediction error by its statistics, one horizon over the whole road against Algorithm 2's
// own closed loop, every row of a multi-horizon drive against the decision of the horizon it
// names, late sets covered by the previous horizon's overlap, and the fallback against the
// ECMS rule evaluated over the grid.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "powerflex/core/online.h"
#include "powerflex/core/terminal_penalty.h"
#include "test_util.h"

namespace powerflex {
namespace {

using test::PriusEngine;
using test::UddsWindow;

// A cost-to-go that needs no training: the tests check what the drive does with the models
// it is given, not the models.
using QuadCost = test::QuadraticCost;

OnlineOptions Options(int h, int t, double noise = 0.0) {
  OnlineOptions o;
  o.horizon_steps = h;
  o.renew_steps = t;
  o.plan_noise = noise;
  return o;
}

HorizonModels Models(const ProblemConfig& cfg, const HorizonPlan& p, Mode mode,
                     std::shared_ptr<const CostToGo> phi) {
  HorizonModels m;
  m.index = p.index;
  m.start = p.start;
  auto model = std::make_shared<VehicleModel>(cfg, PriusEngine(), p.plan);
  m.reach = std::make_shared<ReachableSets>(ReachableSets::Compute(*model, mode, 1));
  m.model = model;
  m.phi = std::move(phi);
  return m;
}

TEST(OnlineTest, HorizonCountByHand) {
  // UDDS, 1369 steps, H = 60, T = 20: starts 0, 20, .., 1320 (1320 + 60 >= 1369; 1300 + 60 < 1369).
  EXPECT_EQ(HorizonCount(1369, Options(60, 20)), 67);
  EXPECT_EQ(HorizonCount(60, Options(60, 20)), 1);
  EXPECT_EQ(HorizonCount(59, Options(60, 20)), 1);
  EXPECT_EQ(HorizonCount(61, Options(60, 20)), 2);
  EXPECT_EQ(HorizonCount(80, Options(60, 20)), 2);
  EXPECT_EQ(HorizonCount(81, Options(60, 20)), 3);
  EXPECT_EQ(HorizonCount(10, Options(3, 3)), 4);  // 0, 3, 6, 9 (9 + 3 >= 10)
  EXPECT_EQ(HorizonCount(0, Options(60, 20)), 0);
}

TEST(OnlineTest, PlansWithoutNoiseAreTheRoad) {
  const DriveCycle road = UddsWindow(180, 330);  // 150 steps
  const OnlineOptions o = Options(60, 20);
  const int n = HorizonCount(road.Steps(), o);
  ASSERT_EQ(n, 6);  // starts 0 .. 100 (100 + 60 >= 150)
  for (int r = 0; r < n; ++r) {
    const HorizonPlan p = PlanHorizon(road, o, r);
    EXPECT_EQ(p.index, r);
    EXPECT_EQ(p.start, 20 * r);
    EXPECT_EQ(p.plan.Steps(), std::min(60, 150 - 20 * r));
    for (int j = 0; j <= p.plan.Steps(); ++j) {
      ASSERT_EQ(p.plan.speed_mps[static_cast<std::size_t>(j)],
                road.speed_mps[static_cast<std::size_t>(p.start + j)]);
    }
  }
  EXPECT_THROW(PlanHorizon(road, o, n), std::invalid_argument);
  EXPECT_THROW(PlanHorizon(road, o, -1), std::invalid_argument);
}

TEST(OnlineTest, PlanErrorIsARandomWalkOfTheGivenSpread) {
  // A constant 20 m/s road (no clipping at 0) and a relative error of 7.5 %: the error is 0 at
  // the start, its spread H steps ahead 1.5 m/s and halfway sqrt(1/2) of it; a plan is a pure
  // function of its index; where the road stops, so does every plan.
  DriveCycle road;
  road.name = "flat";
  road.speed_mps.assign(4001, 20.0);
  for (int i = 3500; i < 3510; ++i) road.speed_mps[static_cast<std::size_t>(i)] = 0.0;
  const OnlineOptions o = Options(40, 1, 0.075);
  const int n = 3000;
  double sum_end = 0, sq_end = 0, sq_mid = 0;
  for (int r = 0; r < n; ++r) {
    const HorizonPlan p = PlanHorizon(road, o, r);
    ASSERT_EQ(p.plan.speed_mps[0], 20.0);
    const double e_end = p.plan.speed_mps[40] - 20.0;
    const double e_mid = p.plan.speed_mps[20] - 20.0;
    sum_end += e_end;
    sq_end += e_end * e_end;
    sq_mid += e_mid * e_mid;
  }
  // Standard errors of a variance estimate from 3000 draws: ~2.6 %; bounds at ~4 of them.
  EXPECT_NEAR(std::sqrt(sq_end / n), 1.5, 0.15);
  EXPECT_NEAR(std::sqrt(sq_mid / n), 1.5 * std::sqrt(0.5), 0.1);
  EXPECT_NEAR(sum_end / n, 0.0, 0.12);  // 4 standard errors of the mean (1.5 / sqrt(3000))
  EXPECT_EQ(PlanHorizon(road, o, 7).plan.speed_mps, PlanHorizon(road, o, 7).plan.speed_mps);
  EXPECT_NE(PlanHorizon(road, o, 7).plan.speed_mps, PlanHorizon(road, o, 8).plan.speed_mps);
  for (int r = 3465; r < 3500; ++r) {
    const HorizonPlan p = PlanHorizon(road, o, r);
    for (int i = std::max(3500, r); i < std::min(3510, r + 41); ++i) {
      ASSERT_EQ(p.plan.speed_mps[static_cast<std::size_t>(i - r)], 0.0) << r << " " << i;
    }
  }
  OnlineOptions other = o;
  other.plan_seed = 2;
  EXPECT_NE(PlanHorizon(road, o, 7).plan.speed_mps, PlanHorizon(road, other, 7).plan.speed_mps);
}

TEST(OnlineTest, AnIntermediateHorizonCostsOnlyItsCharge) {
  // HorizonEnd::kValue: inside the terminal set psi is kappa * (terminal_soc.hi - SoC) (by
  // hand), outside it +inf; the last horizon and kDrivePenalty keep the drive's psi.
  ProblemConfig drive;
  drive.fuel_comp.in_objective = true;
  drive.fuel_comp.kappa_g_per_unit_soc = 250.0;
  const DriveCycle road = UddsWindow(180, 330);  // 150 steps: horizons at 0 .. 100
  const OnlineOptions o = Options(60, 20);
  const HorizonPlan mid = PlanHorizon(road, o, 2);
  const HorizonPlan last = PlanHorizon(road, o, HorizonCount(road.Steps(), o) - 1);
  const ProblemConfig c = HorizonConfig(drive, mid, road.Steps(), HorizonEnd::kValue);
  std::string why;
  ASSERT_TRUE(c.IsValid(&why)) << why;
  const VehicleModel m(c, PriusEngine(), mid.plan);
  const ProblemBounds& b = m.bounds();
  for (const State& x : {State{1.9, -1.4, 0.54}, State{0.0, 0.0, 0.6}, State{-1.99, 1.49, 0.669}}) {
    EXPECT_DOUBLE_EQ(TerminalPenalty(x, b, Mode::kFlexible), 250.0 * (0.67 - x.soc));
  }
  EXPECT_EQ(TerminalPenalty(State{2.1, 0.0, 0.6}, b, Mode::kFlexible),
            std::numeric_limits<double>::infinity());
  EXPECT_EQ(TerminalPenalty(State{0.0, 0.0, 0.52}, b, Mode::kFlexible),
            std::numeric_limits<double>::infinity());
  // The drive's psi: 100 g at 1.9 m is 100 * (1.9 - 0.5) / 1.5 plus the charge.
  const ProblemConfig d = HorizonConfig(drive, mid, road.Steps(), HorizonEnd::kDrivePenalty);
  const VehicleModel md(d, PriusEngine(), mid.plan);
  EXPECT_DOUBLE_EQ(TerminalPenalty(State{1.9, 0.0, 0.6}, md.bounds(), Mode::kFlexible),
                   100.0 * 1.4 / 1.5 + 250.0 * (0.67 - 0.6));
  const ProblemConfig l = HorizonConfig(drive, last, road.Steps(), HorizonEnd::kValue);
  EXPECT_EQ(l.bounds.zero_cost_dx_m.lo, drive.bounds.zero_cost_dx_m.lo);
  EXPECT_EQ(l.bounds.zero_cost_soc.hi, drive.bounds.zero_cost_soc.hi);
}

TEST(OnlineTest, OneHorizonOverTheRoadIsAlgorithmTwo) {
  // H >= N and the plan is the road: the drive is RunClosedLoop's greedy run, bit for bit.
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 215);
  const VehicleModel model(cfg, PriusEngine(), road);
  const OnlineOptions o = Options(40, 20);
  ASSERT_EQ(HorizonCount(road.Steps(), o), 1);
  auto phi = std::make_shared<QuadCost>(300.0, 2.0);
  for (Mode mode : {Mode::kFixed, Mode::kFlexible}) {
    const ReachableSets reach = ReachableSets::Compute(model, mode, 1);
    const RolloutResult ref = RunClosedLoop(model, reach, mode, InitialState(cfg, mode), *phi);
    ASSERT_TRUE(ref.feasible) << ref.reason;
    OnlineDrive drive(model, mode, InitialState(cfg, mode), ClosedLoopOptions{}, 300.0);
    drive.Offer(Models(cfg, PlanHorizon(road, o, 0), mode, phi));
    while (!drive.done()) drive.Step();
    const RolloutResult& got = drive.result();
    ASSERT_TRUE(got.feasible) << got.reason;
    EXPECT_EQ(drive.fallback_steps(), 0);
    EXPECT_EQ(drive.steps_on(0), road.Steps());
    ASSERT_EQ(got.trajectory.size(), ref.trajectory.size());
    for (std::size_t i = 0; i < ref.trajectory.size(); ++i) {
      const TrajectoryPoint& a = got.trajectory[i];
      const TrajectoryPoint& b = ref.trajectory[i];
      ASSERT_EQ(a.x.dx_m, b.x.dx_m) << i;
      ASSERT_EQ(a.x.dv_mps, b.x.dv_mps) << i;
      ASSERT_EQ(a.x.soc, b.x.soc) << i;
      ASSERT_EQ(a.u.w_e_rad_s, b.u.w_e_rad_s) << i;
      ASSERT_EQ(a.u.dT_Nm, b.u.dT_Nm) << i;
      ASSERT_EQ(a.fuel_cum_g, b.fuel_cum_g) << i;
    }
    EXPECT_EQ(got.fuel_g, ref.fuel_g);
    EXPECT_EQ(got.terminal_penalty_g, ref.terminal_penalty_g);
  }
}

// Every row a horizon decided is that horizon's decision (DecideStep on its plan at its own
// step) from the row's state, and the next row is the road's step of it.
void ExpectRowsAreTheirHorizonsDecisions(const OnlineDrive& drive, const VehicleModel& road,
                                         const std::vector<HorizonModels>& sets, Mode mode,
                                         const ClosedLoopOptions& loop) {
  CandidateSet scratch;
  std::vector<CandidateSet> pool;
  const RolloutResult& r = drive.result();
  for (const OnlineStep& s : drive.steps()) {
    const TrajectoryPoint& row = r.trajectory[static_cast<std::size_t>(s.t)];
    if (s.horizon >= 0) {
      const HorizonModels& h = sets[static_cast<std::size_t>(s.horizon)];
      const Decision d =
          DecideStep(*h.model, *h.reach, mode, s.t - h.start, row.x, *h.phi, loop, &scratch, &pool);
      ASSERT_TRUE(d.found) << s.t;
      ASSERT_EQ(d.u.w_e_rad_s, row.u.w_e_rad_s) << s.t;
      ASSERT_EQ(d.u.dT_Nm, row.u.dT_Nm) << s.t;
    }
    const StepResult next = road.Step(s.t, row.x, row.u);
    ASSERT_TRUE(next.feasible()) << s.t;
    const TrajectoryPoint& after = r.trajectory[static_cast<std::size_t>(s.t) + 1];
    ASSERT_EQ(next.next.soc, after.x.soc) << s.t;
    ASSERT_EQ(next.next.dx_m, after.x.dx_m) << s.t;
    ASSERT_EQ(after.fuel_cum_g, row.fuel_cum_g + next.fuel_g) << s.t;
  }
}

TEST(OnlineTest, TheNewestSetThatHoldsTheStateDecides) {
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 220);  // 30 steps
  const VehicleModel model(cfg, PriusEngine(), road);
  const OnlineOptions o = Options(12, 6);
  const int n = HorizonCount(road.Steps(), o);
  ASSERT_EQ(n, 4);  // starts 0, 6, 12, 18 (18 + 12 >= 30)
  const Mode mode = Mode::kFlexible;
  auto phi = std::make_shared<QuadCost>(300.0, 2.0);
  std::vector<HorizonModels> sets;
  for (int r = 0; r < n; ++r) sets.push_back(Models(cfg, PlanHorizon(road, o, r), mode, phi));
  ClosedLoopOptions loop;
  loop.rollout_candidates = 3;
  OnlineDrive drive(model, mode, InitialState(cfg, mode), loop, 300.0);
  // Horizons 0 and 1 arrive 2 steps after they start (steps 0 and 1 have no models);
  // horizon 2 arrives 8 steps late, with horizon 3: its steps 12 .. 17 are horizon 1's
  // overlap (horizon 1 covers steps 6 .. 17), and steps 18 and 19 have no set at all.
  std::vector<int> arrival{2, 8, 20, 20};
  while (!drive.done()) {
    for (int r = 0; r < n; ++r) {
      if (arrival[static_cast<std::size_t>(r)] == drive.t()) drive.Offer(sets[static_cast<std::size_t>(r)]);
    }
    drive.Step();
  }
  ASSERT_TRUE(drive.result().feasible) << drive.result().reason;
  EXPECT_EQ(drive.count(OnlineSource::kNoModels), 4);
  EXPECT_EQ(drive.fallback_steps(), 4);
  EXPECT_EQ(drive.steps_on(0), 6);   // 2 .. 7
  EXPECT_EQ(drive.steps_on(1), 10);  // 8 .. 17
  EXPECT_EQ(drive.steps_on(2), 0);   // arrived with horizon 3, which is newer
  EXPECT_EQ(drive.steps_on(3), 10);  // 20 .. 29
  for (const OnlineStep& s : drive.steps()) {
    const int expect = s.t < 2 ? -1 : s.t < 8 ? 0 : s.t < 18 ? 1 : s.t < 20 ? -1 : 3;
    EXPECT_EQ(s.horizon, expect) << s.t;
  }
  ExpectRowsAreTheirHorizonsDecisions(drive, model, sets, mode, loop);
}

TEST(OnlineTest, FallbackIsFixedDemandEcms) {
  // No set ever arrives: every step is the fallback, dT_d = 0 (the deviations stay 0) and
  // the engine speed minimises fuel - lambda * dSoC over the grid, by a search here.
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 210);
  const VehicleModel model(cfg, PriusEngine(), road);
  const double lambda = 280.0;
  OnlineDrive drive(model, Mode::kFlexible, InitialState(cfg, Mode::kFlexible), {}, lambda);
  while (!drive.done()) drive.Step();
  EXPECT_EQ(drive.count(OnlineSource::kNoModels), road.Steps());
  for (const OnlineStep& s : drive.steps()) EXPECT_EQ(s.horizon, -1);
  const RolloutResult& r = drive.result();
  for (int t = 0; t < road.Steps(); ++t) {
    const TrajectoryPoint& row = r.trajectory[static_cast<std::size_t>(t)];
    ASSERT_EQ(row.u.dT_Nm, 0.0) << t;
    ASSERT_EQ(row.x.dx_m, 0.0) << t;
    ASSERT_EQ(row.x.dv_mps, 0.0) << t;
    double best = std::numeric_limits<double>::infinity();
    for (double w : model.engine_speed_grid()) {
      const StepResult s = model.Step(t, row.x, Input{w, 0.0});
      if (s.feasible()) best = std::min(best, s.fuel_g - lambda * (s.next.soc - row.x.soc));
    }
    const StepResult chosen = model.Step(t, row.x, row.u);
    ASSERT_TRUE(chosen.feasible());
    EXPECT_EQ(chosen.fuel_g - lambda * (chosen.next.soc - row.x.soc), best) << t;
  }
  EXPECT_EQ(r.terminal.dx_m, 0.0);
  EXPECT_TRUE(r.feasible) << r.reason;  // SoC stays in its terminal interval on this window
}

TEST(OnlineTest, FallbackSteersTheDeviationsBack) {
  // From 2 m ahead and 0.5 m/s fast, with no models: each step's dT_d is the grid value whose
  // next dv is nearest -dx / tau (checked over the grid here), and the deviations decay.
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 230);
  const VehicleModel model(cfg, PriusEngine(), road);
  const State x0{2.0, 0.5, 0.6};
  OnlineDrive drive(model, Mode::kFlexible, x0, {}, 300.0);
  while (!drive.done()) drive.Step();
  const RolloutResult& r = drive.result();
  ASSERT_EQ(drive.count(OnlineSource::kNoModels), road.Steps()) << r.reason;
  for (int t = 0; t < road.Steps(); ++t) {
    const TrajectoryPoint& row = r.trajectory[static_cast<std::size_t>(t)];
    const double target = -row.x.dx_m / kFallbackReturnTime_s;
    double best = std::numeric_limits<double>::infinity();
    for (double d : model.torque_deviation_grid()) {
      double dx1 = 0, dv1 = 0;
      model.StepFlexible(t, row.x.dx_m, row.x.dv_mps, d, &dx1, &dv1);
      best = std::min(best, std::abs(dv1 - target));
    }
    double dx1 = 0, dv1 = 0;
    model.StepFlexible(t, row.x.dx_m, row.x.dv_mps, row.u.dT_Nm, &dx1, &dv1);
    EXPECT_EQ(std::abs(dv1 - target), best) << t;  // this window: every such dT_d is feasible
  }
  EXPECT_LT(std::abs(r.terminal.dx_m), 0.2);
  EXPECT_LT(std::abs(r.terminal.dv_mps), 0.1);
  EXPECT_TRUE(r.feasible) << r.reason;
}

TEST(OnlineTest, AWrongPlanStillDrivesTheRoad) {
  // Plans with a 20 % error 12 steps ahead: the decisions are the plan's, the fuel and the
  // states the road's; every row is still its horizon's decision and the road's step.
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 226);
  const VehicleModel model(cfg, PriusEngine(), road);
  const OnlineOptions o = Options(12, 6, 0.2);
  const Mode mode = Mode::kFlexible;
  auto phi = std::make_shared<QuadCost>(300.0, 2.0);
  std::vector<HorizonModels> sets;
  for (int r = 0; r < HorizonCount(road.Steps(), o); ++r) {
    sets.push_back(Models(cfg, PlanHorizon(road, o, r), mode, phi));
  }
  OnlineDrive drive(model, mode, InitialState(cfg, mode), {}, 300.0);
  while (!drive.done()) {
    for (const HorizonModels& h : sets) {
      if (h.start == drive.t()) drive.Offer(h);
    }
    drive.Step();
  }
  EXPECT_EQ(drive.t(), road.Steps());
  EXPECT_GT(drive.count(OnlineSource::kModels), road.Steps() / 2);
  int sum = 0;
  for (int s = 0; s < kOnlineSourceCount; ++s) sum += drive.count(static_cast<OnlineSource>(s));
  EXPECT_EQ(sum, road.Steps());
  ExpectRowsAreTheirHorizonsDecisions(drive, model, sets, mode, {});
}

TEST(OnlineTest, RejectsWhatItCannotUse) {
  ProblemConfig cfg;
  const DriveCycle road = UddsWindow(190, 210);
  const VehicleModel model(cfg, PriusEngine(), road);
  OnlineDrive drive(model, Mode::kFlexible, InitialState(cfg, Mode::kFlexible), {}, 300.0);
  auto phi = std::make_shared<QuadCost>(300.0, 2.0);
  HorizonModels beyond = Models(cfg, PlanHorizon(road, Options(20, 20), 0), Mode::kFlexible, phi);
  beyond.start = 5;  // 5 + 20 > 20 steps
  EXPECT_THROW(drive.Offer(beyond), std::invalid_argument);
  HorizonModels empty;
  EXPECT_THROW(drive.Offer(empty), std::invalid_argument);
  EXPECT_THROW(OnlineDrive(model, Mode::kFlexible, State{}, {}, -1.0), std::invalid_argument);
  ClosedLoopOptions fortified;
  fortified.base_inputs.resize(20);
  EXPECT_THROW(OnlineDrive(model, Mode::kFlexible, State{}, fortified, 300.0), std::invalid_argument);
  std::string why;
  EXPECT_FALSE(Options(60, 61).IsValid(&why));
  EXPECT_NE(why.find("[1, 60]"), std::string::npos) << why;
  EXPECT_FALSE(Options(0, 1).IsValid(&why));
  EXPECT_FALSE(Options(60, 20, -1.0).IsValid(&why));
  EXPECT_FALSE(Options(60, 20, 1.5).IsValid(&why));
  EXPECT_FALSE(Options(60, 20, std::nan("")).IsValid(&why));
  while (!drive.done()) drive.Step();
  EXPECT_THROW(drive.Step(), std::logic_error);
}

}  // namespace
}  // namespace powerflex
