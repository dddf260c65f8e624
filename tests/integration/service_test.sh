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
#                  (the first coordinator fits itself, --fit-on coordinator)
#         ensemble an ensemble of 3 members per step: both workers fit members (fit tasks),
#                  models == in-process solve
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
source "$SRC/tests/integration/lib.sh"

# A small job: 10 s of UDDS where the engine must run, h = 200.
sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 200 --mode flexible)

if [ "$CASE" = ensemble ]; then
  sed -i -e 's/^ensemble_size = .*/ensemble_size = 3/' "$TMP/job.toml"
  grep -q '^ensemble_size = 3' "$TMP/job.toml" || fail "could not set ensemble_size in $TMP/job.toml"
  # 60 steps at h = 1000 (POWERFLEX_TEST_LONG_H in the sanitizer stages), not 10 at 200: the
  # coordinator starts on its first worker, and the second can join up to about a second later
  # (one discovery announcement period). The 10-step job (0.2 s of training) was done before
  # the second worker joined in the fresh-clone run of session 19, and a 60-step one at
  # h = 200 (1 s) in 2 of 3 runs here. This makes it unlikely, not impossible; what would
  # make it impossible is a coordinator that waits for N workers before it starts (not built).
  sed -i -e "s/^samples_per_step = .*/samples_per_step = ${POWERFLEX_TEST_LONG_H:-1000}/" "$TMP/job.toml"
  COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 250 --mode flexible)
fi

# In-process with 2 threads (targets and fits); the workers below fit with 1 thread each and
# the coordinator of `version` with 1: the models must not depend on who fits or with what.
"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet --threads 2 > /dev/null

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
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --threads 3
    wait_for_file "$TMP/job/summary.json" 240
    # Training is over: the controller joins now and must still receive every step.
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 120
    wait "${PIDS[-1]}" || fail "late controller exited with $?"
    ;;
  version)
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" \
      --fit-on coordinator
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
  ensemble)
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 240
    CTL_PID=${PIDS[-1]}
    # Both workers must fit members: both have their endpoints before the 1 s job starts (under
    # load a worker that started late once joined after the job had ended).
    for w in 1 2; do wait_for_log "$TMP/worker-$w.log" "up: " 60; done
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}"
    wait_for_file "$TMP/job/summary.json" 240
    wait "$CTL_PID" || fail "controller exited with $?"
    [ "$(json "$TMP/job/summary.json" fits_on)" = "workers" ] || fail "the fits were not on the workers"
    pf_stop_pids "${PIDS[0]}" "${PIDS[1]}"
    for w in 1 2; do
      fits=$(sed -n 's/.*stopping: [0-9]* tasks done (\([0-9]*\) fits).*/\1/p' "$TMP/worker-$w.log")
      echo "worker w$w fitted ${fits:-0} members"
      [ "${fits:-0}" -gt 0 ] || fail "worker w$w fitted no member"
    done
    ;;
  *) fail "unknown case $CASE" ;;
esac

expect_same_models "$TMP/job" "$TMP/inproc"
expect_same_drive "$TMP/ctl" "$TMP/inproc"
d_in=$(json "$TMP/inproc/summary.json" model_digest)
echo "PASS: $CASE (model_digest $d_in)"
