# DDS Security (deploy/security): real processes with the secured per-role profiles, and a probe
# that tries single writers/readers under a given identity.
add_executable(powerflex-security-probe security_probe.cc)
target_link_libraries(powerflex-security-probe PRIVATE powerflex::idl powerflex::dds fastrtps fastcdr)
powerflex_set_warnings(powerflex-security-probe)

# Exit code 77 (a tool or root missing) is a skip, reported by ctest, never a silent pass.
foreach(case pki job served unauthenticated permissions capture deployment)
  add_test(NAME security_${case}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/security_test.sh
                   ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${case})
  set_tests_properties(security_${case} PROPERTIES
                       LABELS "integration;security" TIMEOUT 300 SKIP_RETURN_CODE 77
                       RESOURCE_LOCK dds_processes)
endforeach()
