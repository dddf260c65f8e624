#pragma once
// R(k) <-> ReachLayerMsg (conversion.h says how the functions behave).

#include <string>

#include "powerflex/core/reachable_set.h"
#include "powerflex/core/terminal_penalty.h"
#include "powerflex/idl/limits.h"
#include "powerflex/idl/powerflex.h"

namespace powerflex::idl {

/// R(k) of `reach`. Throws std::invalid_argument unless 0 <= k <= reach.steps() and job_id
/// is IsValidId.
msg::ReachLayerMsg ToReachLayerMsg(const std::string& job_id, const ReachableSets& reach, int k);

/// Validates a received layer: job id, step in [0, job.steps], nx, nv >= 1 (both 1 in fixed
/// mode), nx * nv <= limits.max_cells, grid origin finite, cell sizes finite and > 0,
/// soc_lo and soc_hi of size nx * nv with finite values. If expected_grid is not null the
/// grid must equal it exactly.
ValidationResult ValidateReachLayerMsg(const msg::ReachLayerMsg& m, const JobContext& job,
                                       const Limits& limits = {},
                                       const ReachGrid* expected_grid = nullptr);

/// One decoded layer. Collect layers 0..N and call ReachableSets::FromLayers(mode, grid, ...).
struct ReachLayerStep {
  int step = 0;
  ReachGrid grid;
  ReachLayer layer;
};

/// Decodes a layer; throws std::invalid_argument if its structure is inconsistent (sizes,
/// non-positive grid dimensions).
ReachLayerStep FromReachLayerMsg(const msg::ReachLayerMsg& m);

}  // namespace powerflex::idl
