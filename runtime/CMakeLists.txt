# powerflex::runtime: what every powerflex process shares and that is not DDS: the console and
# progress output, the command-line conventions and exit codes, structured logs, the health
# file, stop signals, the suspension watch and the main's failure handling.
find_package(spdlog REQUIRED)
add_library(powerflex_runtime src/console.cc src/log.cc src/health.cc src/signals.cc
            src/process.cc src/suspension.cc)
add_library(powerflex::runtime ALIAS powerflex_runtime)
target_include_directories(powerflex_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_runtime PUBLIC powerflex::io nlohmann_json::nlohmann_json
  spdlog::spdlog CLI11::CLI11)
powerflex_set_warnings(powerflex_runtime)
