# Fuzzing the file loaders of powerflex::io (issue 5, "Bad input: config and cycle files") and
# the network input (issue 16, "Network input fuzzed": one target per message type of
# idl/powerflex.idl, raw CDR through the registered TopicDataType and idl's validation).
#
# powerflex_fuzz_targets: the body of every file-loader target (include/powerflex/fuzz/
# targets.h); powerflex_fuzz_message_targets (with the service, as it links powerflex::idl and
# so Fast DDS): the message targets (message_targets.h). Both are built in every
# configuration, so the default suite replays the corpus through the same code
# (tests/fuzz/replay_test.cc). With POWERFLEX_FUZZ (clang, a build dir of its own; see
# tests/fuzz/run.sh) each target also becomes a libFuzzer executable fuzz_<name>.
set(POWERFLEX_FUZZ_FILE_TARGETS config_toml drive_cycle_csv engine_data_csv model_set_json
    model_step_json)
set(POWERFLEX_FUZZ_MESSAGE_TARGETS job_spec_cdr reach_layer_cdr task_cdr result_cdr model_cdr
    worker_status_cdr job_progress_cdr job_request_cdr)

add_library(powerflex_fuzz_targets STATIC src/targets.cc)
add_library(powerflex::fuzz_targets ALIAS powerflex_fuzz_targets)
target_include_directories(powerflex_fuzz_targets PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_fuzz_targets PUBLIC powerflex::io powerflex::core
                      nlohmann_json::nlohmann_json)
powerflex_set_warnings(powerflex_fuzz_targets)

if(POWERFLEX_BUILD_SERVICE)
  add_library(powerflex_fuzz_message_targets STATIC src/message_targets.cc)
  add_library(powerflex::fuzz_message_targets ALIAS powerflex_fuzz_message_targets)
  # The captured job (tests/fuzz/captured_job.cdr) is read from the source tree.
  target_compile_definitions(powerflex_fuzz_message_targets PRIVATE
                             POWERFLEX_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(powerflex_fuzz_message_targets PUBLIC powerflex::fuzz_targets
                        powerflex::idl)
  powerflex_set_warnings(powerflex_fuzz_message_targets)
endif()

# Writes the hand-made seeds of tests/fuzz/corpus (see make_seeds.cc); run by hand only.
add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE powerflex::fuzz_targets)
powerflex_set_warnings(fuzz_make_seeds)

if(POWERFLEX_FUZZ)
  set(names ${POWERFLEX_FUZZ_FILE_TARGETS})
  if(POWERFLEX_BUILD_SERVICE)
    list(APPEND names ${POWERFLEX_FUZZ_MESSAGE_TARGETS})
  endif()
  foreach(name ${names})
    add_executable(fuzz_${name} libfuzzer_main.cc)
    target_compile_definitions(fuzz_${name} PRIVATE POWERFLEX_FUZZ_TARGET="${name}")
    if(name IN_LIST POWERFLEX_FUZZ_MESSAGE_TARGETS)
      target_compile_definitions(fuzz_${name} PRIVATE POWERFLEX_FUZZ_MESSAGES=1)
      target_link_libraries(fuzz_${name} PRIVATE powerflex::fuzz_message_targets)
    else()
      target_link_libraries(fuzz_${name} PRIVATE powerflex::fuzz_targets)
    endif()
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    powerflex_set_warnings(fuzz_${name})
  endforeach()
endif()
