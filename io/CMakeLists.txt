# powerflex::io: files in and out (config, drive cycles, engine data, JSON, model sets, digests).
file(GLOB POWERFLEX_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(powerflex_io ${POWERFLEX_IO_SOURCES})
add_library(powerflex::io ALIAS powerflex_io)
target_include_directories(powerflex_io PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(powerflex_io PUBLIC powerflex::core nlohmann_json::nlohmann_json
  PRIVATE OpenSSL::Crypto)
if(POWERFLEX_FUZZ)
  # Fuzz build: toml++'s parser compiled in (header-only) so that it is instrumented too,
  # instead of Debian's uninstrumented libtomlplusplus.so.
  get_target_property(POWERFLEX_TOML_INCLUDE tomlplusplus::tomlplusplus
                      INTERFACE_INCLUDE_DIRECTORIES)
  target_include_directories(powerflex_io SYSTEM PRIVATE ${POWERFLEX_TOML_INCLUDE})
  target_compile_definitions(powerflex_io PRIVATE TOML_HEADER_ONLY=1)
else()
  target_link_libraries(powerflex_io PRIVATE tomlplusplus::tomlplusplus)
endif()
target_compile_definitions(powerflex_io PRIVATE
  POWERFLEX_SOURCE_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  POWERFLEX_INSTALL_DATA_DIR="${CMAKE_INSTALL_PREFIX}/share/powerflex/data")
set_target_properties(powerflex_io PROPERTIES POSITION_INDEPENDENT_CODE ON)
powerflex_set_warnings(powerflex_io)
