#pragma once
// The fast Bellman-target kernel behind ComputeBellmanTargets (Eq. (36)); docs/performance.md
// has the measurements.
//
// Per call (one step k) the per-input parts of the plant that do not depend on the state are
// computed once: for each grid w_e the engine torque, ring and generator torques and the fuel
// (Eqs. (5), (6), (12), (13)). Per sample, (dx', dv') depend on dT_d only (Eqs. (18), (19)),
// so R(k+1)'s SoC interval is looked up once per dT_d, and the generator's electrical power
// once per w_e; the inner loop over (dT_d, w_e) is then a few multiplications and one square
// root (Eqs. (7)-(10)). It performs exactly the floating-point operations of
// VehicleModel::Powertrain / SocDeltaAndFuel in the same order, so the admissible candidates,
// their fuel and their next states are bit-identical to GenerateCandidates (tested).
//
// phi_{k+1} of the candidates of a chunk of samples is then evaluated either
//   - kDoubleScreened (the default): by the three-level screen of phi_screen.h, which gives
//     the targets and argmins of kDouble bit for bit;
//   - kFloat: in single precision, 8 candidates per SIMD vector (one candidate per lane, no
//     horizontal operation), with a fast tanh (max abs error ~2e-7, see mlp_float.h); or
//   - kDouble: with the double Mlp (AdpModelSet::Evaluate), i.e. exactly the reference.
// With kFloat and kDouble each candidate's value is a pure function of its own next state;
// with kDoubleScreened a candidate may get +inf or a sure +0 depending on its sample's other
// candidates, but each sample's target and argmin are the exact ones. Either way targets and
// argmins never depend on a sample's position in a chunk, the chunk size or the thread.
// The minimum over a sample's candidates is taken in double, in candidate order (dT_d major,
// then w_e), first minimum wins, as Decide.

#include <Eigen/Core>
#include <vector>

#include "powerflex/core/controller.h"
#include "powerflex/core/phi_screen.h"

namespace powerflex {

/// Arithmetic of phi_{k+1} inside the kernel.
enum class KernelPrecision {
  kFloat,   ///< single precision SIMD network with fast tanh (measured in bench/)
  kDouble,  ///< the double reference network (AdpModelSet::Evaluate) on every candidate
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

namespace internal {

/// The state-independent part of the plant at step k for every grid w_e (exactly the values
/// VehicleModel::Powertrain computes).
struct PlantTables {
  std::vector<double> w_e;       ///< engine speed grid, rad/s
  std::vector<double> T_r;       ///< ring torque, Eq. (6)
  std::vector<double> T_g;       ///< generator torque, Eq. (5)
  std::vector<double> fuel_g;    ///< dt * fuel rate, Eq. (12)
  std::vector<unsigned char> ok; ///< 0: the fuel map has no value (never admissible)
  std::vector<double> dT;        ///< dT_d grid (or {0} in fixed mode)
};
PlantTables MakePlantTables(const VehicleModel& model, Mode mode, int k);

/// The admissible candidates of one state, in GenerateCandidates' order, from the tables.
/// Appends to the vectors: input index (dT index * w_e count + w_e index), fuel, next state.
void AppendCandidates(const VehicleModel& model, const ReachableSets& reach, Mode mode, int k,
                      const PlantTables& tables, const State& x, std::vector<int>* input_index,
                      std::vector<double>* fuel_g, std::vector<double>* next_dx,
                      std::vector<double>* next_dv, std::vector<double>* next_soc);

}  // namespace internal

}  // namespace powerflex
