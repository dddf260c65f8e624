#!/usr/bin/env bash
# Hostile and broken DDS messages (issues 5 and 16): while a job trains, powerflex-hostile-peer
# publishes malformed, oversized, non-finite, wrong-job, wrong-step, stale-version and
# duplicate messages on every topic, and floods them with large samples. Every process must
# drop and count them, log the sender, keep running, keep its memory, and produce the
# undisturbed result: the coordinator's models bit-identical to the in-process run, and two
# controllers (one from the start, one joining after training, which also receives the peer's
# TRANSIENT_LOCAL samples) driving the in-process trajectory.
#
# The flood (FLOOD below): 10 samples/s of 128 KiB each, in turn on the model, result, task,
# job and reach topics; in every 4th round of the five (every 2 s) the model and result samples
# are larger than their type's maximum instead (8 MB, 10.5 MB: refused unread), beside the peer's rounds every 0.1 s (which also carry a config of 1 MiB + 1,
# above Limits, and every 5 s a 48 MB reachable-set layer, above its IDL bound). The peer's
# writers keep their last 16 samples for late joiners.
# Memory: the same job runs first without the peer, and every process's peak RSS with the peer
# is reported against its own without. With HOSTILE_RSS_RATIO=R, a process above R times fails
# the test. Not by default: how much a flood makes a process hold depends on how fast it takes
# what arrives and how many datagrams it loses, so on the load of the machine (docs/fastdds.md,
# "Memory": 10 runs in a row within 1.5x at load 2.7-6.7, workers 1.17-1.41x, controllers
# 1.01-1.28x, coordinator 1.01-1.03x; before the workers' readers took their samples on arrival
# and lost their task filter, the workers reached 1.50-1.84x).
# Deterministic by construction: the coordinator starts only after every worker and the first
# controller have dropped the peer's messages of every topic they read (their first drop of a
# topic is logged), and the peer echoes each real result within milliseconds, so each echo is
# counted either as a duplicate (its step still runs) or as stale (it has ended); those two
# counts are reported.
# Discovery: every participant of a run, the peer's too, is a CLIENT of a discovery server of
# its own (Fast DDS's fast-discovery-server, the deploy/qos/powerflex_discovery_client.xml
# variant). A client never checks the lease of another client, so Fast DDS 2.9.1's lease-check
# race (PDP.cpp:1140, a participant leaving while a peer's lease timer for it fires; it aborted
# processes of this test in simple discovery, docs/fastdds.md) cannot happen in any powerflex
# process. The server itself can still meet it as a client leaves: the test fails, saying so,
# if it died before the late controller joins (the first controller has left by then), and
# reports it if it died afterwards.
#
#   hostile_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$1
SRC=$2
CASE=hostile
source "$SRC/tests/integration/lib.sh"
HOSTILE="$BUILD/tests/powerflex-hostile-peer"
RSS=(python3 "$SRC/tests/integration/peak_rss.py")
FLOOD=(--flood-rate 10 --flood-bytes 131072 --flood-above-bound-every 4)
command -v fast-discovery-server > /dev/null || fail "no fast-discovery-server (package fastdds-tools)"
HOSTILE_RSS_RATIO=${HOSTILE_RSS_RATIO:-}

sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
WINDOW=(--cycle "$SRC/data/cycle_udds.csv" --from 190 --to 220 --mode flexible)
COMMON=(--config "$TMP/job.toml" "${WINDOW[@]}")
"$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null

# start_server NAME PORT_OFFSET: a discovery server for run NAME on a port of this run's
# domain that no participant uses (participant i's ports are 7400 + 250 x domain + 0, 1,
# 10 + 2i, 11 + 2i), and QOS, the client profile for it.
start_server() {
  local name=$1 port=$(( 7400 + 250 * DOMAIN + $2 ))
  python3 "$SRC/deploy/qos/make_profiles.py" --discovery-server "127.0.0.1:$port" \
    --out "$TMP/$name-client.xml" > /dev/null
  QOS=(--qos "$TMP/$name-client.xml")
  start "$name-server" fast-discovery-server -i 0 -l 127.0.0.1 -p "$port"
  SERVER=$LAST_PID
}

# run_job NAME: coordinator, two workers, a controller from the start and one joining after
# training, clients of the discovery server started by start_server NAME; outputs in
# $TMP/NAME, peak RSS of each process in $TMP/NAME/rss.<process>.
run_job() {
  local name=$1 d="$TMP/$1" w
  mkdir -p "$d"
  start "$name-worker-1" "${RSS[@]}" "$d/rss.worker-1" "$WORKER" --id w1 --threads 1 --job j "${NET[@]}" "${QOS[@]}"; W1=$LAST_PID
  start "$name-worker-2" "${RSS[@]}" "$d/rss.worker-2" "$WORKER" --id w2 --threads 1 --job j "${NET[@]}" "${QOS[@]}"; W2=$LAST_PID
  start "$name-controller" "${RSS[@]}" "$d/rss.controller" "$CTRL" --job j "${NET[@]}" "${QOS[@]}" --out "$d/ctl" --timeout 300; CTL=$LAST_PID
  if [ -n "${H:-}" ]; then
    # Every receiver has met the peer on every topic it reads before the job starts.
    for w in 1 2; do
      for t in job reach model task; do
        wait_for_log "$TMP/$name-worker-$w.log" "dropped a $t message from" 120
      done
    done
    for t in job reach model; do wait_for_log "$TMP/$name-controller.log" "dropped a $t message from" 120; done
  fi
  # Version 3, so that the peer's stale copies (version 2) are plausible.
  start "$name-coordinator" "${RSS[@]}" "$d/rss.coordinator" "$COORD" "${COMMON[@]}" --job j \
    --job-dir "$d/job" "${NET[@]}" "${QOS[@]}" --task-size 40 --model-version 3; CO=$LAST_PID
  wait_for_file "$d/job/summary.json" 300
  wait "$CTL" || fail "$name: controller exited with $?"
  # Not a powerflex process, but the late controller cannot join without it.
  kill -0 "$SERVER" 2>/dev/null ||
    fail "$name: the discovery server died (Fast DDS's own; see its log and docs/fastdds.md)"
  start "$name-controller-late" "${RSS[@]}" "$d/rss.controller-late" "$CTRL" --job j "${NET[@]}" \
    "${QOS[@]}" --out "$d/ctl-late" --timeout 120
  wait "$LAST_PID" || fail "$name: late controller exited with $?"
  if [ -n "${H:-}" ]; then
    # The coordinator has met the peer on both topics it reads (a short job can end before
    # the peer's writers match it; it keeps reading while it serves the models).
    for t in result worker_status; do
      wait_for_log "$TMP/$name-coordinator.log" "dropped a $t message from" 120
    done
  fi
  for p in "$W1" "$W2" "$CO" ${H:-}; do kill -0 "$p" 2>/dev/null || fail "$name: a process died (pid $p)"; done
  kill -0 "$SERVER" 2>/dev/null || echo "$name: the discovery server died after the late controller joined"
  pf_stop_pids "$W1" "$W2" "$CO"
  for p in "$W1" "$W2" "$CO"; do wait "$p" 2>/dev/null || true; done
  pf_stop_pids "$SERVER"; wait "$SERVER" 2>/dev/null || true
  expect_same_models "$d/job" "$TMP/inproc"
  expect_same_drive "$d/ctl" "$TMP/inproc"
  expect_same_drive "$d/ctl-late" "$TMP/inproc"
}

H=
start_server calm 200
run_job calm
start_server hostile 201
start hostile "$HOSTILE" "${COMMON[@]}" --job j --worker w1 --worker w2 "${NET[@]}" "${QOS[@]}" --period 0.1 \
  "${FLOOD[@]}" --stats "$TMP/hostile.stats" ${HOSTILE_ARGS:-}
H=$LAST_PID
run_job hostile
kill9 "$H"  # its writes may be blocked (see hostile_peer.cc); the counts are in its stats file
# Logs of the hostile run under the names the checks below use.
for p in worker-1 worker-2 controller controller-late coordinator; do cp "$TMP/hostile-$p.log" "$TMP/$p.log"; done
cp -r "$TMP/hostile/job" "$TMP/job"; cp -r "$TMP/hostile/ctl" "$TMP/ctl"
echo "--- the peer sent:"; cat "$TMP/hostile.stats"
# (Its stale copies of the real models and its altered results depend on what its own readers
# got in time; they are sent in most runs and reported above, not required.)
for kind in "result duplicate" "task oversized (count)" "flood model" \
    "flood model above its type's maximum" "flood result above its type's maximum"; do
  grep -q "^sent [1-9][0-9]* x $kind\$" "$TMP/hostile.stats" || fail "no '$kind' message was sent"
done


# Dropped and counted by every receiver, per topic.
dropped() {  # dropped SUMMARY TOPIC -> count
  python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['dropped_by_topic'].get(sys.argv[2], 0))" "$1" "$2"
}
for t in result worker_status; do  # required above (its log); counted here until the job's end
  echo "coordinator dropped $(dropped "$TMP/job/summary.json" $t) $t messages during the job"
done
# The late controller may finish before the peer's samples reach it: it is checked for its
# result only.
# Each echo of a real result is a duplicate (its step still ran) or stale (it had ended).
read -r dups stale < <(python3 -c "import json,sys; s=json.load(open(sys.argv[1]))['scheduler']; print(s['duplicates'], s['stale'])" "$TMP/job/summary.json")
echo "coordinator dropped $dups duplicate and $stale stale results (scheduler)"
# Reported, not required: the echoes need the peer's own result reader to keep up with its
# flood, which a loaded machine does not guarantee (the scheduler's unit tests cover both paths).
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
# Memory: each process's peak RSS with the peer within HOSTILE_RSS_RATIO of its own without.
over=()
for p in coordinator worker-1 worker-2 controller controller-late; do
  calm=$(cat "$TMP/calm/rss.$p"); hostile=$(cat "$TMP/hostile/rss.$p")
  echo "peak RSS $p: $((calm / 1024)) MB undisturbed, $((hostile / 1024)) MB with the peer"
  [ -z "$HOSTILE_RSS_RATIO" ] ||
    python3 -c "import sys; sys.exit(0 if int(sys.argv[2]) <= float(sys.argv[3]) * int(sys.argv[1]) else 1)" \
      "$calm" "$hostile" "$HOSTILE_RSS_RATIO" || over+=("$p ($hostile kB > $HOSTILE_RSS_RATIO x $calm kB)")
done
[ ${#over[@]} -eq 0 ] || fail "peak RSS with the peer above $HOSTILE_RSS_RATIO x without: ${over[*]}"
echo "PASS: hostile (model_digest $(json "$TMP/inproc/summary.json" model_digest))"
