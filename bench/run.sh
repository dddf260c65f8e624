#!/usr/bin/env bash
# All benchmarks of docs/performance.md in one run, side by side on the same machine: the
# Google Benchmark kernels (build/bench/powerflex_bench), the whole job in-process (powerflex
# solve --method adp) with the default fit rule and with the stall rule, the same job with the
# local coordinator and 1 and 2 one-thread workers (plus a controller driving the 2-worker
# job's models), and flexible DP for the memory comparison. Prints a table and writes JSON
# (bench/report.py; keys in docs/performance.md).
#
#   bench/run.sh [--quick] [--out FILE] [--build DIR]
#
# Full: whole UDDS (data/cycle_udds.csv, 1369 steps) for the jobs (four jobs of about 3
# minutes each on 2 cores with the default fit rule: whole_udds_inprocess_s), UDDS 190-250 s
# for the DP memory comparison.
# --quick: UDDS 190-220 s (30 steps) for everything and short kernel runs (about 2 minutes on
# 2 cores).
# Everything it starts runs on an isolated DDS domain and topic prefix and is stopped on exit.
set -euo pipefail
CALLER=$(pwd)
cd "$(dirname "$0")/.."
ROOT=$(pwd)
source "$ROOT/deploy/lib/procs.sh"  # pf_stop_pids; OMP_WAIT_POLICY
BUILD=$ROOT/build
OUT=bench-results.json
QUICK=0
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1; shift ;;
    --out) [ $# -ge 2 ] || { echo "bench/run.sh: --out needs a file" >&2; exit 2; }; OUT=$2; shift 2 ;;
    --build) [ $# -ge 2 ] || { echo "bench/run.sh: --build needs a directory" >&2; exit 2; }; BUILD=$2; shift 2 ;;
    -h|--help) sed -n 2,15p "$0"; exit 0 ;;
    *) echo "bench/run.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$OUT" in /*) ;; *) OUT=$CALLER/$OUT ;; esac
CYCLE=$ROOT/data/cycle_udds.csv
CONFIG=$ROOT/configs/paper.toml
if [ "$QUICK" = 1 ]; then
  WINDOW=(--from 190 --to 220); DPWINDOW=(--from 190 --to 220); MINTIME=0.1
else
  WINDOW=(); DPWINDOW=(--from 190 --to 250); MINTIME=0.5
fi
for tool in python3 /usr/bin/time; do
  command -v "$tool" >/dev/null || { echo "bench/run.sh: $tool is missing (deploy/install-deps.sh)" >&2; exit 1; }
done
if [ ! -f "$BUILD/build.ninja" ] && [ ! -f "$BUILD/Makefile" ]; then
  cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
echo "== build (powerflex_bench powerflex powerflex-coordinator powerflex-worker powerflex-controller)" >&2
cmake --build "$BUILD" --target powerflex_bench powerflex_fit_problem powerflex_target_problem powerflex powerflex-coordinator \
  powerflex-worker powerflex-controller >/dev/null

TMP=$(mktemp -d -t pf-bench-XXXXXX)
PIDS=()
CTRL=
cleanup() {
  # The controller runs under /usr/bin/time, which ignores SIGINT: stop time's child.
  local ctrl_child=
  if [ -n "$CTRL" ]; then ctrl_child=$(pgrep -P "$CTRL" || true); fi
  pf_stop_pids "${PIDS[@]}" $ctrl_child
  for p in "${PIDS[@]}" $CTRL; do wait "$p" 2>/dev/null || true; done
  PIDS=()
  CTRL=
}
trap 'cleanup; rm -rf "$TMP"' EXIT
trap 'exit 130' INT TERM
TIME=/usr/bin/time
now() { date +%s.%N; }
echo "$QUICK" > "$TMP/quick"

# Three repetitions of each: the report takes each benchmark's median, so one run disturbed by
# the shared machine does not make a figure (docs/performance.md, "Machine").
echo "== kernels (Google Benchmark, min time ${MINTIME} s, 3 repetitions, medians)" >&2
"$BUILD/bench/powerflex_bench" --benchmark_min_time="$MINTIME" --benchmark_repetitions=3 \
  --benchmark_out="$TMP/kernels.json" --benchmark_out_format=json >&2

# The fit's peer: step 15 of UDDS 190-220 s (paper.toml) as a problem file with powerflex's
# times on it, then SciPy's least_squares(method="lm") to the same training RMSE, one thread.
echo "== fit peer: SciPy least_squares (MINPACK LM) on one step's fit" >&2
"$BUILD/bench/powerflex_fit_problem" "$CONFIG" "$CYCLE" 190 220 15 "$TMP/fit_problem.json" 2> "$TMP/fit_problem.log" || {
  echo "bench/run.sh: powerflex_fit_problem failed ($TMP/fit_problem.log):" >&2; tail -5 "$TMP/fit_problem.log" >&2; exit 1; }
# Debian's interpreter, for Debian's python3-scipy (deploy/install-deps.sh).
/usr/bin/python3 -c "import scipy" 2>/dev/null || {
  echo "bench/run.sh: /usr/bin/python3 has no scipy (deploy/install-deps.sh installs python3-scipy)" >&2; exit 1; }
/usr/bin/python3 "$ROOT/bench/fit_peer.py" "$TMP/fit_problem.json" "$TMP/fit_peer.json" --threads 1 >&2

# The Bellman kernel's peer: the kernel benchmarks' step as a problem file with powerflex's
# kernel times on it, then the same targets in PyTorch (float64 and float32, batched and
# chunked, 1 and 2 threads). Optional: python3-torch comes with deploy/install-deps.sh --peers.
echo "== kernel peer: the Bellman targets in PyTorch" >&2
if /usr/bin/python3 -c "import torch" 2>/dev/null; then
  mkdir -p "$TMP/target_problem"
  "$BUILD/bench/powerflex_target_problem" "$TMP/target_problem" 2> "$TMP/target_problem.log" || {
    echo "bench/run.sh: powerflex_target_problem failed ($TMP/target_problem.log):" >&2; tail -5 "$TMP/target_problem.log" >&2; exit 1; }
  /usr/bin/python3 "$ROOT/bench/target_peer.py" "$TMP/target_problem" "$TMP/torch_peer.json" >&2
  rm -f "$TMP"/target_problem/*.f64 "$TMP"/target_problem/*.u8
else
  echo "bench/run.sh: /usr/bin/python3 has no PyTorch (deploy/install-deps.sh --peers): kernel_vs_torch stays null" >&2
fi

# The stall rule's config: paper.toml with adp.stall_rmse_tol_g = 1e-3 (docs/performance.md).
sed "s/^stall_rmse_tol_g = .*/stall_rmse_tol_g = 1e-3  # the stall rule (kStallTolG in bench\/kernels_bench.cc)/" "$CONFIG" > "$TMP/stall.toml"
grep -q '^stall_rmse_tol_g = 1e-3' "$TMP/stall.toml" || {
  echo "bench/run.sh: could not set adp.stall_rmse_tol_g in a copy of $CONFIG" >&2; exit 1; }

for rule in default stall; do
  cfg=$CONFIG; [ "$rule" = stall ] && cfg=$TMP/stall.toml
  echo "== job in-process ($rule fit rule): powerflex solve --method adp ${WINDOW[*]}" >&2
  s=$(now)
  $TIME -f "%M" -o "$TMP/rss_solve_$rule" "$BUILD/tools/powerflex" solve --config "$cfg" \
    --cycle "$CYCLE" "${WINDOW[@]}" --mode flexible --method adp --out "$TMP/adp_$rule" --quiet >&2
  echo "$s $(now)" > "$TMP/time_solve_$rule"
done

echo "== DP on ${DPWINDOW[*]} (memory), ADP on the same window" >&2
$TIME -f "%M" -o "$TMP/rss_dp" "$BUILD/tools/powerflex" solve --config "$CONFIG" --cycle "$CYCLE" \
  "${DPWINDOW[@]}" --mode flexible --method dp --out "$TMP/dp" --quiet >&2 || [ $? -eq 3 ]
if [ "$QUICK" = 1 ]; then
  cp -r "$TMP/adp_default" "$TMP/adpmem"
else
  "$BUILD/tools/powerflex" solve --config "$CONFIG" --cycle "$CYCLE" "${DPWINDOW[@]}" \
    --mode flexible --method adp --out "$TMP/adpmem" --quiet >&2
fi

for W in 1 2; do
  echo "== job with the coordinator and $W one-thread worker(s)" >&2
  DOMAIN=$(( ($$ % 100) + 120 + W ))
  PREFIX="pfbench$$w$W"
  for i in $(seq "$W"); do
    # Not under /usr/bin/time: it ignores SIGINT, so the stop would never reach the worker.
    # Its peak RSS is read from /proc (VmHWM) before it is stopped.
    "$BUILD/worker/powerflex-worker" --id "w$i" --threads 1 \
      --domain "$DOMAIN" --prefix "$PREFIX" > "$TMP/w$W-$i.log" 2>&1 &
    PIDS+=("$!")
  done
  if [ "$W" = 2 ]; then
    # A controller drives the cycle with the job's models and exits (its peak RSS).
    $TIME -f "%M" -o "$TMP/rss_controller" "$BUILD/controller/powerflex-controller" \
      --job "bench-w$W" --out "$TMP/ctrl" --domain "$DOMAIN" --prefix "$PREFIX" \
      --timeout 7200 > "$TMP/ctrl.log" 2>&1 &
    CTRL=$!
  fi
  sleep 1
  s=$(now)
  $TIME -f "%M" -o "$TMP/rss_c$W" "$BUILD/coordinator/powerflex-coordinator" --config "$CONFIG" --threads "$(nproc)" \
    --cycle "$CYCLE" "${WINDOW[@]}" --mode flexible --job "bench-w$W" --job-dir "$TMP/job$W" \
    --domain "$DOMAIN" --prefix "$PREFIX" --exit-when-done --quiet 2> "$TMP/coord$W.log" || {
      echo "bench/run.sh: the coordinator failed ($TMP/coord$W.log):" >&2; tail -5 "$TMP/coord$W.log" >&2
      exit 1; }
  echo "$s $(now)" > "$TMP/time_w$W"
  i=0
  for p in "${PIDS[@]}"; do
    i=$((i + 1))
    awk '/VmHWM/ {print $2}' "/proc/$p/status" > "$TMP/rss_w$W-$i" 2>/dev/null || true
  done
  if [ -n "$CTRL" ]; then
    # The coordinator has exited; the controller already holds every model (TRANSIENT_LOCAL
    # samples reach it while the coordinator runs) or gives up after its timeout.
    wait "$CTRL" || echo "bench/run.sh: the controller exited with $? ($TMP/ctrl.log)" >&2
    CTRL=
  fi
  cleanup
done

python3 "$ROOT/bench/report.py" "$TMP" "$OUT"
