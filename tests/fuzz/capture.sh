#!/usr/bin/env bash
# Records the seeds of the message fuzz targets from a small real job (tests/fuzz/corpus/
# README.md): powerflex-capture-samples listens on every topic while the training service
# (powerflex-coordinator --service), one worker and `powerflex submit --wait` run a 6-step
# flexible job of UDDS (190-196 s) with 20 samples per step, an ensemble of 2 (fit tasks on
# the worker), 0.2 m x 0.2 m/s reach cells and tasks of 8 states. A second capture, of the
# job_request topic only, then records the submit of a second, long job (fuzz-cancel: the
# paper's config on 0-600 s, without --wait) and its cancel by `powerflex jobs --cancel`. Every kept sample is written to
# OUT/<target>/ok-<topic>-<n>.cdr, the job's JobSpec also to OUT/captured_job.cdr, and for each
# target one truncated copy of its first sample (bad-truncated-<topic>.cdr, half its bytes).
#
#   tests/fuzz/capture.sh BUILD_DIR OUT_DIR
#
# To recapture the committed seeds (the job id is fixed, so the result, model and reach seeds
# stay valid against the captured job):
#   cmake --build build --target powerflex-coordinator powerflex-worker powerflex \
#     powerflex-capture-samples
#   tests/fuzz/capture.sh build /tmp/capture
#   rm -f tests/fuzz/corpus/*_cdr/ok-* tests/fuzz/corpus/*_cdr/bad-truncated-*
#   for d in /tmp/capture/*_cdr; do cp "$d"/* "tests/fuzz/corpus/$(basename "$d")/"; done
#   cp /tmp/capture/captured_job.cdr tests/fuzz/
# then run fuzz_replay_test: every ok-* file must be accepted.
set -euo pipefail
BUILD=$(cd "${1:?usage: capture.sh BUILD_DIR OUT_DIR}" && pwd)
OUT=${2:?usage: capture.sh BUILD_DIR OUT_DIR}
SRC=$(cd "$(dirname "$0")/../.." && pwd)
CASE=capture
source "$SRC/tests/integration/lib.sh"
CAPTURE="$BUILD/tests/powerflex-capture-samples"
[ -x "$CAPTURE" ] || fail "$CAPTURE is not built"
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)

sed -e 's/^samples_per_step = .*/samples_per_step = 20/' \
    -e 's/^ensemble_size = .*/ensemble_size = 2/' \
    -e 's/^cell_dx_m = .*/cell_dx_m = 0.2/' \
    -e 's/^cell_dv_mps = .*/cell_dv_mps = 0.2/' "$SRC/configs/paper.toml" > "$TMP/job.toml"
for key in 'samples_per_step = 20' 'ensemble_size = 2' 'cell_dx_m = 0.2' 'cell_dv_mps = 0.2'; do
  grep -q "^$key" "$TMP/job.toml" || fail "could not set $key in $TMP/job.toml"
done

start capture "$CAPTURE" "${NET[@]}" --out "$OUT" --per-topic 3 --max-per-topic 6 --max-bytes 16384
CAP=$LAST_PID
sleep 2  # the capture's readers exist before anything is written (durable topics resend anyway)
start service "$COORD" --service --state-dir "$TMP/state" "${NET[@]}" --task-size 8
start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
"$PF" submit --config "$TMP/job.toml" --cycle "$SRC/data/cycle_udds.csv" --from 190 --to 196 \
  --mode flexible --job fuzz-capture "${NET[@]}" --wait --timeout 200 > "$TMP/submit.log" 2>&1 ||
  fail "submit exited with $? ($(tail -3 "$TMP/submit.log"))"
sleep 1
pf_stop_pids "$CAP"
cat "$TMP/capture.log"
# Requests of another job: a submit and a cancel (the other topics' samples of that job would
# not belong to the captured job the message targets know).
start capture-requests "$CAPTURE" "${NET[@]}" --out "$OUT" --only job_request --per-topic 3
CAP=$LAST_PID
sleep 2
"$PF" submit --config "$SRC/configs/paper.toml" --cycle "$SRC/data/cycle_udds.csv" --from 0 --to 600 \
  --mode flexible --job fuzz-cancel "${NET[@]}" > "$TMP/submit-cancel.log" 2>&1 ||
  fail "submit of fuzz-cancel exited with $? ($(tail -3 "$TMP/submit-cancel.log"))"
"$PF" jobs --cancel fuzz-cancel "${NET[@]}" --connect-timeout 20 > "$TMP/cancel.log" 2>&1 ||
  fail "cancel exited with $? ($(tail -3 "$TMP/cancel.log"))"
sleep 1
pf_stop_pids "$CAP"
cat "$TMP/capture-requests.log"

job=$(ls "$OUT"/job_spec_cdr/ok-job-*.cdr 2>/dev/null | head -1)
[ -n "$job" ] || fail "no JobSpec captured"
cp "$job" "$OUT/captured_job.cdr"
for d in "$OUT"/*_cdr; do
  first=$(ls "$d"/ok-*.cdr | head -1)
  name=$(basename "$first" .cdr)
  size=$(stat -c %s "$first")
  head -c $(( size / 2 )) "$first" > "$d/bad-truncated-${name#ok-}.cdr"
done
echo "captured into $OUT: $(ls "$OUT"/*_cdr | grep -c cdr) files"
