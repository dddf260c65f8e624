# powerflex::io: files in and out (config, drive cycles, engine data, JSON, model sets, digests).
file(GLOB POWERFLEX_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(powerflex_io ${POWERFLEX_IO_SOURCES})
add_library(powerflex::io ALIAS powerflex_io)
target_include_directories(powerflex_io PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(powerflex_io PUBLIC powerflex::core nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus OpenSSL::Crypto)
set_target_properties(powerflex_io PROPERTIES POSITION_INDEPENDENT_CODE ON)
powerflex_set_warnings(powerflex_io)
