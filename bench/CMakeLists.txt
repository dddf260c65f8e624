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
