# powerflex::core: pure numerics (vehicle model, reachable sets, DP, MLP, ADP).
# Depends on Eigen and OpenMP only: no DDS, no file or console I/O.
file(GLOB POWERFLEX_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(powerflex_core ${POWERFLEX_CORE_SOURCES})
add_library(powerflex::core ALIAS powerflex_core)
target_include_directories(powerflex_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(powerflex_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
# Eigen must not parallelise products on its own: results must not depend on thread counts.
target_compile_definitions(powerflex_core PUBLIC EIGEN_DONT_PARALLELIZE)
set_target_properties(powerflex_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
powerflex_set_warnings(powerflex_core)
# The single-precision network of the Bellman-target kernel is also compiled for AVX2+FMA and
# chosen at run time by CPUID (mlp_float.h); OFF keeps the x86-64 baseline only, whose results
# are the same bits on every x86-64 machine.
option(POWERFLEX_KERNEL_AVX2 "Runtime-dispatched AVX2+FMA path of the Bellman-target kernel" ON)
if(POWERFLEX_KERNEL_AVX2)
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/mlp_float.cc PROPERTIES
    COMPILE_DEFINITIONS POWERFLEX_KERNEL_AVX2)
endif()
# The Gram matrix of the LM trainer has one fixed rounding order (gram.h): no contraction of
# a * b + c into a fused multiply-add, whatever -march a build adds.
# The same for the fit's forward pass and Jacobian (fit_kernel.h).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/gram.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/src/fit_kernel.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
