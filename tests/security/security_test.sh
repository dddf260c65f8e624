#!/usr/bin/env bash
# DDS Security of the service (deploy/security/make-pki.sh) with real processes. Each run makes
# its own PKI for an isolated domain id and topic prefix derived from its process id, is bounded
# in time, stops every process it started and prints the logs on failure.
#
#   security_test.sh BUILD_DIR SOURCE_DIR CASE
#   CASE: job              coordinator + 2 workers + controller, all with their secured
#                          profiles: the job completes and model_digest equals the in-process
#                          `powerflex solve --method adp`; the controller drives the same trajectory.
#         unauthenticated  a worker (and a model reader probe) with the plain
#                          deploy/qos/powerflex_profiles.xml beside a secured job: it never gets a
#                          job or a task, the coordinator never lists it, the probe gets no model;
#                          the secured worker beside it does all three (so the checks can fail).
#         permissions      powerflex-security-probe under each identity: the coordinator may
#                          publish models and a secured controller receives them; a worker may
#                          publish results but creating a model writer is refused; the controller
#                          identity cannot create a writer on any of the seven topics.
#         capture          no plaintext on the wire. How it checks: the profiles are rebuilt without
#                          shared memory (make_profiles.py --no-shm, UDP on 127.0.0.1 only), so
#                          every byte goes through the loopback interface; tcpdump records the
#                          domain's UDP ports (7400+250*d .. +249) during a whole secured job, then
#                          during the same job unsecured. The raw capture files are searched for
#                          the seven topic names, the job id and the IEEE-754 little-endian bytes
#                          of 8 weights of the job's model_set.json. The secured capture must hold
#                          none of them; the unsecured one must hold every one (proof that the
#                          search finds them when they are sent). tcpdump must report no drops.
# Exit 77 (skip, with the reason) when openssl, tcpdump or the right to capture is missing.
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
PF="$BUILD/tools/powerflex"
COORD="$BUILD/coordinator/powerflex-coordinator"
WORKER="$BUILD/worker/powerflex-worker"
CTRL="$BUILD/controller/powerflex-controller"
PROBE="$BUILD/tests/security/powerflex-security-probe"
PLAIN_QOS="$SRC/deploy/qos/powerflex_profiles.xml"
MAKE_PKI="$SRC/deploy/security/make-pki.sh"
MAKE_PROFILES="$SRC/deploy/security/make_profiles.py"
DOMAIN=$(( ($$ % 180) + 30 ))
PREFIX="sec$$"
JOB="secjob$$"
source "$SRC/deploy/lib/procs.sh"

skip() { echo "SKIP: $*"; exit 77; }
command -v openssl > /dev/null || skip "openssl is not installed (apt-get install openssl)"
command -v python3 > /dev/null || skip "python3 is not installed"
for exe in "$PF" "$COORD" "$WORKER" "$CTRL" "$PROBE"; do
  [ -x "$exe" ] || { echo "FAIL: $exe is not built"; exit 1; }
done

TMP=$(mktemp -d "/tmp/pf-sec-$CASE-XXXXXX")
PIDS=()
cleanup() {
  local rc=$?
  pf_stop_pids "${PIDS[@]}"
  if [ $rc -ne 0 ] && [ $rc -ne 77 ] || [ -n "${KEEP_TMP:-}" ]; then
    echo "---- logs ($TMP) ----"
    for f in "$TMP"/*.log; do [ -e "$f" ] && { echo "== $f"; tail -n 20 "$f"; }; done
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
start() { local name=$1; shift; timeout 200 "$@" > "$TMP/$name.log" 2>&1 & PIDS+=("$!"); }
# forget PID...: drop them from PIDS (they have ended; cleanup must not signal a reused pid).
forget() {
  local keep=() p q
  for p in "${PIDS[@]}"; do
    for q in "$@"; do [ "$p" = "$q" ] && continue 2; done
    keep+=("$p")
  done
  PIDS=("${keep[@]}")
}
stop() { pf_stop_pids "$@"; forget "$@"; }  # stop PID...: SIGINT, wait, forget

# A small job: 10 s of UDDS where the engine must run, h = 200.
sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 200 --mode flexible)
NET=(--domain "$DOMAIN" --prefix "$PREFIX")

make_pki() {  # make_pki DIR [make-pki options]
  local dir=$1; shift
  "$MAKE_PKI" "$dir" --prefix "$PREFIX" --domain "$DOMAIN" "$@" > "$TMP/make-pki.log" 2>&1 ||
    fail "make-pki.sh failed: $(cat "$TMP/make-pki.log")"
}

# run_job TAG COORD_QOS WORKER_QOS CTRL_QOS: the whole job (2 workers, controller) into
# $TMP/TAG-job and $TMP/TAG-ctl; every process of it is stopped on return.
run_job() {
  local tag=$1 cq=$2 wq=$3 kq=$4 ctl coord
  start "$tag-worker-1" "$WORKER" --id w1 --threads 1 "${NET[@]}" --qos "$wq"
  start "$tag-worker-2" "$WORKER" --id w2 --threads 1 "${NET[@]}" --qos "$wq"
  start "$tag-controller" "$CTRL" --job "$JOB" "${NET[@]}" --qos "$kq" --out "$TMP/$tag-ctl" \
    --timeout 150
  ctl=${PIDS[-1]}
  start "$tag-coordinator" "$COORD" "${COMMON[@]}" --job "$JOB" --job-dir "$TMP/$tag-job" \
    "${NET[@]}" --qos "$cq" --task-size 40
  coord=${PIDS[-1]}
  wait_for_file "$TMP/$tag-job/summary.json" 150
  wait "$ctl" || fail "$tag: controller exited with $?"
  stop "${PIDS[@]}"
}

check_same_as_inproc() {  # check_same_as_inproc JOB_DIR CTL_DIR
  local d_in
  d_in=$(json "$TMP/inproc/summary.json" model_digest)
  [ "$(json "$1/summary.json" model_digest)" = "$d_in" ] ||
    fail "model_digest differs: coordinator $(json "$1/summary.json" model_digest), in-process $d_in"
  [ "$(json "$2/summary.json" model_digest)" = "$d_in" ] || fail "controller model_digest differs"
  cmp -s "$2/trajectory.csv" "$TMP/inproc/trajectory.csv" ||
    fail "controller trajectory.csv differs from powerflex solve"
  echo "model_digest $d_in"
}

case "$CASE" in
  job)
    make_pki "$TMP/pki"
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null
    run_job secure "$TMP/pki/coordinator.xml" "$TMP/pki/worker.xml" "$TMP/pki/controller.xml"
    check_same_as_inproc "$TMP/secure-job" "$TMP/secure-ctl"
    ;;

  unauthenticated)
    make_pki "$TMP/pki"
    # The intruders come first, so they are there for the whole job.
    start intruder "$WORKER" --id intruder --threads 1 "${NET[@]}" --qos "$PLAIN_QOS"
    intruder=${PIDS[-1]}
    start probe-model "$PROBE" --qos "$PLAIN_QOS" "${NET[@]}" --topic model read --wait 150 \
      --count 1
    probe=${PIDS[-1]}
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}" --qos "$TMP/pki/worker.xml"
    w1=${PIDS[-1]}
    start coordinator "$COORD" "${COMMON[@]}" --job "$JOB" --job-dir "$TMP/job" "${NET[@]}" \
      --qos "$TMP/pki/coordinator.xml" --task-size 40
    wait_for_file "$TMP/job/summary.json" 150
    kill -0 "$intruder" 2> /dev/null || fail "the unauthenticated worker died during the job"
    stop "${PIDS[@]}"
    # The secured worker was listed, got the job and did tasks: the checks below look at the
    # right log lines.
    grep -q "worker w1 joined" "$TMP/coordinator.log" || fail "coordinator never listed w1"
    grep -q "job $JOB " "$TMP/worker-1.log" || fail "the secured worker never got job $JOB"
    grep -Eq "stopping: [1-9][0-9]* tasks done" "$TMP/worker-1.log" ||
      fail "the secured worker did no task"
    # The unauthenticated one: never listed, never a job, no task.
    ! grep -q "intruder" "$TMP/coordinator.log" || fail "the coordinator listed the intruder"
    ! grep -q "job $JOB " "$TMP/intruder.log" || fail "the unauthenticated worker got job $JOB"
    grep -q "stopping: 0 tasks done" "$TMP/intruder.log" ||
      fail "the unauthenticated worker did tasks (or did not stop cleanly)"
    grep -q "^samples: 0$" "$TMP/probe-model.log" && grep -q "^matched: 0$" "$TMP/probe-model.log" ||
      fail "the unauthenticated model reader matched or received models"
    echo "intruder: never listed, no job, 0 tasks; unauthenticated model reader: 0 matched, 0 samples"
    ;;

  permissions)
    make_pki "$TMP/pki"
    P=(--domain "$DOMAIN" --prefix "$PREFIX")
    expect() {  # expect CODE LINE LOG: the probe's exit code and one line of its output
      [ "$1" = "$4" ] || fail "$3: probe exited with $4, expected $1: $(tr '\n' ' ' < "$TMP/$3.log")"
      grep -q "^$2" "$TMP/$3.log" || fail "$3: no line '$2': $(tr '\n' ' ' < "$TMP/$3.log")"
    }
    probe() {  # probe LOG ARGS...: runs the probe in the foreground, returns its exit code
      local log=$1; shift
      local rc=0
      timeout 60 "$PROBE" "${P[@]}" "$@" > "$TMP/$log.log" 2>&1 || rc=$?
      echo $rc
    }
    # Positive control: the coordinator identity publishes a model, a secured controller reads it.
    start ctl-reads-model "$PROBE" "${P[@]}" --qos "$TMP/pki/controller.xml" --topic model read \
      --wait 40 --count 1
    reader=${PIDS[-1]}
    rc=$(probe coord-writes-model --qos "$TMP/pki/coordinator.xml" --topic model write --wait 30)
    expect 0 "matched: 1" coord-writes-model "$rc"
    rc=0; wait "$reader" || rc=$?
    forget "$reader"
    expect 0 "samples: 1" ctl-reads-model "$rc"
    echo "coordinator identity: model writer created, matched by the secured controller, delivered"
    # A worker identity publishes results (matched by a coordinator-identity reader) ...
    start coord-reads-result "$PROBE" "${P[@]}" --qos "$TMP/pki/coordinator.xml" --topic result \
      read --wait 40 --count 1
    reader=${PIDS[-1]}
    rc=$(probe worker-writes-result --qos "$TMP/pki/worker.xml" --topic result write --wait 30)
    expect 0 "matched: 1" worker-writes-result "$rc"
    rc=0; wait "$reader" || rc=$?
    forget "$reader"
    expect 0 "samples: 1" coord-reads-result "$rc"
    echo "worker identity: result writer created, matched, delivered"
    # ... but may not publish models: access control refuses to create the writer.
    rc=$(probe worker-writes-model --qos "$TMP/pki/worker.xml" --topic model write --wait 5)
    expect 4 "writer: refused" worker-writes-model "$rc"
    echo "worker identity: model writer refused"
    # The controller identity publishes nothing.
    for topic in job reach task result model worker_status job_progress; do
      rc=$(probe "ctl-writes-$topic" --qos "$TMP/pki/controller.xml" --topic "$topic" write --wait 5)
      expect 4 "writer: refused" "ctl-writes-$topic" "$rc"
    done
    echo "controller identity: writers on all 7 topics refused"
    ;;

  capture)
    command -v tcpdump > /dev/null || skip "tcpdump is not installed (deploy/install-deps.sh installs it)"
    # The same job twice over UDP only: secured, then plain.
    python3 "$MAKE_PROFILES" --base "$PLAIN_QOS" --out "$TMP/udp_plain.xml" --no-shm ||
      fail "make_profiles.py --no-shm failed"
    make_pki "$TMP/pki" --qos "$TMP/udp_plain.xml"
    port0=$(( 7400 + 250 * DOMAIN ))
    capture() {  # capture TAG COORD_QOS WORKER_QOS CTRL_QOS
      local tag=$1 pid; shift
      tcpdump -i lo -U -n -B 16384 -w "$TMP/$tag.pcap" "udp and portrange $port0-$(( port0 + 249 ))" \
        > "$TMP/$tag-tcpdump.log" 2>&1 &
      pid=$!
      PIDS+=("$pid")
      for _ in $(seq 50); do grep -q "listening on" "$TMP/$tag-tcpdump.log" && break; sleep 0.1; done
      if ! grep -q "listening on" "$TMP/$tag-tcpdump.log"; then
        skip "tcpdump cannot capture on lo (root / CAP_NET_RAW needed): $(head -n 3 "$TMP/$tag-tcpdump.log")"
      fi
      run_job "$tag" "$@"
      sleep 0.5
      stop "$pid"
      grep -q " 0 packets dropped by kernel" "$TMP/$tag-tcpdump.log" ||
        fail "$tag: tcpdump dropped packets: $(tr '\n' ' ' < "$TMP/$tag-tcpdump.log")"
      grep "packets captured" "$TMP/$tag-tcpdump.log" | sed "s/^/$tag: /"
    }
    capture secure "$TMP/pki/coordinator.xml" "$TMP/pki/worker.xml" "$TMP/pki/controller.xml"
    capture plain "$TMP/udp_plain.xml" "$TMP/udp_plain.xml" "$TMP/udp_plain.xml"
    [ "$(json "$TMP/secure-job/summary.json" model_digest)" = "$(json "$TMP/plain-job/summary.json" model_digest)" ] ||
      fail "the secured and the plain run trained different models"
    # Known plaintext: topic names, job id, 8 weights (2 of each of 4 steps) as CDR sends them.
    python3 - "$TMP/secure-job/model_set.json" "$TMP/secure.pcap" "$TMP/plain.pcap" \
      "$PREFIX" "$JOB" <<'PY' || fail "plaintext check failed (see above)"
import json, struct, sys
model_set, secure, plain, prefix, job = sys.argv[1:]
markers = {prefix + "/" + t: (prefix + "/" + t).encode() for t in
           ("job", "reach", "task", "result", "model", "worker_status", "job_progress")}
markers["job id " + job] = job.encode()
models = json.load(open(model_set))["models"]
assert len(models) >= 4, "model_set.json has fewer than 4 steps"
for m in (models[0], models[len(models) // 3], models[2 * len(models) // 3], models[-1]):
    for i in (0, len(m["params"]) // 2):
        v = float(m["params"][i])
        markers["step %d param %d (%r)" % (m["step"], i, v)] = struct.pack("<d", v)
data = {name: open(path, "rb").read() for name, path in (("secure", secure), ("plain", plain))}
ok = True
for label, needle in markers.items():
    found = {name: needle in blob for name, blob in data.items()}
    print("%-40s secured: %-7s plain: %s" % (label, "FOUND" if found["secure"] else "absent",
                                                "found" if found["plain"] else "ABSENT"))
    if found["secure"] or not found["plain"]:
        ok = False
sys.exit(0 if ok else 1)
PY
    ;;

  *) fail "unknown case $CASE" ;;
esac
echo "PASS: $CASE"
