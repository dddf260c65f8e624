#!/usr/bin/env bash
# DDS Security of the service (deploy/security/make-pki.sh) with real processes. Each run makes
# its own PKI for an isolated domain id and topic prefix derived from its process id, is bounded
# in time, stops every process it started and prints the logs on failure.
#
#   security_test.sh BUILD_DIR SOURCE_DIR CASE
#   CASE: pki              make-pki.sh alone: certificates and signatures verify with openssl, the
#                          subject names match, each role's permissions are exactly the table of
#                          deploy/security/README.md, each profile file is the base file plus
#                          only the propertiesPolicy (naming that role's files), --no-shm drops
#                          only the SHM transports, bad options are refused naming the option.
#         job              coordinator + 2 workers + controller, all with their secured
#                          profiles: the job completes and model_digest equals the in-process
#                          `powerflex solve --method adp`; the controller drives the same trajectory.
#         served           the training service, a worker and `powerflex submit --wait`, secured:
#                          once the job ended (its writers in the served partition), a secured
#                          controller that joins drives with its models (bit-identical, the
#                          trajectory of `powerflex solve`) and a secured worker that joins
#                          takes nothing of it.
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
#                          during the same job unsecured (tcpdump must report no drops). The raw
#                          capture files are searched for the seven topic names, the job id and
#                          the IEEE-754 little-endian bytes of 8 weights of the job's
#                          model_set.json. The weights must be absent from the secured capture.
#                          The topic names may occur there only inside "<topic>...</topic>" (the
#                          permissions documents, which the PKI-DH handshake sends in clear) and
#                          the job id nowhere (the participant names, which SPDP never
#                          encrypts, carry the role only).
#                          The unsecured capture must hold every marker outside those contexts
#                          (proof that the search finds them when they are sent), and the secured
#                          one at least 100 protected (SRTPS) RTPS messages with at least half the
#                          bytes of the unsecured job (proof that it recorded the job).
#         deployment       the secured container deployment (deploy/docker/compose.yaml, the
#                          same wiring as deploy/k8s) run on this host from its own files: the
#                          pki service's step (deploy/security/install-pki.sh with compose's
#                          options), then each role started through the image's entrypoint
#                          (deploy/docker/entrypoint.sh, POWERFLEX_ROLE, POWERFLEX_PEERS as
#                          compose sets them, POWERFLEX_PKI_DIR = that role's directory only),
#                          with compose's command lines (a 10 s window). Beside them for the whole
#                          job, two unauthenticated participants in powerflex-security-probe's
#                          intrude mode: one with the deployment's own profile made with
#                          POWERFLEX_SECURITY=off (same peers, no security), one with the plain
#                          deploy/qos/powerflex_profiles.xml. Each has a writer and a reader on all
#                          8 topics, publishes on all of them every 100 ms and records every
#                          endpoint discovery. Checked: each role's rendered profile names only its
#                          own role's files; the intruders wrote samples, discovered no endpoint,
#                          matched no reader and no writer, received nothing; the coordinator's
#                          and the controller's dropped_messages are 0, the workers dropped 0
#                          messages, no log of the deployment mentions the intruders' ids
#                          ("probe"); the models are bit-identical to `powerflex solve` and the
#                          controller's trajectory byte-identical. Positive control: a secured
#                          client-identity probe (the online controller's role) started the same
#                          way discovers the coordinator's model writer and receives models.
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
# Domains 210-232: apart from tests/integration/service_test.sh (30-209), whose plain runs of the
# same small job would put identical model bytes on the wire of a shared domain.
DOMAIN=$(( ($$ % 23) + 210 ))
PREFIX="sec$$"
JOB="secjob$$"
source "$SRC/deploy/lib/procs.sh"

skip() { echo "SKIP: $*"; exit 77; }
command -v openssl > /dev/null || skip "openssl is not installed (apt-get install openssl)"
command -v python3 > /dev/null || skip "python3 is not installed"
for exe in "$PF" "$COORD" "$WORKER" "$CTRL" "$PROBE"; do
  [ -x "$exe" ] || { echo "FAIL: $exe is not built"; exit 1; }
done

TMP=$(mktemp -d -t "pf-sec-$CASE-XXXXXX")  # under $TMPDIR (default /tmp)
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
# start_probe NAME ARGS...: the probe's own lines (stdout) apart from Fast DDS's log (stderr), which
# comes from another thread and would otherwise land in the middle of them.
start_probe() {
  local name=$1; shift
  timeout 200 "$PROBE" "$@" > "$TMP/$name.log" 2> "$TMP/$name.stderr.log" & PIDS+=("$!")
}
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
  local tag=$1 cq=$2 wq=$3 kq=$4 ctl first=${#PIDS[@]}
  start "$tag-worker-1" "$WORKER" --id w1 --threads 1 "${NET[@]}" --qos "$wq"
  start "$tag-worker-2" "$WORKER" --id w2 --threads 1 "${NET[@]}" --qos "$wq"
  start "$tag-controller" "$CTRL" --job "$JOB" "${NET[@]}" --qos "$kq" --out "$TMP/$tag-ctl" \
    --timeout 150
  ctl=${PIDS[-1]}
  start "$tag-coordinator" "$COORD" "${COMMON[@]}" --job "$JOB" --job-dir "$TMP/$tag-job" \
    "${NET[@]}" --qos "$cq" --task-size 40
  wait_for_file "$TMP/$tag-job/summary.json" 150
  wait "$ctl" || fail "$tag: controller exited with $?"
  forget "$ctl"
  stop "${PIDS[@]:$first}"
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
  pki)
    make_pki "$TMP/pki"
    for role in coordinator worker controller client; do
      openssl verify -CAfile "$TMP/pki/ca.pem" "$TMP/pki/$role.pem" > /dev/null ||
        fail "$role.pem does not verify against ca.pem"
      openssl x509 -in "$TMP/pki/$role.pem" -noout -text | grep -q "ASN1 OID: prime256v1" ||
        fail "$role.pem is not an ECDSA P-256 key"
    done
    for doc in governance permissions_coordinator permissions_worker permissions_controller \
        permissions_client; do
      openssl smime -verify -text -in "$TMP/pki/$doc.p7s" -CAfile "$TMP/pki/ca.pem" \
        -out "$TMP/$doc.signed" 2> /dev/null || fail "$doc.p7s does not verify"
      # The signed text is the .xml (smime -text adds a Content-Type header and CRLFs).
      diff <(tr -d '\r' < "$TMP/$doc.signed") "$TMP/pki/$doc.xml" > /dev/null ||
        fail "$doc.p7s does not sign $doc.xml"
    done
    python3 - "$TMP/pki" "$PLAIN_QOS" "$PREFIX" "$DOMAIN" <<'PY' || fail "PKI contents (see above)"
import os, subprocess, sys, xml.etree.ElementTree as ET
pki, base, prefix, domain = sys.argv[1:]
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
errors = []
# The role table of deploy/security/README.md, written out independently of make-pki.sh.
expected = {
    "coordinator": ({"job", "reach", "task", "model", "job_progress"},
                    {"result", "worker_status", "job_request"}),
    "worker": ({"result", "worker_status"}, {"job", "reach", "model", "task", "job_progress"}),
    "controller": (set(), {"job", "reach", "model", "job_progress"}),
    "client": ({"job_request"}, {"job_progress", "model"}),
}
# The rules that also cover the served partition (idl/catalogue.h kServedPartition: the
# ended jobs' writers); every other rule covers the default partition only (no <partitions>).
# The default partition is the empty name: an empty <partition/>.
served = {("coordinator", "publish"), ("controller", "subscribe"), ("client", "subscribe")}
g = ET.parse(os.path.join(pki, "governance.xml")).getroot().find("domain_access_rules/domain_rule")
for tag, want in (("allow_unauthenticated_participants", "false"),
                  ("enable_join_access_control", "true"), ("discovery_protection_kind", "ENCRYPT"),
                  ("liveliness_protection_kind", "ENCRYPT"), ("rtps_protection_kind", "ENCRYPT"),
                  ("topic_access_rules/topic_rule/metadata_protection_kind", "ENCRYPT"),
                  ("topic_access_rules/topic_rule/data_protection_kind", "ENCRYPT"),
                  ("domains/id", domain)):
    if (g.findtext(tag) or "").strip() != want:
        errors.append("governance %s = %r, expected %r" % (tag, g.findtext(tag), want))
for role, (pub, sub) in expected.items():
    grant = ET.parse(os.path.join(pki, "permissions_%s.xml" % role)).getroot().find("permissions/grant")
    subject = subprocess.run(["openssl", "x509", "-in", os.path.join(pki, role + ".pem"), "-noout",
                              "-subject", "-nameopt", "RFC2253"], capture_output=True, text=True,
                             check=True).stdout.strip().removeprefix("subject=")
    if grant.findtext("subject_name") != subject:
        errors.append("%s: subject_name %r, certificate %r" % (role, grant.findtext("subject_name"), subject))
    if not subject.startswith("CN="):
        errors.append("%s: subject %r not in RFC 2253 order" % (role, subject))
    for kind, want in (("publish", pub), ("subscribe", sub)):
        got = {t.text for t in grant.findall("allow_rule/%s/topics/topic" % kind)}
        if got != {prefix + "/" + t for t in want}:
            errors.append("%s %s %s, expected %s" % (role, kind, sorted(got), sorted(want)))
        parts = sorted((p.text or "") for p in grant.findall("allow_rule/%s/partitions/partition" % kind))
        want_parts = ["", "served"] if (role, kind) in served else []
        if want and parts != want_parts:
            errors.append("%s %s partitions %s, expected %s" % (role, kind, parts, want_parts))
    if grant.findtext("allow_rule/domains/id") != domain or grant.findtext("default") != "DENY":
        errors.append("%s: domain or default wrong" % role)
    # The profile file: the base file plus one propertiesPolicy per participant profile.
    prof = ET.parse(os.path.join(pki, role + ".xml")).getroot()
    files = {"ca.pem", role + ".pem", role + ".key", "governance.p7s", "permissions_%s.p7s" % role}
    parts = prof.findall(NS + "profiles/" + NS + "participant")
    for part in parts:
        rtps = part.find(NS + "rtps")
        pol = rtps.find(NS + "propertiesPolicy")
        props = {p.findtext(NS + "name"): p.findtext(NS + "value")
                 for p in pol.iter(NS + "property")}
        uris = {v for k, v in props.items() if v.startswith("file://")}
        if {os.path.basename(u) for u in uris} != files or \
                not all(os.path.isfile(u[len("file://"):]) for u in uris):
            errors.append("%s.xml %s: files %s" % (role, part.get("profile_name"), sorted(uris)))
        for k, v in (("dds.sec.auth.plugin", "builtin.PKI-DH"),
                     ("dds.sec.access.plugin", "builtin.Access-Permissions"),
                     ("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC")):
            if props.get(k) != v:
                errors.append("%s.xml: %s = %r" % (role, k, props.get(k)))
        rtps.remove(pol)
    canon = lambda root: ET.canonicalize(ET.tostring(root), strip_text=True)
    if len(parts) < 2 or canon(prof) != canon(ET.parse(base).getroot()):
        errors.append("%s.xml is not the base profiles file plus the propertiesPolicy" % role)
for e in errors:
    print("PKI:", e)
sys.exit(1 if errors else 0)
PY
    # --no-shm removes exactly the SHM transport ids from the participants: on a base whose
    # participants use shared memory (the shipped one does not, powerflex_profiles.xml).
    # (participants' <userTransports> entries are indented by 10 spaces, descriptors' by 8)
    sed 's|^          <transport_id>powerflex_udp_|          <transport_id>powerflex_shm</transport_id>\n&|' \
      "$PLAIN_QOS" > "$TMP/withshm.xml"
    [ "$(grep -c "<transport_id>powerflex_shm</transport_id>" "$TMP/withshm.xml")" = 3 ] ||
      fail "could not make a base with shared memory"
    python3 "$MAKE_PROFILES" --base "$TMP/withshm.xml" --out "$TMP/noshm.xml" --no-shm ||
      fail "make_profiles.py --no-shm failed"
    [ "$(grep -c "<transport_id>powerflex_shm</transport_id>" "$TMP/noshm.xml")" = 1 ] ||
      fail "--no-shm left powerflex_shm in a participant (only its descriptor may remain)"
    # Bad input: exit 2 and a message naming the option.
    bad() {  # bad "MESSAGE" ARGS...
      local want=$1 rc=0; shift
      "$MAKE_PKI" "$@" > "$TMP/bad.log" 2>&1 || rc=$?
      [ $rc = 2 ] && grep -q -- "$want" "$TMP/bad.log" ||
        fail "make-pki.sh $*: exit $rc, expected 2 and '$want': $(cat "$TMP/bad.log")"
    }
    bad "--prefix 'a b'" "$TMP/bad1" --prefix "a b"
    bad "--domain '300'" "$TMP/bad2" --domain 300
    bad "unknown option '--colour'" "$TMP/bad3" --colour
    bad "ca.pem exists" "$TMP/pki"
    bad "base profiles file" "$TMP/bad4" --qos "$TMP/missing.xml"
    echo "certificates, signatures, permissions table, profiles and bad options checked"
    ;;

  job)
    make_pki "$TMP/pki"
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null
    run_job secure "$TMP/pki/coordinator.xml" "$TMP/pki/worker.xml" "$TMP/pki/controller.xml"
    check_same_as_inproc "$TMP/secure-job" "$TMP/secure-ctl"
    ;;

  served)
    make_pki "$TMP/pki"
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}" --qos "$TMP/pki/worker.xml"
    start service "$COORD" --service --state-dir "$TMP/state" "${NET[@]}" \
      --qos "$TMP/pki/coordinator.xml" --task-size 40
    start submit "$PF" submit "${COMMON[@]}" --job "$JOB" "${NET[@]}" --qos "$TMP/pki/client.xml" \
      --wait --timeout 150
    sub=${PIDS[-1]}
    wait "$sub" || fail "the secured submit exited with $?"
    forget "$sub"
    wait_for_file "$TMP/state/jobs/$JOB/summary.json" 30
    # After its end: the job's writers are in the served partition. A secured controller that
    # joins now drives with its models (its permissions cover that partition, and the
    # service's do), and a secured worker that joins now receives nothing of it.
    start controller "$CTRL" --job "$JOB" "${NET[@]}" --qos "$TMP/pki/controller.xml" \
      --out "$TMP/ctl" --timeout 120
    ctl=${PIDS[-1]}
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}" --qos "$TMP/pki/worker.xml"
    wait "$ctl" || fail "the late secured controller exited with $?"
    forget "$ctl"
    sleep 3  # what a wrongly matched writer would have sent the late worker has arrived
    grep -q "job $JOB (epoch" "$TMP/worker-1.log" || fail "worker-1 never took the job (the check below could not fail)"
    ! grep -q "job $JOB (epoch" "$TMP/worker-2.log" ||
      fail "the late worker took the job, which had ended (served partition)"
    grep -q "job $JOB: .*partition" "$TMP/service.log" && fail "the service could not move the job's writers"
    stop "${PIDS[@]}"
    check_same_as_inproc "$TMP/state/jobs/$JOB" "$TMP/ctl"
    ;;

  unauthenticated)
    make_pki "$TMP/pki"
    # The intruders come first, so they are there for the whole job.
    start intruder "$WORKER" --id intruder --threads 1 "${NET[@]}" --qos "$PLAIN_QOS"
    intruder=${PIDS[-1]}
    start_probe probe-model --qos "$PLAIN_QOS" "${NET[@]}" --topic model read --wait 150 \
      --count 1
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}" --qos "$TMP/pki/worker.xml"
    # All three up, then two announcement periods (1 s each) for discovery, before the job.
    for _ in $(seq 100); do
      grep -q "up:" "$TMP/intruder.log" && grep -q "^reader: created" "$TMP/probe-model.log" &&
        grep -q "up:" "$TMP/worker-1.log" && break
      sleep 0.1
    done
    sleep 2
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
      timeout 60 "$PROBE" "${P[@]}" "$@" > "$TMP/$log.log" 2> "$TMP/$log.stderr.log" || rc=$?
      echo $rc
    }
    # Positive control: the coordinator identity publishes a model, a secured controller reads it.
    start_probe ctl-reads-model "${P[@]}" --qos "$TMP/pki/controller.xml" --topic model read \
      --wait 40 --count 1
    reader=${PIDS[-1]}
    rc=$(probe coord-writes-model --qos "$TMP/pki/coordinator.xml" --topic model write --wait 30)
    expect 0 "matched: 1" coord-writes-model "$rc"
    rc=0; wait "$reader" || rc=$?
    forget "$reader"
    expect 0 "samples: 1" ctl-reads-model "$rc"
    echo "coordinator identity: model writer created, matched by the secured controller, delivered"
    # A worker identity publishes results (matched by a coordinator-identity reader) ...
    start_probe coord-reads-result "${P[@]}" --qos "$TMP/pki/coordinator.xml" --topic result \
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
      # --immediate-mode: without it libpcap hands packets over in blocks (up to 1 s late)
      # and what is still in the ring buffer at SIGINT is lost from the file.
      tcpdump -i lo -U -n --immediate-mode -B 16384 -w "$TMP/$tag.pcap" \
        "udp and portrange $port0-$(( port0 + 249 ))" \
        > "$TMP/$tag-tcpdump.log" 2>&1 &
      pid=$!
      PIDS+=("$pid")
      for _ in $(seq 50); do grep -q "listening on" "$TMP/$tag-tcpdump.log" && break; sleep 0.1; done
      if ! grep -q "listening on" "$TMP/$tag-tcpdump.log"; then
        skip "tcpdump cannot capture on lo (root / CAP_NET_RAW needed): $(head -n 3 "$TMP/$tag-tcpdump.log")"
      fi
      run_job "$tag" "$@"
      sleep 1
      stop "$pid"
      grep -q "^0 packets dropped by kernel" "$TMP/$tag-tcpdump.log" ||
        fail "$tag: tcpdump dropped packets: $(tr '\n' ' ' < "$TMP/$tag-tcpdump.log")"
      grep "packets captured" "$TMP/$tag-tcpdump.log" | sed "s/^/$tag: /"
    }
    capture secure "$TMP/pki/coordinator.xml" "$TMP/pki/worker.xml" "$TMP/pki/controller.xml"
    capture plain "$TMP/udp_plain.xml" "$TMP/udp_plain.xml" "$TMP/udp_plain.xml"
    [ "$(json "$TMP/secure-job/summary.json" model_digest)" = "$(json "$TMP/plain-job/summary.json" model_digest)" ] ||
      fail "the secured and the plain run trained different models"
    # Known plaintext: the topic names, the job id, and 8 doubles of the models of 4 steps (the
    # first and the last trained among them) as CDR sends them (IEEE-754 little endian).
    python3 - "$TMP/secure-job/model_set.json" "$TMP/secure.pcap" "$TMP/plain.pcap" \
      "$PREFIX" "$JOB" <<'PY' || fail "plaintext found in the secured capture (see above)"
import json, re, struct, sys
model_set, secure, plain, prefix, job = sys.argv[1:]
# label -> (pattern, allowed context). An occurrence inside its allowed context is the known,
# documented exposure of DDS Security (README): a permissions document, which the PKI-DH
# handshake sends unencrypted, lists the topic names. The participant names, which SPDP sends
# unencrypted, are the roles only ("powerflex-coordinator", "powerflex-controller",
# "worker-<id>"), so the job id must not appear at all. Anything else is a leak. Names must not be followed by a name character ("P/job" vs "P/job_progress").
markers = {}
for t in ("job", "reach", "task", "result", "model", "worker_status", "job_progress"):
    name = re.escape((prefix + "/" + t).encode())
    markers[prefix + "/" + t] = (name + rb"(?![A-Za-z0-9_.-])", rb"<topic>" + name + rb"</topic>")
jid = re.escape(job.encode())
markers["job id " + job] = (jid + rb"(?![A-Za-z0-9_.-])", None)  # participant names hold none
# Doubles whose 8 bytes hold at least 7 distinct values: a weight like 2^-600 is mostly zero
# bytes and turns up by chance in any capture. The largest weights first, then the output
# offset and scale (also model data) when the weights are not specific enough.
models = json.load(open(model_set))["models"]
assert len(models) >= 4, "model_set.json has fewer than 4 steps"
for m in (models[0], models[len(models) // 3], models[2 * len(models) // 3], models[-1]):
    cands = [("params[%d]" % i, v) for i, v in
             sorted(enumerate(m["params"]), key=lambda iv: abs(iv[1]), reverse=True)]
    cands += [("output_offset", m["output_offset"]), ("output_scale", m["output_scale"])]
    chosen = [(w, v) for w, v in cands if len(set(struct.pack("<d", v))) >= 7][:2]
    assert len(chosen) == 2, "step %d: no two specific doubles in its model" % m["step"]
    for what, v in chosen:
        markers["step %d %s %r" % (m["step"], what, v)] = (re.escape(struct.pack("<d", v)), None)
data = {"secure": open(secure, "rb").read(), "plain": open(plain, "rb").read()}
def outside(blob, pattern, allowed):  # occurrences not inside the allowed context
    n = len(re.findall(pattern, blob))
    return n - (len(re.findall(allowed, blob)) if allowed else 0), n
ok = True
print("%-36s %-24s %s" % ("known plaintext", "secured (elsewhere/all)", "plain (elsewhere/all)"))
for label, (pattern, allowed) in markers.items():
    s_out, s_all = outside(data["secure"], pattern, allowed)
    p_out, p_all = outside(data["plain"], pattern, allowed)
    bad = s_out != 0 or p_out == 0
    ok = ok and not bad
    print("%-36s %-24s %s%s" % (label, "%d/%d" % (s_out, s_all), "%d/%d" % (p_out, p_all),
                                "   <-- FAIL" if bad else ""))
# The secured capture is not vacuous: the job's traffic is in it, as RTPS messages whose first
# submessage is SRTPS_PREFIX (0x33, a protected message), carrying at least half the bytes the
# plain job sent. pcap records: 16-byte header, Ethernet 14, IPv4 (IHL), UDP 8, RTPS.
def rtps(blob):
    o = 24
    while o + 16 <= len(blob):
        incl = struct.unpack_from("<I", blob, o + 8)[0]
        pkt = blob[o + 16:o + 16 + incl]
        o += 16 + incl
        payload = pkt[14 + (pkt[14] & 15) * 4 + 8:]
        if payload[:4] == b"RTPS" and len(payload) > 20:
            yield payload
protected = [r for r in rtps(data["secure"]) if r[20] == 0x33]
plain_bytes = sum(len(r) for r in rtps(data["plain"]))
print("secured capture: %d protected RTPS messages, %d bytes; plain capture: %d RTPS bytes"
      % (len(protected), sum(map(len, protected)), plain_bytes))
if len(protected) < 100 or 2 * sum(map(len, protected)) < plain_bytes:
    print("the secured capture does not hold the job's protected traffic")
    ok = False
sys.exit(0 if ok else 1)
PY
    ;;

  deployment)
    ENTRY="$SRC/deploy/docker/entrypoint.sh"
    # The image's /usr/local/share/powerflex, from the sources (cmake/PowerflexInstall.cmake
    # installs deploy/qos and deploy/security there).
    mkdir -p "$TMP/share"
    ln -s "$SRC/deploy/qos" "$TMP/share/qos"
    ln -s "$SRC/deploy/security" "$TMP/share/security"
    # The pki service of compose.yaml: install-pki.sh CA_DIR ROLES_DIR --prefix P --domain D.
    "$SRC/deploy/security/install-pki.sh" "$TMP/pki-ca" "$TMP/pki" --prefix "$PREFIX" \
      --domain "$DOMAIN" > "$TMP/install-pki.log" 2>&1 ||
      fail "install-pki.sh failed: $(cat "$TMP/install-pki.log")"
    for role in coordinator worker controller client; do
      got=$(cd "$TMP/pki/$role" && ls -A | sort | tr '\n' ' ')
      want=$(printf '%s\n' ca.pem governance.p7s "$role.key" "$role.pem" "permissions_$role.p7s" |
        sort | tr '\n' ' ')
      [ "$got" = "$want" ] || fail "$TMP/pki/$role holds '$got', expected '$want'"
    done
    # as NAME ROLE PEERS SECURITY CMD...: CMD through the entrypoint as compose runs service
    # NAME (its own run directory for the rendered profile, only its role's PKI directory);
    # output to NAME.log (a probe's stderr, Fast DDS's log, apart in NAME.stderr.log).
    as() {
      local name=$1 role=$2 peers=$3 sec=$4; shift 4
      env -u POWERFLEX_QOS_FILE -u POWERFLEX_DISCOVERY_SERVER POWERFLEX_SHARE_DIR="$TMP/share" \
        POWERFLEX_RUN_DIR="$TMP/run-$name" POWERFLEX_PKI_DIR="$TMP/pki/$role" \
        POWERFLEX_ROLE="$role" POWERFLEX_PEERS="$peers" POWERFLEX_SECURITY="$sec" \
        POWERFLEX_PKI_WAIT=0 POWERFLEX_WORKER_ID="$name" SKIP_DEFAULT_XML_FILE=1 \
        timeout 200 sh "$ENTRY" "$@" > "$TMP/$name.log" 2> "$TMP/$name.$(
          case "$name" in intruder-* | control) echo stderr. ;; esac)log" &
      PIDS+=("$!")
    }
    PEER=127.0.0.1  # compose: POWERFLEX_PEERS=coordinator (the service's name)
    # DEPLOYMENT_SECURITY=off runs the deployment's processes unsecured: the checks below must
    # then fail (how the case was seen to fail; never set in CI).
    SEC=${DEPLOYMENT_SECURITY:-on}
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet > /dev/null
    # The intruders first, there for the whole job: the deployment's own profile unsecured,
    # and the plain one.
    as intruder-deployment controller "$PEER" off sh -c \
      'exec "$0" --qos "$POWERFLEX_QOS_FILE" "$@"' "$PROBE" "${NET[@]}" intrude --wait 150
    intruders=("${PIDS[-1]}")
    start_probe intruder-plain --qos "$PLAIN_QOS" "${NET[@]}" intrude --wait 150
    intruders+=("${PIDS[-1]}")
    # The positive control: the client identity (the online controller's), listening only.
    as control client "$PEER" on sh -c 'exec "$0" --qos "$POWERFLEX_QOS_FILE" "$@"' "$PROBE" \
      "${NET[@]}" intrude --wait 150 --no-write
    intruders+=("${PIDS[-1]}")
    # compose.yaml's services, their command lines with this host's paths and the small job.
    as worker-1 worker "$PEER" "$SEC" "$WORKER" --id worker-1 --threads 1 "${NET[@]}" \
      --health-file "$TMP/run-worker-1/health.json"
    as worker-2 worker "$PEER" "$SEC" "$WORKER" --id worker-2 --threads 1 "${NET[@]}" \
      --health-file "$TMP/run-worker-2/health.json"
    as controller controller "$PEER" "$SEC" "$CTRL" --job "$JOB" --out "$TMP/ctl" "${NET[@]}" \
      --timeout 150 --health-file "$TMP/run-controller/health.json"
    ctl=${PIDS[-1]}
    for _ in $(seq 100); do
      grep -q "^writers: " "$TMP/intruder-deployment.log" &&
        grep -q "^writers: " "$TMP/intruder-plain.log" && grep -q "up:" "$TMP/worker-1.log" &&
        grep -q "up:" "$TMP/worker-2.log" && break
      sleep 0.1
    done
    sleep 2  # two announcement periods with everyone up but the coordinator
    as coordinator coordinator "" "$SEC" "$COORD" "${COMMON[@]}" --job "$JOB" --job-dir "$TMP/job" \
      "${NET[@]}" --task-size 40 --health-file "$TMP/run-coordinator/health.json"
    wait_for_file "$TMP/job/summary.json" 150
    wait "$ctl" || fail "controller exited with $?"
    forget "$ctl"
    sleep 2  # the intruders keep publishing while the coordinator serves the models
    for p in "${intruders[@]}"; do
      kill -0 "$p" 2> /dev/null || fail "an intruder or the control probe ended early"
    done
    stop "${intruders[@]}"
    stop "${PIDS[@]}"
    # The intruders: they sent, and got nothing back (checked first: the rest may fail because of
    # them when security is off).
    for name in intruder-deployment intruder-plain; do
      log=$TMP/$name.log
      grep -Eq "^written: [1-9][0-9]{2,}" "$log" ||
        fail "$name: wrote fewer than 100 samples: $(tr '\n' ' ' < "$log")"
      grep -q "^writers: 8 created" "$log" && grep -q "^readers: 8 created" "$log" ||
        fail "$name: not all 8 writers and readers were created"
      for fact in "endpoints: 0" "matched readers: 0" "matched writers: 0" "samples: 0"; do
        grep -q "^$fact$" "$log" || fail "$name: expected '$fact': $(tr '\n' ' ' < "$log")"
      done
      echo "$name: $(grep -E '^(participants|endpoints|matched|written|samples)' "$log" | tr '\n' ' ')"
    done
    check_same_as_inproc "$TMP/job" "$TMP/ctl"
    # Each role ran its own secured profile: every file it names is in its role's directory.
    # (With DEPLOYMENT_SECURITY=off only the control's: the intruder checks are the point.)
    names=(control)
    [ "$SEC" = off ] || names+=(coordinator worker-1 worker-2 controller)
    for name in "${names[@]}"; do
      f="$TMP/run-$name/qos.xml"
      [ -s "$f" ] || fail "$name: no rendered profile $f"
      role=$(sed -n 's|.*file://'"$TMP"'/pki/\([a-z]*\)/.*|\1|p' "$f" | sort -u)
      case "$name" in worker-*) want=worker ;; control) want=client ;; *) want=$name ;; esac
      [ "$role" = "$want" ] || fail "$name: its profile names the files of '$role', expected $want"
      [ "$(grep -c 'file://' "$f")" -ge 5 ] || fail "$name: its profile is not secured"
      ! grep -q "file://$TMP/pki-ca" "$f" || fail "$name: its profile names the CA directory"
    done
    grep -q "dds.sec" "$TMP/run-intruder-deployment/qos.xml" &&
      fail "the intruder's profile (POWERFLEX_SECURITY=off) is secured"
    grep -q "POWERFLEX_SECURITY=off: running without DDS Security" \
      "$TMP/intruder-deployment.stderr.log" || fail "the entrypoint did not say it runs unsecured"
    # The deployment ran distributed: both workers got the job, tasks were done by them (which
    # worker does how many is a matter of timing).
    for w in 1 2; do
      grep -q "job $JOB (epoch" "$TMP/worker-$w.log" || fail "worker-$w never got job $JOB"
    done
    cat "$TMP/worker-1.log" "$TMP/worker-2.log" | grep -Eq "stopping: [1-9][0-9]* tasks done" ||
      fail "the workers did no task"
    # The control probe saw the secured deployment: so the intruders' checks can fail.
    log=$TMP/control.log
    if [ "$SEC" = on ]; then
      grep -q "^endpoint: writer $PREFIX/model$" "$log" ||
        fail "control: the coordinator's model writer was not discovered: $(tr '\n' ' ' < "$log")"
      grep -Eq "^samples: [1-9]" "$log" || fail "control: no model received: $(tr '\n' ' ' < "$log")"
      grep -Eq "^matched writers: [1-9]" "$log" || fail "control: matched no writer"
    fi
    # Nothing the intruders sent was accepted: no drop counted, no id of theirs in any log.
    for f in "$TMP/job/summary.json" "$TMP/ctl/summary.json"; do
      [ "$(json "$f" dropped_messages)" = 0 ] ||
        fail "$f: dropped_messages $(json "$f" dropped_messages), expected 0"
    done
    for w in 1 2; do
      grep -q "0 messages dropped" "$TMP/worker-$w.log" || fail "worker-$w dropped messages"
    done
    for name in coordinator worker-1 worker-2 controller; do
      ! grep -qi "probe" "$TMP/$name.log" ||
        fail "$name's log mentions the intruders: $(grep -i probe "$TMP/$name.log" | head -n 3)"
    done
    echo "deployment: 0 messages dropped by the coordinator, the controller and both workers"
    ;;

  *) fail "unknown case $CASE" ;;
esac
echo "PASS: $CASE"
