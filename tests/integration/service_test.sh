#!/usr/bin/env bash
# Integration tests of the DDS service with real processes (coordinator, workers, controller).
# Each run isolates itself with a domain id and topic prefix derived from its process id, is
# bounded in time, and stops every process it started.
#
#   service_test.sh BUILD_DIR SOURCE_DIR CASE
#   CASE: equal    2 workers end to end: coordinator models == in-process solve (model_digest),
#                  controller trajectory == in-process trajectory
#         late     a controller started after training still gets every model
#         version  a running controller switches to a newer model version when it is published
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
PF="$BUILD/tools/powerflex"
COORD="$BUILD/coordinator/powerflex-coordinator"
WORKER="$BUILD/worker/powerflex-worker"
CTRL="$BUILD/controller/powerflex-controller"
TMP=$(mktemp -d "/tmp/pf-it-$CASE-XXXXXX")
DOMAIN=$(( ($$ % 180) + 30 ))
PREFIX="it$$"
source "$SRC/deploy/lib/procs.sh"
PIDS=()
cleanup() {
  local rc=$?
  pf_stop_pids "${PIDS[@]}"
  if [ $rc -ne 0 ] || [ -n "${KEEP_TMP:-}" ]; then
    echo "---- logs ($TMP) ----"
    tail -n 15 "$TMP"/*.log 2>/dev/null || true
  else
    rm -rf "$TMP"
  fi
  exit $rc
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }
wait_for_file() {  # wait_for_file PATH SECONDS
  for _ in $(seq $(( $2 * 10 ))); do [ -s "$1" ] && return 0; sleep 0.1; done
  fail "timed out after $2 s waiting for $1"
}
json() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

# A small job: 10 s of UDDS where the engine must run, h = 200.
sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 200 --mode flexible)
NET=(--domain "$DOMAIN" --prefix "$PREFIX")

"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null

start() { local name=$1; shift; timeout 300 "$@" > "$TMP/$name.log" 2>&1 & PIDS+=("$!"); }

start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
case "$CASE" in
  equal)
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 240
    CTL_PID=${PIDS[-1]}
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --task-size 40
    wait_for_file "$TMP/job/summary.json" 240
    wait "$CTL_PID" || fail "controller exited with $?"
    ;;
  late)
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}"
    wait_for_file "$TMP/job/summary.json" 240
    # Training is over: the controller joins now and must still receive every step.
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 120
    wait "${PIDS[-1]}" || fail "late controller exited with $?"
    ;;
  version)
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}"
    wait_for_file "$TMP/job/summary.json" 240
    # A slow controller (1 s per step) starts on version 1 ...
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 120 --step-period 1.0
    CTL_PID=${PIDS[-1]}
    sleep 2
    # ... while a second coordinator retrains the same job and publishes version 2.
    start coordinator-v2 "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job2" "${NET[@]}" \
      --model-version 2
    wait "$CTL_PID" || fail "controller exited with $?"
    used=$(python3 -c "import json; print(' '.join(map(str, json.load(open('$TMP/ctl/summary.json'))['model_versions_used'])))")
    echo "model versions used per step: $used"
    case " $used " in *" 1 "*) ;; *) fail "the controller never ran on version 1: $used" ;; esac
    case " $used " in *" 2 "*) ;; *) fail "the controller did not switch to version 2: $used" ;; esac
    [ "$(json "$TMP/ctl/summary.json" model_version)" = "2" ] || fail "final model version is not 2"
    grep -q "switched to model version 2" "$TMP/controller.log" || fail "no switch logged"
    ;;
  *) fail "unknown case $CASE" ;;
esac

# The coordinator's models are the in-process models, bit for bit.
d_job=$(json "$TMP/job/summary.json" model_digest)
d_in=$(json "$TMP/inproc/summary.json" model_digest)
[ "$d_job" = "$d_in" ] || fail "model_digest differs: coordinator $d_job, in-process $d_in"
# The controller drove the same models to the same trajectory as powerflex solve.
[ "$(json "$TMP/ctl/summary.json" model_digest)" = "$d_in" ] || fail "controller model_digest differs"
cmp -s "$TMP/ctl/trajectory.csv" "$TMP/inproc/trajectory.csv" || fail "trajectory.csv differs from powerflex solve"
for key in fuel_g terminal_soc terminal_dx_m terminal_dv_mps feasible; do
  [ "$(json "$TMP/ctl/summary.json" $key)" = "$(json "$TMP/inproc/summary.json" $key)" ] ||
    fail "summary.json $key differs"
done
echo "PASS: $CASE (model_digest $d_in)"
