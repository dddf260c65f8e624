#!/usr/bin/env bash
# The long-running training service with real processes (powerflex-coordinator --service, two
# workers, `powerflex submit` and `powerflex jobs`). Every job's models must be the bits of
# `powerflex solve` (model_digest), whatever else the service does at the same time.
#
#   training_service_test.sh BUILD_DIR SOURCE_DIR CASE
#   CASE: jobs     three jobs (flexible, fixed, an ensemble of 3) submitted at once, in
#                  random order, all started before a worker joins, then trained side by
#                  side; `powerflex jobs` lists them done; a worker is SIGKILLed while it
#                  holds tasks of two jobs (a third worker joins)
#         refuse   a submit with no service says so (exit 1); a job beyond the service's
#                  --max-steps is refused with the bound named
#                  (exit 2), a full queue refuses with --max-queued named, and the jobs taken
#                  are trained undisturbed
#         restart  four jobs queued (--max-running 1); the service is SIGKILLed mid-way and
#                  restarted on the same state directory: every job finishes, bit-identical,
#                  and the finished ones are served again
#         online   powerflex-controller --online drives UDDS 180-300 s with 40 s horizons renewed
#                  every 20 s on a clock 2x real time while a worker is SIGKILLed: it finishes,
#                  every step is decided by the newest complete set that covers it (or the
#                  fallback, counted), and two intermediate horizons' models are `powerflex
#                  solve`'s with the zero-cost boxes widened to the terminal set
#         retain   --retain-finished 1: three jobs one after the other; a worker drops each job
#                  once it ended, the service retires each older one (its writers deleted), a
#                  late worker finds the writers of the job still served and receives nothing
#                  of it (they moved to the served partition when it ended), a new submit of a retired
#                  job serves it again (bit-identical, from its checkpoints), a restart serves
#                  only the finished job submitted last, and the workers end holding no job
#         cancel   a job cancelled with `powerflex jobs --cancel` ends cancelled (and stays so
#                  after a restart); the other job trains undisturbed; cancelling a finished
#                  or an unknown job fails and says which
set -euo pipefail
BUILD=$1
SRC=$2
CASE=$3
source "$SRC/tests/integration/lib.sh"

sed -e 's/^samples_per_step = .*/samples_per_step = 200/' "$SRC/configs/paper.toml" > "$TMP/small.toml"
sed -e 's/^ensemble_size = .*/ensemble_size = 3/' "$TMP/small.toml" > "$TMP/ensemble.toml"
# paper.toml's h = 1000: long enough (a few seconds) to kill or cancel mid-job. The sanitizer
# stages (tests/run.sh --sanitize, --tsan), 10 to 30 times slower, set POWERFLEX_TEST_LONG_H
# lower: the same code paths, still long enough to be caught mid-job.
sed -e "s/^samples_per_step = .*/samples_per_step = ${POWERFLEX_TEST_LONG_H:-1000}/" \
  "$SRC/configs/paper.toml" > "$TMP/long.toml"
CYCLE=(--cycle "$SRC/data/cycle_udds.csv")
# Job specs: id config from to mode
JOBS_A=("fa small 190 200 flexible" "xb small 200 210 fixed" "ec ensemble 190 200 flexible")

inproc() {  # inproc ID CONFIG FROM TO MODE -> $TMP/inproc-ID
  "$PF" solve --config "$TMP/$2.toml" "${CYCLE[@]}" --from "$3" --to "$4" --mode "$5" \
    --method adp --out "$TMP/inproc-$1" --quiet --threads 2 > /dev/null
}
submit() {  # submit ID CONFIG FROM TO MODE [ARGS...]: in the background, log submit-ID.log
  local id=$1 cfg=$2 from=$3 to=$4 mode=$5; shift 5
  start "submit-$id" "$PF" submit --config "$TMP/$cfg.toml" "${CYCLE[@]}" --from "$from" --to "$to" \
    --mode "$mode" --job "$id" "${NET[@]}" --json "$@"
}
submit_digest() {  # the model_digest of submit-ID.log's summary
  python3 - "$TMP/submit-$1.log" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    line = line.strip()
    if line.startswith("{"):
        e = json.loads(line)
        if e.get("event") == "summary":
            print(e.get("summary", {}).get("model_digest", ""))
PY
}
expect_job_done() {  # expect_job_done ID STATE_DIR: its summary.json == powerflex solve's
  wait_for_file "$2/jobs/$1/summary.json" 240
  expect_same_models "$2/jobs/$1" "$TMP/inproc-$1"
}
# run_rc NAME CMD...: runs CMD in the foreground, stderr in $TMP/NAME.err (shown), its exit
# code in RC (the script's `set -e` kept).
run_rc() {
  local name=$1; shift
  set +e
  "$@" > /dev/null 2> "$TMP/$name.err"
  RC=$?
  set -e
  cat "$TMP/$name.err"
}
service() {  # service NAME [ARGS...]
  local name=$1; shift
  start "$name" "$COORD" --service --state-dir "$TMP/state" "${NET[@]}" "$@"
  SVC=$LAST_PID
}

case "$CASE" in
  jobs)
    for spec in "${JOBS_A[@]}"; do inproc $spec; done
    # Submitted at once, in a random order, before the service is up: each submitter waits
    # for it. The service starts with no worker, so no job can finish (its Bellman targets
    # come from workers only) until all three have started: a service that ran them one at a
    # time would start only one, and the wait below fails. (Before, the workers were up first
    # and the test read the log's order; under CI's load one request came 0.6 s after the
    # others, when a 10-step job had already finished.)
    mapfile -t order < <(printf '%s\n' "${JOBS_A[@]}" | shuf)
    SUBMITS=()
    for spec in "${order[@]}"; do submit $spec --wait --timeout 200; SUBMITS+=("$LAST_PID"); done
    sleep 3
    service service
    for spec in "${JOBS_A[@]}"; do
      read -r id _ <<< "$spec"
      wait_for_log "$TMP/service.log" "job $id started" 60
    done
    ! grep -q "job [a-z]* trained in" "$TMP/service.log" || fail "a job finished with no worker"
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"; W1=$LAST_PID
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
    for p in "${SUBMITS[@]}"; do wait "$p" || fail "a submit exited with $?"; done
    for spec in "${JOBS_A[@]}"; do
      read -r id _ <<< "$spec"
      expect_job_done "$id" "$TMP/state"
      [ "$(submit_digest "$id")" = "$(json "$TMP/inproc-$id/summary.json" model_digest)" ] ||
        fail "the models $id's submitter received differ from powerflex solve's"
    done
    "$PF" jobs "${NET[@]}" > "$TMP/jobs.txt"
    cat "$TMP/jobs.txt"
    for id in fa xb ec; do grep -Eq "^$id +done, " "$TMP/jobs.txt" || fail "powerflex jobs does not list $id done"; done
    # A worker killed while it holds tasks of two jobs: long jobs, w1 killed once both have
    # steps done, a third worker joins.
    inproc la long 190 210 flexible
    inproc lb long 220 240 flexible
    submit la long 190 210 flexible --wait --timeout 300; SA=$LAST_PID
    submit lb long 220 240 flexible --wait --timeout 300; SB=$LAST_PID
    wait_for_fits "$TMP/state/jobs/la/fits.csv" 2 120
    wait_for_fits "$TMP/state/jobs/lb/fits.csv" 2 120
    kill9 "$W1"
    echo "killed w1 with jobs la and lb in training"
    start worker-3 "$WORKER" --id w3 --threads 1 "${NET[@]}"
    wait "$SA" || fail "submit la exited with $?"
    wait "$SB" || fail "submit lb exited with $?"
    expect_job_done la "$TMP/state"
    expect_job_done lb "$TMP/state"
    grep -q "worker w1 lost" "$TMP/service.log" || fail "w1's loss was not seen"
    ;;
  refuse)
    inproc ok small 190 200 flexible
    # No service yet: the submit says so, naming the domain and prefix, and exits 1.
    run_rc early "$PF" submit --config "$TMP/small.toml" "${CYCLE[@]}" --from 190 --to 200 --job early \
      "${NET[@]}" --connect-timeout 2
    [ $RC -eq 1 ] || fail "a submit with no service: exit $RC, expected 1"
    grep -q "no training service on domain $DOMAIN, prefix '$PREFIX' within 2 s" "$TMP/early.err" ||
      fail "the submit did not say that no service answered"
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
    service service --max-steps 20 --max-queued 1 --max-running 1
    run_rc big "$PF" submit --config "$TMP/small.toml" "${CYCLE[@]}" --from 190 --to 250 --job big "${NET[@]}"
    [ $RC -eq 2 ] || fail "a job beyond --max-steps: exit $RC, expected 2"
    grep -q "refused: steps of the cycle = 60 exceeds Limits.max_steps = 20" "$TMP/big.err" ||
      fail "the refusal does not name the bound"
    # One long job running, one queued: the next is refused, naming --max-queued.
    submit run long 190 210 flexible
    wait "$LAST_PID" || fail "submit run exited with $?"
    submit queued small 200 210 flexible
    wait "$LAST_PID" || fail "submit queued exited with $?"
    run_rc full "$PF" submit --config "$TMP/small.toml" "${CYCLE[@]}" --from 190 --to 200 --job ok "${NET[@]}"
    if [ $RC -eq 2 ]; then
      grep -q "service full: 1 jobs running (--max-running 1) and 1 queued (--max-queued 1)" "$TMP/full.err" ||
        fail "no --max-queued in the refusal"
    else
      # The long job may have finished already and the queued one started: then ok is taken.
      [ $RC -eq 0 ] || fail "submit ok: exit $RC"
      echo "(the queue had room again; ok was taken)"
    fi
    # The service is undisturbed: a valid job still trains bit-identically.
    wait_for_file "$TMP/state/jobs/run/summary.json" 240
    "$PF" submit --config "$TMP/small.toml" "${CYCLE[@]}" --from 190 --to 200 --job ok "${NET[@]}" \
      --wait --timeout 200 --quiet || fail "submit ok --wait failed"
    expect_job_done ok "$TMP/state"
    kill -0 "$SVC" 2>/dev/null || fail "the service exited"
    ;;
  restart)
    JOBS_R=("r1 long 190 250 flexible" "r2 small 200 210 fixed" "r3 long 250 310 flexible" "r4 ensemble 190 200 flexible")
    for spec in "${JOBS_R[@]}"; do inproc $spec; done
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
    service service --max-running 1
    SUBMITS=()
    for spec in "${JOBS_R[@]}"; do submit $spec; SUBMITS+=("$LAST_PID"); done
    for p in "${SUBMITS[@]}"; do wait "$p" || fail "a submit exited with $?"; done
    # Killed in the middle of a long job, with the others queued behind it.
    mid=
    for _ in $(seq 1200); do
      for id in r1 r3; do
        f="$TMP/state/jobs/$id/fits.csv"
        if [ "$(fits_rows "$f")" -ge 5 ] && [ ! -e "$TMP/state/jobs/$id/summary.json" ]; then mid=$id; fi
      done
      [ -n "$mid" ] && break
      sleep 0.1
    done
    [ -n "$mid" ] || fail "no long job was caught mid-way"
    kill9 "$SVC"
    done_before=$(find "$TMP/state/jobs" -name summary.json | wc -l)
    echo "killed the service during $mid ($(fits_rows "$TMP/state/jobs/$mid/fits.csv") steps done, $done_before jobs finished)"
    [ "$done_before" -lt 4 ] || fail "every job finished before the kill"
    service service-2 --max-running 2
    for spec in "${JOBS_R[@]}"; do read -r id _ <<< "$spec"; expect_job_done "$id" "$TMP/state"; done
    grep -q "job $mid started: .* steps from checkpoints" "$TMP/service-2.log" ||
      fail "$mid did not resume from its checkpoints"
    # Restarted again: everything is finished, and served again.
    kill9 "$SVC"
    service service-3
    for id in r1 r2 r3 r4; do wait_for_log "$TMP/service-3.log" "job $id served again" 60; done
    "$PF" jobs "${NET[@]}" > "$TMP/jobs.txt"
    cat "$TMP/jobs.txt"
    for id in r1 r2 r3 r4; do grep -Eq "^$id +done, " "$TMP/jobs.txt" || fail "$id is not done after the restart"; done
    ;;
  retain)
    JOBS_T=("ta small 190 200 flexible" "tb small 200 210 fixed" "tc small 210 220 flexible")
    for spec in "${JOBS_T[@]}"; do inproc $spec; done
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"; W1=$LAST_PID
    service service --retain-finished 1
    for spec in "${JOBS_T[@]}"; do
      read -r id _ <<< "$spec"
      submit $spec --wait --timeout 200
      wait "$LAST_PID" || fail "submit $id exited with $?"
      expect_job_done "$id" "$TMP/state"
      [ "$(submit_digest "$id")" = "$(json "$TMP/inproc-$id/summary.json" model_digest)" ] ||
        fail "the models $id's submitter received differ from powerflex solve's"
    done
    # The worker dropped each job once it ended; the service retired ta when tb ended and tb
    # when tc did; tc is served.
    for id in ta tb; do
      wait_for_log "$TMP/service.log" "job $id retired: its inputs and models are no longer served" 30
      wait_for_log "$TMP/worker-1.log" "job $id retired: it ended" 30
    done
    ! grep -q "job tc retired" "$TMP/service.log" || fail "tc was retired, though it ended last"
    # A late worker finds the writers of the job served only (those of the retired ones are
    # deleted; at debug it logs the writers it finds), and receives nothing of it: tc ended, so
    # its writers are in the served partition, which a worker does not read.
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}" --log-level debug; W2=$LAST_PID
    wait_for_log "$TMP/worker-2.log" "peer writer .* on $PREFIX/job: found" 60
    sleep 3
    for topic in job reach model; do
      n=$(grep -c "peer writer .* on $PREFIX/$topic: found" "$TMP/worker-2.log" || true)
      [ "$n" = 1 ] || fail "the late worker found $n writers of $topic, expected 1 (tc's)"
    done
    ! grep -q "job t[ab] (epoch" "$TMP/worker-2.log" || fail "the late worker took a retired job"
    ! grep -q "job tc (epoch" "$TMP/worker-2.log" ||
      fail "the late worker took tc, which had ended (its writers are in the served partition)"
    "$PF" jobs "${NET[@]}" > "$TMP/jobs.txt"
    cat "$TMP/jobs.txt"
    grep -Eq "^ta +done, .*retired" "$TMP/jobs.txt" || fail "powerflex jobs does not list ta done and retired"
    # Submitted again: served again from its checkpoints, the same bits; tc is retired then.
    rm -rf "$TMP/submit-ta.log"
    submit ta small 190 200 flexible --wait --timeout 200
    wait "$LAST_PID" || fail "the second submit of ta exited with $?"
    [ "$(submit_digest ta)" = "$(json "$TMP/inproc-ta/summary.json" model_digest)" ] ||
      fail "the models of ta served again differ from powerflex solve's"
    grep -q "job ta queued to be served again" "$TMP/service.log" || fail "ta was not queued to be served again"
    wait_for_log "$TMP/service.log" "job ta served again" 30
    wait_for_log "$TMP/service.log" "job tc retired" 30
    # Restarted: the finished job submitted last is served again, the older ones are not.
    kill9 "$SVC"
    service service-2 --retain-finished 1
    wait_for_log "$TMP/service-2.log" "job tc served again" 60
    for id in ta tb; do
      grep -q "job $id not served again" "$TMP/service-2.log" || fail "$id was served again after the restart"
    done
    # A job served again from its checkpoints (ta submitted again, tc after the restart) has
    # its writers in the served partition from the start: no worker takes it up again (before,
    # each restart of the service made every worker take up and drop every job it served
    # again: the chaos soak). worker-1 took each job once, to train it; worker-2 none.
    grep -q "job tc: every step from its checkpoints" "$TMP/service-2.log" ||
      fail "the restarted service did not serve tc from its checkpoints"
    sleep 5  # for service-2's announcement of tc, out since before "served again", to arrive
    for id in ta tb tc; do
      n=$(grep -c "job $id (epoch" "$TMP/worker-1.log" || true)
      [ "$n" = 1 ] || fail "worker-1 took $id $n times, expected once (to train it)"
    done
    ! grep -q "job t[abc] (epoch" "$TMP/worker-2.log" ||
      fail "worker-2 took a job served again from its checkpoints: $(grep "job t[abc] (epoch" "$TMP/worker-2.log")"
    # Every job has ended: neither worker holds one.
    kill -INT "$W1" "$W2"
    wait "$W1" "$W2" || true
    for w in 1 2; do
      grep -q "stopping: .*; jobs held 0, " "$TMP/worker-$w.log" ||
        fail "worker-$w still holds jobs at its end: $(grep stopping "$TMP/worker-$w.log")"
    done
    ;;
  cancel)
    inproc keep small 200 210 fixed
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"
    service service
    # 300 steps, so that it is still training when the cancel comes (it is cancelled after 2;
    # under TSan a 60-step job at h = 200 ended before `powerflex jobs --cancel` had listened).
    submit gone long 190 490 flexible --wait --timeout 200; SG=$LAST_PID
    wait_for_fits "$TMP/state/jobs/gone/fits.csv" 2 120
    "$PF" jobs --cancel gone "${NET[@]}" || fail "powerflex jobs --cancel failed"
    set +e; wait "$SG"; rc=$?; set -e
    [ $rc -eq 1 ] || fail "the cancelled job's submit --wait exited $rc, expected 1"
    grep -q '"state":"cancelled"' "$TMP/submit-gone.log" || fail "the submitter did not see the cancel"
    [ -e "$TMP/state/jobs/gone/cancelled" ] || fail "no cancelled mark in the job directory"
    [ ! -e "$TMP/state/jobs/gone/summary.json" ] || fail "the cancelled job wrote a summary"
    submit keep small 200 210 fixed --wait --timeout 200
    wait "$LAST_PID" || fail "submit keep exited with $?"
    expect_job_done keep "$TMP/state"
    # A job that has ended is not cancelled, nor is one the service does not have; both say so.
    run_rc cancel-done "$PF" jobs --cancel keep "${NET[@]}"
    [ "$RC" -eq 1 ] && grep -q "job keep has already ended (done)" "$TMP/cancel-done.err" ||
      fail "cancelling a finished job: exit $RC, expected 1 and 'already ended'"
    run_rc cancel-unknown "$PF" jobs --cancel nosuch --connect-timeout 3 "${NET[@]}"
    [ "$RC" -eq 1 ] && grep -q "reports a job nosuch" "$TMP/cancel-unknown.err" ||
      fail "cancelling an unknown job: exit $RC, expected 1 and 'reports a job nosuch'"
    kill9 "$SVC"
    service service-2
    sleep 2
    "$PF" jobs "${NET[@]}" > "$TMP/jobs.txt"
    cat "$TMP/jobs.txt"
    grep -Eq "^gone +cancelled" "$TMP/jobs.txt" || fail "gone is not cancelled after a restart"
    ;;
  online)
    # kappa fixed: each horizon's job then equals `powerflex solve` of its window (a solve fits
    # kappa on its own window otherwise).
    sed -e 's/^samples_per_step = .*/samples_per_step = 200/' \
        -e 's/^in_objective = true.*/in_objective = true\nkappa_g_per_unit_soc = 290.0/' \
        "$SRC/configs/online.toml" > "$TMP/online.toml"
    grep -q "^kappa_g_per_unit_soc = 290.0" "$TMP/online.toml" || fail "could not set kappa"
    # An intermediate horizon's job (--horizon-end value): the zero-cost boxes are the terminal set.
    sed -e 's/^zero_cost_dx_m = .*/zero_cost_dx_m = [-2.0, 2.0]/' \
        -e 's/^zero_cost_dv_mps = .*/zero_cost_dv_mps = [-1.5, 1.5]/' \
        -e 's/^zero_cost_soc = .*/zero_cost_soc = [0.53, 0.67]/' "$TMP/online.toml" > "$TMP/mid.toml"
    [ "$(grep -c '^zero_cost_.* = \[-2.0, 2.0\]\|^zero_cost_.* = \[-1.5, 1.5\]\|^zero_cost_soc = \[0.53, 0.67\]' "$TMP/mid.toml")" = 3 ] ||
      fail "could not widen the zero-cost boxes"
    start worker-1 "$WORKER" --id w1 --threads 1 "${NET[@]}"; W1=$LAST_PID
    start worker-2 "$WORKER" --id w2 --threads 1 "${NET[@]}"
    service service
    start controller "$CTRL" --online --config "$TMP/online.toml" "${CYCLE[@]}" --from 180 --to 300 \
      --horizon 40 --renew 20 --time-scale 2 --job-prefix on --out "$TMP/online" "${NET[@]}"
    CT=$LAST_PID
    wait_for_log "$TMP/controller.log" "horizon 1 submitted" 120
    kill9 "$W1"
    echo "killed w1 while the controller drives"
    inproc h0 mid 180 220 flexible
    inproc h2 mid 220 260 flexible
    wait "$CT" || fail "the online controller exited with $?"
    grep -q "worker w1 lost" "$TMP/service.log" || fail "w1's loss was not seen"
    for h in 0 2; do
      wait_for_file "$TMP/state/jobs/on-h$h/summary.json" 240
      expect_same_models "$TMP/state/jobs/on-h$h" "$TMP/inproc-h$h"
    done
    python3 - "$TMP/online" <<'PY' || fail "the online drive's outputs do not hold together"
import csv, json, math, sys
d = sys.argv[1]
s = json.load(open(f"{d}/summary.json"))
for k in ("fuel_comp_g", "fallback_share", "time_to_model_p50_s", "time_to_model_p99_s", "realtime_margin"):
    assert k in s, f"summary.json has no {k}"
assert s["feasible"], s.get("reason")
# Sets that arrive after the drive's end are not waited for (a loaded machine): at least the
# first three must have come.
assert s["steps"] == 120 and s["horizons"] == 5 and s["horizons_complete"] >= 3, s
hz = {int(r["horizon"]): r for r in csv.DictReader(open(f"{d}/horizons.csv"))}
assert sorted(hz) == [0, 1, 2, 3, 4], hz
for h, r in hz.items():
    assert int(r["start_step"]) == 20 * h and int(r["steps"]) == min(40, 120 - 20 * h), r
    if int(r["first_step"]) < 0:
        assert float(r["time_to_model_s"]) < 0 and int(r["steps_driven"]) == 0, r
        continue
    assert r["service_state"] == "done", r
    assert float(r["time_to_model_s"]) > 0 and int(r["first_step"]) >= 20 * h, r
steps = list(csv.DictReader(open(f"{d}/steps.csv")))
assert len(steps) == 120
fallback = 0
used = {h: 0 for h in hz}
for t, row in enumerate(steps):
    h = int(row["horizon"])
    avail = [g for g, r in hz.items()
             if 0 <= int(r["first_step"]) <= t < int(r["start_step"]) + int(r["steps"])]
    if h < 0:
        fallback += 1
        if row["source"] == "no_models":
            assert not avail, f"step {t}: on the fallback with sets {avail} there"
        continue
    used[h] += 1
    assert row["source"] == "models"
    assert avail and h == max(avail), f"step {t}: horizon {h}, the newest there is {avail}"
assert fallback == s["fallback_steps"] == sum(s["fallback_by_reason"].values()), (fallback, s)
assert math.isclose(s["fallback_share"], fallback / 120)
for h, r in hz.items():
    assert used[h] == int(r["steps_driven"]), (h, used[h], r)
assert sum(1 for _ in open(f"{d}/trajectory.csv")) == 122
print(f"online: fuel_comp {s['fuel_comp_g']:.2f} g, {fallback} fallback steps, "
      f"time to a set p50 {s['time_to_model_p50_s']:.2f} s")
PY
    ;;
  *) fail "unknown case $CASE" ;;
esac
echo "PASS: $CASE"
