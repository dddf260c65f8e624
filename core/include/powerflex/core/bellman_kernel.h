#pragma once
// The Bellman targets of Eq. (36) for a batch of states (ComputeBellmanTargets: what the
// workers compute), their fast kernel and its reference; docs/performance.md has the
// measurements.
//
// Per call (one step k) the plant is hoisted out of the per-sample loop (plant_tables.h: the
// state-independent part per grid w_e once, R(k+1)'s SoC interval once per dT_d), and the
// admissible candidates, their fuel and their next states are bit-identical to
// GenerateCandidates (tested).
//
// phi_{k+1} of the candidates of a chunk of samples is then evaluated either
//   - kDoubleScreened (the default): by the three-level screen of phi_screen.h, which gives
//     the targets and argmins of kDouble bit for bit;
//   - kFloat: in single precision, 8 candidates per SIMD vector (one candidate per lane, no
//     horizontal operation), with a fast tanh (max abs error ~2e-7, see mlp_float.h); or
//   - kDouble: with CostToGo::Evaluate (the double Mlp), i.e. exactly the reference.
// With kFloat and kDouble each candidate's value is a pure function of its own next state;
// with kDoubleScreened a candidate may get +inf or a sure +0 depending on its sample's other
// candidates, but each sample's target and argmin are the exact ones. Either way targets and
// argmins never depend on a sample's position in a chunk, the chunk size or the thread.
// The minimum over a sample's candidates is taken in double, in candidate order (dT_d major,
// then w_e), first minimum wins, as Decide.
//
// The fast paths apply when phi_{k+1} is a network (CostToGo::NetworkAt, cost_to_go.h; an
// AdpModelSet outside its exact tail) or psi (k + 1 == N); any other cost-to-go (DP tables, an
// exact tail, ECMS) takes the reference, every candidate through Evaluate.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "powerflex/core/cost_to_go.h"
#include "powerflex/core/mode.h"
#include "powerflex/core/phi_screen.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {

/// Arithmetic of phi_{k+1} inside the kernel.
enum class KernelPrecision {
  kFloat,   ///< single precision SIMD network with fast tanh (measured in bench/)
  kDouble,  ///< the double reference network (CostToGo::Evaluate) on every candidate
  /// The default: the values of kDouble bit for bit (targets and argmins identical, tested),
  /// by the screen of phi_screen.h (as Decide): every candidate by the float network, those
  /// that can be, or tie, a sample's minimum by a double SIMD network, and the few that still
  /// can by the double Mlp.
  kDoubleScreened,
};

/// Options of the Bellman-target kernel.
struct BellmanKernelOptions {
  /// kDoubleScreened by default: the targets of kDouble bit for bit, faster. kFloat stays
  /// opt-in: it changes the trained models (targets move by up to 1.3e-4 g, which 30 chained
  /// fits turn into a +2 % Fuel_comp change on UDDS 190-220 s; docs/performance.md).
  KernelPrecision precision = KernelPrecision::kDoubleScreened;
  /// Samples whose candidates are evaluated as one batch; [1, 64]. Affects speed only.
  int chunk_samples = 4;
  /// If set, kDoubleScreened adds what each level of the screen evaluated (measurements).
  ScreenStats* screen_stats = nullptr;
};

/// Status of one Bellman target.
enum class TargetStatus : std::uint8_t {
  kOk = 0,
  kNoAdmissibleInput = 1,  ///< no grid input keeps the state in R(k+1) (the sample is dropped)
  kNonFinite = 2,          ///< the best cost was not finite (phi_{k+1} returned inf/NaN)
};

/// Eq. (36) for a batch of states at step k: targets(i) = min over the grid of
/// dt*fuel + phi_{k+1}(X'), argmin input, status. phi_next is null when k + 1 == N (psi).
/// The kernel with default BellmanKernelOptions (phi_{k+1} screened when it is a network,
/// CostToGo::NetworkAt); parallel over chunks of samples with ParallelFor; each sample's
/// target and argmin are a function of its own candidates only, so results do not depend on
/// `threads` or on the chunking.
void ComputeBellmanTargets(const VehicleModel& model, const ReachableSets& reach, Mode mode,
                           int k, const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                           const CostToGo* phi_next, int threads, Eigen::Ref<Eigen::VectorXd> targets,
                           std::vector<Input>* argmin, std::vector<TargetStatus>* status);

/// ComputeBellmanTargets with explicit kernel options. The fast path applies when phi_next
/// has a network at k + 1 (CostToGo::NetworkAt) or k + 1 == N, and adp.refine_w_e is off;
/// otherwise it is internal::ComputeBellmanTargetsReference.
void ComputeBellmanTargetsWith(const BellmanKernelOptions& options, const VehicleModel& model,
                               const ReachableSets& reach, Mode mode, int k,
                               const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                               const CostToGo* phi_next, int threads,
                               Eigen::Ref<Eigen::VectorXd> targets, std::vector<Input>* argmin,
                               std::vector<TargetStatus>* status);

namespace internal {
/// The reference: internal::DecideReference (every candidate in double, batched per sample)
/// for every sample; any CostToGo.
void ComputeBellmanTargetsReference(const VehicleModel& model, const ReachableSets& reach,
                                    Mode mode, int k,
                                    const Eigen::Ref<const Eigen::Matrix3Xd>& states,
                                    const CostToGo* phi_next, int threads,
                                    Eigen::Ref<Eigen::VectorXd> targets, std::vector<Input>* argmin,
                                    std::vector<TargetStatus>* status);
}  // namespace internal

}  // namespace powerflex
