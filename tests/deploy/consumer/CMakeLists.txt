# A tiny project built against an installed powerflex (tests/deploy/install_test.sh): it finds
# the package, links powerflex::core (and powerflex::idl when WITH_IDL) and checks answers
# computed by hand.
cmake_minimum_required(VERSION 3.25)
project(powerflex_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
option(WITH_IDL "Also link powerflex::idl (the DDS message types)" OFF)

if(WITH_IDL)
  find_package(powerflex 0.1 CONFIG REQUIRED COMPONENTS idl)
else()
  find_package(powerflex 0.1 CONFIG REQUIRED)
endif()
message(STATUS "powerflex ${powerflex_VERSION} from ${powerflex_DIR}")

add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE powerflex::core)
if(WITH_IDL)
  target_link_libraries(consumer PRIVATE powerflex::idl)
  target_compile_definitions(consumer PRIVATE CONSUMER_WITH_IDL)
endif()
