#!/usr/bin/env bash
# A worker survives payloads Fast CDR cannot decode (tests/fuzz/regressions/README.md, message
# targets): the three reproducers of tests/fuzz/regressions/{model_cdr,job_spec_cdr}/ that Fast
# CDR cannot decode are each sent
# once, unchanged, on its topic by powerflex-capture-samples --send, and the worker must still
# be running afterwards and stop cleanly (exit 0) on SIGTERM. Before idl::WireType it aborted
# on the first one ("terminate called after throwing ... BadParamException").
#
#   raw_payload_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$1
SRC=$2
CASE=raw-payload
source "$SRC/tests/integration/lib.sh"
CAPTURE="$BUILD/tests/powerflex-capture-samples"

start worker "$WORKER" --id w1 --threads 1 "${NET[@]}"
W=$LAST_PID
wait_for_log "$TMP/worker.log" "up:" 30
sent=0
for f in "$SRC"/tests/fuzz/regressions/model_cdr/bad-model-clamp-2.cdr \
         "$SRC"/tests/fuzz/regressions/model_cdr/bad-model-xcdr2-encapsulation.cdr \
         "$SRC"/tests/fuzz/regressions/job_spec_cdr/bad-job-xcdr2-encapsulation.cdr; do
  case "$f" in */model_cdr/*) topic=model ;; *) topic=job ;; esac
  # Waits up to 3 s for the worker's reader to match, writes once, stays until 3 s are up.
  "$CAPTURE" "${NET[@]}" --send "$topic" --file "$f" --seconds 3 >> "$TMP/send.log" 2>&1 ||
    fail "could not send $f"
  sent=$((sent + 1))
  kill -0 "$W" 2>/dev/null || fail "the worker died on $(basename "$f")"
done
[ "$sent" -ge 3 ] || fail "only $sent reproducers found"
[ "$(grep -c "to 1 matched reader(s): ok" "$TMP/send.log")" -eq "$sent" ] ||
  fail "not every payload was written to the worker's reader: $(cat "$TMP/send.log")"
sleep 1
kill -0 "$W" 2>/dev/null || fail "the worker died"
pkill -TERM -P "$W"
wait "$W" || fail "the worker exited with $? on SIGTERM"
grep -q "BadParamException\|terminate called" "$TMP/worker.log" && fail "exception in the worker log"
echo "PASS: the worker survived $sent payloads that Fast CDR cannot decode"
