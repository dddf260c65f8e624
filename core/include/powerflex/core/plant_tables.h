#pragma once
// The plant of one step hoisted out of the per-state loop: shared by Decide (controller.h) and
// the Bellman-target kernel (bellman_kernel.h).
//
// Per step k, the per-input parts of the plant that do not depend on the state are computed
// once: for each grid w_e the engine torque, ring and generator torques and the fuel
// (Eqs. (5), (6), (12), (13)). Per state, (dx', dv') depend on dT_d only (Eqs. (18), (19)),
// so R(k+1)'s SoC interval is looked up once per dT_d, and the generator's electrical power
// once per w_e; the inner loop over (dT_d, w_e) is then a few multiplications and one square
// root (Eqs. (7)-(10)). It performs exactly the floating-point operations of
// VehicleModel::Powertrain / SocDeltaAndFuel in the same order, so the admissible candidates,
// their fuel and their next states are bit-identical to GenerateCandidates (tested).

#include <vector>

#include "powerflex/core/mode.h"
#include "powerflex/core/reachable_set.h"
#include "powerflex/core/vehicle_model.h"

namespace powerflex {
namespace internal {

/// The state-independent part of the plant at step k for every grid w_e (exactly the values
/// VehicleModel::Powertrain computes).
struct PlantTables {
  std::vector<double> w_e;        ///< engine speed grid, rad/s
  std::vector<double> T_r;        ///< ring torque, Eq. (6)
  std::vector<double> T_g;        ///< generator torque, Eq. (5)
  std::vector<double> fuel_g;     ///< dt * fuel rate, Eq. (12)
  std::vector<unsigned char> ok;  ///< 0: the fuel map has no value (never admissible)
  std::vector<double> dT;         ///< dT_d grid (or {0} in fixed mode)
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
