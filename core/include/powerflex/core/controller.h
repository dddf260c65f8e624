#pragma once
// One-step decisions over the input grid (the min of Eq. (36) and the argmin of Algorithm 2),
// and the closed-loop rollout of Algorithm 2 that steps the plant model. Shared by exact DP
// (with interpolated value tables), ADP (with the networks) and the service's controller.

#include <Eigen/Dense>
#include <functional>
#include <string>
#include <vector>

#include "powerflex/core/cost_to_go.h"
#include "powerflex/core/mode.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

/// The admissible candidates of one state at step k: inputs u on the grid with the plant step
/// feasible and X' in R(k+1). Reused buffers (no allocation once grown).
struct CandidateSet {
  std::vector<Input> inputs;
  std::vector<double> fuel_g;
  Eigen::Matrix3Xd next;     ///< columns 0 .. size()-1 valid
  Eigen::VectorXd value;     ///< cost-to-go of each candidate's next state (after Decide:
                             ///< +inf for candidates that cannot be the argmin, see Decide)
  int size() const { return static_cast<int>(inputs.size()); }
};

/// Fills `out` with the admissible candidates (in a fixed order: dT_d major, then w_e).
void GenerateCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                        const State& x, CandidateSet* out);

/// The result of one minimisation over the grid.
struct Decision {
  bool found = false;   ///< false: no admissible input
  Input u;              ///< the argmin (first minimum in candidate order)
  double cost = 0.0;    ///< dt * fuel + phi_{k+1}(X'), Eq. (36)
  State next;
  double fuel_g = 0.0;
};

/// min over the grid of dt*fuel + phi_{k+1}(X') (phi_N = psi), Eq. (36) / Algorithm 2 line 2.
/// `phi` may be null only when k + 1 == N.
///
/// The same decision as internal::DecideReference (same input, cost, next state and fuel, bit
/// for bit; tested), faster when phi_{k+1} is a network without log scale
/// (CostToGo::NetworkAt, e.g. an AdpModelSet's): the candidates go through the screen of the
/// Bellman kernel (phi_screen.h: float SIMD network, double SIMD network, each with a forward
/// error bound from the weights), and only those that can still be, or tie, the minimum are
/// evaluated by phi->Evaluate. Afterwards scratch->value holds the double cost-to-go of those
/// candidates (+0 where the clamp makes it sure) and +inf for the others.
Decision Decide(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                const State& x, const CostToGo* phi, CandidateSet* scratch);

namespace internal {
/// Decide with every candidate evaluated by phi (double): the reference.
Decision DecideReference(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                         const State& x, const CostToGo* phi, CandidateSet* scratch);
}  // namespace internal

/// The optional local refinement (AdpOptions::refine_w_e, applied by Decide): golden-section
/// search on w_e within one grid step of the grid argmin, dT_d fixed, X' kept in R(k+1); the
/// refined input replaces the grid one only if its cost is lower.
void RefineEngineSpeed(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                       const State& x, const CostToGo* phi, Decision* d);

/// Per step of a closed-loop run: the columns of trajectory.csv.
struct TrajectoryPoint {
  double t_s = 0.0;
  double v_mps = 0.0;       ///< planned speed v(k)
  State x;                  ///< state at k
  Input u;                  ///< applied input (zero on the final row)
  double T_e_Nm = 0.0;
  double P_e_W = 0.0;
  double P_batt_W = 0.0;
  double fuel_cum_g = 0.0;  ///< fuel used before step k
};

/// What the fortified rollout (ClosedLoopOptions::base_inputs) did in one run.
struct FortifyReport {
  bool base_given = false;      ///< ClosedLoopOptions::base_inputs was not empty
  bool base_feasible = false;   ///< its replay from x0 reached the terminal set inside R(k)
  std::string base_reason;      ///< why not, when given and infeasible
  double base_cost_g = 0.0;      ///< its J = fuel + psi(X_N), when feasible
  /// Steps whose applied input was the tentative best trajectory's where the step's own
  /// choice (greedy or rollout) scored worse; 0 when the safeguard never acted.
  int steps_kept = 0;
  int steps_on_base = 0;        ///< of those, steps still on the base trajectory's own inputs
};

struct RolloutResult {
  bool feasible = false;   ///< reached the terminal set
  std::string reason;      ///< why not, when infeasible
  std::vector<TrajectoryPoint> trajectory;  ///< k = 0 .. N (or up to the failure)
  State terminal;
  double fuel_g = 0.0;
  double terminal_penalty_g = 0.0;
  FortifyReport fortify;
};

/// How Algorithm 2 decides.
struct ClosedLoopOptions {
  /// 0: the paper's greedy decision (the argmin of Decide). L > 0: rollout, i.e. one step of
  /// policy improvement on the greedy policy (Bertsekas): at each step the L best candidates
  /// by dt*fuel + phi_{k+1}(X') (the greedy argmin among them) are each continued by the
  /// greedy policy to N on the plant model, and the one whose simulated cost
  /// J = fuel + psi(X_N) is lowest is applied (on ties the greedy choice, then the better
  /// ranked by fuel + phi). Since the greedy continuation of the greedy choice is the greedy
  /// run itself, J never exceeds the greedy run's J (the cost improvement property; tested).
  /// With fuel_comp.in_objective, psi values the final SoC at kappa and J is Fuel_comp + psi
  /// (up to a constant): the measure the results are judged by.
  /// [0, 4096].
  int rollout_candidates = 0;
  /// Fortified rollout (Bertsekas, "Rollout, Policy Iteration, and Distributed Reinforcement
  /// Learning", 2020) with a second base policy: empty, or the inputs u_0 .. u_{N-1} of a
  /// complete run from x0 of another controller (e.g. the fixed-demand one, whose
  /// run is a feasible run of the flexible problem with dT_d = 0). The controller keeps a
  /// tentative best trajectory, at first this one replayed on the plant; at each step it
  /// applies its own choice (greedy, or rollout) only when that choice's simulated trajectory
  /// has a strictly lower J than the tentative trajectory's rest, which it then becomes, and
  /// otherwise the tentative trajectory's input. J is then never above the base run's, nor
  /// above the greedy run's (tested). An infeasible base (it leaves R(k) or misses the
  /// terminal set) is reported in RolloutResult::fortify and ignored.
  std::vector<Input> base_inputs;
  /// Threads of a rollout's simulations: the candidates' greedy runs side by side (1: in
  /// turn; 0: OpenMP's default). The run does not depend on it (tested). [0, 1024].
  int threads = 1;
  /// Called after each applied step with (steps done, N); may be empty.
  std::function<void(int done, int total)> progress;
  bool IsValid(std::string* error) const;
};

/// ClosedLoopOptions of a config (adp.rollout_candidates; base_inputs empty).
ClosedLoopOptions ClosedLoopOptionsFrom(const ProblemConfig& config);

/// Algorithm 2 from x0: at each k pick the Decide() argmin (or the rollout choice, see
/// ClosedLoopOptions) and step the plant model; fuel and states come from the plant, never
/// from phi. A state outside R(k) or without admissible input ends the run as infeasible
/// with the reason. (The service's controller process, which runs this loop on the models
/// it receives, is controller::RunController.)
RolloutResult RunClosedLoop(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                            const State& x0, const CostToGo& phi,
                            const ClosedLoopOptions& options = {});

/// The same with the cost-to-go chosen before each decision: phi_for_step(k) returns the
/// phi used for the decision at step k (a controller that swaps in newer models between
/// decisions, never within one; a rollout simulates the future with that same phi);
/// returning null stops the run (reason "stopped").
RolloutResult RunClosedLoop(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                            const State& x0,
                            const std::function<const CostToGo*(int k)>& phi_for_step,
                            const ClosedLoopOptions& options = {});

/// One decision of Algorithm 2 at step k from x, on its own: the Decide() argmin or, with
/// options.rollout_candidates > 0, the rollout's choice among the best candidates (each
/// continued greedily to N on `model`), but without RunClosedLoop's memory of a tentative
/// trajectory across steps (options.base_inputs must be empty: checked). For a controller
/// whose plant is not `model`: the online drive decides on each horizon's plan and steps the
/// road (online.h). found = false when no input is admissible; `next` and `fuel_g` are
/// `model`'s. The scratch buffers are reused across calls.
Decision DecideStep(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                    const State& x, const CostToGo& phi, const ClosedLoopOptions& options,
                    CandidateSet* scratch, std::vector<CandidateSet>* pool);

/// J = fuel + psi(X_N) of the greedy Algorithm 2 run from x at step k (k = N: psi(x)); +inf
/// when it fails to reach the terminal set. The base policy of the rollout.
double GreedyCostToGo(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                      const State& x, const CostToGo& phi, CandidateSet* scratch);

/// The inputs u_0 .. u_{N-1} of a complete run (empty when it did not reach step N): the
/// base_inputs of another run's ClosedLoopOptions.
std::vector<Input> AppliedInputs(const RolloutResult& run, int steps);

/// The initial state for a mode (fixed demand zeroes dx, dv).
State InitialState(const ProblemConfig& config, Mode mode);

}  // namespace powerflex
