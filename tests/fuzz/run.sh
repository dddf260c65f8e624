#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ with clang (ASan + UBSan, POWERFLEX_FUZZ=ON) in a build
# dir of their own and runs each for a bounded time on the corpus of tests/fuzz/.
#
#   tests/fuzz/run.sh [--seconds S] [--runs N] [--build DIR] [--target NAME]... [--merge]
#                     [--no-build]
#
#   --seconds S     run time per target (default 60)
#   --runs N        stop a target after N executions (libFuzzer -runs), S then only bounds a
#                   slow machine: a target stopped by S before N fails the run (exit 1)
#   --build DIR     the clang build dir (default build-fuzz/ in the source tree)
#   --target NAME   only this target (repeatable; default all: the file loaders config_toml
#                   drive_cycle_csv engine_data_csv model_set_json model_step_json and the
#                   message types job_spec_cdr reach_layer_cdr task_cdr result_cdr model_cdr
#                   worker_status_cdr job_progress_cdr job_request_cdr)
#   --merge         afterwards, add the new inputs that raise coverage to tests/fuzz/corpus/
#                   (libFuzzer -merge=1); without it the source tree is never written to
#   --no-build      use the executables already in DIR
#
# New inputs of a run go to DIR/fuzz-work/<target>/, logs to DIR/fuzz-logs/<target>.log, crash,
# timeout and out-of-memory reproducers to DIR/fuzz-artifacts/<target>/ (those of the run
# before are moved to DIR/fuzz-artifacts/<target>.previous/). Exits 0 when no target
# found anything, 1 when one did (its artifacts are listed), 2 on bad usage, 77 (skip) when
# clang++ or libFuzzer is not installed.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)

SECONDS_PER_TARGET=60
RUNS=0
BUILD_DIR=$ROOT/build-fuzz
MERGE=0
BUILD=1
TARGETS=()
ALL_TARGETS=(config_toml drive_cycle_csv engine_data_csv model_set_json model_step_json
  job_spec_cdr reach_layer_cdr task_cdr result_cdr model_cdr worker_status_cdr job_progress_cdr
  job_request_cdr)
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) SECONDS_PER_TARGET=${2:?--seconds needs a value}; shift 2 ;;
    --runs) RUNS=${2:?--runs needs a value}; shift 2 ;;
    --build) BUILD_DIR=${2:?--build needs a directory}; shift 2 ;;
    --target) TARGETS+=("${2:?--target needs a name}"); shift 2 ;;
    --merge) MERGE=1; shift ;;
    --no-build) BUILD=0; shift ;;
    -h|--help) sed -n '2,27p' "$0"; exit 0 ;;
    *) echo "tests/fuzz/run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
case "$SECONDS_PER_TARGET" in
  ''|*[!0-9]*|0) echo "tests/fuzz/run.sh: --seconds must be a positive integer, got '$SECONDS_PER_TARGET'" >&2; exit 2 ;;
esac
case "$RUNS" in
  ''|*[!0-9]*) echo "tests/fuzz/run.sh: --runs must be a non-negative integer, got '$RUNS'" >&2; exit 2 ;;
esac
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=("${ALL_TARGETS[@]}")

# Bounds of one input (bytes; as fuzz::Targets() max_len) and of the process.
max_len() {
  case "$1" in
    config_toml) echo 8192 ;;
    drive_cycle_csv) echo 4096 ;;
    engine_data_csv) echo 8192 ;;
    model_set_json) echo 16384 ;;
    model_step_json) echo 8192 ;;
    job_spec_cdr|job_request_cdr) echo 16384 ;;
    reach_layer_cdr) echo 8192 ;;
    task_cdr|result_cdr|model_cdr) echo 4096 ;;
    worker_status_cdr) echo 512 ;;
    job_progress_cdr) echo 1024 ;;
    *) echo "tests/fuzz/run.sh: unknown target $1 (known: ${ALL_TARGETS[*]})" >&2; exit 2 ;;
  esac
}
for t in "${TARGETS[@]}"; do max_len "$t" >/dev/null; done
RSS_LIMIT_MB=2048     # the whole process
MALLOC_LIMIT_MB=256   # one allocation: more from an input of a few kB is a bug
TIMEOUT_S=10          # one input

CXX_BIN=$(command -v clang++ || true)
FUZZER_LIB=$(ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a 2>/dev/null | head -1 || true)
if [ -z "$CXX_BIN" ] || [ -z "$FUZZER_LIB" ]; then
  echo "tests/fuzz/run.sh: SKIPPED: needs clang++ and libFuzzer (Debian: clang libclang-rt-dev libomp-dev)" >&2
  exit 77
fi

if [ "$BUILD" -eq 1 ]; then
  echo "== configuring and building $BUILD_DIR (clang, ASan + UBSan + libFuzzer)"
  # -O1 -g1: ASan's advice (as tests/run.sh --sanitize), and the clang build of core, io and the
  # generated idl code takes about half as long on 2 cores as with the default -O2 -g.
  cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" \
    -DCMAKE_CXX_COMPILER="$CXX_BIN" -DPOWERFLEX_FUZZ=ON -DPOWERFLEX_BUILD_TESTS=OFF \
    -DPOWERFLEX_BUILD_SERVICE=ON -DPOWERFLEX_BUILD_BENCH=OFF >/dev/null
  cmake --build "$BUILD_DIR" -j "${JOBS:-2}" --target "${TARGETS[@]/#/fuzz_}"
fi

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:symbolize=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}

found=()
summary=()
short=()
for t in "${TARGETS[@]}"; do
  exe=$BUILD_DIR/fuzz/fuzz_$t
  [ -x "$exe" ] || { echo "tests/fuzz/run.sh: $exe is not built" >&2; exit 1; }
  work=$BUILD_DIR/fuzz-work/$t
  artifacts=$BUILD_DIR/fuzz-artifacts/$t
  log=$BUILD_DIR/fuzz-logs/$t.log
  # Reproducers of an earlier run are kept one run longer, in <target>.previous/.
  if [ -d "$artifacts" ] && [ -n "$(ls -A "$artifacts")" ]; then
    rm -rf "$artifacts.previous"
    mv "$artifacts" "$artifacts.previous"
  fi
  mkdir -p "$work" "$artifacts" "$(dirname "$log")"
  seeds=("$ROOT/tests/fuzz/corpus/$t")
  [ -d "$ROOT/tests/fuzz/regressions/$t" ] && seeds+=("$ROOT/tests/fuzz/regressions/$t")
  dict=()
  [ -f "$ROOT/fuzz/dicts/$t.dict" ] && dict=("-dict=$ROOT/fuzz/dicts/$t.dict")
  runs=()
  [ "$RUNS" -gt 0 ] && runs=("-runs=$RUNS")
  echo "== $t: ${SECONDS_PER_TARGET} s${runs:+ or $RUNS runs}, -max_len=$(max_len "$t") (log: $log)"
  # The first directory receives new inputs; the source-tree seeds are only read.
  rc=0
  start_s=$(date +%s)
  "$exe" -max_total_time="$SECONDS_PER_TARGET" "${runs[@]}" -max_len="$(max_len "$t")" \
    -rss_limit_mb="$RSS_LIMIT_MB" -malloc_limit_mb="$MALLOC_LIMIT_MB" -timeout="$TIMEOUT_S" \
    -use_value_profile=1 -print_final_stats=1 "${dict[@]}" \
    -artifact_prefix="$artifacts/" "$work" "${seeds[@]}" >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  wall_s=$(( $(date +%s) - start_s ))
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corp=$(sed -n 's/.* corp: \([0-9]*\/[0-9a-zA-Z]*\).*/\1/p' <<<"$last")
  summary+=("$(printf '%-18s execs %-9s exec/s %-6s %4s s  cov %-5s ft %-6s corpus %-10s exit %s' \
    "$t" "${execs:-?}" "${rate:-?}" "$wall_s" "${cov:-?}" "${ft:-?}" "${corp:-?}" "$rc")")
  if [ "$RUNS" -gt 0 ] && [ "${execs:-0}" -lt "$RUNS" ]; then
    short+=("$t (${execs:-0} of $RUNS in ${SECONDS_PER_TARGET} s)")
  fi
  if [ "$rc" -ne 0 ] || [ -n "$(ls -A "$artifacts")" ]; then
    found+=("$t")
    echo "!! $t: the fuzzer stopped with exit $rc; reproducers in $artifacts:" >&2
    ls -l "$artifacts" >&2 || true
    grep -E 'ERROR|SUMMARY|uncaught exception|runtime error|invariant' "$log" | head -20 >&2 || true
  fi
  if [ "$MERGE" -eq 1 ]; then
    echo "== $t: merging new coverage into tests/fuzz/corpus/$t"
    "$exe" -merge=1 -max_len="$(max_len "$t")" -rss_limit_mb="$RSS_LIMIT_MB" \
      -malloc_limit_mb="$MALLOC_LIMIT_MB" -timeout="$TIMEOUT_S" \
      "$ROOT/tests/fuzz/corpus/$t" "$work" >>"$log" 2>&1
  fi
done

echo "== summary (${SECONDS_PER_TARGET} s${runs:+ or $RUNS runs} per target)"
printf '%s\n' "${summary[@]}"
if [ ${#short[@]} -gt 0 ]; then
  echo "tests/fuzz/run.sh: FAILED: stopped by --seconds before --runs: ${short[*]}" >&2
  exit 1
fi
if [ ${#found[@]} -gt 0 ]; then
  echo "tests/fuzz/run.sh: FOUND problems in: ${found[*]}" >&2
  exit 1
fi
echo "tests/fuzz/run.sh: no crash, timeout, leak, out-of-memory or sanitizer report"
