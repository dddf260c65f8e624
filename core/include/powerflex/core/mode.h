#pragma once
// The demand mode of a problem (DESIGN.md section 1): which state and input a controller has.

namespace powerflex {

/// Demand mode: fixed (state [SoC], input [w_e]; dx = dv = 0 and dT_d = 0 by construction) or
/// flexible (state [dx, dv, SoC], input [w_e, dT_d]).
enum class Mode { kFixed, kFlexible };

/// "fixed" or "flexible" (the spelling of configs and model files).
const char* ToString(Mode mode);

}  // namespace powerflex
