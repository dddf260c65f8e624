# powerflex-controller: a small library plus a thin main.
add_library(powerflex_controller src/controller_app.cc src/online_app.cc)
add_library(powerflex::controller ALIAS powerflex_controller)
target_include_directories(powerflex_controller PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_controller PUBLIC powerflex::core powerflex::io powerflex::dds powerflex::runtime
  powerflex::job_intake)
powerflex_set_warnings(powerflex_controller)

add_executable(powerflex-controller main.cc)
target_link_libraries(powerflex-controller PRIVATE powerflex::controller CLI11::CLI11)
target_compile_definitions(powerflex-controller PRIVATE POWERFLEX_VERSION_STRING="${PROJECT_VERSION}")
powerflex_set_warnings(powerflex-controller)
