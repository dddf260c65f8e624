# powerflex-worker: a small library plus a thin main.
add_library(powerflex_worker src/worker_app.cc)
add_library(powerflex::worker ALIAS powerflex_worker)
target_include_directories(powerflex_worker PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(powerflex_worker PUBLIC powerflex::core powerflex::dds powerflex::job_intake)
powerflex_set_warnings(powerflex_worker)

add_executable(powerflex-worker main.cc)
target_link_libraries(powerflex-worker PRIVATE powerflex::worker CLI11::CLI11)
target_compile_definitions(powerflex-worker PRIVATE POWERFLEX_VERSION_STRING="${PROJECT_VERSION}")
powerflex_set_warnings(powerflex-worker)
