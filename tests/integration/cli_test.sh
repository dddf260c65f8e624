#!/usr/bin/env bash
# The command lines of powerflex-coordinator, -worker, -controller and `powerflex`, with real
# processes on an isolated DDS domain and topic prefix.
#
#   cli_test.sh BUILD_DIR SOURCE_DIR CASE
#   CASE: health   --health-file: the files appear, parse, check-health accepts them while
#                  the processes are ready, states progress in the documented order, a
#                  SIGKILLed worker's file goes stale, a stopped process's file says "stopped";
#                  the models stay bit-identical to the in-process run
#         options  --options FILE (TOML): a value from the file is used, the command line wins,
#                  an unknown key or a missing file is exit 2 naming it
#         output   --json lines parse and hold the documented fields (solve, coordinator,
#                  workers, controller); --quiet prints nothing on success; plain mode has
#                  no carriage returns; the terminal mode rewrites one line
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
source "$SRC/tests/integration/lib.sh"
CHECK="$SRC/tools/health/check-health"

sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
COMMON=(--config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 200 --mode flexible)

# health_field FILE KEY: one key of a health file ("" while it does not parse or exist).
health_field() {
  python3 -c "import json,sys
try: print(json.load(open(sys.argv[1]))[sys.argv[2]])
except Exception: print('')" "$1" "$2"
}
wait_for_state() {  # wait_for_state FILE STATE SECONDS
  for _ in $(seq $(( $3 * 10 ))); do
    [ "$(health_field "$1" state)" = "$2" ] && return 0
    sleep 0.1
  done
  fail "timed out after $3 s waiting for state '$2' in $1 (now: $(cat "$1" 2>/dev/null))"
}
wait_for_seen() {  # wait_for_seen STATES_FILE STATE SECONDS: watch_health recorded STATE
  for _ in $(seq $(( $3 * 10 ))); do
    grep -q "^$2 " "$1" 2>/dev/null && return 0
    sleep 0.1
  done
  fail "timed out after $3 s waiting for state '$2' in $1 ($(tr '\n' ',' < "$1" 2>/dev/null))"
}
# watch_health FILE OUT: records every state change of FILE into OUT, in the background.
watch_health() {
  python3 - "$1" "$2" <<'PY' &
import json, os, sys, time
path, out = sys.argv[1], sys.argv[2]
last = None
end = time.time() + 380
parent = os.getppid()
open(out + ".up", "w").close()
while time.time() < end and os.getppid() == parent:  # ends with the test script
    try:
        with open(path) as f:
            d = json.load(f)  # atomic writes: a parse error here would be a torn file
        cur = (d["state"], d["ready"])
        if cur != last:
            with open(out, "a") as o:
                o.write("%s %s\n" % (d["state"], str(d["ready"]).lower()))
            last = cur
    except FileNotFoundError:
        pass
    except ValueError as e:
        with open(out, "a") as o:
            o.write("TORN %s\n" % e)
    time.sleep(0.02)
PY
  WATCHERS+=("$!")
  wait_for_file_exists "$2.up" 30  # the watcher runs before the process starts
}
wait_for_file_exists() {
  for _ in $(seq $(( $2 * 10 ))); do [ -e "$1" ] && return 0; sleep 0.1; done
  fail "timed out after $2 s waiting for $1"
}
WATCHERS=()
stop_watchers() { kill "${WATCHERS[@]}" 2>/dev/null || true; wait "${WATCHERS[@]}" 2>/dev/null || true; }
# expect_order OUT STATE...: the states seen in OUT, in the given order (each one seen).
expect_order() {
  local out=$1; shift
  python3 - "$out" "$@" <<'PY' || fail "states in $out: $(tr '\n' ',' < "$out"), expected order: $*"
import sys
seen = [l.split()[0] for l in open(sys.argv[1])]
assert "TORN" not in seen, "a torn health file was read"
want = sys.argv[2:]
pos = -1
for s in want:
    assert s in seen[pos + 1:], "%s not seen after position %d" % (s, pos)
    pos = seen.index(s, pos + 1)
PY
}
expect_ready() {  # expect_ready FILE ROLE [MAX_AGE]
  "$CHECK" "$1" --role "$2" --max-age "${3:-15}" 2> "$TMP/check.err" ||
    fail "check-health refused $1: $(cat "$TMP/check.err")"
}
expect_not_ready() {  # expect_not_ready FILE REASON_PATTERN [MAX_AGE]
  local rc=0
  "$CHECK" "$1" --max-age "${3:-15}" 2> "$TMP/check.err" || rc=$?
  [ $rc -eq 1 ] || fail "check-health accepted $1 (exit $rc): $(cat "$1")"
  grep -q -- "$2" "$TMP/check.err" || fail "check-health: '$2' not in: $(cat "$TMP/check.err")"
}

case "$CASE" in
  health)
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/inproc" --quiet
    H=$TMP/health
    for f in coordinator controller w1 w2; do watch_health "$H/$f.json" "$TMP/$f.states"; done
    # The coordinator first, with no worker: it publishes the job and waits.
    start coordinator "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" \
      --health-file "$H/coordinator.json"
    COORD_PID=$LAST_PID
    wait_for_state "$H/coordinator.json" waiting_for_workers 60
    expect_ready "$H/coordinator.json" coordinator
    [ "$(health_field "$H/coordinator.json" id)" = j ] || fail "coordinator id is not the job id"
    # A controller before any model: not ready.
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 240 \
      --step-period 1 --health-file "$H/controller.json"
    CTL_PID=$LAST_PID
    wait_for_state "$H/controller.json" waiting_for_models 30
    expect_not_ready "$H/controller.json" "not ready (state 'waiting_for_models')"
    for w in w1 w2; do
      start "worker-$w" "$WORKER" --id "$w" --threads 1 "${NET[@]}" --health-file "$H/$w.json"
      eval "PID_$w=$LAST_PID"
    done
    for w in w1 w2; do
      wait_for_file "$H/$w.json" 30
      for _ in $(seq 300); do [ "$(health_field "$H/$w.json" ready)" = True ] && break; sleep 0.1; done
      expect_ready "$H/$w.json" worker
      [ "$(health_field "$H/$w.json" id)" = "$w" ] || fail "$w: wrong id in its health file"
    done
    wait_for_seen "$TMP/controller.states" driving 240
    expect_ready "$H/controller.json" controller  # 10 steps of 1 s: still driving
    wait_for_seen "$TMP/coordinator.states" serving 240
    expect_ready "$H/coordinator.json" coordinator
    wait "$CTL_PID" || fail "controller exited with $?"
    [ "$(health_field "$H/controller.json" state)" = stopped ] || fail "controller: no final write"
    expect_not_ready "$H/controller.json" "not ready (state 'stopped')"
    # Kept fresh while alive: every 1 s, so a 2 s max age passes 3 s later.
    sleep 3
    expect_ready "$H/w2.json" worker 2
    expect_ready "$H/coordinator.json" coordinator 2
    # SIGKILL: no final write; the file keeps saying ready but goes stale.
    kill9 "$PID_w1"
    [ "$(health_field "$H/w1.json" ready)" = True ] || fail "w1's file changed after SIGKILL"
    sleep 3
    expect_not_ready "$H/w1.json" "stale: updated" 2
    expect_ready "$H/w2.json" worker 2
    # SIGINT: the final write.
    pf_stop_pids "$COORD_PID" "$PID_w2"
    for f in coordinator w2; do
      [ "$(health_field "$H/$f.json" state)" = stopped ] || fail "$f: no final write: $(cat "$H/$f.json")"
      expect_not_ready "$H/$f.json" "not ready (state 'stopped')"
    done
    sleep 0.5
    stop_watchers
    expect_order "$TMP/coordinator.states" waiting_for_workers training serving stopped
    expect_order "$TMP/controller.states" waiting_for_models driving stopped
    expect_order "$TMP/w2.states" idle stopped
    grep -q "^working true$" "$TMP/w1.states" "$TMP/w2.states" || fail "no worker was seen working"
    grep -q "^waiting_for_models false$" "$TMP/controller.states" || fail "controller ready too early"
    grep -q "^driving true$" "$TMP/controller.states" || fail "controller driving but not ready"
    expect_same_models "$TMP/job" "$TMP/inproc"
    expect_same_drive "$TMP/ctl" "$TMP/inproc"
    # A path that cannot be written: exit 2 naming the option.
    touch "$TMP/plainfile"
    rc=0
    "$WORKER" --id wx "${NET[@]}" --health-file "$TMP/plainfile/h.json" 2> "$TMP/bad.err" || rc=$?
    [ $rc -eq 2 ] && grep -q -- "--health-file $TMP/plainfile" "$TMP/bad.err" ||
      fail "unwritable --health-file: exit $rc, $(cat "$TMP/bad.err")"
    ;;

  options)
    H=$TMP/health
    # A value from the file is used ...
    cat > "$TMP/worker.toml" <<EOF
id = "wfile"
threads = 1
health-file = "$H/wfile.json"
domain = $DOMAIN
prefix = "$PREFIX"
EOF
    start worker-file "$WORKER" --options "$TMP/worker.toml"
    W1=$LAST_PID
    wait_for_state "$H/wfile.json" idle 30
    [ "$(health_field "$H/wfile.json" id)" = wfile ] || fail "worker id from the options file not used"
    # ... and the command line wins over it.
    start worker-cli "$WORKER" --options "$TMP/worker.toml" --id wcli --health-file "$H/wcli.json"
    W2=$LAST_PID
    wait_for_state "$H/wcli.json" idle 30
    [ "$(health_field "$H/wcli.json" id)" = wcli ] || fail "--id on the command line did not win"
    pf_stop_pids "$W1" "$W2"
    grep -q "domain $DOMAIN, prefix '$PREFIX'" "$TMP/worker-file.log" ||
      fail "domain/prefix from the options file not used: $(cat "$TMP/worker-file.log")"
    # The coordinator: required options (--cycle, --job-dir) from the file; --job overridden.
    cat > "$TMP/coord.toml" <<EOF
config = "$TMP/job.toml"
cycle = "$SRC/data/cycle_udds.csv"
from = 190
to = 200
job = "fromfile"
job-dir = "$TMP/job"
health-file = "$H/coord.json"
domain = $DOMAIN
prefix = "$PREFIX"
EOF
    start coordinator "$COORD" --options "$TMP/coord.toml"
    C1=$LAST_PID
    wait_for_state "$H/coord.json" waiting_for_workers 60
    [ "$(health_field "$H/coord.json" id)" = fromfile ] || fail "coordinator job id from the file not used"
    pf_stop_pids "$C1"
    start coordinator-cli "$COORD" --options "$TMP/coord.toml" --job fromcli --out "$TMP/job2"
    C2=$LAST_PID
    wait_for_state "$H/coord.json" waiting_for_workers 60
    [ "$(health_field "$H/coord.json" id)" = fromcli ] || fail "--job on the command line did not win"
    [ -d "$TMP/job2/steps" ] || fail "--out (alias of --job-dir) on the command line did not win"
    pf_stop_pids "$C2"
    # The controller: --timeout from the file (the default, 0, would wait for ever).
    printf 'job = "nojob"\nout = "%s"\ntimeout = 1\ndomain = %s\nprefix = "%s"\n' \
      "$TMP/ctl" "$DOMAIN" "$PREFIX" > "$TMP/ctl.toml"
    rc=0
    timeout 60 "$CTRL" --options "$TMP/ctl.toml" > /dev/null 2> "$TMP/ctl.err" || rc=$?
    [ $rc -eq 1 ] && grep -q "timed out after" "$TMP/ctl.err" ||
      fail "controller --timeout from the file: exit $rc, $(cat "$TMP/ctl.err")"
    # powerflex: subcommand options in their section.
    printf '[solve]\nmethod = "dp"\nmode = "fixed"\nout = "%s"\n' "$TMP/solve-file" > "$TMP/pf.toml"
    "$PF" --options "$TMP/pf.toml" solve "${COMMON[@]:0:8}" --quiet
    [ "$(json "$TMP/solve-file/summary.json" method)" = dp ] || fail "powerflex [solve] method not used"
    [ "$(json "$TMP/solve-file/summary.json" mode)" = fixed ] || fail "powerflex [solve] mode not used"
    # What deploy/ passes (compose, Kubernetes, systemd) is what the binaries accept.
    for b in "$WORKER" "$COORD" "$CTRL"; do "$b" --help > "$TMP/$(basename "$b").help"; done
    python3 - "$SRC" "$TMP" <<'PY' || fail "deploy/ passes an option a binary does not have"
import glob, re, sys, yaml
src, tmp = sys.argv[1], sys.argv[2]
helps = {b: open("%s/%s.help" % (tmp, b)).read() for b in
         ("powerflex-worker", "powerflex-coordinator", "powerflex-controller")}
cmds = []  # (where, [words])
compose = yaml.safe_load(open(src + "/deploy/docker/compose.yaml"))
for name, svc in compose["services"].items():
    c = svc.get("command")
    cmds.append(("compose " + name, c if isinstance(c, list) else [c]))
for f in glob.glob(src + "/deploy/k8s/*.yaml"):
    for doc in yaml.safe_load_all(open(f)):
        spec = (doc or {}).get("spec", {})
        tmpl = spec.get("template", spec.get("jobTemplate", {}).get("spec", {}).get("template", {}))
        for c in tmpl.get("spec", {}).get("containers", []):
            cmds.append((f + " " + c["name"], (c.get("command") or []) + (c.get("args") or [])))
for f in glob.glob(src + "/deploy/systemd/*.service"):
    text = open(f).read().replace("\\\n", " ")  # continuation lines joined
    cmds += [(f, l.split()) for l in text.splitlines() if l.startswith("ExecStart")]
checked = 0
for where, words in cmds:
    words = " ".join(str(w) for w in words).split()
    for b, text in helps.items():
        if any(w.endswith(b) for w in words):
            for opt in (w for w in words if w.startswith("--")):
                assert re.search(r"[ ,]%s(?![\w-])" % re.escape(opt), text), "%s: %s has no %s" % (where, b, opt)
                checked += 1
assert checked > 20, checked
print("deploy options checked:", checked)
PY
    # Errors: exit 2 naming the key or the file.
    for b in "$WORKER" "$COORD" "$CTRL"; do
      printf 'no-such-option = 1\n' > "$TMP/bad.toml"
      rc=0
      "$b" --options "$TMP/bad.toml" > /dev/null 2> "$TMP/bad.err" || rc=$?
      [ $rc -eq 2 ] && grep -q "no-such-option" "$TMP/bad.err" ||
        fail "$(basename "$b"): unknown key: exit $rc, $(cat "$TMP/bad.err")"
      rc=0
      "$b" --options "$TMP/missing.toml" > /dev/null 2> "$TMP/bad.err" || rc=$?
      [ $rc -eq 2 ] && grep -q "missing.toml" "$TMP/bad.err" ||
        fail "$(basename "$b"): missing options file: exit $rc, $(cat "$TMP/bad.err")"
      "$b" --help > "$TMP/help.txt" || fail "$(basename "$b") --help"
      for opt in --options --health-file --quiet --json --domain --prefix --qos --log-level \
                 --version "Exit codes: 0 done, 1 failure, 2 bad usage"; do
        grep -q -- "$opt" "$TMP/help.txt" || fail "$(basename "$b") --help lacks $opt"
      done
    done
    ;;

  output)
    # powerflex solve --json: every stdout line is a JSON object; the last one is the summary.
    rc=0
    "$PF" solve "${COMMON[@]}" --method adp --out "$TMP/solve" --json > "$TMP/solve.jsonl" \
      2> "$TMP/solve.err" || rc=$?
    [ $rc -eq 0 ] || fail "solve --json exit $rc: $(cat "$TMP/solve.err")"
    python3 - "$TMP/solve.jsonl" "$TMP/solve/summary.json" solve 0 <<'PY' || fail "solve --json"
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1])]   # each line parses on its own
summary_file = json.load(open(sys.argv[2]))
role, rc = sys.argv[3], int(sys.argv[4])
assert all(l["role"] == role for l in lines), lines
progress = [l for l in lines if l["event"] == "progress"]
assert progress, "no progress events"
for p in progress:
    for k in ("phase", "done", "total", "elapsed_s", "eta_s", "message"):
        assert k in p, (k, p)
    assert 0 <= p["done"] <= max(p["total"], 0) or p["total"] == 0, p
phases = {p["phase"] for p in progress}
assert {"reachable_sets", "adp"} <= phases, phases
last_adp = [p for p in progress if p["phase"] == "adp"][-1]
assert last_adp["done"] == last_adp["total"] == summary_file["steps"], last_adp
s = lines[-1]
assert s["event"] == "summary" and s["exit_code"] == rc, s
for k in ("fuel_g", "model_digest", "terminal_soc"):
    assert s["summary"][k] == summary_file[k], k
PY
    # --quiet: nothing at all on success.
    "$PF" solve "${COMMON[@]}" --method dp --out "$TMP/solve-q" --quiet > "$TMP/q.out" 2> "$TMP/q.err"
    [ ! -s "$TMP/q.out" ] && [ ! -s "$TMP/q.err" ] ||
      fail "solve --quiet printed: $(cat "$TMP/q.out" "$TMP/q.err")"
    # Not a terminal: whole lines, no carriage return; the table on stdout.
    "$PF" solve "${COMMON[@]}" --method dp --out "$TMP/solve-p" > "$TMP/p.out" 2> "$TMP/p.err"
    ! grep -q $'\r' "$TMP/p.err" || fail "plain progress has carriage returns"
    grep -q "^reachable sets: " "$TMP/p.err" || fail "no plain progress line: $(cat "$TMP/p.err")"
    grep -q "fuel" "$TMP/p.out" || fail "no results table on stdout"
    # A terminal (script(1) gives one): one rewritten line.
    if command -v script > /dev/null; then
      script -qec "$PF solve ${COMMON[*]} --method dp --out $TMP/solve-t" /dev/null > "$TMP/t.out"
      grep -q $'\r''reachable sets: .*\[' "$TMP/t.out" || fail "no status line on a terminal"
    fi
    # The service, all --json; the coordinator --quiet --json exits after training.
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}" --json
    W1=$LAST_PID
    start controller "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl" --timeout 240 --json
    CTL_PID=$LAST_PID
    rc=0
    timeout 300 "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --exit-when-done \
      --json --quiet > "$TMP/coord.jsonl" 2> "$TMP/coord.err" || rc=$?
    [ $rc -eq 0 ] || fail "coordinator exit $rc: $(cat "$TMP/coord.err")"
    [ ! -s "$TMP/coord.err" ] || fail "coordinator --quiet wrote to stderr: $(cat "$TMP/coord.err")"
    python3 - "$TMP/coord.jsonl" "$TMP/job/summary.json" coordinator 0 <<'PY' || fail "coordinator --json"
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1])]
summary_file = json.load(open(sys.argv[2]))
assert all(l["role"] == "coordinator" for l in lines)
progress = [l for l in lines if l["event"] == "progress"]
assert {p["phase"] for p in progress} >= {"reachable_sets", "training"}, progress
t = [p for p in progress if p["phase"] == "training"][-1]
assert t["done"] == t["total"] == summary_file["steps"], t
s = lines[-1]
assert s["event"] == "summary" and s["exit_code"] == 0, s
assert s["summary"]["model_digest"] == summary_file["model_digest"]
assert s["summary"]["job_dir"].endswith("/job")
PY
    wait "$CTL_PID" || fail "controller exited with $?"
    python3 - "$TMP/controller.log" "$TMP/ctl/summary.json" <<'PY' || fail "controller --json"
import json, sys
# stdout and stderr share the log file here: the JSON lines are those starting with '{'.
lines = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
summary_file = json.load(open(sys.argv[2]))
phases = [l["phase"] for l in lines if l["event"] == "progress"]
assert "driving" in phases, phases
s = lines[-1]
assert s["event"] == "summary" and s["role"] == "controller" and s["exit_code"] == 0, s
assert s["summary"]["fuel_g"] == summary_file["fuel_g"]
PY
    # A controller --quiet on a finished job prints nothing on success.
    start coordinator-serve "$COORD" "${COMMON[@]}" --job j --job-dir "$TMP/job" "${NET[@]}" --quiet
    rc=0
    timeout 120 "$CTRL" --job j "${NET[@]}" --out "$TMP/ctl-q" --timeout 100 --quiet \
      > "$TMP/cq.out" 2> "$TMP/cq.err" || rc=$?
    [ $rc -eq 0 ] || fail "quiet controller exit $rc: $(cat "$TMP/cq.err")"
    [ ! -s "$TMP/cq.out" ] && [ ! -s "$TMP/cq.err" ] ||
      fail "controller --quiet printed: $(cat "$TMP/cq.out" "$TMP/cq.err")"
    pf_stop_pids "$W1"
    python3 - "$TMP/worker-1.log" <<'PY' || fail "worker --json"
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
status = [l for l in lines if l["event"] == "status"]
assert status and all({"id", "state", "job_id", "tasks_done"} <= set(l) for l in status), status
assert any(l["state"] == "working" or l["tasks_done"] > 0 for l in status), status
s = lines[-1]
assert s["event"] == "summary" and s["summary"]["tasks_done"] > 0, s
PY
    ;;
  *) fail "unknown case $CASE" ;;
esac
echo "PASS: $CASE"
