#!/usr/bin/env bash
# The service on this machine with 1 and then 2 one-thread workers, side by side in one run
# (the fits on the workers, the coordinator only scheduling):
#   - one job of configs/paper.toml (one network per step): its wall time with 1 and 2
#     workers (two_workers_speedup) and where the time goes (targets, fits, transport);
#   - one job with an ensemble of 2 networks per step (adp.ensemble_size = 2), whose members
#     are fitted on different workers at once (ensemble2_two_workers_speedup, goal >= 1.6);
#   - four 30-step jobs submitted at once to the training service (powerflex-coordinator
#     --service --max-running 4): steps trained per second with 2 workers against 1
#     (jobs4_two_workers_throughput_ratio, goal >= 1.8).
# Every pair must give the same models with 1 and 2 workers (model_digest), else it fails.
# Prints a table and writes JSON (--out FILE; merged into FILE's object when FILE exists, so
# `--out bench-results.json` adds the keys to bench/run.sh's results).
#
#   bench/service_scaling.sh [--build DIR] [--from S --to S] [--samples H] [--out FILE]
set -euo pipefail
CALLER=$(pwd)
cd "$(dirname "$0")/.."
ROOT=$(pwd)
source "$ROOT/deploy/lib/procs.sh"  # pf_stop_pids; OMP_WAIT_POLICY
BUILD=$ROOT/build
FROM=190
TO=220
H=1000
OUT=
while [ $# -gt 0 ]; do
  case "$1" in
    --from) FROM=$2; shift 2 ;;
    --to) TO=$2; shift 2 ;;
    --samples) H=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --build) BUILD=$2; shift 2 ;;
    -h|--help) sed -n 2,13p "$0"; exit 0 ;;
    *) echo "bench/service_scaling.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [ -n "$OUT" ]; then case "$OUT" in /*) ;; *) OUT=$CALLER/$OUT ;; esac; fi
TMP=$(mktemp -d -t pf-bench-XXXXXX)
PIDS=()
cleanup() { pf_stop_pids "${PIDS[@]}"; PIDS=(); }
trap 'cleanup; rm -rf "$TMP"' EXIT
sed -e "s/^samples_per_step = .*/samples_per_step = $H/" "$ROOT/configs/paper.toml" > "$TMP/single.toml"
sed -e "s/^ensemble_size = .*/ensemble_size = 2/" "$TMP/single.toml" > "$TMP/ensemble2.toml"
grep -q '^ensemble_size = 2' "$TMP/ensemble2.toml" || { echo "could not set ensemble_size" >&2; exit 1; }
run=0
# start_workers N LOG_PREFIX: N one-thread workers on $DOMAIN / $PREFIX (pids in PIDS).
start_workers() {
  local i
  for i in $(seq "$1"); do
    "$BUILD/worker/powerflex-worker" --id "w$i" --threads 1 --domain "$DOMAIN" --prefix "$PREFIX" \
      > "$TMP/$2-$i.log" 2>&1 &
    PIDS+=("$!")
  done
}
for CASE in single ensemble2; do
  for W in 1 2; do
    run=$(( run + 1 ))
    DOMAIN=$(( ($$ % 100) + 100 + run ))
    PREFIX="bench$$r$run"
    start_workers "$W" "$CASE-w$W"
    echo "== $CASE job, $W one-thread worker(s)" >&2
    "$BUILD/coordinator/powerflex-coordinator" --config "$TMP/$CASE.toml" \
      --cycle "$ROOT/data/cycle_udds.csv" --from "$FROM" --to "$TO" --mode flexible \
      --job "bench-$CASE-w$W" --job-dir "$TMP/$CASE-$W" --domain "$DOMAIN" --prefix "$PREFIX" \
      --exit-when-done --quiet 2> "$TMP/$CASE-coord$W.log" ||
      { echo "the coordinator failed ($TMP/$CASE-coord$W.log):" >&2; tail -5 "$TMP/$CASE-coord$W.log" >&2; exit 1; }
    cleanup
  done
done
# Four jobs at once through the service: windows of 30 steps each.
JOBS4=("190 220" "220 250" "250 280" "280 310")
for W in 1 2; do
  run=$(( run + 1 ))
  DOMAIN=$(( ($$ % 100) + 100 + run ))
  PREFIX="bench$$r$run"
  start_workers "$W" "jobs4-w$W"
  "$BUILD/coordinator/powerflex-coordinator" --service --state-dir "$TMP/jobs4-$W" --max-running 4 \
    --domain "$DOMAIN" --prefix "$PREFIX" > "$TMP/jobs4-service$W.log" 2>&1 &
  PIDS+=("$!")
  echo "== four jobs at once through the service, $W one-thread worker(s)" >&2
  start=$(date +%s.%N)
  SUBMITS=()
  for j in "${JOBS4[@]}"; do
    read -r a b <<< "$j"
    "$BUILD/tools/powerflex" submit --config "$TMP/single.toml" --cycle "$ROOT/data/cycle_udds.csv" \
      --from "$a" --to "$b" --mode flexible --job "j$a" --wait --timeout 900 --quiet \
      --domain "$DOMAIN" --prefix "$PREFIX" > /dev/null 2> "$TMP/jobs4-submit$W-$a.log" &
    SUBMITS+=("$!")
  done
  for p in "${SUBMITS[@]}"; do wait "$p" || { echo "a submit failed ($TMP/jobs4-submit$W-*.log)" >&2; exit 1; }; done
  end=$(date +%s.%N)
  echo "$start $end" > "$TMP/jobs4-time$W"
  cleanup
done
python3 - "$TMP" "$OUT" "$FROM" "$TO" "$H" <<'PY'
import datetime, glob, json, os, re, sys
tmp, out, start, end, h = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5]
res = {}
for case in ("single", "ensemble2"):
    s = {w: json.load(open(f"{tmp}/{case}-{w}/summary.json")) for w in (1, 2)}
    for w in (1, 2):
        r = s[w]
        print(f"{case:9s} {w} worker(s): train {r['train_wall_s']:.2f} s = targets {r['targets_wait_s']:.2f} s"
              f" + fits {r['fit_s']:.2f} s; workers' compute: targets {r['workers_compute_s']:.2f} s,"
              f" fits {r['workers_fit_compute_s']:.2f} s; digest {r['model_digest'][:12]}")
    if s[1]["model_digest"] != s[2]["model_digest"]:
        sys.exit(f"{case}: the models differ between 1 and 2 workers")
    res[case] = s
single, ens = res["single"], res["ensemble2"]
jobs4 = {}
for w in (1, 2):
    t0, t1 = map(float, open(f"{tmp}/jobs4-time{w}").read().split())
    sums = {os.path.basename(os.path.dirname(p)): json.load(open(p))
            for p in glob.glob(f"{tmp}/jobs4-{w}/jobs/*/summary.json")}
    if len(sums) != 4:
        sys.exit(f"jobs4 with {w} worker(s): {len(sums)} of 4 jobs finished")
    steps = sum(s["steps"] for s in sums.values())
    cpu = None
    queued, started, trained = {}, {}, {}
    stamp = lambda line: datetime.datetime.strptime(line[:23], "%Y-%m-%dT%H:%M:%S.%f").timestamp()
    for line in open(f"{tmp}/jobs4-service{w}.log"):
        m = re.search(r"service stopping: .* (\d+) tasks sent, .*cpu ([0-9.]+) s", line)
        if m:
            cpu = float(m.group(2))
        for what, table in (("queued", queued), ("started", started), ("trained in", trained)):
            m = re.search(r"job (\S+) " + what, line)
            if m:
                table[m.group(1)] = stamp(line)
    # The coordinator's own time to start a job (R(N)..R(0) and their announcement): from the
    # later of its submission and the previous start to its start, in start order.
    start_s, prev = [], 0.0
    for job, t in sorted(started.items(), key=lambda kv: kv[1]):
        start_s.append(t - max(queued[job], prev))
        prev = t
    jobs4[w] = {"wall_s": t1 - t0, "steps": steps, "steps_per_s": steps / (t1 - t0),
                "service_cpu_s": cpu,
                "service_wall_s": max(trained.values()) - min(queued.values()),
                "job_start_s": sum(start_s) / len(start_s),
                "tasks_sent": sum(v["scheduler"]["tasks_sent"] for v in sums.values()),
                "digests": {k: v["model_digest"] for k, v in sums.items()}}
    print(f"jobs4     {w} worker(s): {steps} steps of 4 jobs in {t1 - t0:.2f} s, "
          f"{steps / (t1 - t0):.2f} steps/s (submission to the last model received)")
if jobs4[1]["digests"] != jobs4[2]["digests"]:
    sys.exit("jobs4: the models differ between 1 and 2 workers")
keys = {
    "service_scaling_window": f"UDDS {start}-{end} s, h = {h}, flexible",
    "two_workers_speedup": single[1]["train_wall_s"] / single[2]["train_wall_s"],
    "two_workers_targets_speedup": single[1]["targets_wait_s"] / single[2]["targets_wait_s"],
    "ensemble2_two_workers_speedup": ens[1]["train_wall_s"] / ens[2]["train_wall_s"],
    "ensemble2_two_workers_fit_speedup": ens[1]["fit_s"] / ens[2]["fit_s"],
    "ensemble2_job_one_worker_s": ens[1]["train_wall_s"],
    "ensemble2_job_two_workers_s": ens[2]["train_wall_s"],
    "jobs4_one_worker_steps_per_s": jobs4[1]["steps_per_s"],
    "jobs4_two_workers_steps_per_s": jobs4[2]["steps_per_s"],
    "jobs4_two_workers_throughput_ratio": jobs4[2]["steps_per_s"] / jobs4[1]["steps_per_s"],
    # What bench/service_model.py is calibrated on and checked against.
    "service_scaling_raw": {
        "samples_per_step": int(h),
        "single": {str(w): {k: single[w][k] for k in ("train_wall_s", "targets_wait_s", "fit_s",
                                                     "workers_compute_s", "workers_fit_compute_s",
                                                     "steps", "scheduler")} for w in (1, 2)},
        "ensemble2": {str(w): {k: ens[w][k] for k in ("train_wall_s", "targets_wait_s", "fit_s",
                                                      "workers_compute_s", "workers_fit_compute_s",
                                                      "steps", "scheduler")} for w in (1, 2)},
        "jobs4": {str(w): {k: jobs4[w][k] for k in ("wall_s", "steps", "service_cpu_s", "tasks_sent",
                                                    "service_wall_s", "job_start_s")}
                  for w in (1, 2)},
    },
}
for k in ("two_workers_speedup", "two_workers_targets_speedup", "ensemble2_two_workers_speedup",
          "ensemble2_two_workers_fit_speedup", "jobs4_two_workers_throughput_ratio"):
    print(f"{k} = {keys[k]:.2f}")
if out:
    merged = {}
    if os.path.exists(out):
        with open(out) as f:
            merged = json.load(f)
    merged.update(keys)
    with open(out + ".tmp", "w") as f:
        json.dump(merged, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(out + ".tmp", out)
    print(f"wrote {out}")
PY
