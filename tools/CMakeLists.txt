# The `powerflex` command-line tool (solve, experiment, plot; submit and jobs with the service). The solve logic is a small
# library so the service processes can write the same outputs.
file(GLOB POWERFLEX_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/app/*.cc)
add_library(powerflex_app ${POWERFLEX_APP_SOURCES})
add_library(powerflex::app ALIAS powerflex_app)
target_include_directories(powerflex_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/app/include)
target_link_libraries(powerflex_app PUBLIC powerflex::core powerflex::io powerflex::runtime CLI11::CLI11)
powerflex_set_warnings(powerflex_app)

add_executable(powerflex powerflex/main.cc)
target_compile_definitions(powerflex PRIVATE POWERFLEX_VERSION_STRING="${PROJECT_VERSION}"
  POWERFLEX_SOURCE_PLOT_SCRIPT="${PROJECT_SOURCE_DIR}/tools/plot/powerflex_plot.py"
  POWERFLEX_INSTALL_PLOT_SCRIPT="${CMAKE_INSTALL_PREFIX}/share/powerflex/plot/powerflex_plot.py")
target_link_libraries(powerflex PRIVATE powerflex::app CLI11::CLI11)
powerflex_set_warnings(powerflex)
target_compile_definitions(powerflex_app PRIVATE POWERFLEX_VERSION="${PROJECT_VERSION}")
# The service's client commands (submit, jobs) speak DDS: client/CMakeLists.txt adds them to
# this tool when the service is built (this directory is configured before that option).
