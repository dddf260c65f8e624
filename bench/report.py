#!/usr/bin/env python3
"""The table and JSON of bench/run.sh from the raw outputs of one run.

    bench/report.py RAW_DIR OUT_JSON

RAW_DIR holds what bench/run.sh wrote: kernels.json (Google Benchmark; with repetitions,
each benchmark's median aggregate is used), time_* ("start end"
in seconds), rss_* (kB, from /usr/bin/time -f %M or VmHWM), the summary.json of each job
(adp_default/, adp_stall/, dp/, adpmem/, job1/, job2/, ctrl/) and fits.csv of the in-process
jobs. A missing optional input (a process's RSS, the controller's run) gives null, never a
made-up number; a missing required one is an error naming the file.
"""
import csv
import json
import os
import sys


class ReportError(Exception):
    pass


def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise ReportError(f"{path}: {e}")


def wall(raw, name):
    path = os.path.join(raw, name)
    try:
        s, e = map(float, open(path).read().split())
    except (OSError, ValueError) as e:
        raise ReportError(f"{path}: expected 'start end' in seconds ({e})")
    return e - s


def rss_bytes(raw, name):
    """Peak RSS in bytes from a kB figure (last token), or None if absent."""
    try:
        return int(open(os.path.join(raw, name)).read().split()[-1]) * 1024
    except (OSError, ValueError, IndexError):
        return None


def fit_stats(raw, job):
    path = os.path.join(raw, job, "fits.csv")
    try:
        rows = list(csv.DictReader(open(path)))
    except OSError as e:
        raise ReportError(f"{path}: {e}")
    if not rows:
        raise ReportError(f"{path}: no steps")
    n = len(rows)
    return {
        "ms_per_step": 1e3 * sum(float(r["fit_s"]) for r in rows) / n,
        "iterations_mean": sum(float(r["iterations"]) for r in rows) / n,
        "targets_ms_per_step": 1e3 * sum(float(r["targets_s"]) for r in rows) / n,
    }


def machine():
    cpu, flags = "unknown", ""
    try:
        flags = open("/proc/cpuinfo").read()
        text = flags
        for line in text.splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu_model": cpu, "avx2": " avx2" in flags,
            "avx512f": " avx512f" in flags, "load_average": list(os.getloadavg())}


def build(raw):
    kernels = load_json(os.path.join(raw, "kernels.json"))
    # With repetitions (bench/run.sh runs 3), each benchmark's median aggregate (its counters
    # are medians too); a run without repetitions has only the iteration entries.
    entries = kernels.get("benchmarks", [])
    k = {b["name"].split("/")[0]: b for b in entries if b.get("run_type", "iteration") == "iteration"}
    for b in entries:
        if b.get("run_type") == "aggregate" and b.get("aggregate_name") == "median":
            k[b.get("run_name", b["name"]).split("/")[0]] = b

    def bench(name, key):
        if name not in k or key not in k[name]:
            raise ReportError(f"{raw}/kernels.json: no '{key}' for {name}")
        return float(k[name][key])

    def bench_opt(name, key):
        return float(k[name][key]) if name in k and key in k[name] else None

    quick = open(os.path.join(raw, "quick")).read().strip() == "1"
    adp = load_json(os.path.join(raw, "adp_default", "summary.json"))
    adp_stall = load_json(os.path.join(raw, "adp_stall", "summary.json"))
    dp = load_json(os.path.join(raw, "dp", "summary.json"))
    adpmem = load_json(os.path.join(raw, "adpmem", "summary.json"))
    jobs = {w: load_json(os.path.join(raw, f"job{w}", "summary.json")) for w in (1, 2)}
    ctrl_path = os.path.join(raw, "ctrl", "summary.json")
    ctrl = load_json(ctrl_path) if os.path.exists(ctrl_path) else None
    j1, j2 = wall(raw, "time_w1"), wall(raw, "time_w2")
    s2 = jobs[2]
    # Transport: the 2-worker job's time waiting on targets beyond the workers' own compute
    # (summed over both workers, so halved), as a share of its training wall time.
    transport = max(0.0, s2["targets_wait_s"] - s2["workers_compute_s"] / 2) / s2["train_wall_s"]
    default_fits, stall_fits = fit_stats(raw, "adp_default"), fit_stats(raw, "adp_stall")
    # The fit's peer (bench/fit_peer.py, one thread; optional: null when it did not run).
    peer_path = os.path.join(raw, "fit_peer.json")
    peer = load_json(peer_path) if os.path.exists(peer_path) else None
    # The kernel's PyTorch peer (bench/target_peer.py; optional, as the fit's).
    torch_path = os.path.join(raw, "torch_peer.json")
    torch_peer = load_json(torch_path) if os.path.exists(torch_path) else None
    fit_ref = bench_opt("BM_FitWarm", "cpu_time")
    fit_ker = bench_opt("BM_FitWarmKernel", "cpu_time")
    fit_ref2 = bench_opt("BM_FitWarm2Threads", "real_time")
    fit_ker2 = bench_opt("BM_FitWarmKernel2Threads", "real_time")
    fit_rec = bench_opt("BM_FitWarmRecommended", "cpu_time")
    fit_rec2 = bench_opt("BM_FitWarmRecommended2Threads", "real_time")
    scalar = bench("BM_KernelScalar", "cand_per_s")
    float_vs_scalar = bench("BM_KernelFloat", "cand_per_s") / scalar
    screened_vs_scalar = (None if "BM_KernelScreened" not in k
                          else bench("BM_KernelScreened", "cand_per_s") / scalar)
    r = {
        "quick": quick,
        "window": "UDDS 190-220 s" if quick else "UDDS whole cycle",
        "kernel_isa": k.get("BM_NetFloat", {}).get("label", ""),
        "kernel_cand_per_s": bench("BM_KernelFloat", "cand_per_s"),
        "kernel_2threads_cand_per_s": bench("BM_KernelFloat2Threads", "cand_per_s"),
        "scalar_cand_per_s": bench("BM_KernelScalar", "cand_per_s"),
        "previous_kernel_cand_per_s": bench("BM_KernelReference", "cand_per_s"),
        "double_kernel_cand_per_s": bench("BM_KernelDouble", "cand_per_s"),
        "screened_kernel_cand_per_s": bench_opt("BM_KernelScreened", "cand_per_s"),
        "screened_kernel_vs_scalar": screened_vs_scalar,
        "screened_vs_double_max_target_error_g": bench_opt("BM_KernelScreened", "max_err_g"),
        # The default kernel (screened; the float kernel if an old run has no screened figure).
        "kernel_vs_scalar": float_vs_scalar if screened_vs_scalar is None else screened_vs_scalar,
        "float_kernel_vs_scalar": float_vs_scalar,
        "screen_double_share": bench_opt("BM_KernelScreened", "double_screen_share"),
        "screen_exact_share": bench_opt("BM_KernelScreened", "exact_share"),
        "double_kernel_vs_scalar": bench("BM_KernelDouble", "cand_per_s") / bench("BM_KernelScalar", "cand_per_s"),
        "kernel_vs_previous": bench("BM_KernelFloat", "cand_per_s") / bench("BM_KernelReference", "cand_per_s"),
        "float_vs_double_speedup": bench("BM_KernelFloat", "cand_per_s") / bench("BM_KernelDouble", "cand_per_s"),
        "kernel_matmul_flops": bench("BM_NetMatmulOnly", "flops"),
        "gemm_flops": bench("BM_GemmFloatAvx2", "flops"),
        "kernel_gemm_fraction": bench("BM_NetMatmulOnly", "flops") / bench("BM_GemmFloatAvx2", "flops"),
        "network_with_tanh_flops": bench("BM_NetFloat", "flops"),
        # A 5-network ensemble (configs/powerflex.toml), zero blocks skipped vs every column.
        "ensemble5_zero_skip_speedup": (
            None if "BM_NetEnsemble5" not in k or "BM_NetEnsemble5Dense" not in k
            else bench("BM_NetEnsemble5", "cand_per_s") / bench("BM_NetEnsemble5Dense", "cand_per_s")),
        "float_vs_double_max_target_error_g": bench("BM_KernelFloat", "max_err_g"),
        "fit_ms_per_step": {
            "warm_start": bench("BM_FitWarm", "cpu_time"),
            "cold_start": bench("BM_FitCold", "cpu_time"),
            "warm_iterations": bench("BM_FitWarm", "lm_iterations"),
            "cold_iterations": bench("BM_FitCold", "lm_iterations"),
            "warm_start_2_threads": bench_opt("BM_FitWarm2Threads", "real_time"),
            "warm_start_stall_rule": bench("BM_FitWarmStall", "cpu_time"),
            "cold_start_stall_rule": bench("BM_FitColdStall", "cpu_time"),
            "warm_iterations_stall_rule": bench("BM_FitWarmStall", "lm_iterations"),
            "cold_iterations_stall_rule": bench("BM_FitColdStall", "lm_iterations"),
            "job_mean": default_fits["ms_per_step"],
            "job_mean_stall_rule": stall_fits["ms_per_step"],
            "job_iterations_mean": default_fits["iterations_mean"],
            "job_iterations_mean_stall_rule": stall_fits["iterations_mean"],
        },
        # The recommended fit (configs/powerflex.toml: the fit kernel and the stall rule at
        # 0.01 g), warm, 2 threads, wall (issue 13's key); an older run without that benchmark
        # gives the kernel's with the paper's rule, or the reference's.
        "fit_ms_per_step_2threads": fit_rec2 if fit_rec2 is not None
                                    else (fit_ref2 if fit_ker2 is None else fit_ker2),
        "fit_reference_ms_per_step_2threads": fit_ref2,
        "fit_recommended_ms_per_step": {"warm_start": fit_rec, "warm_start_2_threads": fit_rec2,
                                        "iterations": bench_opt("BM_FitWarmRecommended",
                                                                "lm_iterations")},
        # The recommended fit over the reference evaluation with the paper's rule (200 LM
        # steps), 2 threads, side by side: the speed-up issue 13 asks for.
        "fit_recommended_speedup_2threads": None if fit_rec2 is None or fit_ref2 is None
                                            else fit_ref2 / fit_rec2,
        # The fit kernel (LmTrainerOptions::fit_kernel) beside it, same fixture, same run.
        "fit_kernel_ms_per_step": {"warm_start": fit_ker, "warm_start_2_threads": fit_ker2},
        "fit_kernel_speedup": None if fit_ker is None else fit_ref / fit_ker,
        "fit_kernel_speedup_2threads": None if fit_ker2 is None or fit_ref2 is None
                                       else fit_ref2 / fit_ker2,
        # SciPy's least_squares(method="lm") to the same training RMSE, over powerflex's fit
        # kernel, one thread each (bench/fit_peer.py).
        "fit_vs_scipy": None if peer is None else peer["fit_vs_scipy"],
        "fit_peer": peer,
        # powerflex's default (double, screened) target kernel over the best PyTorch float64
        # variant, and the float kernel over float32, each at the thread count (1 or 2) where
        # the ratio is smallest (bench/target_peer.py; the peer is given the plant step).
        "kernel_vs_torch": None if torch_peer is None else torch_peer["kernel_vs_torch"],
        "kernel_vs_torch_float32": None if torch_peer is None
                                   else torch_peer["kernel_vs_torch_float32"],
        "torch_peer": torch_peer,
        "targets_ms_per_step_job": default_fits["targets_ms_per_step"],
        "gram_dots_us": bench("BM_GramDots", "cpu_time"),
        "gram_syrk_us": bench("BM_GramSyrk", "cpu_time"),
        "gram_kernel_us": bench_opt("BM_GramKernel", "cpu_time"),
        "gram_kernel_2threads_us": bench_opt("BM_GramKernel2Threads", "real_time"),
        "reachable_ms_per_step": bench("BM_ReachablePerStep", "ms_per_step"),
        "reachable_ms_per_step_2threads": bench_opt("BM_ReachablePerStep2Threads", "ms_per_step"),
        # The vector paths side by side (the same bits): AVX-512 over AVX2 where the CPU has
        # AVX-512 (1.0-ish otherwise: both benchmarks then take the AVX2 path).
        "gram_avx512_vs_avx2": None if "BM_GramKernelAvx2" not in k or "BM_GramKernel" not in k
                               else bench("BM_GramKernelAvx2", "cpu_time") / bench("BM_GramKernel", "cpu_time"),
        "float_net_avx512_vs_avx2": None if "BM_NetFloatAvx2" not in k
                                    else bench("BM_NetFloat", "cand_per_s") / bench("BM_NetFloatAvx2", "cand_per_s"),
        # The 3-D DP at the default grid (the grid study's), per step, and its table per step.
        "dp_ms_per_step": bench_opt("BM_DpPerStep", "ms_per_step"),
        "dp_ms_per_step_2threads": bench_opt("BM_DpPerStep2Threads", "ms_per_step"),
        "dp_mib_per_step": bench_opt("BM_DpPerStep", "mib_per_step"),
        "dp_nodes_per_step": bench_opt("BM_DpPerStep", "nodes_per_step"),
        # The whole UDDS flexible job in process with the default config (the full run only).
        "whole_udds_inprocess_s": None if quick else wall(raw, "time_solve_default"),
        "job_inprocess_s": wall(raw, "time_solve_default"),
        "job_inprocess_stall_rule_s": wall(raw, "time_solve_stall"),
        "job_inprocess_steps": adp["steps"],
        "job_fuel_comp_g": adp["fuel_comp_g"],
        "job_fuel_comp_stall_rule_g": adp_stall["fuel_comp_g"],
        "job_one_worker_s": j1,
        "job_two_workers_s": j2,
        "two_workers_speedup": j1 / j2,
        "two_workers_targets_speedup": jobs[1]["targets_wait_s"] / jobs[2]["targets_wait_s"],
        "transport_share": transport,
        "coordinator_fit_share": s2["fit_s"] / s2["train_wall_s"],
        "same_models_1_2_workers_inprocess":
            jobs[1]["model_digest"] == jobs[2]["model_digest"] == adp["model_digest"],
        "controller_decision_p50_us": bench("BM_ControllerDecide", "p50_us"),
        "controller_decision_p99_us": bench("BM_ControllerDecide", "p99_us"),
        "controller_decision_p50_cpu_us": bench("BM_ControllerDecide", "p50_cpu_us"),
        "controller_decision_p99_cpu_us": bench("BM_ControllerDecide", "p99_cpu_us"),
        "controller_decision_reference_p50_us": bench("BM_ControllerDecideReference", "p50_us"),
        "controller_decision_reference_p99_cpu_us": bench("BM_ControllerDecideReference", "p99_cpu_us"),
        "controller_service_fuel_comp_g": ctrl.get("fuel_comp_g") if ctrl else None,
        "adp_memory_bytes": adpmem["value_memory_bytes"],
        "dp_memory_bytes": dp["value_memory_bytes"],
        "adp_vs_dp_memory_ratio": adpmem["value_memory_bytes"] / dp["value_memory_bytes"],
        "peak_rss_bytes": {
            "solve_adp": rss_bytes(raw, "rss_solve_default"),
            "solve_adp_stall_rule": rss_bytes(raw, "rss_solve_stall"),
            "solve_dp": rss_bytes(raw, "rss_dp"),
            "coordinator_1_worker": rss_bytes(raw, "rss_c1"),
            "coordinator_2_workers": rss_bytes(raw, "rss_c2"),
            "worker_1_of_1": rss_bytes(raw, "rss_w1-1"),
            "worker_1_of_2": rss_bytes(raw, "rss_w2-1"),
            "worker_2_of_2": rss_bytes(raw, "rss_w2-2"),
            "controller": rss_bytes(raw, "rss_controller"),
        },
        "machine": machine(),
    }
    return r


def opt(x, fmt):
    return "n/a" if x is None else fmt.format(x)


def mib(b):
    return "n/a" if b is None else f"{b / 2**20:.0f}"


def table(r):
    f = r["fit_ms_per_step"]
    rss = r["peak_rss_bytes"]
    rows = [
        ("kernel vs scalar (screened default / float / double)",
         f"{r['kernel_vs_scalar']:.1f}x / {r['float_kernel_vs_scalar']:.1f}x"
         f" / {r['double_kernel_vs_scalar']:.1f}x", ">= 10x"),
        ("screen: share in double SIMD / in the double Mlp",
         f"{opt(r['screen_double_share'], '{:.4f}')} / {opt(r['screen_exact_share'], '{:.5f}')}", ""),
        ("screened kernel max |target - double|",
         "n/a" if r["screened_vs_double_max_target_error_g"] is None
         else f"{r['screened_vs_double_max_target_error_g']:.1e} g", "0"),
        ("kernel vs previous kernel", f"{r['kernel_vs_previous']:.1f}x", ""),
        ("kernel matmul / AVX2 GEMM rate (the kernel: its best path)",
         f"{r['kernel_gemm_fraction']:.2f} ({r['kernel_matmul_flops'] / 1e9:.1f} / "
         f"{r['gemm_flops'] / 1e9:.1f} GFLOP/s)", ">= 0.5"),
        ("5-network ensemble, zero blocks skipped vs every column",
         "n/a" if r["ensemble5_zero_skip_speedup"] is None
         else f"{r['ensemble5_zero_skip_speedup']:.2f}x (same bits)", ""),
        ("float vs double max target error", f"{r['float_vs_double_max_target_error_g']:.2e} g", ""),
        ("fit ms/step warm / cold (iterations)",
         f"{f['warm_start']:.0f} / {f['cold_start']:.0f} ({f['warm_iterations']:.0f} / "
         f"{f['cold_iterations']:.0f})", ""),
        ("fit ms/step warm, 2 threads (wall; powerflex.toml's: kernel, stall 0.01 g)",
         f"{opt(r['fit_ms_per_step_2threads'], '{:.0f}')} "
         f"({opt(r['fit_recommended_speedup_2threads'], '{:.1f}x')} the reference)", "<= 30"),
        ("fit kernel ms/step warm, 1 / 2 threads (speedup)",
         f"{opt(r['fit_kernel_ms_per_step']['warm_start'], '{:.0f}')} / "
         f"{opt(r['fit_kernel_ms_per_step']['warm_start_2_threads'], '{:.0f}')} "
         f"({opt(r['fit_kernel_speedup'], '{:.2f}x')} / "
         f"{opt(r['fit_kernel_speedup_2threads'], '{:.2f}x')})", ""),
        ("fit vs SciPy LM, same RMSE, 1 thread", opt(r["fit_vs_scipy"], "{:.1f}x"), ">= 10x"),
        ("targets vs PyTorch, double / float (plant step given to the peer)",
         f"{opt(r['kernel_vs_torch'], '{:.1f}x')} / {opt(r['kernel_vs_torch_float32'], '{:.1f}x')}",
         ">= 10x"),
        ("J^T J us: dots / syrk / kernel / kernel 2 threads",
         f"{r['gram_dots_us']:.0f} / {r['gram_syrk_us']:.0f} / {opt(r['gram_kernel_us'], '{:.0f}')}"
         f" / {opt(r['gram_kernel_2threads_us'], '{:.0f}')}", ""),
        ("fit ms/step warm / cold, stall rule",
         f"{f['warm_start_stall_rule']:.0f} / {f['cold_start_stall_rule']:.0f} "
         f"({f['warm_iterations_stall_rule']:.0f} / {f['cold_iterations_stall_rule']:.0f})", ""),
        ("fit ms/step in the job, default / stall",
         f"{f['job_mean']:.0f} / {f['job_mean_stall_rule']:.0f} (mean it "
         f"{f['job_iterations_mean']:.0f} / {f['job_iterations_mean_stall_rule']:.0f})", ""),
        ("reachable ms/step, 1 / 2 threads",
         f"{r['reachable_ms_per_step']:.1f} / {opt(r['reachable_ms_per_step_2threads'], '{:.1f}')}",
         "<= 5"),
        ("3-D DP ms/step 1 / 2 threads (MiB/step)",
         f"{opt(r['dp_ms_per_step'], '{:.0f}')} / {opt(r['dp_ms_per_step_2threads'], '{:.0f}')}"
         f" ({opt(r['dp_mib_per_step'], '{:.1f}')})", ""),
        ("AVX-512 vs AVX2, same bits: J^T J / float network",
         f"{opt(r['gram_avx512_vs_avx2'], '{:.2f}x')} / {opt(r['float_net_avx512_vs_avx2'], '{:.2f}x')}",
         ""),
        ("whole UDDS in-process (full run only)", opt(r["whole_udds_inprocess_s"], "{:.1f} s"),
         "< 60 s"),
        (f"job in-process ({r['window']}, {r['job_inprocess_steps']} steps)",
         f"{r['job_inprocess_s']:.1f} s (stall rule {r['job_inprocess_stall_rule_s']:.1f} s)",
         "< 60 s (whole UDDS)"),
        ("job fuel_comp default / stall rule",
         f"{r['job_fuel_comp_g']:.2f} / {r['job_fuel_comp_stall_rule_g']:.2f} g", ""),
        ("job 1 / 2 workers", f"{r['job_one_worker_s']:.1f} / {r['job_two_workers_s']:.1f} s", ""),
        ("two workers speedup (targets alone)",
         f"{r['two_workers_speedup']:.2f} ({r['two_workers_targets_speedup']:.2f})", ">= 1.8"),
        ("transport share / fit share (2 workers)",
         f"{r['transport_share']:.3f} / {r['coordinator_fit_share']:.3f}", ""),
        ("same models 1 / 2 workers / in-process", str(r["same_models_1_2_workers_inprocess"]), "True"),
        ("controller decision p50 / p99 wall",
         f"{r['controller_decision_p50_us']:.0f} / {r['controller_decision_p99_us']:.0f} us",
         "p99 < 50 us"),
        ("controller decision p50 / p99 CPU",
         f"{r['controller_decision_p50_cpu_us']:.0f} / {r['controller_decision_p99_cpu_us']:.0f} us", ""),
        ("reference decision p50 wall / p99 CPU",
         f"{r['controller_decision_reference_p50_us']:.0f} / "
         f"{r['controller_decision_reference_p99_cpu_us']:.0f} us", ""),
        ("ADP / DP value memory", f"{r['adp_vs_dp_memory_ratio']:.2e}", ""),
        ("peak RSS MiB: solve adp / dp / coord / worker / ctrl",
         f"{mib(rss['solve_adp'])} / {mib(rss['solve_dp'])} / {mib(rss['coordinator_2_workers'])}"
         f" / {mib(rss['worker_1_of_2'])} / {mib(rss['controller'])}", ""),
    ]
    w = max(len(a) for a, _, _ in rows)
    lines = [f"{a:<{w}}  {b:<40} {c}" for a, b, c in rows]
    m = r["machine"]
    lines.append(f"machine: {m['cores']} cores, {m['cpu_model']}, load {m['load_average'][0]:.1f}")
    return "\n".join(lines)


def main(argv):
    if len(argv) != 3:
        print("usage: bench/report.py RAW_DIR OUT_JSON", file=sys.stderr)
        return 2
    try:
        r = build(argv[1])
    except ReportError as e:
        print(f"bench/report.py: {e}", file=sys.stderr)
        return 1
    with open(argv[2], "w") as f:
        json.dump(r, f, indent=2)
    print(table(r))
    print(f"wrote {argv[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
