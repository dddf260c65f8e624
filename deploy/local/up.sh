#!/usr/bin/env bash
# The one-machine quick start: installs what is missing, builds, and runs the main job on a
# bundled drive cycle with real processes over Fast DDS (UDP on loopback): one
# coordinator, N workers (one thread each) and a controller, for fixed and for flexible demand,
# then prints the results table (with the exact-DP optimum beside it).
#
#   ./deploy/local/up.sh [--config FILE] [--cycle FILE] [--from S --to S] [--workers N]
#                        [--out DIR] [--no-dp]
#   ./deploy/local/up.sh --online [--cycle FILE] [--horizon H] [--renew T] [--time-scale X]
#                        [--plan-noise F] [--horizon-end value|drive-penalty] [--config FILE]
#                        [--workers N] [--out DIR] [--no-offline]
#
# --online: the receding-horizon demo. A training service (powerflex-coordinator --service)
# and N workers; powerflex-controller --online drives the whole cycle (default UDDS, 1369 s)
# on a clock X times real time (default 1: real time, 23 min for UDDS), submitting the next H s
# (default 60) of its plan every T s (default 20). Then the offline whole-cycle runs it is
# judged against, in process with the same config (default configs/online.toml): fixed and
# flexible ADP, and fixed-demand DP at two SoC grids (its convergence). Writes
# DIR/online/summary.json (the controller's, with offline_* keys added) and prints a table.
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
ONLINE=0
HORIZON=60
RENEW=20
TIME_SCALE=1
PLAN_NOISE=0
HORIZON_END=value
OFFLINE=1
CONFIG_SET=0
FROM_SET=0
while [ $# -gt 0 ]; do
  case "$1" in
    --config) CONFIG=$2; CONFIG_SET=1; shift 2 ;;
    --cycle) CYCLE=$2; shift 2 ;;
    --from) FROM=$2; FROM_SET=1; shift 2 ;;
    --to) TO=$2; FROM_SET=1; shift 2 ;;
    --workers) WORKERS=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --no-dp) DP=0; shift ;;
    --online) ONLINE=1; shift ;;
    --horizon) HORIZON=$2; shift 2 ;;
    --renew) RENEW=$2; shift 2 ;;
    --time-scale) TIME_SCALE=$2; shift 2 ;;
    --plan-noise) PLAN_NOISE=$2; shift 2 ;;
    --horizon-end) HORIZON_END=$2; shift 2 ;;
    --no-offline) OFFLINE=0; shift ;;
    -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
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

if [ "$ONLINE" -eq 1 ]; then
  [ "$CONFIG_SET" -eq 1 ] || CONFIG="$ROOT/configs/online.toml"
  WINDOW=()
  [ "$FROM_SET" -eq 1 ] && WINDOW=(--from "$FROM" --to "$TO")
  ON="$OUT/online"
  mkdir -p "$ON"
  rm -rf "$ON/state"
  echo "powerflex online: domain $DOMAIN, prefix $PREFIX, $WORKERS worker(s), $(basename "$CYCLE"), horizon $HORIZON s renewed every $RENEW s, clock x$TIME_SCALE" >&2
  start service "$COORD" --service --state-dir "$ON/state" --domain "$DOMAIN" --prefix "$PREFIX"
  for i in $(seq "$WORKERS"); do
    start "worker-$i" "$WORKER" --id "w$i" --threads 1 --domain "$DOMAIN" --prefix "$PREFIX"
  done
  rc=0
  "$CTRL" --online --config "$CONFIG" --cycle "$CYCLE" "${WINDOW[@]}" --horizon "$HORIZON" \
    --renew "$RENEW" --time-scale "$TIME_SCALE" --plan-noise "$PLAN_NOISE" --horizon-end "$HORIZON_END" --job-prefix "up$$" \
    --out "$ON" --domain "$DOMAIN" --prefix "$PREFIX" > "$ON/online.table" \
    2> "$OUT/logs/controller-online.log" || rc=$?
  if [ $rc -ne 0 ] && [ $rc -ne 3 ]; then
    echo "up.sh: the online controller failed (exit $rc); see $OUT/logs/" >&2
    tail -5 "$OUT/logs/service.log" "$OUT/logs/controller-online.log" >&2 || true
    exit 1
  fi
  pf_stop_pids "${PIDS[@]}"
  PIDS=()
  rm -f "$OUT"/pids/*.pid
  TABLES=("$ON/online.table")
  REFS=()
  if [ "$OFFLINE" -eq 1 ]; then
    # The yardsticks, whole cycle, in process: the same config with the drive's kappa (a fit
    # depends on the DP's SoC grid, which the DP's grid study changes).
    python3 "$ROOT/deploy/local/online_summary.py" --config-with-kappa "$CONFIG" "$ON/summary.json" \
      > "$ON/offline.toml"
    for run in fixed-adp flexible-adp; do
      echo "== offline ${run%-adp} ADP over the whole cycle (in process)" >&2
      "$PF" solve --config "$ON/offline.toml" --cycle "$CYCLE" "${WINDOW[@]}" --mode "${run%-adp}" --method adp \
        --threads "$(nproc)" --out "$ON/offline-$run" > "$ON/offline-$run.table" \
        2> "$OUT/logs/solve-offline-$run.log" || [ $? -eq 3 ]
      TABLES+=("$ON/offline-$run.table")
      REFS+=("$ON/offline-$run")
    done
    SOC_STEP=$(sed -n 's/^fixed_soc_step *= *\([0-9.eE-]*\).*/\1/p' "$CONFIG")
    SOC_STEP=${SOC_STEP:-0.0001}
    HALF=$(python3 -c "print($SOC_STEP / 2)")
    for step in "$SOC_STEP" "$HALF"; do
      echo "== offline fixed-demand DP, SoC grid $step (in process)" >&2
      sed -e "s/^fixed_soc_step *=.*/fixed_soc_step = $step/" "$ON/offline.toml" > "$ON/dp-$step.toml"
      grep -q "^fixed_soc_step" "$ON/dp-$step.toml" || sed -i "s/^\[dp\]/[dp]\nfixed_soc_step = $step/" "$ON/dp-$step.toml"
      "$PF" solve --config "$ON/dp-$step.toml" --cycle "$CYCLE" "${WINDOW[@]}" --mode fixed --method dp \
        --threads "$(nproc)" --out "$ON/offline-fixed-dp-$step" > "$ON/offline-fixed-dp-$step.table" \
        2> "$OUT/logs/solve-offline-dp-$step.log" || [ $? -eq 3 ]
      TABLES+=("$ON/offline-fixed-dp-$step.table")
      REFS+=("$ON/offline-fixed-dp-$step")
    done
    python3 "$ROOT/deploy/local/online_summary.py" "$ON/summary.json" "${REFS[@]}"
  fi
  echo
  echo "Results ($(basename "$CYCLE"); online: horizon $HORIZON s every $RENEW s, clock x$TIME_SCALE; outputs under $ON):"
  head -1 "${TABLES[0]}"
  for t in "${TABLES[@]}"; do tail -n +2 "$t"; done
  python3 - "$ON/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
def g(k, f="{:.3f}"):
    v = s.get(k)
    return "n/a" if v is None else f.format(v)
print(f"online: {s['fallback_steps']} of {s['steps']} steps on the fallback ({100 * s['fallback_share']:.1f} %, "
      f"{s['fallback_steps_after_first_set']} after the first set); time to a set p50 {g('time_to_model_p50_s', '{:.1f}')} s, "
      f"p99 {g('time_to_model_p99_s', '{:.1f}')} s; real-time margin {g('realtime_margin', '{:.2f}')}")
if "online_vs_offline_flexible_adp_pct" in s:
    print(f"online Fuel_comp {s['fuel_comp_g']:.2f} g: {s['online_vs_offline_flexible_adp_pct']:+.2f} % against offline flexible ADP")
PY
  exit 0
fi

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
