#!/usr/bin/env bash
# Builds powerflex and runs the whole default test suite (well under 15 minutes on 2 cores).
# Installs missing Debian packages first (as root). Idempotent.
#
#   ./tests/run.sh              default suite (Release build in build/)
#   ./tests/run.sh --long       also the long tests (label "long": the
#                               chaos soak chaos_soak (~12 min: 10 min of random SIGKILLs and
#                               SIGSTOPs of the training service's processes, link cuts and the
#                               hostile peer; CHAOS_SECONDS, CHAOS_SEED, CHAOS_JSON; docs/chaos.md),
#                               the whole bench/run.sh --quick), the bounded fuzzing runs (label "fuzz":
#                               fuzz_short, 15 s per file loader; fuzz_messages, 10^6
#                               executions per message type, up to 600 s each) and the
#                               container deployment (label "container": podman, ~20 min
#                               cold, ~2 min warm; tests/container/container_test.sh)
#   ./tests/run.sh --sanitize   the ASan + UBSan stage instead (CI: on even days): a build in
#                               build-asan/ and, under it, the core, io, runtime, service, app,
#                               idl, dds and intake unit tests (less the slow end-to-end ones)
#                               and every process test (label integration, less long and
#                               less training_service_online, whose drive cannot keep its clock
#                               sanitized), one at a time; SANITIZE_PROCESSES=four: only the
#                               four of issue 5 (a quicker local run). Every sanitizer report
#                               of any process fails the stage
#                               (ASan's go to files, UBSan's are looked for in the process logs,
#                               so a report from a worker whose exit code a test ignores still
#                               counts).
#   ./tests/run.sh --tsan       the ThreadSanitizer stage instead (CI: on odd days): a clang build in build-tsan/
#                               (OpenMP through libomp, whose synchronisation libarcher tells
#                               TSan) and, under it, the same unit tests and the process tests
#                               of the training service, the faults and the command lines
#                               (training_service_*, service_integration_*, faults_*, cli_*).
#                               Reports go to files; each fails the stage. tests/tsan.supp
#                               suppresses named third-party frames only, each with its reason.
#   In both sanitizer stages the jobs that must last long enough to be killed mid-way run at
#   h = POWERFLEX_TEST_LONG_H = 200 instead of paper.toml's 1000 (each step is 10 to 30 times
#   slower there): the same code paths.
#   BUILD_DIR=... ./tests/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
LONG=0
SANITIZE=0
TSAN=0
for arg in "$@"; do
  case "$arg" in
    --long) LONG=1 ;;
    --sanitize) SANITIZE=1 ;;
    --tsan) TSAN=1 ;;
    -h|--help) sed -n '2,36p' "$0"; exit 0 ;;
    *) echo "tests/run.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

"$ROOT/deploy/install-deps.sh"
JOBS=${JOBS:-$(nproc)}
# Idle OpenMP threads sleep instead of spinning, as in up.sh and bench/run.sh: with ctest -j
# and libgomp's default, one ADP run under load took 122 s instead of 16 s (issue 12 session).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
# CTEST_STOP_TIME=HH:MM:SS (as .ci/run sets it): no test runs past it (ctest --stop-time; a
# test stopped or not started fails the stage), so a slow machine fails CI instead of
# overrunning its limit.
STOP=()
[ -n "${CTEST_STOP_TIME:-}" ] && STOP=(--stop-time "$CTEST_STOP_TIME")

# Every sanitizer report of any process fails the stage: the report files of log_path, listed
# with their first lines.
# A file that holds only "Can't read from symbolizer" (the symbolizer subprocess of a process
# that was being killed; seen under TSan in cli_options) is listed but is no report.
check_reports() {  # check_reports DIR STAGE
  local f found=0
  for f in "$1"/*; do
    [ -e "$f" ] || continue
    echo "== $f" >&2
    head -n 60 "$f" >&2
    grep -qv "WARNING: Can't read from symbolizer" "$f" && found=1
  done
  if [ "$found" -eq 1 ]; then
    echo "tests/run.sh $2: sanitizer reports above" >&2
    return 1
  fi
}
# The process tests of the sanitizer stages: every one (label integration) less the long ones.
# 10 to 30 times slower there, the jobs that must last long enough to be killed mid-way use
# h = 200 instead of paper.toml's 1000 (tests/integration/faults_test.sh,
# training_service_test.sh): the same code paths, each step still far longer than a Release one.
export POWERFLEX_TEST_LONG_H_SANITIZED=200

if [ "$SANITIZE" -eq 1 ]; then
  BUILD_DIR=${BUILD_DIR:-$ROOT/build-asan}
  # -O1: ASan's own advice (usable speed, exact reports); no benchmarks (not tests).
  cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Debug \
    "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g1" -DPOWERFLEX_SANITIZE=ON -DPOWERFLEX_BUILD_BENCH=OFF \
    -DPOWERFLEX_WERROR=ON > /dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS"
  REPORTS="$BUILD_DIR/sanitizer-reports"
  rm -rf "$REPORTS"
  mkdir -p "$REPORTS"
  # Leaks are checked too (detect_leaks is ASan's default on Linux); halt on the first error.
  ASAN_BASE="log_path=$REPORTS/asan:halt_on_error=1:detect_leaks=1:strict_string_checks=1"
  # UBSan next to ASan ignores log_path: its reports go to stderr, fail the test binary (built
  # with -fno-sanitize-recover) and, from a process, are found in its log by
  # tests/integration/lib.sh.
  export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
  rc=0
  # 1. Unit tests of core, io, runtime, service and app (no DDS), with every ASan check; less the end-to-end
  #    runs that take minutes under ASan (they run in the default suite).
  ASAN_OPTIONS=$ASAN_BASE ctest "${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" \
    --timeout 900 -L "^(core|io|runtime|service|app)$" -E "EndToEnd|fuzz_short" || rc=$?
  # 2. With DDS: the idl, dds and intake tests, then every process test, one at a time.
  #    new_delete_type_mismatch=0 here only: Fast DDS 2.9.1 itself deletes each DataReader's
  #    64-byte statistics::StatisticsReaderImpl through its 56-byte RTPSReader base (a sized
  #    delete inside libfastrtps when a participant deletes its readers), which would abort
  #    every DDS process at exit.
  export ASAN_OPTIONS="$ASAN_BASE:new_delete_type_mismatch=0"
  ctest "${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 900 \
    -L "^(idl|dds|intake)$" || rc=$?
  # Every process test (28 of them: 640 s here on 2 cores, the unit tests before them 122 s; the
  # process tests wait on heartbeats and timeouts more than they compute, so ASan costs them
  # 10-30 % only) less training_service_online, whose controller
  # drives on a clock 2x real time: sanitized, a horizon's job took 112 s instead of 5.6, so
  # the drive ended on the fallback before any horizon arrived (as under TSan; it runs in the
  # default suite). SANITIZE_PROCESSES=four: the four of issue 5 only (a job with a
  # controller, a killed worker, a restarted coordinator, the service with three jobs).
  if [ "${SANITIZE_PROCESSES:-all}" = four ]; then
    PROCESS_TESTS=(-R '^(service_integration_equal|faults_worker_kill|faults_coordinator_restart|training_service_jobs)$')
  else
    PROCESS_TESTS=(-L integration -LE long -E '^training_service_online$')
  fi
  POWERFLEX_TEST_LONG_H=$POWERFLEX_TEST_LONG_H_SANITIZED \
    ctest "${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j 1 --timeout 900 \
    "${PROCESS_TESTS[@]}" || rc=$?
  check_reports "$REPORTS" --sanitize || rc=1
  [ "$rc" -eq 0 ] && echo "tests/run.sh --sanitize: passed, no sanitizer report"
  exit "$rc"
fi

if [ "$TSAN" -eq 1 ]; then
  BUILD_DIR=${BUILD_DIR:-$ROOT/build-tsan}
  # clang (ThreadSanitizer with OpenMP needs LLVM's libomp, and libarcher of the same LLVM).
  CXX_BIN=$(command -v clang++ || true)
  LLVM_LIB=$( [ -n "$CXX_BIN" ] && dirname "$(dirname "$(readlink -f "$CXX_BIN")")" )/lib
  ARCHER="$LLVM_LIB/libarcher.so"
  if [ -z "$CXX_BIN" ] || [ ! -e "$ARCHER" ]; then
    echo "tests/run.sh --tsan: needs clang++ and libarcher.so (Debian: clang libomp-dev)" >&2
    exit 1
  fi
  # -O1 -g: TSan's advice (usable speed, exact stacks).
  cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Debug \
    -DCMAKE_CXX_COMPILER="$CXX_BIN" "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g" -DPOWERFLEX_TSAN=ON \
    -DPOWERFLEX_BUILD_BENCH=OFF -DPOWERFLEX_WERROR=ON > /dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS"
  REPORTS="$BUILD_DIR/sanitizer-reports"
  rm -rf "$REPORTS"
  mkdir -p "$REPORTS"
  # Reports go to files (a worker whose exit code a test ignores still counts); every process
  # goes on after a report (exit code 66 at its end) so that one run shows them all.
  # tests/tsan.supp names the third-party frames suppressed, each with its reason.
  # ignore_noninstrumented_modules twice: libarcher reads the first (=1; otherwise it prints a
  # warning into every process's output, failing cli_output's --quiet) and cannot parse the
  # quoted last one, which TSan reads (='0', the last wins): libomp alone is ignored, by name
  # in tests/tsan.supp, and every other library's locks stay visible to TSan.
  TSAN_FLAGS="log_path=$REPORTS/tsan:suppressions=$ROOT/tests/tsan.supp:halt_on_error=0"
  TSAN_FLAGS+=":second_deadlock_stack=1:history_size=4"
  export TSAN_OPTIONS="ignore_noninstrumented_modules=1:$TSAN_FLAGS:ignore_noninstrumented_modules='0'"
  # libomp's own synchronisation (barriers, reductions, tasks) is told to TSan by libarcher,
  # loaded as an OMPT tool: without it every parallel loop would be a false race.
  export OMP_TOOL_LIBRARIES="$ARCHER"
  export ARCHER_OPTIONS="verbose=0"
  rc=0
  # 1. The unit tests, less the end-to-end runs (minutes under TSan; in the default suite).
  ctest "${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 900 \
    -L "^(core|io|runtime|service|app|idl|dds|intake)$" -E "EndToEnd|fuzz_short" || rc=$?
  # 2. The process tests of the training service (training_service_*, service_integration_*),
  #    the faults and the command lines, one at a time; less training_service_online, whose
  #    controller drives on a clock 2x real time: under TSan its horizons' jobs cannot keep up
  #    (it ran into its 600 s timeout here; it runs in the default suite and under ASan).
  POWERFLEX_TEST_LONG_H=$POWERFLEX_TEST_LONG_H_SANITIZED \
    ctest "${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j 1 --timeout 900 \
    -R "^(training_service_|service_integration_|faults_|cli_)" -E "^training_service_online$" \
    -LE long || rc=$?
  check_reports "$REPORTS" --tsan || rc=1
  [ "$rc" -eq 0 ] && echo "tests/run.sh --tsan: passed, no ThreadSanitizer report"
  exit "$rc"
fi

BUILD_DIR=${BUILD_DIR:-$ROOT/build}
cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPOWERFLEX_WERROR=ON >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"

CTEST_ARGS=("${STOP[@]}" --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 600)
if [ "$LONG" -eq 0 ]; then
  # long: the chaos soak and bench_quick_run; fuzz: the bounded libFuzzer runs
  # (its corpus replay is in the default run, label io); container: the image built and the
  # compose deployment run with podman.
  CTEST_ARGS+=(-LE "long|fuzz|container")
fi
ctest "${CTEST_ARGS[@]}"
