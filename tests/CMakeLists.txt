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
powerflex_add_test_dir(runtime powerflex::runtime)
powerflex_add_test_dir(app powerflex::app)
if(POWERFLEX_BUILD_SERVICE)
  powerflex_add_test_dir(idl powerflex::idl)
  powerflex_add_test_dir(dds powerflex::dds)
  powerflex_add_test_dir(intake powerflex::job_intake)
  # A real worker process, stopped, leaves without a participant DISPOSE.
  target_compile_definitions(dds_departure_test PRIVATE
                             POWERFLEX_WORKER_BIN="$<TARGET_FILE:powerflex-worker>")
  add_dependencies(dds_departure_test powerflex-worker)
endif()

# Real processes over Fast DDS (isolated by domain id and topic prefix from the process id).
if(POWERFLEX_BUILD_SERVICE)
  foreach(case jobs refuse restart cancel online retain)
    add_test(NAME training_service_${case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/training_service_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
    set_tests_properties(training_service_${case} PROPERTIES LABELS integration TIMEOUT 600
                         RESOURCE_LOCK dds_processes)
  endforeach()
  foreach(case equal late version ensemble)
    add_test(NAME service_integration_${case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/service_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
    set_tests_properties(service_integration_${case} PROPERTIES LABELS integration TIMEOUT 400
                         RESOURCE_LOCK dds_processes)
  endforeach()
  # Faults (issue 5): processes killed at random steps; the models must come out bit-identical.
  foreach(case worker_kill workers_gone coordinator_restart controller_restart pause limits)
    add_test(NAME faults_${case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/faults_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
    set_tests_properties(faults_${case} PROPERTIES LABELS "integration;faults" TIMEOUT 400
                         RESOURCE_LOCK dds_processes)
  endforeach()
  # Two hosts as two network namespaces with a discovery server; the link is cut mid-job.
  add_test(NAME faults_netns_link_cut
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/netns_test.sh
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(faults_netns_link_cut PROPERTIES LABELS "integration;faults" TIMEOUT 400
                       SKIP_RETURN_CODE 77 RESOURCE_LOCK dds_processes)
  # A participant publishing bad messages on every topic during a job.
  add_executable(powerflex-hostile-peer integration/hostile_peer.cc)
  target_link_libraries(powerflex-hostile-peer PRIVATE powerflex::dds powerflex::app CLI11::CLI11)
  powerflex_set_warnings(powerflex-hostile-peer)
  add_test(NAME hostile_messages
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/hostile_test.sh
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  # In the default stage since issue 16: neither Fast DDS 2.9.1 abort it met can happen now
  # (DataReaderHistory.cpp:822: the bulk topics have no key; PDP.cpp:1140: no powerflex process
  # sends a participant DISPOSE, and every participant of the test is a discovery-server
  # client). docs/fastdds.md.
  set_tests_properties(hostile_messages PROPERTIES LABELS "integration;faults" TIMEOUT 600
                       RESOURCE_LOCK dds_processes)
  # The chaos soak (issue 16 item 4, docs/chaos.md): the training service with random SIGKILLs
  # and SIGSTOPs of its processes, link cuts and the hostile peer for CHAOS_SECONDS (600 by
  # default); label long (tests/run.sh --long). 600 s of soak, 100-700 s of in-process solves
  # (quiet to heavily loaded machine), a drain of a few s when all is well and up to ~500 s
  # when jobs or drives hang (300 s for the jobs, 90 s for the drives, 30 s per probe): the
  # first full run, which hung, took 1194 s.
  add_test(NAME chaos_soak
           COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/chaos_test.py
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(chaos_soak PROPERTIES LABELS "integration;faults;long" TIMEOUT 1800
                       RESOURCE_LOCK dds_processes)
  # The soak's memory rules on series whose verdict is known (leaks, transients, a start-up
  # rise): a second, in the default stage.
  add_test(NAME chaos_rss_rule
           COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/integration/rss_rule_test.py)
  set_tests_properties(chaos_rss_rule PROPERTIES LABELS chaos TIMEOUT 60)
  # The command lines of the three processes: health files, options files, --json/--quiet.
  foreach(case health options output)
    add_test(NAME cli_${case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/integration/cli_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
    set_tests_properties(cli_${case} PROPERTIES LABELS integration TIMEOUT 400
                         RESOURCE_LOCK dds_processes)
  endforeach()
  # DDS Security as a deployment option (deploy/security): security_test.sh and its probe.
  add_subdirectory(security)
  # Wire compatibility with Cyclone DDS: a C subscriber and a hostile writer (label interop).
  add_subdirectory(interop)
endif()

# Deployment files (deploy/, tools/health, tools/plot): tests/deploy.
# Debian's interpreter, for the Debian packages python3-yaml and python3-matplotlib.
find_program(POWERFLEX_DEBIAN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(POWERFLEX_DEBIAN_PYTHON3)
  add_test(NAME deploy_qos_generated_up_to_date
           COMMAND ${POWERFLEX_DEBIAN_PYTHON3} ${PROJECT_SOURCE_DIR}/deploy/qos/make_profiles.py --check)
  add_test(NAME deploy_files
           COMMAND ${POWERFLEX_DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/deploy/deploy_files_test.py
                   ${PROJECT_SOURCE_DIR})
  add_test(NAME deploy_plot
           COMMAND ${POWERFLEX_DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/deploy/plot_test.py
                   $<TARGET_FILE:powerflex> ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy_qos_generated_up_to_date deploy_files deploy_plot
                       PROPERTIES LABELS deploy TIMEOUT 300)
  # The benchmark suite end to end: `powerflex experiment --suite configs/suite.toml --quick`
  # (about 4 minutes on 2 shared cores), then --resume --gate. "EndToEnd" keeps it out of the
  # sanitizer stages (tests/run.sh --sanitize, --tsan), where it would take far longer.
  add_test(NAME app_experiment_suite_quick_EndToEnd
           COMMAND ${POWERFLEX_DEBIAN_PYTHON3}
                   ${CMAKE_CURRENT_SOURCE_DIR}/app/experiment_suite_e2e_test.py
                   $<TARGET_FILE:powerflex> ${PROJECT_SOURCE_DIR})
  set_tests_properties(app_experiment_suite_quick_EndToEnd PROPERTIES LABELS app TIMEOUT 900
                       PROCESSORS 2 ENVIRONMENT "OMP_WAIT_POLICY=passive")
endif()
# cmake --install into a temporary prefix and a tiny consumer built against it.
add_test(NAME deploy_install_consumer
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deploy/install_test.sh ${PROJECT_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_install_consumer PROPERTIES LABELS deploy TIMEOUT 300)
if(POWERFLEX_BUILD_SERVICE)
  add_test(NAME deploy_install_consumer_idl
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deploy/install_test.sh ${PROJECT_BINARY_DIR}
                   ${PROJECT_SOURCE_DIR} idl)
  set_tests_properties(deploy_install_consumer_idl PROPERTIES LABELS deploy TIMEOUT 300)
endif()
if(POWERFLEX_BUILD_SERVICE AND POWERFLEX_DEBIAN_PYTHON3)
  # The Kubernetes manifests against the Kubernetes 1.22 API schema of Debian's
  # python3-kubernetes, a subset of the API server's rules, and the options the built binaries
  # accept (their --help); compose.yaml's commands too. No cluster (docs/user-guide.md).
  add_test(NAME deploy_k8s_manifests
           COMMAND ${POWERFLEX_DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/deploy/k8s_manifests_test.py
                   ${PROJECT_SOURCE_DIR} $<TARGET_FILE:powerflex> $<TARGET_FILE:powerflex-coordinator>
                   $<TARGET_FILE:powerflex-worker> $<TARGET_FILE:powerflex-controller>)
  set_tests_properties(deploy_k8s_manifests PROPERTIES LABELS deploy TIMEOUT 300)
endif()
# The container deployment for real (tests/container/container_test.sh, rootful podman): the
# image built from deploy/docker/Dockerfile, compose.yaml secured by default (the pki service, a
# coordinator, two workers and a controller, each with its role's DDS Security identity), the
# job's model_digest against the in-process one. Label
# container: not in the default run; tests/run.sh --long runs it, .ci/run when its time allows.
# About 20 minutes cold (base image, image build), 2 warm; skipped (77) without root or when
# its Debian packages cannot be installed.
add_test(NAME container_compose_job
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/container/container_test.sh ${PROJECT_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(container_compose_job PROPERTIES LABELS container TIMEOUT 3600
                     SKIP_RETURN_CODE 77 PROCESSORS 2 RESOURCE_LOCK podman)
if(POWERFLEX_BUILD_SERVICE)
  # One process per profiles file: Fast DDS refuses a second file with the same profile names.
  add_executable(deploy_qos_variants_test deploy/qos_variants_test.cc)
  target_link_libraries(deploy_qos_variants_test PRIVATE powerflex_test_util powerflex::idl
                        GTest::gtest_main)
  powerflex_set_warnings(deploy_qos_variants_test)
  foreach(kind one_machine lan discovery_client)
    add_test(NAME deploy_qos_${kind} COMMAND deploy_qos_variants_test)
    set_tests_properties(deploy_qos_${kind} PROPERTIES LABELS deploy TIMEOUT 120 ENVIRONMENT
      "POWERFLEX_TEST_QOS_FILE=${PROJECT_SOURCE_DIR}/deploy/qos/powerflex_${kind}.xml;POWERFLEX_TEST_QOS_KIND=${kind}")
  endforeach()
  # The client profile against a real fast-discovery-server on a free loopback port.
  add_test(NAME deploy_qos_discovery_live
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deploy/qos_discovery_test.sh
                   $<TARGET_FILE:deploy_qos_variants_test> ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy_qos_discovery_live PROPERTIES LABELS deploy TIMEOUT 120)
endif()

# Fuzzing the file loaders (fuzz/, tests/fuzz/): the corpus and every crash reproducer replayed
# through the fuzz target bodies with the normal compiler (label io), and a short bounded
# libFuzzer run of every target, built with clang in a build dir of its own (label fuzz;
# skipped, exit 77, without clang).
# With the service, the message targets (network input, issue 16) are replayed too.
add_executable(fuzz_replay_test fuzz/replay_test.cc)
target_link_libraries(fuzz_replay_test PRIVATE powerflex::fuzz_targets powerflex_test_util
                      GTest::gtest_main)
if(POWERFLEX_BUILD_SERVICE)
  target_compile_definitions(fuzz_replay_test PRIVATE POWERFLEX_FUZZ_MESSAGES=1)
  target_link_libraries(fuzz_replay_test PRIVATE powerflex::fuzz_message_targets)
  # Records the payloads real processes put on the wire (tests/fuzz/capture.sh), or sends one.
  add_executable(powerflex-capture-samples fuzz/capture_samples.cc)
  target_link_libraries(powerflex-capture-samples PRIVATE powerflex::dds powerflex::runtime
                        CLI11::CLI11)
  powerflex_set_warnings(powerflex-capture-samples)
  # A real worker survives the message targets' reproducers sent on its topics.
  add_test(NAME fuzz_raw_payloads
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/raw_payload_test.sh
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(fuzz_raw_payloads PROPERTIES LABELS integration TIMEOUT 120
                       RESOURCE_LOCK dds_processes)
endif()
powerflex_set_warnings(fuzz_replay_test)
gtest_discover_tests(fuzz_replay_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS io)
add_test(NAME fuzz_short
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh --seconds 15
                 --build ${PROJECT_BINARY_DIR}/fuzz-build --target config_toml
                 --target drive_cycle_csv --target engine_data_csv --target model_set_json
                 --target model_step_json)
set_tests_properties(fuzz_short PROPERTIES LABELS fuzz TIMEOUT 1800 SKIP_RETURN_CODE 77
                     RESOURCE_LOCK fuzz_build)
# The message targets (network input, issue 16): 10^6 executions each, at most 600 s per target;
# a target stopped by the time first fails the test. Measured on this 2-core machine, quiet
# (load ~1): 3,400-14,900 exec/s per target under ASan + UBSan, 69-296 s per target, 1,154 s for
# all eight. Shared (load ~15) it was 200-2,100 exec/s, and 10^6 did not fit in 600 s
# (tests/fuzz/README.md has the figures).
if(POWERFLEX_BUILD_SERVICE)
  set(fuzz_message_args)
  foreach(t job_spec_cdr reach_layer_cdr task_cdr result_cdr model_cdr worker_status_cdr
            job_progress_cdr job_request_cdr)
    list(APPEND fuzz_message_args --target ${t})
  endforeach()
  add_test(NAME fuzz_messages
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh --runs 1000000 --seconds 600
                   --build ${PROJECT_BINARY_DIR}/fuzz-build ${fuzz_message_args})
  set_tests_properties(fuzz_messages PROPERTIES LABELS fuzz TIMEOUT 6000 SKIP_RETURN_CODE 77
                       RESOURCE_LOCK fuzz_build)
endif()
