#!/usr/bin/env bash
# All benchmarks of docs/performance.md in one run, side by side: the Google Benchmark kernels
# (build/bench/powerflex_bench), the whole job in-process (powerflex solve --method adp) and
# with the local coordinator and 1 and 2 one-thread workers, and DP on the same window for the
# memory comparison. Prints a table and writes JSON.
#
#   bench/run.sh [--quick] [--out FILE] [--build DIR]
#
# Full: whole UDDS (data/cycle_udds.csv) for the jobs, UDDS 190-250 s for DP memory.
# --quick: UDDS 190-220 s for everything and short kernel runs (minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=$ROOT/build
OUT=bench-results.json
QUICK=0
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1; shift ;;
    --out) OUT=$2; shift 2 ;;
    --build) BUILD=$2; shift 2 ;;
    -h|--help) sed -n 2,10p "$0"; exit 0 ;;
    *) echo "bench/run.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
CYCLE=$ROOT/data/cycle_udds.csv
if [ "$QUICK" = 1 ]; then
  WINDOW=(--from 190 --to 220); DPWINDOW=(--from 190 --to 220); MINTIME=0.1
else
  WINDOW=(); DPWINDOW=(--from 190 --to 250); MINTIME=0.5
fi
if [ ! -f "$BUILD/build.ninja" ] && [ ! -f "$BUILD/Makefile" ]; then
  cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$BUILD" --target powerflex_bench powerflex powerflex-coordinator powerflex-worker >/dev/null

TMP=$(mktemp -d /tmp/pf-bench-XXXXXX)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for p in "${PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
  PIDS=()
}
trap 'cleanup; rm -rf "$TMP"' EXIT
TIME=/usr/bin/time

echo "== kernels (Google Benchmark)" >&2
"$BUILD/bench/powerflex_bench" --benchmark_min_time="$MINTIME" \
  --benchmark_out="$TMP/kernels.json" --benchmark_out_format=json >&2

echo "== job in-process: powerflex solve --method adp ${WINDOW[*]}" >&2
s=$(date +%s.%N)
$TIME -f "%M" -o "$TMP/rss_solve" "$BUILD/tools/powerflex" solve --cycle "$CYCLE" "${WINDOW[@]}" \
  --mode flexible --method adp --out "$TMP/adp" --quiet >&2
e=$(date +%s.%N)
echo "$s $e" > "$TMP/time_solve"

echo "== DP on ${DPWINDOW[*]} (memory), ADP on the same window" >&2
$TIME -f "%M" -o "$TMP/rss_dp" "$BUILD/tools/powerflex" solve --cycle "$CYCLE" "${DPWINDOW[@]}" \
  --mode flexible --method dp --out "$TMP/dp" --quiet >&2
if [ "$QUICK" = 1 ]; then
  cp -r "$TMP/adp" "$TMP/adpmem"
else
  "$BUILD/tools/powerflex" solve --cycle "$CYCLE" "${DPWINDOW[@]}" --mode flexible --method adp \
    --out "$TMP/adpmem" --quiet >&2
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
  sleep 1
  s=$(date +%s.%N)
  $TIME -f "%M" -o "$TMP/rss_c$W" "$BUILD/coordinator/powerflex-coordinator" --cycle "$CYCLE" \
    "${WINDOW[@]}" --mode flexible --job "bench-w$W" --job-dir "$TMP/job$W" \
    --domain "$DOMAIN" --prefix "$PREFIX" --exit-when-done --quiet 2> "$TMP/coord$W.log"
  e=$(date +%s.%N)
  echo "$s $e" > "$TMP/time_w$W"
  i=0
  for p in "${PIDS[@]}"; do
    i=$((i + 1))
    awk '/VmHWM/ {print $2}' "/proc/$p/status" > "$TMP/rss_w$W-$i" 2>/dev/null || true
  done
  cleanup
done

python3 - "$TMP" "$OUT" "$QUICK" <<'PY'
import json, os, platform, sys
tmp, out, quick = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
k = {b["name"].split("/")[0]: b for b in json.load(open(f"{tmp}/kernels.json"))["benchmarks"]}
def wall(name):
    s, e = map(float, open(f"{tmp}/{name}").read().split()); return e - s
def rss(name):
    try: return int(open(f"{tmp}/{name}").read().split()[-1]) * 1024
    except Exception: return None
cpu = "unknown"
for line in open("/proc/cpuinfo"):
    if line.startswith("model name"): cpu = line.split(":", 1)[1].strip(); break
flags = open("/proc/cpuinfo").read()
adp = json.load(open(f"{tmp}/adp/summary.json"))
dp = json.load(open(f"{tmp}/dp/summary.json"))
adpmem = json.load(open(f"{tmp}/adpmem/summary.json"))
jobs = {w: json.load(open(f"{tmp}/job{w}/summary.json")) for w in (1, 2)}
fits = [float(l.split(",")[12]) for l in open(f"{tmp}/adp/fits.csv").read().splitlines()[1:]]
j1, j2 = wall("time_w1"), wall("time_w2")
s2 = jobs[2]
transport = max(0.0, s2["targets_wait_s"] - s2["workers_compute_s"] / 2) / s2["train_wall_s"]
r = {
  "quick": quick,
  "window": "UDDS 190-220 s" if quick else "UDDS whole cycle",
  "kernel_isa": k["BM_NetFloat"].get("label", ""),
  "kernel_cand_per_s": k["BM_KernelFloat"]["cand_per_s"],
  "kernel_2threads_cand_per_s": k["BM_KernelFloat2Threads"]["cand_per_s"],
  "scalar_cand_per_s": k["BM_KernelScalar"]["cand_per_s"],
  "previous_kernel_cand_per_s": k["BM_KernelReference"]["cand_per_s"],
  "double_kernel_cand_per_s": k["BM_KernelDouble"]["cand_per_s"],
  "kernel_vs_scalar": k["BM_KernelFloat"]["cand_per_s"] / k["BM_KernelScalar"]["cand_per_s"],
  "kernel_vs_previous": k["BM_KernelFloat"]["cand_per_s"] / k["BM_KernelReference"]["cand_per_s"],
  "float_vs_double_speedup": k["BM_KernelFloat"]["cand_per_s"] / k["BM_KernelDouble"]["cand_per_s"],
  "kernel_matmul_flops": k["BM_NetMatmulOnly"]["flops"],
  "gemm_flops": k["BM_GemmFloatAvx2"]["flops"],
  "kernel_gemm_fraction": k["BM_NetMatmulOnly"]["flops"] / k["BM_GemmFloatAvx2"]["flops"],
  "network_with_tanh_flops": k["BM_NetFloat"]["flops"],
  "float_vs_double_max_target_error_g": k["BM_KernelFloat"]["max_err_g"],
  "fit_ms_per_step": {"warm_start": k["BM_FitWarm"]["cpu_time"], "cold_start": k["BM_FitCold"]["cpu_time"],
                      "warm_iterations": k["BM_FitWarm"]["iterations"], "cold_iterations": k["BM_FitCold"]["iterations"],
                      "job_mean": 1e3 * sum(fits) / max(1, len(fits))},
  "gram_dots_us": k["BM_GramDots"]["cpu_time"], "gram_syrk_us": k["BM_GramSyrk"]["cpu_time"],
  "reachable_ms_per_step": k["BM_ReachablePerStep"]["ms_per_step"],
  "job_inprocess_s": wall("time_solve"),
  "job_inprocess_steps": adp["steps"],
  "job_one_worker_s": j1,
  "job_two_workers_s": j2,
  "two_workers_speedup": j1 / j2,
  "two_workers_targets_speedup": jobs[1]["targets_wait_s"] / jobs[2]["targets_wait_s"],
  "transport_share": transport,
  "coordinator_fit_share": s2["fit_s"] / s2["train_wall_s"],
  "same_models_1_2_workers_inprocess": jobs[1]["model_digest"] == jobs[2]["model_digest"] == adp["model_digest"],
  "controller_decision_p50_us": k["BM_ControllerDecide"]["p50_us"],
  "controller_decision_p99_us": k["BM_ControllerDecide"]["p99_us"],
  "adp_memory_bytes": adpmem["value_memory_bytes"],
  "dp_memory_bytes": dp["value_memory_bytes"],
  "adp_vs_dp_memory_ratio": adpmem["value_memory_bytes"] / dp["value_memory_bytes"],
  "peak_rss_bytes": {"solve_adp": rss("rss_solve"), "solve_dp": rss("rss_dp"),
                     "coordinator": rss("rss_c2"), "worker": rss("rss_w2-1")},
  "machine": {"cores": os.cpu_count(), "cpu_model": cpu, "avx2": " avx2" in flags,
              "avx512f": " avx512f" in flags, "load_average": os.getloadavg()},
}
json.dump(r, open(out, "w"), indent=2)
rows = [
  ("kernel vs scalar", f"{r['kernel_vs_scalar']:.1f}x", ">= 10x"),
  ("kernel vs previous kernel", f"{r['kernel_vs_previous']:.1f}x", ""),
  ("kernel matmul / GEMM rate", f"{r['kernel_gemm_fraction']:.2f} ({r['kernel_matmul_flops']/1e9:.1f} / {r['gemm_flops']/1e9:.1f} GFLOP/s)", ">= 0.5"),
  ("float vs double max target error", f"{r['float_vs_double_max_target_error_g']:.2e} g", ""),
  ("fit ms/step warm / cold", f"{r['fit_ms_per_step']['warm_start']:.0f} / {r['fit_ms_per_step']['cold_start']:.0f}", ""),
  ("reachable ms/step", f"{r['reachable_ms_per_step']:.1f}", ""),
  (f"job in-process ({r['window']}, {r['job_inprocess_steps']} steps)", f"{r['job_inprocess_s']:.1f} s", "< 60 s (whole UDDS)"),
  ("job 1 / 2 workers", f"{j1:.1f} / {j2:.1f} s", ""),
  ("two workers speedup", f"{r['two_workers_speedup']:.2f}", ">= 1.8"),
  ("transport share / fit share (2 workers)", f"{transport:.3f} / {r['coordinator_fit_share']:.3f}", ""),
  ("controller decision p50 / p99", f"{r['controller_decision_p50_us']:.0f} / {r['controller_decision_p99_us']:.0f} us", "p99 < 100 us"),
  ("ADP / DP value memory", f"{r['adp_vs_dp_memory_ratio']:.2e}", ""),
]
w = max(len(a) for a, _, _ in rows)
for a, b, c in rows: print(f"{a:<{w}}  {b:<34} {c}")
print(f"machine: {r['machine']['cores']} cores, {cpu}, load {r['machine']['load_average'][0]:.1f}; wrote {out}")
PY
