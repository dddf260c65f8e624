#!/usr/bin/env bash
# The one-machine quick start: installs what is missing, builds, runs the main job on a
# bundled drive cycle and prints the results table.
#
#   ./deploy/local/up.sh [--config FILE] [--cycle FILE] [--from S --to S] [--out DIR]
#
# Defaults: configs/paper.toml, data/cycle_udds.csv, window 0-60 s, out/ in the repository.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
CONFIG="$ROOT/configs/paper.toml"
CYCLE="$ROOT/data/cycle_udds.csv"
FROM=0
TO=60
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
for mode in fixed flexible; do
  echo "== $mode demand, exact DP, $(basename "$CYCLE") ${FROM}-${TO} s" >&2
  "$PF" solve --config "$CONFIG" --cycle "$CYCLE" --from "$FROM" --to "$TO" \
    --mode "$mode" --method dp --out "$OUT/$mode-dp" --quiet > "$OUT/$mode-dp.table" || {
      rc=$?; [ $rc -eq 3 ] || exit $rc; }
done
echo
echo "Results ($(basename "$CYCLE"), ${FROM}-${TO} s; outputs under $OUT):"
head -1 "$OUT/fixed-dp.table"
tail -n +2 "$OUT/fixed-dp.table"
tail -n +2 "$OUT/flexible-dp.table"
