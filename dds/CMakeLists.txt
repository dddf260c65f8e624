# powerflex::dds: one Fast DDS participant with typed readers/writers and the DDS options,
# shared by the processes (what they share beyond DDS is powerflex::runtime).
add_library(powerflex_dds src/node.cc src/log.cc)
add_library(powerflex::dds ALIAS powerflex_dds)
target_include_directories(powerflex_dds PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_dds PUBLIC powerflex::idl powerflex::runtime fastrtps fastcdr CLI11::CLI11)
target_compile_definitions(powerflex_dds PRIVATE
  POWERFLEX_SOURCE_QOS_DIR="${PROJECT_SOURCE_DIR}/deploy/qos"
  POWERFLEX_INSTALL_QOS_DIR="${CMAKE_INSTALL_PREFIX}/share/powerflex/qos")
powerflex_set_warnings(powerflex_dds)
