# Wire compatibility with another DDS implementation (issue 16): two C programs on Debian's
# Cyclone DDS 0.10 (packages cyclonedds-dev, cyclonedds-tools), built from idl/powerflex.idl
# unchanged by Cyclone's idlc at build time, against real powerflex processes
# (interop_test.sh). Without Cyclone DDS the tests exist and skip (exit 77) saying what to
# install.
set(POWERFLEX_INTEROP_CASES models hostile capture)
find_package(CycloneDDS CONFIG QUIET)
# cyclonedds-dev only recommends cyclonedds-tools, and its idlc_generate() fails the whole
# configuration without idlc: look for it first.
find_program(POWERFLEX_CYCLONE_IDLC idlc)
if(NOT CycloneDDS_FOUND OR NOT POWERFLEX_CYCLONE_IDLC)
  if(NOT CycloneDDS_FOUND)
    set(missing "Cyclone DDS is not installed (apt-get install cyclonedds-dev cyclonedds-tools)")
  else()
    set(missing "Cyclone DDS's idlc is not installed (apt-get install cyclonedds-tools)")
  endif()
  message(STATUS "${missing}: the interop tests will skip")
  foreach(case IN LISTS POWERFLEX_INTEROP_CASES)
    add_test(NAME interop_${case} COMMAND sh -c "echo 'SKIP: ${missing}'; exit 77")
    set_tests_properties(interop_${case} PROPERTIES LABELS interop SKIP_RETURN_CODE 77)
  endforeach()
  return()
endif()
enable_language(C)

# idlc -x final: every type is final, as Fast DDS 2.9.1 treats them (idlc 0.10 defaults to
# final too, with a warning that the default may become appendable). The project's types keep
# their TypeInformation (a stock Cyclone client); raw.idl's types are published under other
# type names, so they carry none (-t).
idlc_generate(TARGET powerflex_cyclone_idl FILES ${PROJECT_SOURCE_DIR}/idl/powerflex.idl
              DEFAULT_EXTENSIBILITY final)
idlc_generate(TARGET powerflex_cyclone_raw_idl FILES ${CMAKE_CURRENT_SOURCE_DIR}/raw.idl
              DEFAULT_EXTENSIBILITY final NO_TYPE_INFO)
# The generated C compiled once, without our warning set (it is not ours to fix).
# (PRIVATE: the interface libraries of idlc_generate carry the sources, which must be
# compiled here only.)
add_library(powerflex_cyclone_types STATIC)
target_link_libraries(powerflex_cyclone_types PRIVATE powerflex_cyclone_idl
                      powerflex_cyclone_raw_idl PUBLIC CycloneDDS::ddsc)
target_include_directories(powerflex_cyclone_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})

foreach(program models hostile)
  add_executable(powerflex-cyclone-${program} cyclone_${program}.c cyclone_common.c)
  target_link_libraries(powerflex-cyclone-${program} PRIVATE powerflex_cyclone_types m)
  set_target_properties(powerflex-cyclone-${program} PROPERTIES C_STANDARD 11
                        C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_compile_definitions(powerflex-cyclone-${program} PRIVATE _POSIX_C_SOURCE=200809L)
  powerflex_set_warnings(powerflex-cyclone-${program})
endforeach()

foreach(case IN LISTS POWERFLEX_INTEROP_CASES)
  add_test(NAME interop_${case}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interop_test.sh ${PROJECT_BINARY_DIR}
                   ${PROJECT_SOURCE_DIR} ${case})
  set_tests_properties(interop_${case} PROPERTIES LABELS interop TIMEOUT 400
                       SKIP_RETURN_CODE 77 RESOURCE_LOCK dds_processes)
endforeach()
