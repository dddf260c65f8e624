#pragma once
// Receding-horizon driving ("online"): a vehicle on the road drives a whole cycle while its
// plan is renewed. Every T steps the motion planner gives the next H steps of the plan; each
// such horizon is a job of its own (its R(k) and phi_k, trained backward from its end, Eqs.
// (25)-(36)); the vehicle keeps deciding with the model sets it holds and uses a horizon's set
// from the first step boundary after every step of it has arrived. The paper's remark that
// "the optimization can be done for each time period going forward one by one", made a
// controller.
//
// What drives the car is the road (the recorded cycle: what the car must really drive); what
// a horizon's models were trained on is that horizon's plan, a prediction of the road that can
// be wrong (PlanHorizon). Each decision is Algorithm 2's (DecideStep) on the plan's model at
// the horizon's own step k = t - start, and the input it picks is then applied to the road's
// plant: the fuel, the SoC and the deviations are the road's.
//
// The terminal set of every horizon is the drive's own (ProblemBounds: dx and dv in the
// terminal box, SoC in its interval): each horizon asks that the deviations be back in the
// terminal box by its end, as the paper asks of one. Its terminal cost (HorizonEnd): by
// default an intermediate horizon costs only the charge it leaves, at the same kappa that
// Fuel_comp charges for the whole drive (fuel_comp.in_objective), so that a horizon neither
// hoards nor drains the battery for the next and keeps the freedom the whole drive has; the
// last horizon ends with the drive's psi of Eqs. (34)-(35). Only the last horizon's end is the
// drive's end; the earlier ends are never reached, since the next horizon takes over T steps
// after the previous one started. HorizonEnd::kDrivePenalty (every end the drive's psi) is
// kept for the comparison in docs/results.md.
//
// Fallback (a step not decided by a horizon's models; counted by reason, OnlineSource): the
// newest horizon that covers step t and whose R(k) holds the state decides; when none does
// (before the first set arrives, every covering set late, or the state outside their R(k)),
// or its input is not feasible on the road (a wrong plan), a rule decides: the torque
// deviation steers the car back onto the plan, dT_d the grid value whose next dv is nearest
// -dx / tau (tau = kFallbackReturnTime_s; with no deviation that is dT_d = 0, fixed demand:
// exactly the planned wheel torque), and the engine speed is ECMS's, argmin fuel - lambda *
// dSoC over the feasible grid inputs with lambda = kappa (ecms.h): the rule a practitioner
// would use with no model at all. When that dT_d has no feasible input, the next nearest.
//
// Pure numerics: no clock, no DDS; the controller process (powerflex-controller --online)
// submits the horizons and Offer()s each set as it arrives, and tests offer them in process.

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "powerflex/core/controller.h"
#include "powerflex/core/cost_to_go.h"
#include "powerflex/core/drive_cycle.h"
#include "powerflex/core/mode.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

struct OnlineOptions {
  int horizon_steps = 60;  ///< H / dt: the steps of plan each job covers, [1, 100000]
  int renew_steps = 20;    ///< T / dt: a new horizon every T, [1, horizon_steps]
  /// The standard deviation of the plan's relative speed error H steps ahead (0.1: 10 %); 0:
  /// every plan is the road itself. Finite, [0, 1].
  double plan_noise = 0.0;
  std::uint64_t plan_seed = 1;  ///< the plans' prediction errors (with the horizon's index)
  bool IsValid(std::string* error) const;
};

/// One renewal: the plan for the road's steps start .. start + plan.Steps().
struct HorizonPlan {
  int index = 0;
  int start = 0;
  DriveCycle plan;
};

/// The number of horizons of a drive of `road_steps` steps: horizon r starts at r * T; the
/// last is the first that reaches the road's end.
int HorizonCount(int road_steps, const OnlineOptions& options);

/// Horizon `index` (< HorizonCount): min(H, N - start) steps from start = index * T. Its speed
/// is the road's times (1 + e(j)), a relative prediction error that is 0 at start (the car
/// knows its own speed) and grows as a random walk, e(j) = e(j-1) + plan_noise / sqrt(H) * z_j
/// (z standard normal), to a standard deviation of plan_noise H steps ahead; clipped at 0 m/s.
/// Relative, so a stop is predicted as a stop (a planner knows a red light or a stopped
/// leader) and the error grows with the speed. A pure function of (road, options, index): the
/// same plan whoever computes it.
HorizonPlan PlanHorizon(const DriveCycle& road, const OnlineOptions& options, int index);

/// What a horizon's end costs (its job's terminal penalty psi).
enum class HorizonEnd {
  /// Intermediate horizons keep the drive's terminal set (dx, dv, SoC in their terminal
  /// intervals) but cost only the charge they leave, at kappa: the zero-cost boxes of Eq. (35)
  /// widened to the terminal set, so psi = kappa * (terminal_soc.hi - SoC) inside it. Nothing
  /// ends there (the next horizon takes over), so the deviations and the charge are free within
  /// the set, and the charge is priced as Fuel_comp prices it. The last horizon: the drive's psi.
  kValue = 0,
  /// Every horizon ends with the drive's own psi (Eqs. (34)-(35): the deviations and SoC pulled
  /// into the zero-cost boxes, up to gamma at the set's edge), as if each were the drive's end.
  kDrivePenalty,
};
const char* ToString(HorizonEnd end);

/// The config of horizon `plan`'s job: the drive's, with the end of HorizonEnd for a horizon
/// that ends before the road's end (road_steps); the last horizon's is the drive's.
ProblemConfig HorizonConfig(const ProblemConfig& drive, const HorizonPlan& plan, int road_steps,
                            HorizonEnd end);

/// A horizon's complete model set, as it arrives.
struct HorizonModels {
  int index = 0;
  int start = 0;
  std::shared_ptr<const VehicleModel> model;   ///< on the horizon's plan
  std::shared_ptr<const ReachableSets> reach;  ///< its R(k), k = 0 .. steps
  std::shared_ptr<const CostToGo> phi;         ///< its phi_k (phi_N = psi)
  int steps() const { return model->steps(); }
};

/// What decided one step of the drive.
enum class OnlineSource {
  kModels = 0,    ///< a horizon's models (Algorithm 2 on its plan)
  kNoModels,      ///< fallback: no set that covers this step has arrived
  kOutsideSet,    ///< fallback: sets cover the step, but the state is in none of their R(k)
  kRoadRejects,   ///< fallback: the models' input (or none) is not feasible on the road
};
const char* ToString(OnlineSource source);
constexpr int kOnlineSourceCount = 4;

/// The fallback's return time: it aims at dv = -dx / tau, s.
constexpr double kFallbackReturnTime_s = 5.0;

/// One step of the drive.
struct OnlineStep {
  int t = 0;
  int horizon = -1;  ///< the horizon whose models decided (-1: a fallback)
  OnlineSource source = OnlineSource::kNoModels;
};

/// The drive: Offer() sets between steps, Step() until done().
class OnlineDrive {
 public:
  /// `road`: the plant, over the whole drive (not owned; must outlive this). `loop`: how the
  /// models decide (rollout_candidates, threads; base_inputs must be empty). fallback_lambda:
  /// the fallback's ECMS lambda, g per unit SoC (kappa), finite and >= 0. All checked.
  OnlineDrive(const VehicleModel& road, Mode mode, const State& x0, const ClosedLoopOptions& loop,
              double fallback_lambda_g_per_unit_soc);

  /// A complete set, used from the next Step() on while it covers the step; a set older than
  /// one held (a lower index) is still used where no newer one covers or holds the state.
  /// Its start must be a step of the road and its plan must end inside it (checked).
  void Offer(HorizonModels models);

  /// Decides step t() and steps the road. Requires !done().
  const OnlineStep& Step();

  int t() const { return t_; }
  bool done() const { return t_ >= road_.steps() || failed_; }
  /// The road's trajectory so far (every row the controller drove), fuel, terminal state,
  /// terminal penalty; feasible once done, when the final state is in the terminal set.
  const RolloutResult& result() const { return result_; }
  const std::vector<OnlineStep>& steps() const { return steps_; }
  /// Steps decided by each source (index: OnlineSource).
  int count(OnlineSource source) const { return counts_[static_cast<int>(source)]; }
  int fallback_steps() const { return static_cast<int>(steps_.size()) - count(OnlineSource::kModels); }
  /// Steps of horizon `index`'s models (0 when never used).
  int steps_on(int index) const;

 private:
  bool Fallback(const State& x, StepResult* out, Input* u) const;

  const VehicleModel& road_;
  Mode mode_;
  ClosedLoopOptions loop_;
  double lambda_;
  std::vector<HorizonModels> held_;  ///< newest (highest index) first
  int t_ = 0;
  State x_;
  double fuel_ = 0.0;
  bool failed_ = false;
  RolloutResult result_;
  std::vector<OnlineStep> steps_;
  int counts_[kOnlineSourceCount] = {0, 0, 0, 0};
  std::map<int, int> per_horizon_;
  CandidateSet scratch_;
  std::vector<CandidateSet> pool_;
};

}  // namespace powerflex
