#pragma once
// Loading the raw engine data (fuel-rate map and full-load curve) from CSV, see
// data/PROVENANCE.md for the vendored Prius files.

#include <string>
#include <string_view>

#include "powerflex/core/engine_map.h"

namespace powerflex::io {

/// Loads EngineMapData from two CSV files:
/// - `fuel_map_csv`: header `speed_rad_s,torque_Nm,fuel_g_s`, long form, speed-major (for each
///   speed, every torque in increasing order). The rows must form a full rectangular grid:
///   speeds strictly increasing from block to block, the same strictly increasing torques in
///   every block, fuel finite and >= 0.
/// - `max_torque_csv`: header `speed_rad_s,max_torque_Nm,closed_throttle_torque_Nm`, speeds
///   strictly increasing, torques finite (the closed-throttle column is checked, not kept).
/// Then EngineMapData::Validate() runs (its message is prefixed with both paths). Throws
/// LoadError naming the file, the line and the problem.
EngineMapData LoadEngineMapData(const std::string& fuel_map_csv, const std::string& max_torque_csv);

/// LoadEngineMapData on CSV text already in memory; the two source names take the place of
/// the paths in every message.
EngineMapData ParseEngineMapData(std::string_view fuel_map_text, const std::string& fuel_map_csv,
                                 std::string_view max_torque_text,
                                 const std::string& max_torque_csv);

}  // namespace powerflex::io
