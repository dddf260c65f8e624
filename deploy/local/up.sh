#!/usr/bin/env bash
# The one-machine quick start: installs what is missing, builds, runs the main job on a
# bundled drive cycle and prints the results table.
#
#   ./deploy/local/up.sh [--config FILE] [--cycle FILE] [--from S --to S] [--out DIR]
#
# Defaults: configs/paper.toml, data/cycle_udds.csv, window 190-250 s (the 60 s of highest wheel
# energy: the engine has to run), out/local in the repository. Runs ADP (the method) and exact DP
# (the optimum) for fixed and flexible demand, about 2-3 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
CONFIG="$ROOT/configs/paper.toml"
CYCLE="$ROOT/data/cycle_udds.csv"
FROM=190
TO=250
OUT="$ROOT/out/local"
while [ $# -gt 0 ]; do
  case "$1" in
    --config) CONFIG=$2; shift 2 ;;
    --cycle) CYCLE=$2; shift 2 ;;
    --from) FROM=$2; shift 2 ;;
    --to) TO=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "up.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done

"$ROOT/deploy/install-deps.sh"
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j "$(nproc)" --target powerflex
PF="$BUILD_DIR/tools/powerflex"

mkdir -p "$OUT"
RUNS=(fixed-adp flexible-adp fixed-dp flexible-dp)
for run in "${RUNS[@]}"; do
  mode=${run%-*}
  method=${run#*-}
  echo "== $mode demand, $method, $(basename "$CYCLE") ${FROM}-${TO} s" >&2
  rc=0
  "$PF" solve --config "$CONFIG" --cycle "$CYCLE" --from "$FROM" --to "$TO" \
    --mode "$mode" --method "$method" --out "$OUT/$run" > "$OUT/$run.table" || rc=$?
  # Exit code 3 is a finished but infeasible run: it is reported in the table.
  if [ $rc -ne 0 ] && [ $rc -ne 3 ]; then exit $rc; fi
done
echo
echo "Results ($(basename "$CYCLE"), ${FROM}-${TO} s; outputs under $OUT):"
head -1 "$OUT/${RUNS[0]}.table"
for run in "${RUNS[@]}"; do tail -n +2 "$OUT/$run.table"; done
