# powerflex-coordinator: a small library plus a thin main.
add_library(powerflex_coordinator src/dds_transport.cc src/coordinator_app.cc src/service_app.cc)
add_library(powerflex::coordinator ALIAS powerflex_coordinator)
target_include_directories(powerflex_coordinator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_coordinator PUBLIC powerflex::core powerflex::dds powerflex::service
  powerflex::runtime)
powerflex_set_warnings(powerflex_coordinator)

add_executable(powerflex-coordinator main.cc)
target_link_libraries(powerflex-coordinator PRIVATE powerflex::coordinator CLI11::CLI11)
target_compile_definitions(powerflex-coordinator PRIVATE POWERFLEX_VERSION_STRING="${PROJECT_VERSION}")
powerflex_set_warnings(powerflex-coordinator)
