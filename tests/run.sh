#!/usr/bin/env bash
# Builds powerflex and runs the whole default test suite (well under 15 minutes on 2 cores).
# Installs missing Debian packages first (as root). Idempotent.
#
#   ./tests/run.sh              default suite (Release build in build/)
#   ./tests/run.sh --long       also the long tests (label "long": the hostile-peer flood, the
#                               whole bench/run.sh --quick),
#                               the bounded fuzzing run (label "fuzz", ~4 min) and the
#                               container deployment (label "container": podman, ~20 min
#                               cold, ~2 min warm; tests/container/container_test.sh)
#   ./tests/run.sh --sanitize   the sanitizer stage instead (CI runs both): an ASan + UBSan build
#                               in build-asan/ and, under it, the core, io, service, app, idl
#                               and dds unit tests (less the slow end-to-end ones) and the
#                               process tests of SANITIZE_TESTS below. Every sanitizer report of any process fails
#                               the stage (ASan's go to files, UBSan's are looked for in the
#                               process logs, so a report from a worker whose exit code a test
#                               ignores still counts).
#   BUILD_DIR=... ./tests/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
LONG=0
SANITIZE=0
for arg in "$@"; do
  case "$arg" in
    --long) LONG=1 ;;
    --sanitize) SANITIZE=1 ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "tests/run.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

"$ROOT/deploy/install-deps.sh"
JOBS=${JOBS:-$(nproc)}
# Idle OpenMP threads sleep instead of spinning, as in up.sh and bench/run.sh: with ctest -j
# and libgomp's default, one ADP run under load took 122 s instead of 16 s (issue 12 session).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"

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
  ASAN_OPTIONS=$ASAN_BASE ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" \
    --timeout 900 -L "^(core|io|runtime|service|app)$" -E "EndToEnd|fuzz_short" || rc=$?
  # 2. With DDS: the idl and dds tests, then real processes (a job with a controller, a killed
  #    worker, a coordinator killed and restarted, the service with three jobs). new_delete_type_mismatch=0 here only: Fast
  #    DDS 2.9.1 itself deletes each DataReader's 64-byte statistics::StatisticsReaderImpl through its
  #    56-byte RTPSReader base (a sized delete inside libfastrtps when a participant deletes its
  #    readers), which would abort every DDS process at exit.
  SANITIZE_TESTS='^(service_integration_equal|faults_worker_kill|faults_coordinator_restart|training_service_jobs)$'
  export ASAN_OPTIONS="$ASAN_BASE:new_delete_type_mismatch=0"
  ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 900 \
    -L "^(idl|dds|intake)$" || rc=$?
  ctest --test-dir "$BUILD_DIR" --output-on-failure -j 1 --timeout 900 \
    -R "$SANITIZE_TESTS" || rc=$?
  if compgen -G "$REPORTS/*" > /dev/null; then
    echo "tests/run.sh --sanitize: sanitizer reports:" >&2
    for f in "$REPORTS"/*; do echo "== $f" >&2; head -n 60 "$f" >&2; done
    rc=1
  fi
  [ "$rc" -eq 0 ] && echo "tests/run.sh --sanitize: passed, no sanitizer report"
  exit "$rc"
fi

BUILD_DIR=${BUILD_DIR:-$ROOT/build}
cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPOWERFLEX_WERROR=ON >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"

CTEST_ARGS=(--test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 600)
if [ "$LONG" -eq 0 ]; then
  # long: soak/scale, the flaky-by-Fast-DDS hostile flood and bench_quick_run; fuzz: the bounded libFuzzer run
  # (its corpus replay is in the default run, label io); container: the image built and the
  # compose deployment run with podman.
  CTEST_ARGS+=(-LE "long|fuzz|container")
fi
ctest "${CTEST_ARGS[@]}"
