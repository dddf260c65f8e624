# Install rules and the CMake package config (included last by the top-level CMakeLists.txt,
# once every target exists).
#
# Components (a plain `cmake --install` installs runtime and dev):
#   runtime    the binaries, check-health, data/, configs/, the plot script, the Fast DDS
#              profiles and make_profiles.py: what a machine running powerflex needs
#   dev        the static libraries, headers, IDL and CMake package config (find_package)
#   container  the container image's entrypoint, bin/powerflex-entrypoint; only with
#              `--component container` (deploy/docker/Dockerfile installs runtime, then this)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(POWERFLEX_INSTALL_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/powerflex)
# The same share directory that the binaries look in (tools/ and dds/ compile it in).
set(POWERFLEX_INSTALL_QOS_DIR ${CMAKE_INSTALL_DATADIR}/powerflex/qos)
set(POWERFLEX_INSTALL_IDL_DIR ${CMAKE_INSTALL_DATADIR}/powerflex/idl)
set(POWERFLEX_INSTALL_DATA_DIR ${CMAKE_INSTALL_DATADIR}/powerflex/data)

# Libraries: exported as powerflex::core and powerflex::io.
set_target_properties(powerflex_core PROPERTIES EXPORT_NAME core)
set_target_properties(powerflex_io PROPERTIES EXPORT_NAME io)
install(TARGETS powerflex_core powerflex_io EXPORT powerflexTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/core/include/ ${PROJECT_SOURCE_DIR}/io/include/
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev FILES_MATCHING PATTERN "*.h")
install(EXPORT powerflexTargets NAMESPACE powerflex:: DESTINATION ${POWERFLEX_INSTALL_CMAKE_DIR}
        COMPONENT dev)

# Data the binaries read: the engine map and cycles, the configs, the plot script.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/data/ DESTINATION ${POWERFLEX_INSTALL_DATA_DIR}
        COMPONENT runtime)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/powerflex/configs
        COMPONENT runtime)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/tools/plot/powerflex_plot.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/powerflex/plot COMPONENT runtime)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/tools/health/check-health DESTINATION ${CMAKE_INSTALL_BINDIR}
        COMPONENT runtime)
install(TARGETS powerflex RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)

if(POWERFLEX_BUILD_SERVICE)
  # The message types: our conversion layer's headers plus the fastddsgen output.
  set_target_properties(powerflex_idl PROPERTIES EXPORT_NAME idl)
  target_include_directories(powerflex_idl PUBLIC
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  install(TARGETS powerflex_idl EXPORT powerflexIdlTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/idl/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
          COMPONENT dev FILES_MATCHING PATTERN "*.h")
  install(DIRECTORY ${PROJECT_BINARY_DIR}/idl/generated/powerflex/idl/
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/powerflex/idl COMPONENT dev
          FILES_MATCHING PATTERN "*.h")
  install(EXPORT powerflexIdlTargets NAMESPACE powerflex::
          DESTINATION ${POWERFLEX_INSTALL_CMAKE_DIR} COMPONENT dev)
  install(FILES ${PROJECT_SOURCE_DIR}/idl/powerflex.idl DESTINATION ${POWERFLEX_INSTALL_IDL_DIR}
          COMPONENT dev)
  # The profiles and the script that renders a discovery-client profile from them (it reads
  # powerflex_profiles.xml from its own directory).
  file(GLOB POWERFLEX_QOS_PROFILES ${PROJECT_SOURCE_DIR}/deploy/qos/*.xml)
  install(FILES ${POWERFLEX_QOS_PROFILES} DESTINATION ${POWERFLEX_INSTALL_QOS_DIR}
          COMPONENT runtime)
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/deploy/qos/make_profiles.py
          DESTINATION ${POWERFLEX_INSTALL_QOS_DIR} COMPONENT runtime)
  # DDS Security: the PKI maker, its install-time step and the profile renderer, next to qos/
  # (make-pki.sh reads ../qos/powerflex_profiles.xml). The container entrypoint renders each
  # role's secured profile with make_profiles.py from here.
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/deploy/security/make-pki.sh
                   ${PROJECT_SOURCE_DIR}/deploy/security/install-pki.sh
                   ${PROJECT_SOURCE_DIR}/deploy/security/make_profiles.py
          DESTINATION ${CMAKE_INSTALL_DATADIR}/powerflex/security COMPONENT runtime)
  install(TARGETS powerflex-coordinator powerflex-worker powerflex-controller
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
  # The container image's entrypoint (it calls make_profiles.py at the path above, under
  # /usr/local): not part of a full install, only of `--component container`.
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/deploy/docker/entrypoint.sh
          DESTINATION ${CMAKE_INSTALL_BINDIR} RENAME powerflex-entrypoint
          COMPONENT container EXCLUDE_FROM_ALL)
endif()

configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/powerflexConfig.cmake.in
  ${PROJECT_BINARY_DIR}/powerflexConfig.cmake
  INSTALL_DESTINATION ${POWERFLEX_INSTALL_CMAKE_DIR}
  PATH_VARS POWERFLEX_INSTALL_QOS_DIR POWERFLEX_INSTALL_IDL_DIR POWERFLEX_INSTALL_DATA_DIR)
# 0.x: a minor version may break the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/powerflexConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/powerflexConfig.cmake
              ${PROJECT_BINARY_DIR}/powerflexConfigVersion.cmake
        DESTINATION ${POWERFLEX_INSTALL_CMAKE_DIR} COMPONENT dev)
