# Fuzzing the file loaders of powerflex::io (issue 5, "Bad input: config and cycle files").
#
# powerflex_fuzz_targets: the body of every target (include/powerflex/fuzz/targets.h), built in
# every configuration, so the default suite replays the corpus through the same code
# (tests/fuzz/replay_test.cc). With POWERFLEX_FUZZ (clang, a build dir of its own; see
# tests/fuzz/run.sh) each target also becomes a libFuzzer executable fuzz_<name>.
add_library(powerflex_fuzz_targets STATIC src/targets.cc)
add_library(powerflex::fuzz_targets ALIAS powerflex_fuzz_targets)
target_include_directories(powerflex_fuzz_targets PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_fuzz_targets PUBLIC powerflex::io powerflex::core
                      nlohmann_json::nlohmann_json)
powerflex_set_warnings(powerflex_fuzz_targets)

# Writes the hand-made seeds of tests/fuzz/corpus (see make_seeds.cc); run by hand only.
add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE powerflex::fuzz_targets)
powerflex_set_warnings(fuzz_make_seeds)

if(POWERFLEX_FUZZ)
  foreach(name config_toml drive_cycle_csv engine_data_csv model_set_json model_step_json)
    add_executable(fuzz_${name} libfuzzer_main.cc)
    target_compile_definitions(fuzz_${name} PRIVATE POWERFLEX_FUZZ_TARGET="${name}")
    target_link_libraries(fuzz_${name} PRIVATE powerflex::fuzz_targets)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    powerflex_set_warnings(fuzz_${name})
  endforeach()
endif()
