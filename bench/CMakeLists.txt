# Google Benchmark kernels (bench/run.sh runs them with the end-to-end jobs).
add_executable(powerflex_bench kernels_bench.cc gemm_avx2.cc)
target_link_libraries(powerflex_bench PRIVATE powerflex::core powerflex::io benchmark::benchmark)
target_compile_definitions(powerflex_bench PRIVATE POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
powerflex_set_warnings(powerflex_bench)
# The machine's dense matrix-multiply rate is measured with Eigen's float GEMM built for the
# same instruction set as the kernel's fast path (AVX2+FMA). Only this file is built so, and
# it is the only user of float GEMM in the binary; bench only (not portable, never shipped).
set_source_files_properties(gemm_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
# Per-iteration trace of Algorithm 1's fits (stopping-rule measurements, docs/performance.md).
add_executable(powerflex_fit_trace fit_trace.cc)
target_link_libraries(powerflex_fit_trace PRIVATE powerflex::core powerflex::io)
target_compile_definitions(powerflex_fit_trace PRIVATE POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
powerflex_set_warnings(powerflex_fit_trace)
# One step's fit as a problem file and powerflex's times on it, for the SciPy peer (fit_peer.py).
add_executable(powerflex_fit_problem fit_problem.cc)
target_link_libraries(powerflex_fit_problem PRIVATE powerflex::core powerflex::io
                      nlohmann_json::nlohmann_json)
target_compile_definitions(powerflex_fit_problem PRIVATE POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
powerflex_set_warnings(powerflex_fit_problem)
# One step's Bellman targets as a problem file and powerflex's kernel times on it, for the
# PyTorch peer (target_peer.py).
add_executable(powerflex_target_problem target_problem.cc)
target_link_libraries(powerflex_target_problem PRIVATE powerflex::core powerflex::io
                      nlohmann_json::nlohmann_json)
target_compile_definitions(powerflex_target_problem PRIVATE POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
powerflex_set_warnings(powerflex_target_problem)
# The flexible DP's closed loop against its own tables, step by step (the grid study's tool).
add_executable(powerflex_dp_trace dp_trace.cc)
target_link_libraries(powerflex_dp_trace PRIVATE powerflex::core powerflex::io)
target_compile_definitions(powerflex_dp_trace PRIVATE POWERFLEX_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
powerflex_set_warnings(powerflex_dp_trace)
if(POWERFLEX_BUILD_TESTS)
  # The report writer of bench/run.sh on made-up raw outputs (fast, default run), and the whole
  # quick benchmark run for real (label long: opt-in, ./tests/run.sh --long; ~5-10 min).
  add_test(NAME bench_report_smoke COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/report_test.py)
  set_tests_properties(bench_report_smoke PROPERTIES LABELS bench TIMEOUT 60)
  # The service's discrete-event model against hand calculations (docs/scaling.md).
  add_test(NAME bench_service_model_smoke COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/service_model_test.py)
  set_tests_properties(bench_service_model_smoke PROPERTIES LABELS bench TIMEOUT 60)
  # The fit's SciPy peer on a made-up problem (Debian's interpreter, for python3-scipy).
  find_program(POWERFLEX_BENCH_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(POWERFLEX_BENCH_PYTHON3)
    add_test(NAME bench_fit_peer_smoke
             COMMAND ${POWERFLEX_BENCH_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/fit_peer_test.py)
    set_tests_properties(bench_fit_peer_smoke PROPERTIES LABELS bench TIMEOUT 120)
    # The Bellman kernel's PyTorch peer on a made-up problem; skipped (77) without
    # python3-torch (deploy/install-deps.sh --peers, which .ci/run runs).
    add_test(NAME bench_target_peer_smoke
             COMMAND ${POWERFLEX_BENCH_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/target_peer_test.py)
    set_tests_properties(bench_target_peer_smoke PROPERTIES LABELS bench TIMEOUT 120
                         SKIP_RETURN_CODE 77)
  endif()
  add_test(NAME bench_quick_run
           COMMAND ${PROJECT_SOURCE_DIR}/bench/run.sh --quick --build ${PROJECT_BINARY_DIR}
                   --out ${PROJECT_BINARY_DIR}/bench-results-quick.json)
  set_tests_properties(bench_quick_run PROPERTIES LABELS "bench;long" TIMEOUT 1800 RUN_SERIAL ON)
endif()
