#include "powerflex/io/data_dir.h"

#include <cstdlib>
#include <filesystem>

#include "powerflex/io/engine_data_loader.h"

namespace powerflex::io {

std::string DefaultDataDir() {
  if (const char* env = std::getenv("POWERFLEX_DATA_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  if (std::filesystem::exists(std::filesystem::path(POWERFLEX_INSTALL_DATA_DIR) /
                              "fc_prius_jpn_fuel_map.csv")) {
    return POWERFLEX_INSTALL_DATA_DIR;
  }
  return POWERFLEX_SOURCE_DATA_DIR;
}

EngineMapData LoadBundledEngine(const std::string& data_dir) {
  return LoadEngineMapData(data_dir + "/fc_prius_jpn_fuel_map.csv",
                           data_dir + "/fc_prius_jpn_max_torque.csv");
}

}  // namespace powerflex::io
