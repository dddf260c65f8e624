#!/usr/bin/env bash
# The one-machine quick start: installs what is missing, builds, and runs the main job on a
# bundled drive cycle with real processes over Fast DDS (UDP on loopback): one
# coordinator, N workers (one thread each) and a controller, for fixed and for flexible demand,
# then prints the results table (with the exact-DP optimum beside it).
#
#   ./deploy/local/up.sh [--config FILE] [--cycle FILE] [--from S --to S] [--workers N]
#                        [--out DIR] [--no-dp]
#
# Defaults: configs/paper.toml, data/cycle_udds.csv, 190-250 s (the 60 s of highest wheel energy
# of UDDS: the engine has to run), 2 workers, out/local. Each process's id is written to
# DIR/pids/ROLE-N.pid while it runs; every process started here is stopped on exit, Ctrl-C or
# failure. Job directories: DIR/jobs/<mode>; controller outputs: DIR/<mode>-adp.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
CONFIG="$ROOT/configs/paper.toml"
CYCLE="$ROOT/data/cycle_udds.csv"
FROM=190
TO=250
WORKERS=2
OUT="$ROOT/out/local"
DP=1
while [ $# -gt 0 ]; do
  case "$1" in
    --config) CONFIG=$2; shift 2 ;;
    --cycle) CYCLE=$2; shift 2 ;;
    --from) FROM=$2; shift 2 ;;
    --to) TO=$2; shift 2 ;;
    --workers) WORKERS=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --no-dp) DP=0; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "up.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$WORKERS" in ''|*[!0-9]*) echo "up.sh: --workers needs a positive integer" >&2; exit 2 ;; esac
[ "$WORKERS" -ge 1 ] || { echo "up.sh: --workers must be >= 1" >&2; exit 2; }
CONFIG=$(realpath "$CONFIG")
CYCLE=$(realpath "$CYCLE")

"$ROOT/deploy/install-deps.sh"
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j "$(nproc)" --target powerflex powerflex-coordinator \
  powerflex-worker powerflex-controller
PF="$BUILD_DIR/tools/powerflex"
COORD="$BUILD_DIR/coordinator/powerflex-coordinator"
WORKER="$BUILD_DIR/worker/powerflex-worker"
CTRL="$BUILD_DIR/controller/powerflex-controller"

mkdir -p "$OUT/pids" "$OUT/logs" "$OUT/jobs"
# A domain and topic prefix of our own, so other jobs on this machine are not disturbed.
DOMAIN=$(( ($$ % 200) + 10 ))
PREFIX="up$$"
source "$ROOT/deploy/lib/procs.sh"
PIDS=()
cleanup() {
  local rc=$?
  pf_stop_pids "${PIDS[@]}"
  rm -f "$OUT"/pids/*.pid
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

start() {  # start ROLE-N LOGNAME command...
  local name=$1; shift
  "$@" > "$OUT/logs/$name.log" 2>&1 &
  local pid=$!
  PIDS+=("$pid")
  echo "$pid" > "$OUT/pids/$name.pid"
}

echo "powerflex: domain $DOMAIN, prefix $PREFIX, $WORKERS worker(s), $(basename "$CYCLE") ${FROM}-${TO} s" >&2
TABLES=()
for mode in fixed flexible; do
  job="up-$mode"
  # One topic prefix and one set of processes per job: a second job on a prefix whose first
  # coordinator still serves was seen to stall on a task deadline now and then (see the notes).
  PIDS=()
  for i in $(seq "$WORKERS"); do
    start "worker-$i" "$WORKER" --id "w$i" --threads 1 --domain "$DOMAIN" --prefix "$PREFIX-$mode"
  done
  echo "== $mode demand: training job $job (logs in $OUT/logs)" >&2
  start "coordinator-$mode" "$COORD" --threads "$(nproc)" --config "$CONFIG" --cycle "$CYCLE" --from "$FROM" --to "$TO" \
    --mode "$mode" --job "$job" --job-dir "$OUT/jobs/$mode" --domain "$DOMAIN" --prefix "$PREFIX-$mode"
  rc=0
  "$CTRL" --job "$job" --out "$OUT/$mode-adp" --domain "$DOMAIN" --prefix "$PREFIX-$mode" \
    --timeout 3600 > "$OUT/$mode-adp.table" 2> "$OUT/logs/controller-$mode.log" || rc=$?
  # Exit code 3: finished but infeasible, reported in the table.
  if [ $rc -ne 0 ] && [ $rc -ne 3 ]; then
    echo "up.sh: the $mode controller failed (exit $rc); see $OUT/logs/" >&2
    tail -5 "$OUT/logs/coordinator-$mode.log" "$OUT/logs/controller-$mode.log" >&2 || true
    exit 1
  fi
  TABLES+=("$OUT/$mode-adp.table")
  grep -h "trained in" "$OUT/logs/coordinator-$mode.log" | sed 's/^.*job /   job /' >&2 || true
  pf_stop_pids "${PIDS[@]}"
  PIDS=()
  rm -f "$OUT"/pids/*.pid
done
if [ "$DP" -eq 1 ]; then
  for mode in fixed flexible; do
    echo "== $mode demand: exact DP (the optimum, in process)" >&2
    rc=0
    "$PF" solve --config "$CONFIG" --cycle "$CYCLE" --from "$FROM" --to "$TO" --mode "$mode" \
      --method dp --out "$OUT/$mode-dp" > "$OUT/$mode-dp.table" \
      2> "$OUT/logs/solve-$mode-dp.log" || rc=$?
    if [ $rc -ne 0 ] && [ $rc -ne 3 ]; then exit $rc; fi
    TABLES+=("$OUT/$mode-dp.table")
  done
fi
echo
echo "Results ($(basename "$CYCLE"), ${FROM}-${TO} s; ADP trained by the coordinator and $WORKERS worker(s), run by the controller; outputs under $OUT):"
head -1 "${TABLES[0]}"
for t in "${TABLES[@]}"; do tail -n +2 "$t"; done
