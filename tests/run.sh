#!/usr/bin/env bash
# Builds powerflex and runs the whole default test suite (well under 15 minutes on 2 cores).
# Installs missing Debian packages first (as root). Idempotent.
#
#   ./tests/run.sh              default suite
#   ./tests/run.sh --long       also the long tests (label "long": the hostile-peer flood) and
#                               the bounded fuzzing run (label "fuzz", ~4 min)
#   BUILD_DIR=... ./tests/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
LONG=0
for arg in "$@"; do
  case "$arg" in
    --long) LONG=1 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "tests/run.sh: unknown option $arg" >&2; exit 2 ;;
  esac
done

"$ROOT/deploy/install-deps.sh"

BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}
cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPOWERFLEX_WERROR=ON >/dev/null
cmake --build "$BUILD_DIR" -j "$JOBS"

CTEST_ARGS=(--test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" --timeout 600)
if [ "$LONG" -eq 0 ]; then
  # long: soak/scale and the flaky-by-Fast-DDS hostile flood; fuzz: the bounded libFuzzer run
  # (its corpus replay is in the default run, label io).
  CTEST_ARGS+=(-LE "long|fuzz")
fi
ctest "${CTEST_ARGS[@]}"
