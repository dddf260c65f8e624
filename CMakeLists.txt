cmake_minimum_required(VERSION 3.25)
project(powerflex VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(POWERFLEX_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(POWERFLEX_BUILD_TESTS "Build the test suite" ON)
option(POWERFLEX_WERROR "Treat warnings in our own targets as errors" OFF)
option(POWERFLEX_BUILD_BENCH "Build the benchmarks" ON)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(PowerflexWarnings)

if(POWERFLEX_SANITIZE)
  # Applies to everything built here (our code and the tests); -fno-sanitize-recover
  # turns every UBSan report into a failure instead of a message.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# ThreadSanitizer (clang, in a build dir of its own: tests/run.sh --tsan). OpenMP is then
# LLVM's libomp, whose synchronisation TSan learns from libarcher at run time
# (OMP_TOOL_LIBRARIES=.../libarcher.so), so the OpenMP kernels are checked too.
option(POWERFLEX_TSAN "Build with ThreadSanitizer (needs clang)" OFF)
if(POWERFLEX_TSAN)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "POWERFLEX_TSAN needs clang (libomp + libarcher): configure with "
                        "-DCMAKE_CXX_COMPILER=clang++ in a separate build directory")
  endif()
  if(POWERFLEX_SANITIZE)
    message(FATAL_ERROR "POWERFLEX_TSAN and POWERFLEX_SANITIZE cannot be combined")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# libFuzzer targets of fuzz/ (clang only, in a build dir of its own: tests/fuzz/run.sh). Every
# target is then instrumented for coverage and built with ASan + UBSan.
option(POWERFLEX_FUZZ "Build the libFuzzer targets of fuzz/ (needs clang)" OFF)
if(POWERFLEX_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "POWERFLEX_FUZZ needs clang (libFuzzer): configure with "
                        "-DCMAKE_CXX_COMPILER=clang++ in a separate build directory")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(runtime)
add_subdirectory(tools)
option(POWERFLEX_BUILD_SERVICE "Build the DDS service (needs Fast DDS and fastddsgen)" ON)
if(POWERFLEX_BUILD_SERVICE)
  add_subdirectory(idl)
  add_subdirectory(dds)
  add_subdirectory(worker)
endif()
# After idl/: the message fuzz targets link powerflex::idl when the service is built.
add_subdirectory(fuzz)


if(POWERFLEX_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
# The DDS-free service logic (scheduling, transports behind interfaces); after the tests block
# so its tests can use the shared test utilities.
add_subdirectory(service)
if(POWERFLEX_BUILD_SERVICE)
  add_subdirectory(coordinator)
  add_subdirectory(controller)
  add_subdirectory(client)
endif()
if(POWERFLEX_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()

# Installation: the binaries, the library headers (core, io, the generated idl types), the
# IDL, the Fast DDS profiles, the bundled data and a CMake package config, so that another
# project can `find_package(powerflex CONFIG REQUIRED)` and link powerflex::core, powerflex::io
# and (component idl) powerflex::idl. See cmake/PowerflexInstall.cmake.
include(PowerflexInstall)
