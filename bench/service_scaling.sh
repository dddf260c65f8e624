#!/usr/bin/env bash
# One training job with 1 and then 2 workers (one thread each) on this machine, side by side in
# one run: wall times, their ratio, and where the coordinator's time goes (waiting on the
# workers' targets vs its own fitting; transport = waiting minus the workers' compute time per
# worker).
#
#   bench/service_scaling.sh [BUILD_DIR] [--from S --to S] [--samples H]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=$ROOT/build
FROM=190
TO=250
H=1000
while [ $# -gt 0 ]; do
  case "$1" in
    --from) FROM=$2; shift 2 ;;
    --to) TO=$2; shift 2 ;;
    --samples) H=$2; shift 2 ;;
    *) BUILD=$1; shift ;;
  esac
done
TMP=$(mktemp -d -t pf-bench-XXXXXX)
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill -INT "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
sed -e "s/^samples_per_step = .*/samples_per_step = $H/" "$ROOT/configs/paper.toml" > "$TMP/c.toml"
for W in 1 2; do
  DOMAIN=$(( ($$ % 150) + 60 + W ))
  PREFIX="bench$$w$W"
  PIDS=()
  for i in $(seq "$W"); do
    "$BUILD/worker/powerflex-worker" --id "w$i" --threads 1 --domain "$DOMAIN" --prefix "$PREFIX" \
      > "$TMP/w$W-$i.log" 2>&1 &
    PIDS+=("$!")
  done
  sleep 1
  start=$(date +%s.%N)
  "$BUILD/coordinator/powerflex-coordinator" --config "$TMP/c.toml" --cycle "$ROOT/data/cycle_udds.csv" \
    --from "$FROM" --to "$TO" --mode flexible --job "bench-w$W" --job-dir "$TMP/job$W" \
    --domain "$DOMAIN" --prefix "$PREFIX" --exit-when-done --quiet 2> "$TMP/coord$W.log"
  end=$(date +%s.%N)
  echo "$start $end" > "$TMP/time$W"
  cleanup
done
python3 - "$TMP" <<'PY'
import json, sys
tmp = sys.argv[1]
rows = {}
for w in (1, 2):
    s = json.load(open(f"{tmp}/job{w}/summary.json"))
    rows[w] = s
    wait = s["targets_wait_s"]; fit = s["fit_s"]; comp = s["workers_compute_s"]
    transport = max(0.0, wait - comp / w)
    print(f"{w} worker(s): train {s['train_wall_s']:.1f} s = targets wait {wait:.1f} s + fit {fit:.1f} s; "
          f"workers' compute {comp:.1f} s; transport/dispatch {transport:.1f} s "
          f"({100*transport/s['train_wall_s']:.1f} % of the coordinator's time), digest {s['model_digest'][:12]}")
r = rows[1]["train_wall_s"] / rows[2]["train_wall_s"]
print(f"two_workers_speedup = {r:.2f} (targets only: {rows[1]['targets_wait_s']/rows[2]['targets_wait_s']:.2f})")
print("same models:", rows[1]["model_digest"] == rows[2]["model_digest"])
PY
rm -rf "$TMP"
