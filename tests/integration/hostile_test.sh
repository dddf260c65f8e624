#!/usr/bin/env bash
# Hostile and broken DDS messages (issue 5): while a job trains, powerflex-hostile-peer
# publishes malformed, oversized, non-finite, wrong-job, wrong-step, stale-version and
# duplicate messages on every topic. Every process must drop and count them, log the sender,
# keep running, and produce the undisturbed result: the coordinator's models bit-identical to
# the in-process run, and two controllers (one from the start, one joining after training,
# which also receives the peer's TRANSIENT_LOCAL samples) driving the in-process trajectory.
#
#   hostile_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$1
SRC=$2
CASE=hostile
source "$SRC/tests/integration/lib.sh"
HOSTILE="$BUILD/tests/powerflex-hostile-peer"

sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
WINDOW=(--cycle "$SRC/data/cycle_udds.csv" --from 190 --to 220 --mode flexible)
COMMON=(--config "$TMP/job.toml" "${WINDOW[@]}")
"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null

start hostile "$HOSTILE" "${COMMON[@]}" --job j --worker w1 --worker w2 "${NET[@]}" --period 0.1 --stats "$TMP/hostile.stats" ${HOSTILE_ARGS:-}
H=$LAST_PID
sleep 4  # reachable sets, then its first rounds: some bad samples are there before the job
start worker-1 "$WORKER" --id w1 --threads 1 --job j "${NET[@]}"; W1=$LAST_PID
start worker-2 "$WORKER" --id w2 --threads 1 --job j "${NET[@]}"; W2=$LAST_PID
start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 300; CTL=$LAST_PID
# Version 3, so that the peer's stale copies (version 2) are plausible.
start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --task-size 40 \
  --model-version 3; CO=$LAST_PID
wait_for_file "$TMP/job/summary.json" 300
wait "$CTL" || fail "controller exited with $?"
start controller-late "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl-late" --timeout 120
wait "$LAST_PID" || fail "late controller exited with $?"
for p in "$W1" "$W2" "$CO" "$H"; do kill -0 "$p" 2>/dev/null || fail "a process died (pid $p)"; done
kill9 "$H"  # its writes may be blocked (see hostile_peer.cc); the counts are in its stats file
pf_stop_pids "$W1" "$W2" "$CO"
echo "--- the peer sent:"; cat "$TMP/hostile.stats"
for kind in "model stale version" "result duplicate, altered" "result duplicate" "task oversized (count)"; do
  grep -q "^sent [1-9][0-9]* x $kind\$" "$TMP/hostile.stats" || fail "no '$kind' message was sent"
done

expect_same_models "$TMP/job" "$TMP/inproc"
expect_same_drive "$TMP/ctl" "$TMP/inproc"
expect_same_drive "$TMP/ctl-late" "$TMP/inproc"

# Dropped and counted by every receiver, per topic.
dropped() {  # dropped SUMMARY TOPIC -> count
  python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['dropped_by_topic'].get(sys.argv[2], 0))" "$1" "$2"
}
for t in result worker_status; do
  n=$(dropped "$TMP/job/summary.json" $t)
  echo "coordinator dropped $n $t messages"
  [ "$n" -gt 0 ] || fail "the coordinator dropped no $t message"
done
# The late controller may finish before the peer's samples reach it: it is checked for its
# result only.
dups=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['scheduler']['duplicates'])" "$TMP/job/summary.json")
echo "coordinator dropped $dups duplicate results (scheduler)"
[ "$dups" -gt 0 ] || fail "no duplicate result was dropped"
for c in ctl; do
  for t in job reach model; do
    n=$(dropped "$TMP/$c/summary.json" $t)
    echo "$c dropped $n $t messages"
    [ "$n" -gt 0 ] || fail "$c dropped no $t message"
  done
done
for w in worker-1 worker-2; do
  line=$(grep "stopping:" "$TMP/$w.log") || fail "$w did not stop cleanly"
  echo "$w: ${line#*stopping: }"
  for t in job reach model task; do
    echo "$line" | grep -Eq "[ (]$t [1-9]" || fail "$w dropped no $t message: $line"
  done
done
# The sender is logged (a GUID), and the reasons name the field.
grep -Eq "dropped a model message from [0-9a-f.]+\|[0-9a-f.]+" "$TMP/worker-1.log" || fail "no sender logged"
grep -q "JobSpec.epoch" "$TMP/worker-1.log" || fail "no field named in the job drops"
echo "PASS: hostile (model_digest $(json "$TMP/inproc/summary.json" model_digest))"
