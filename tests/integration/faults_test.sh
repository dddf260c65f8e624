#!/usr/bin/env bash
# Fault tests with real processes (issue 5): the job must finish with the models bit-identical
# to the undisturbed in-process run (model_digest) whatever is killed, and when.
#
#   faults_test.sh BUILD_DIR SOURCE_DIR CASE [SEED]
#   CASE: worker_kill          SIGKILL one of two workers at a random step and pause the other; a
#                              third joins mid-job and must finish steps alone
#         workers_gone         SIGKILL every worker; the coordinator waits, saying so, and goes on
#                              when one comes back
#         coordinator_restart  SIGKILL the coordinator twice at random steps and restart it on the
#                              same job dir; the first time one checkpoint is corrupted and a
#                              torn temp file left behind. A controller started before the first
#                              kill drives the final models.
#         controller_restart   SIGKILL a controller mid-drive; restarted, it gets every model again
#         pause                SIGSTOP the coordinator for 8 s mid-job, then a worker for 8 s:
#                              longer than the coordinator's 3 s worker heartbeat (the paused
#                              worker is lost and found again), shorter than the 20 s DDS
#                              lease, so no participant drops another (at --log-level
#                              debug every process logs its peers: no "dropped", no "left").
#                              With the lease of 3 s of before, the workers dropped the paused
#                              coordinator; one side only, and 1 run in 7 then never finished
#                              (docs/fastdds.md, "A peer dropped on one side only").
#                              Then a worker with a lease of 4 s, paused for 5 s, must exit
#                              with 75 (suspended for longer than its peers wait).
#         limits               jobs beyond --max-samples-per-step/--max-tasks-per-step/--max-params
#                              are refused before they start, naming the bound
# SEED (default: random) picks the kill points; it is printed so a failure can be replayed.
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
SEED=${4:-$(( $(date +%s%N) % 100000 ))}
source "$SRC/tests/integration/lib.sh"
RANDOM=$SEED
echo "seed $SEED"

# 60 s of UDDS where the engine must run: 60 steps. h = 200 for most cases (a few seconds
# under the sanitizers). The two cases that kill workers mid-job run at paper.toml's h = 1000,
# about 7 s of training with one worker: since the speed-ups of session 13 an h = 200 job
# trained in 0.9 s, before the second worker had even joined, and worker_kill had nothing
# left to kill. The sanitizer stages (tests/run.sh --sanitize, --tsan), 10 to 30 times
# slower, set POWERFLEX_TEST_LONG_H lower for these two: the same code paths and kills.
H=200
case "$CASE" in worker_kill|workers_gone|pause) H=${POWERFLEX_TEST_LONG_H:-1000} ;; esac
sed -e "s/^samples_per_step = .*/samples_per_step = $H/" "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 250 --mode flexible)
N=60
CO=("$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --task-size 40 --task-deadline 20)

if [ "$CASE" = limits ]; then
  refused() {  # refused NAME EXPECTED_MESSAGE ARGS...
    local name=$1 msg=$2 rc=0; shift 2
    "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/$name" "${NET[@]}" "$@" > "$TMP/$name.log" 2>&1 || rc=$?
    [ "$rc" = 2 ] || fail "$name: exit code $rc, expected 2"
    grep -qF -- "$msg" "$TMP/$name.log" || fail "$name: message '$msg' not in: $(cat "$TMP/$name.log")"
    ! grep -q "reachable sets" "$TMP/$name.log" || fail "$name: work started before the refusal"
    [ ! -e "$TMP/$name" ] || fail "$name: the job directory was created"
  }
  refused samples "adp.samples_per_step = 200 exceeds Limits.max_samples_per_step = 199" --max-samples-per-step 199
  refused tasks "tasks per step (adp.samples_per_step / task size, rounded up) = 5 exceeds Limits.max_tasks_per_step = 4" \
    --task-size 40 --max-tasks-per-step 4
  refused params "network parameters (from adp.hidden_layers and adp.ensemble_size) = 113 exceeds Limits.max_params = 112" --max-params 112
  refused steps "steps of the cycle = 60 exceeds Limits.max_steps = 59" --max-steps 59
  echo "PASS: limits"
  exit 0
fi

"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null
kill_at() {  # kill_at ROWS PID: SIGKILL PID once ROWS steps are finished, plus up to 0.3 s
  wait_for_fits "$TMP/job/fits.csv" "$1" 120
  sleep "0.$(( RANDOM % 4 ))"
  kill9 "$2"
}

case "$CASE" in
  worker_kill)
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"; W1=$LAST_PID
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"; W2=$LAST_PID
    start coordinator "${CO[@]}"
    # Discovery can miss an announcement (FASTDDS_NOTES.md): both must be in the job before one
    # is killed, or the kill tests nothing.
    wait_for_log "$TMP/coordinator.log" "worker w1 joined" 60
    wait_for_log "$TMP/coordinator.log" "worker w2 joined" 60
    AT=$(( 2 + RANDOM % 14 ))
    kill_at "$AT" "$W1"
    # w2 is paused (SIGSTOP) until w3 has joined and finished work: otherwise w2 alone may finish
    # the job before w3 is discovered, and "a worker joining mid-job gets work" is not tested. A
    # pause longer than the lease also makes w2 lost, and then found again, when it goes on.
    pkill -STOP -P "$W2"
    echo "killed w1 and paused w2 after $AT steps"
    start worker-3 "$WORKER" --id w3 --threads 1 "${NET[@]}"; W3=$LAST_PID
    wait_for_log "$TMP/coordinator.log" "worker w1 lost" 30
    wait_for_log "$TMP/coordinator.log" "worker w3 joined" 60
    # Two more finished steps: with w1 dead and w2 paused, only w3 can have done their tasks.
    wait_for_fits "$TMP/job/fits.csv" "$(( $(fits_rows "$TMP/job/fits.csv") + 2 ))" 120
    pkill -CONT -P "$W2"
    echo "w3 joined and finished steps alone; w2 resumed"
    wait_for_file "$TMP/job/summary.json" 240
    [ "$(fits_rows "$TMP/job/fits.csv")" -eq "$N" ] || fail "fits.csv has $(fits_rows "$TMP/job/fits.csv") rows"
    grep -q "worker w3 joined" "$TMP/coordinator.log" || fail "w3 never joined"
    pf_stop_pids "$W3"
    done3=$(sed -n 's/.*stopping: \([0-9]*\) tasks done.*/\1/p' "$TMP/worker-3.log")
    [ "${done3:-0}" -gt 0 ] || fail "the worker that joined mid-job did no task"
    echo "w3 (joined after the kill) did $done3 tasks"
    ;;
  workers_gone)
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"; W1=$LAST_PID
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"; W2=$LAST_PID
    start coordinator "${CO[@]}"; CO_PID=$LAST_PID
    AT=$(( 2 + RANDOM % 20 ))
    wait_for_fits "$TMP/job/fits.csv" "$AT" 120
    kill9 "$W1" "$W2"
    echo "killed both workers after $AT steps"
    # Both lost, then the wait they cause. The job's start may log the same wait (when the
    # coordinator is up before any worker joins) or may not (CI saw both), so what counts is a
    # wait line after the second loss (a step in flight when the workers died can still finish).
    wait_for_log "$TMP/coordinator.log" "worker w1 lost" 30
    wait_for_log "$TMP/coordinator.log" "worker w2 lost" 30
    waited_after_loss() {
      awk '/worker w[12] lost/ { lost++ } lost >= 2 && /no live worker: waiting/ { found = 1 }
           END { exit !found }' "$TMP/coordinator.log"
    }
    for _ in $(seq 300); do waited_after_loss && break; sleep 0.1; done
    waited_after_loss ||
      fail "the coordinator did not say it was waiting after the workers were lost"
    rows=$(fits_rows "$TMP/job/fits.csv")
    sleep 4
    [ "$(fits_rows "$TMP/job/fits.csv")" -eq "$rows" ] || fail "steps finished without any worker"
    kill -0 "$CO_PID" 2>/dev/null || fail "the coordinator exited while waiting for workers"
    start worker-3 "$WORKER" --id w3 --threads 1 "${NET[@]}"
    wait_for_file "$TMP/job/summary.json" 240
    ;;
  coordinator_restart)
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 300; CTL=$LAST_PID
    start coordinator "${CO[@]}"; C1=$LAST_PID
    AT1=$(( 3 + RANDOM % 15 ))
    kill_at "$AT1" "$C1"
    done1=$(ls "$TMP"/job/steps/phi_*.json | wc -l)
    echo "killed the coordinator after $AT1 steps ($done1 checkpoints)"
    # Corrupt the second checkpoint (one digit of its parameters) and leave a torn temp file.
    BAD=$(( N - 2 ))
    python3 - "$TMP/job/steps/phi_$BAD.json" <<'PY'
import re, sys
p = sys.argv[1]
s = open(p).read()
i = s.index('"params":[') + 12
j = next(k for k in range(i, len(s)) if s[k] in "123456789")
s = s[:j] + ("8" if s[j] == "9" else chr(ord(s[j]) + 1)) + s[j + 1:]
open(p, "w").write(s)
PY
    echo '{"format":"powerflex-model-st' > "$TMP/job/steps/phi_3.json.tmp"
    start coordinator-2 "${CO[@]}"; C2=$LAST_PID
    wait_for_log "$TMP/coordinator-2.log" "checkpoint refused, step $BAD will be retrained" 60
    grep -q "checksum mismatch" "$TMP/coordinator-2.log" || fail "the corruption was not named"
    wait_for_log "$TMP/coordinator-2.log" "resuming job j: 1 of $N steps finished" 60
    [ -e "$TMP/job/steps/phi_$BAD.json.corrupt" ] || fail "the corrupted checkpoint was not set aside"
    [ ! -e "$TMP/job/steps/phi_3.json.tmp" ] || fail "the torn temp file was left"
    AT2=$(( AT1 + 2 + RANDOM % 15 ))
    kill_at "$AT2" "$C2"
    done2=$(ls "$TMP"/job/steps/phi_*.json | wc -l)
    echo "killed it again after $AT2 steps ($done2 checkpoints)"
    start coordinator-3 "${CO[@]}"
    wait_for_log "$TMP/coordinator-3.log" "resuming job j: $done2 of $N steps finished" 60
    wait_for_file "$TMP/job/summary.json" 240
    python3 - "$TMP/job/fits.csv" "$N" <<'PY' || fail "fits.csv does not hold each step once"
import csv, sys
steps = [int(r["step"]) for r in csv.DictReader(open(sys.argv[1]))]
assert sorted(steps) == list(range(int(sys.argv[2]))), steps
PY
    wait "$CTL" || fail "the controller started before the kills exited with $?"
    expect_same_drive "$TMP/ctl" "$TMP/inproc"
    ;;
  pause)
    DEBUG=(--log-level debug)
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}" "${DEBUG[@]}"; W1=$LAST_PID
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}" "${DEBUG[@]}"
    start coordinator "${CO[@]}" "${DEBUG[@]}"; CO_PID=$LAST_PID
    wait_for_log "$TMP/coordinator.log" "worker w1 joined" 60
    wait_for_log "$TMP/coordinator.log" "worker w2 joined" 60
    joins() { grep -c "worker $1 joined" "$TMP/coordinator.log" || true; }
    AT=$(( 2 + RANDOM % 6 ))
    wait_for_fits "$TMP/job/fits.csv" "$AT" 120
    pkill -STOP -P "$CO_PID"; sleep 8; pkill -CONT -P "$CO_PID"
    # On SIGCONT the coordinator may read the workers' queued heartbeats before it checks
    # them, and so lose neither: what counts is that steps finish again.
    echo "paused the coordinator for 8 s after $AT steps"
    wait_for_fits "$TMP/job/fits.csv" "$(( $(fits_rows "$TMP/job/fits.csv") + 1 ))" 60
    [ ! -e "$TMP/job/summary.json" ] || fail "the job ended before the worker's pause"
    pkill -STOP -P "$W1"; sleep 8; pkill -CONT -P "$W1"
    echo "paused w1 for 8 s after $(fits_rows "$TMP/job/fits.csv") steps"
    wait_for_log "$TMP/coordinator.log" "worker w1 lost" 30
    for _ in $(seq 300); do [ "$(joins w1)" -ge 2 ] && break; sleep 0.1; done
    [ "$(joins w1)" -ge 2 ] || fail "w1 did not join again after its pause"
    wait_for_file "$TMP/job/summary.json" 240
    for name in coordinator worker-1 worker-2; do
      grep -q "peer .* joined" "$TMP/$name.log" || fail "$name logged no peer (log level debug?)"
      ! grep -E "peer .* (dropped|left)" "$TMP/$name.log" ||
        fail "$name dropped a peer that was only paused (above)"
    done
    echo "no participant dropped another; the workers were lost and found again by heartbeat"
    # Suspended for longer than its peers wait (lease less one announcement period), a process
    # exits with 75, saying why, for its supervisor to start it afresh: w3 with a lease of 4 s
    # (3 s of silence), paused for 5 s.
    sed 's#<sec>20</sec>#<sec>4</sec>#' "$SRC/deploy/qos/powerflex_one_machine.xml" > "$TMP/lease4.xml"
    grep -q "<sec>4</sec>" "$TMP/lease4.xml" || fail "no lease in powerflex_one_machine.xml"
    start worker-3 "$WORKER" --id w3 --threads 1 "${NET[@]}" --qos "$TMP/lease4.xml"; W3=$LAST_PID
    wait_for_log "$TMP/worker-3.log" "up:" 60
    pkill -STOP -P "$W3"; sleep 5; pkill -CONT -P "$W3"
    rc=0; wait "$W3" || rc=$?
    [ "$rc" = 75 ] || fail "w3, suspended for 5 s with a 4 s lease, exited with $rc, expected 75"
    grep -q "was suspended for .* exiting with code 75" "$TMP/worker-3.log" ||
      fail "w3 did not say why it exited"
    echo "w3, suspended for 5 s with a lease of 4 s: exit code 75, $(grep -o 'suspended for [0-9.]* s' "$TMP/worker-3.log")"
    ;;
  controller_restart)
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
    start coordinator "${CO[@]}"
    wait_for_file "$TMP/job/summary.json" 240
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 120 --step-period 0.2
    CTL=$LAST_PID
    wait_for_log "$TMP/controller.log" "running Algorithm 2" 60
    sleep "$(( 1 + RANDOM % 3 )).$(( RANDOM % 10 ))"
    kill9 "$CTL"
    [ ! -e "$TMP/ctl/summary.json" ] || fail "the killed controller had already finished"
    start controller-2 "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 120
    wait "$LAST_PID" || fail "the restarted controller exited with $?"
    expect_same_drive "$TMP/ctl" "$TMP/inproc"
    ;;
  *) fail "unknown case $CASE" ;;
esac

expect_same_models "$TMP/job" "$TMP/inproc"
echo "PASS: $CASE (seed $SEED, model_digest $(json "$TMP/inproc/summary.json" model_digest))"
