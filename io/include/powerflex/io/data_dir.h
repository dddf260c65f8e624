#pragma once
// Where the bundled data (the engine map, the drive cycles) is found.

#include <string>

#include "powerflex/core/engine_map.h"

namespace powerflex::io {

/// The data directory: $POWERFLEX_DATA_DIR, else the installed share dir (when it holds the
/// engine map), else the source tree's data/ (both compiled in).
std::string DefaultDataDir();

/// The bundled engine data (fuel map and maximum torque) of a data directory.
EngineMapData LoadBundledEngine(const std::string& data_dir);

}  // namespace powerflex::io
