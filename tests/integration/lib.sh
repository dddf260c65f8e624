# Shared by the integration tests (source it after setting CASE, BUILD and SRC): binaries, an
# isolated DDS domain and topic prefix from the process id, a scratch dir kept (and its logs
# shown) on failure, and helpers to start, wait and compare. Every process started with
# `start` is stopped on exit.
PF="$BUILD/tools/powerflex"
COORD="$BUILD/coordinator/powerflex-coordinator"
WORKER="$BUILD/worker/powerflex-worker"
CTRL="$BUILD/controller/powerflex-controller"
TMP=$(mktemp -d -t "pf-it-$CASE-XXXXXX")  # under $TMPDIR (default /tmp)
DOMAIN=${DOMAIN:-$(( ($$ % 180) + 30 ))}
PREFIX=${PREFIX:-it$$}
NET=(--domain "$DOMAIN" --prefix "$PREFIX")
source "$SRC/deploy/lib/procs.sh"
PIDS=()
cleanup() {
  local rc=$?
  pf_stop_pids "${PIDS[@]}"
  # A sanitizer report of any process fails the test, even of one whose exit code is not checked
  # (a worker that died of it is survived by design). UBSan next to ASan ignores log_path, so its
  # reports are in the process logs; ASan's and TSan's are there too when log_path is not set.
  if grep -l -E "runtime error: |==[0-9]+==ERROR: |WARNING: ThreadSanitizer: " "$TMP"/*.log 2>/dev/null; then
    echo "FAIL: sanitizer report in the logs above"
    [ $rc -eq 0 ] && rc=1
  fi
  if [ $rc -ne 0 ] && [ $rc -ne 77 ] || [ -n "${KEEP_TMP:-}" ]; then
    echo "---- logs ($TMP) ----"
    tail -n 25 "$TMP"/*.log 2>/dev/null || true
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
wait_for_log() {  # wait_for_log FILE PATTERN SECONDS
  for _ in $(seq $(( $3 * 10 ))); do grep -q -- "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  fail "timed out after $3 s waiting for '$2' in $1"
}
# Rows in a job's fits.csv (steps finished), 0 if none yet.
fits_rows() { local n=1; [ -e "$1" ] && n=$(wc -l < "$1"); echo $(( n > 0 ? n - 1 : 0 )); }
wait_for_fits() {  # wait_for_fits FITS_CSV ROWS SECONDS
  for _ in $(seq $(( $3 * 10 ))); do [ "$(fits_rows "$1")" -ge "$2" ] && return 0; sleep 0.1; done
  fail "timed out after $3 s waiting for $2 finished steps in $1"
}
# SIGKILL a process started with `start` (that is, the child of its `timeout`) and reap it.
kill9() {
  local pid
  for pid in "$@"; do pkill -KILL -P "$pid" 2>/dev/null || true; done
  for pid in "$@"; do wait "$pid" 2>/dev/null || true; done
}
json() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }
start() {  # start NAME CMD...: runs CMD in the background, log in $TMP/NAME.log, pid in LAST_PID
  local name=$1; shift
  timeout 400 "$@" >> "$TMP/$name.log" 2>&1 &
  LAST_PID=$!
  PIDS+=("$LAST_PID")
}
# The models of a job directory are the in-process ones, bit for bit.
expect_same_models() {  # expect_same_models JOB_DIR INPROC_DIR
  local a b
  a=$(json "$1/summary.json" model_digest)
  b=$(json "$2/summary.json" model_digest)
  [ "$a" = "$b" ] || fail "model_digest differs: $1 has $a, in-process $b"
}
# A controller's output equals powerflex solve's: same models, same trajectory, same summary.
expect_same_drive() {  # expect_same_drive CTL_DIR INPROC_DIR
  [ "$(json "$1/summary.json" model_digest)" = "$(json "$2/summary.json" model_digest)" ] ||
    fail "controller model_digest differs"
  cmp -s "$1/trajectory.csv" "$2/trajectory.csv" || fail "trajectory.csv differs from powerflex solve"
  local key
  for key in fuel_g terminal_soc terminal_dx_m terminal_dv_mps feasible; do
    [ "$(json "$1/summary.json" $key)" = "$(json "$2/summary.json" $key)" ] ||
      fail "summary.json $key differs"
  done
}
