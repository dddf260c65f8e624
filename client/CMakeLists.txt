# powerflex::client: the training service's client commands of the `powerflex` tool (submit,
# jobs). The only part of the tool that speaks DDS; built with the service.
add_library(powerflex_client src/client.cc)
add_library(powerflex::client ALIAS powerflex_client)
target_include_directories(powerflex_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_client PUBLIC powerflex::core powerflex::io powerflex::dds
  powerflex::job_intake powerflex::runtime CLI11::CLI11)
powerflex_set_warnings(powerflex_client)

# `powerflex submit` and `powerflex jobs` in the tool (tools/ is configured before the service).
target_link_libraries(powerflex PRIVATE powerflex::client)
target_compile_definitions(powerflex PRIVATE POWERFLEX_WITH_CLIENT=1)
