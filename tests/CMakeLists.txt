include(GoogleTest)

# Shared test utilities (CompareMatrices, data paths).
add_library(powerflex_test_util STATIC util/test_util.cc)
target_include_directories(powerflex_test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/util)
target_link_libraries(powerflex_test_util PUBLIC powerflex::core powerflex::io GTest::gtest)
target_compile_definitions(powerflex_test_util PUBLIC
  POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  POWERFLEX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# One binary per component: every tests/<area>/<name>_test.cc becomes <area>_<name>_test.
function(powerflex_add_test_dir area)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*_test.cc)
  foreach(src IN LISTS sources)
    get_filename_component(name ${src} NAME_WE)
    set(target ${area}_${name})
    add_executable(${target} ${src})
    target_link_libraries(${target} PRIVATE powerflex_test_util ${ARGN} GTest::gtest_main GTest::gmock)
    powerflex_set_warnings(${target})
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${area})
  endforeach()
endfunction()

powerflex_add_test_dir(core powerflex::core)
powerflex_add_test_dir(io powerflex::io)
powerflex_add_test_dir(app powerflex::app)
if(POWERFLEX_BUILD_SERVICE)
  powerflex_add_test_dir(idl powerflex::idl)
endif()

# Real processes over Fast DDS (isolated by domain id and topic prefix from the process id).
if(POWERFLEX_BUILD_SERVICE)
  foreach(case equal late version)
    add_test(NAME service_integration_${case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/service_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
    set_tests_properties(service_integration_${case} PROPERTIES LABELS integration TIMEOUT 400)
  endforeach()
endif()

# Fuzzing the file loaders (fuzz/, tests/fuzz/): the corpus and every crash reproducer replayed
# through the fuzz target bodies with the normal compiler (label io), and a short bounded
# libFuzzer run of every target, built with clang in a build dir of its own (label fuzz;
# skipped, exit 77, without clang).
add_executable(fuzz_replay_test fuzz/replay_test.cc)
target_link_libraries(fuzz_replay_test PRIVATE powerflex::fuzz_targets powerflex_test_util
                      GTest::gtest_main)
powerflex_set_warnings(fuzz_replay_test)
gtest_discover_tests(fuzz_replay_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS io)
add_test(NAME fuzz_short
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh --seconds 15
                 --build ${PROJECT_BINARY_DIR}/fuzz-build)
set_tests_properties(fuzz_short PROPERTIES LABELS fuzz TIMEOUT 1800 SKIP_RETURN_CODE 77)
