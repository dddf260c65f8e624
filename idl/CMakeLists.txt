# powerflex::idl: the fastddsgen-generated message types (idl/powerflex.idl) plus the one
# hand-written conversion layer between them and the core types (src/conversion.cc).
#
# Generated at build time into ${CMAKE_CURRENT_BINARY_DIR}/generated/powerflex/idl/ (never
# committed). Include them as
#   #include "powerflex/idl/powerflex.h"              // the structs, namespace powerflex::msg
#   #include "powerflex/idl/powerflexPubSubTypes.h"   // the TopicDataTypes (XxxPubSubType)
#   #include "powerflex/idl/powerflexTypeObject.h"    // registerpowerflexTypes() (prefer
#                                                     // idl::RegisterTypeObjects())
# and the conversion layer as #include "powerflex/idl/conversion.h".
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_program(FASTDDSGEN_EXECUTABLE fastddsgen REQUIRED)

set(POWERFLEX_IDL_FILE ${CMAKE_CURRENT_SOURCE_DIR}/powerflex.idl)
set(POWERFLEX_IDL_GEN_ROOT ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(POWERFLEX_IDL_GEN_DIR ${POWERFLEX_IDL_GEN_ROOT}/powerflex/idl)
set(POWERFLEX_IDL_GENERATED
  ${POWERFLEX_IDL_GEN_DIR}/powerflex.h
  ${POWERFLEX_IDL_GEN_DIR}/powerflex.cxx
  ${POWERFLEX_IDL_GEN_DIR}/powerflexPubSubTypes.h
  ${POWERFLEX_IDL_GEN_DIR}/powerflexPubSubTypes.cxx
  ${POWERFLEX_IDL_GEN_DIR}/powerflexTypeObject.h
  ${POWERFLEX_IDL_GEN_DIR}/powerflexTypeObject.cxx)

# fastddsgen exits 255 when -d names a missing directory, and without -replace it silently
# keeps stale files (shared/FASTDDS_NOTES.md), hence the mkdir and -replace. -typeobject
# generates the TypeObjects that Fast DDS's SQL content filter needs (a worker's task reader
# filters on worker_id; without them create_contentfilteredtopic fails with "No TypeObject
# found for type powerflex::msg::TaskMsg"). idl::RegisterTypeObjects() registers them.
add_custom_command(
  OUTPUT ${POWERFLEX_IDL_GENERATED}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${POWERFLEX_IDL_GEN_DIR}
  COMMAND ${FASTDDSGEN_EXECUTABLE} -replace -typeobject -d ${POWERFLEX_IDL_GEN_DIR} ${POWERFLEX_IDL_FILE}
  DEPENDS ${POWERFLEX_IDL_FILE}
  COMMENT "fastddsgen: generating the powerflex message types from powerflex.idl"
  VERBATIM)

# Generated code: compiled without our warning flags (it is not ours to fix).
add_library(powerflex_idl_generated OBJECT
  ${POWERFLEX_IDL_GEN_DIR}/powerflex.cxx
  ${POWERFLEX_IDL_GEN_DIR}/powerflexPubSubTypes.cxx
  ${POWERFLEX_IDL_GEN_DIR}/powerflexTypeObject.cxx)
target_include_directories(powerflex_idl_generated PUBLIC
  $<BUILD_INTERFACE:${POWERFLEX_IDL_GEN_ROOT}>)
target_link_libraries(powerflex_idl_generated PUBLIC fastcdr fastrtps)
set_target_properties(powerflex_idl_generated PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Our conversion code, with the project's warning set, plus the generated objects.
add_library(powerflex_idl src/catalogue.cc src/limits.cc src/job.cc src/reach.cc src/task.cc
  src/result.cc src/model.cc src/status.cc src/request.cc $<TARGET_OBJECTS:powerflex_idl_generated>)
add_library(powerflex::idl ALIAS powerflex_idl)
target_include_directories(powerflex_idl PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${POWERFLEX_IDL_GEN_ROOT}>)
target_link_libraries(powerflex_idl PUBLIC powerflex::core powerflex::io fastcdr fastrtps)
# The generated headers must exist before conversion.cc (or any dependent) is compiled.
add_dependencies(powerflex_idl powerflex_idl_generated)
set_target_properties(powerflex_idl PROPERTIES POSITION_INDEPENDENT_CODE ON)
powerflex_set_warnings(powerflex_idl)
