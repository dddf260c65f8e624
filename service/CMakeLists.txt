# powerflex::service: the DDS-free service logic (DESIGN.md section 5). Transport sits behind
# small interfaces (transport.h); the step scheduler and the coordinator's training loop are
# plain classes tested with the in-memory transport. The DDS implementations live elsewhere.
file(GLOB POWERFLEX_SERVICE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(powerflex_service ${POWERFLEX_SERVICE_SOURCES})
add_library(powerflex::service ALIAS powerflex_service)
target_include_directories(powerflex_service PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(powerflex_service PUBLIC powerflex::core)
set_target_properties(powerflex_service PROPERTIES POSITION_INDEPENDENT_CODE ON)
powerflex_set_warnings(powerflex_service)

if(POWERFLEX_BUILD_TESTS)
  # Harmless if the top level did these already; needed if this directory is added first.
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB POWERFLEX_SERVICE_TESTS CONFIGURE_DEPENDS
       ${CMAKE_CURRENT_SOURCE_DIR}/../tests/service/*_test.cc)
  foreach(src IN LISTS POWERFLEX_SERVICE_TESTS)
    get_filename_component(name ${src} NAME_WE)
    set(target service_${name})
    add_executable(${target} ${src})
    target_link_libraries(${target} PRIVATE powerflex_service powerflex::io powerflex_test_util
                          GTest::gtest_main GTest::gmock)
    powerflex_set_warnings(${target})
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service)
  endforeach()
endif()

# The job intake of workers and controllers (job_intake.h) and a worker's task processing
# (task_processor.h): DDS-free too, but they read and write the messages (idl) through
# idl::Inbox / idl::Outbox, so they are built with the service processes.
if(POWERFLEX_BUILD_SERVICE)
  add_library(powerflex_job_intake intake/job_intake.cc intake/job_cache.cc intake/task_processor.cc)
  add_library(powerflex::job_intake ALIAS powerflex_job_intake)
  target_include_directories(powerflex_job_intake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(powerflex_job_intake PUBLIC powerflex::core powerflex::idl
                        powerflex::runtime powerflex::service)
  powerflex_set_warnings(powerflex_job_intake)
endif()
