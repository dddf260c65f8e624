#!/usr/bin/env python3
"""bench/report.py on made-up raw outputs: every figure is checked against a value computed
by hand from the inputs below, and missing inputs give a clear error or null."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
REPORT = os.path.join(HERE, "report.py")

REQUIRED = ["kernel_vs_scalar", "kernel_gemm_fraction", "float_vs_double_max_target_error_g",
            "fit_ms_per_step", "reachable_ms_per_step", "job_inprocess_s", "job_two_workers_s",
            "fit_ms_per_step_2threads", "kernel_vs_torch", "fit_vs_scipy", "whole_udds_inprocess_s",
            "two_workers_speedup", "transport_share", "controller_decision_p50_us",
            "controller_decision_p99_us", "adp_vs_dp_memory_ratio", "machine", "peak_rss_bytes"]


def bench(name, **counters):
    return dict(name=name, **counters)


def write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)


def make_raw(d, with_controller=True, job2_digest="abc", with_screened=True):
    """with_screened=False: an old run (no screened kernel, no recommended fit)."""
    kernels = {"benchmarks": [
        bench("BM_KernelFloat", cand_per_s=60e6, max_err_g=1.5e-4),
        bench("BM_KernelDouble", cand_per_s=6e6),
        bench("BM_KernelScreened", cand_per_s=30e6, max_err_g=0.0, double_screen_share=0.09,
              exact_share=0.0013),
        bench("BM_KernelFloat2Threads", cand_per_s=110e6),
        bench("BM_KernelScalar", cand_per_s=3e6),
        bench("BM_KernelReference", cand_per_s=5e6),
        bench("BM_NetMatmulOnly", flops=40e9),
        bench("BM_NetFloat", flops=20e9, cand_per_s=100e6, label="avx512+fma"),
        bench("BM_GemmFloatAvx2", flops=50e9),
        bench("BM_FitWarm", cpu_time=370.0, lm_iterations=200),
        bench("BM_FitCold", cpu_time=380.0, lm_iterations=200),
        bench("BM_FitWarmStall", cpu_time=30.0, lm_iterations=16),
        bench("BM_FitColdStall", cpu_time=60.0, lm_iterations=31),
        bench("BM_GramDots", cpu_time=1000.0),
        bench("BM_GramSyrk", cpu_time=700.0),
        bench("BM_GramKernel", cpu_time=270.0),
        bench("BM_GramKernel2Threads/real_time", real_time=145.0),
        bench("BM_FitWarm2Threads/real_time", real_time=190.0),
        bench("BM_FitWarmKernel", cpu_time=185.0, lm_iterations=200),
        bench("BM_FitWarmKernel2Threads/real_time", real_time=95.0),
        bench("BM_FitWarmRecommended", cpu_time=30.0, lm_iterations=20),
        bench("BM_FitWarmRecommended2Threads/real_time", real_time=19.0),
        bench("BM_ReachablePerStep/iterations:1", ms_per_step=12.5),
        bench("BM_ReachablePerStep2Threads/real_time", ms_per_step=7.5),
        bench("BM_GramKernelAvx2", cpu_time=540.0),
        bench("BM_NetFloatAvx2", cand_per_s=40e6),
        bench("BM_DpPerStep", ms_per_step=280.0, mib_per_step=7.2, nodes_per_step=941949),
        bench("BM_DpPerStep2Threads/real_time", ms_per_step=160.0),
        bench("BM_ControllerDecide/iterations:5000", p50_us=40.0, p99_us=90.0, p50_cpu_us=38.0,
              p99_cpu_us=70.0),
        bench("BM_ControllerDecideReference/iterations:2000", p50_us=180.0, p99_us=400.0,
              p50_cpu_us=175.0, p99_cpu_us=300.0),
    ]}
    if not with_screened:
        kernels["benchmarks"] = [b for b in kernels["benchmarks"]
                                 if b["name"] != "BM_KernelScreened"
                                 and not b["name"].startswith("BM_FitWarmRecommended")]
    write(f"{d}/kernels.json", json.dumps(kernels))
    write(f"{d}/quick", "1\n")
    write(f"{d}/time_solve_default", "100.0 130.0\n")   # 30 s
    write(f"{d}/time_solve_stall", "200.0 210.0\n")     # 10 s
    write(f"{d}/time_w1", "0 36\n")                     # 36 s
    write(f"{d}/time_w2", "50 74\n")                    # 24 s
    for name, kb in [("rss_solve_default", 1000), ("rss_solve_stall", 900), ("rss_dp", 50000),
                     ("rss_c1", 2000), ("rss_c2", 2100), ("rss_w1-1", 300), ("rss_w2-1", 310),
                     ("rss_w2-2", 320), ("rss_controller", 400)]:
        if name == "rss_controller" and not with_controller:
            continue
        write(f"{d}/{name}", f"{kb}\n")
    fits = "step,iterations,targets_s,fit_s\n0,200,0.02,0.4\n1,100,0.04,0.2\n"
    fits_stall = "step,iterations,targets_s,fit_s\n0,20,0.02,0.04\n1,10,0.04,0.02\n"
    write(f"{d}/adp_default/fits.csv", fits)
    write(f"{d}/adp_stall/fits.csv", fits_stall)
    write(f"{d}/adp_default/summary.json",
          json.dumps({"steps": 30, "fuel_comp_g": 26.5, "model_digest": "abc"}))
    write(f"{d}/adp_stall/summary.json", json.dumps({"steps": 30, "fuel_comp_g": 26.4}))
    write(f"{d}/adpmem/summary.json", json.dumps({"value_memory_bytes": 1000}))
    write(f"{d}/dp/summary.json", json.dumps({"value_memory_bytes": 4000000}))
    write(f"{d}/job1/summary.json", json.dumps(
        {"targets_wait_s": 12.0, "workers_compute_s": 11.0, "train_wall_s": 35.0, "fit_s": 22.0,
         "model_digest": "abc"}))
    write(f"{d}/job2/summary.json", json.dumps(
        {"targets_wait_s": 8.0, "workers_compute_s": 12.0, "train_wall_s": 20.0, "fit_s": 11.0,
         "model_digest": job2_digest}))
    if with_controller:
        write(f"{d}/ctrl/summary.json", json.dumps({"fuel_comp_g": 26.5}))
        write(f"{d}/fit_peer.json", json.dumps({"fit_vs_scipy": 7.5, "seconds": 1.5,
                                                "powerflex_seconds": 0.2}))
        write(f"{d}/torch_peer.json", json.dumps({"kernel_vs_torch": 6.5,
                                                 "kernel_vs_torch_float32": 3.9}))


def run(raw, out):
    return subprocess.run([sys.executable, REPORT, raw, out], capture_output=True, text=True)


class ReportTest(unittest.TestCase):
    def test_figures_from_the_raw_outputs(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d)
            out = os.path.join(d, "r.json")
            p = run(d, out)
            self.assertEqual(p.returncode, 0, p.stderr)
            r = json.load(open(out))
            for key in REQUIRED:
                self.assertIn(key, r)
            self.assertAlmostEqual(r["kernel_vs_scalar"], 10.0)          # screened: 30e6 / 3e6
            self.assertAlmostEqual(r["float_kernel_vs_scalar"], 20.0)    # 60e6 / 3e6
            self.assertAlmostEqual(r["double_kernel_vs_scalar"], 2.0)    # 6e6 / 3e6
            self.assertAlmostEqual(r["screened_kernel_vs_scalar"], 10.0)  # 30e6 / 3e6
            self.assertEqual(r["screened_vs_double_max_target_error_g"], 0.0)
            self.assertAlmostEqual(r["kernel_vs_previous"], 12.0)        # 60e6 / 5e6
            self.assertAlmostEqual(r["kernel_gemm_fraction"], 0.8)       # 40e9 / 50e9
            self.assertEqual(r["float_vs_double_max_target_error_g"], 1.5e-4)
            f = r["fit_ms_per_step"]
            self.assertEqual((f["warm_start"], f["cold_start"]), (370.0, 380.0))
            self.assertEqual(f["warm_start_stall_rule"], 30.0)
            self.assertAlmostEqual(f["job_mean"], 300.0)                 # (0.4 + 0.2) / 2 s
            self.assertAlmostEqual(f["job_mean_stall_rule"], 30.0)
            self.assertAlmostEqual(f["job_iterations_mean"], 150.0)
            self.assertEqual(r["reachable_ms_per_step"], 12.5)
            self.assertEqual(r["reachable_ms_per_step_2threads"], 7.5)
            self.assertAlmostEqual(r["gram_avx512_vs_avx2"], 2.0)         # 540 / 270
            self.assertAlmostEqual(r["float_net_avx512_vs_avx2"], 2.5)    # 100e6 / 40e6
            self.assertEqual((r["dp_ms_per_step"], r["dp_ms_per_step_2threads"]), (280.0, 160.0))
            self.assertEqual(r["dp_mib_per_step"], 7.2)
            self.assertIsNone(r["whole_udds_inprocess_s"])  # a quick run: no whole cycle
            self.assertAlmostEqual(r["job_inprocess_s"], 30.0)
            self.assertAlmostEqual(r["job_inprocess_stall_rule_s"], 10.0)
            self.assertAlmostEqual(r["job_two_workers_s"], 24.0)
            self.assertAlmostEqual(r["two_workers_speedup"], 1.5)        # 36 / 24
            self.assertAlmostEqual(r["two_workers_targets_speedup"], 1.5)  # 12 / 8
            self.assertAlmostEqual(r["transport_share"], 0.1)            # (8 - 12 / 2) / 20
            self.assertAlmostEqual(r["coordinator_fit_share"], 0.55)     # 11 / 20
            self.assertTrue(r["same_models_1_2_workers_inprocess"])
            self.assertEqual(r["controller_decision_p50_us"], 40.0)
            self.assertEqual(r["controller_decision_p99_us"], 90.0)
            self.assertAlmostEqual(r["adp_vs_dp_memory_ratio"], 2.5e-4)  # 1000 / 4e6
            self.assertEqual(r["peak_rss_bytes"]["solve_dp"], 50000 * 1024)
            self.assertEqual(r["peak_rss_bytes"]["worker_2_of_2"], 320 * 1024)
            self.assertEqual(r["peak_rss_bytes"]["controller"], 400 * 1024)
            self.assertAlmostEqual(r["screen_double_share"], 0.09)
            self.assertAlmostEqual(r["screen_exact_share"], 0.0013)
            self.assertEqual(r["gram_kernel_us"], 270.0)
            self.assertEqual(r["gram_kernel_2threads_us"], 145.0)
            self.assertEqual(f["warm_start_2_threads"], 190.0)
            self.assertAlmostEqual(r["targets_ms_per_step_job"], 30.0)   # (0.02 + 0.04) / 2 s
            self.assertEqual(r["controller_decision_p99_cpu_us"], 70.0)
            self.assertEqual(r["controller_decision_reference_p99_cpu_us"], 300.0)
            self.assertEqual(r["controller_service_fuel_comp_g"], 26.5)
            self.assertEqual(r["fit_ms_per_step_2threads"], 19.0)  # powerflex.toml's fit
            self.assertAlmostEqual(r["fit_recommended_speedup_2threads"], 10.0)  # 190 / 19
            self.assertEqual(r["fit_recommended_ms_per_step"]["iterations"], 20)
            self.assertEqual(r["fit_reference_ms_per_step_2threads"], 190.0)
            self.assertEqual(r["kernel_vs_torch"], 6.5)
            self.assertEqual(r["kernel_vs_torch_float32"], 3.9)
            self.assertIn("targets vs PyTorch", p.stdout)
            self.assertAlmostEqual(r["fit_kernel_speedup"], 2.0)          # 370 / 185
            self.assertAlmostEqual(r["fit_kernel_speedup_2threads"], 2.0)  # 190 / 95
            self.assertEqual(r["fit_kernel_ms_per_step"]["warm_start"], 185.0)
            self.assertEqual(r["fit_vs_scipy"], 7.5)
            self.assertIn("kernel vs scalar", p.stdout)
            self.assertIn("fit vs SciPy", p.stdout)

    def test_different_models_and_an_old_run_without_the_screened_kernel(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d, job2_digest="def", with_screened=False)
            out = os.path.join(d, "r.json")
            p = run(d, out)
            self.assertEqual(p.returncode, 0, p.stderr)
            r = json.load(open(out))
            self.assertFalse(r["same_models_1_2_workers_inprocess"])
            self.assertAlmostEqual(r["kernel_vs_scalar"], 20.0)          # float: 60e6 / 3e6
            # An old run had no recommended fit: the kernel's with the paper's rule.
            self.assertEqual(r["fit_ms_per_step_2threads"], 95.0)
            self.assertIsNone(r["fit_recommended_speedup_2threads"])
            self.assertIsNone(r["screened_kernel_vs_scalar"])

    def test_missing_optional_input_is_null(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d, with_controller=False)
            out = os.path.join(d, "r.json")
            p = run(d, out)
            self.assertEqual(p.returncode, 0, p.stderr)
            r = json.load(open(out))
            self.assertIsNone(r["peak_rss_bytes"]["controller"])
            self.assertIsNone(r["controller_service_fuel_comp_g"])
            self.assertIsNone(r["fit_vs_scipy"])  # the peer did not run either
            self.assertIsNone(r["kernel_vs_torch"])

    def test_repetitions_give_the_median(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d)
            kernels = json.load(open(f"{d}/kernels.json"))
            # Three repetitions of the fit with the median aggregate Google Benchmark writes:
            # the report takes the median (40), not the last or a disturbed repetition (90).
            for t in (30.0, 90.0):
                kernels["benchmarks"].append(dict(name="BM_FitWarmRecommended",
                                                  run_name="BM_FitWarmRecommended",
                                                  run_type="iteration", cpu_time=t,
                                                  lm_iterations=20))
            kernels["benchmarks"].append(dict(name="BM_FitWarmRecommended_median",
                                              run_name="BM_FitWarmRecommended",
                                              run_type="aggregate", aggregate_name="median",
                                              cpu_time=40.0, lm_iterations=20))
            kernels["benchmarks"].append(dict(name="BM_FitWarmRecommended_stddev",
                                              run_name="BM_FitWarmRecommended",
                                              run_type="aggregate", aggregate_name="stddev",
                                              cpu_time=25.0, lm_iterations=0))
            write(f"{d}/kernels.json", json.dumps(kernels))
            out = os.path.join(d, "r.json")
            p = run(d, out)
            self.assertEqual(p.returncode, 0, p.stderr)
            r = json.load(open(out))
            self.assertEqual(r["fit_recommended_ms_per_step"]["warm_start"], 40.0)
            self.assertEqual(r["fit_recommended_ms_per_step"]["iterations"], 20)

    def test_a_full_run_has_the_whole_cycle_time(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d)
            write(f"{d}/quick", "0\n")
            out = os.path.join(d, "r.json")
            p = run(d, out)
            self.assertEqual(p.returncode, 0, p.stderr)
            r = json.load(open(out))
            self.assertAlmostEqual(r["whole_udds_inprocess_s"], 30.0)  # time_solve_default
            self.assertEqual(r["window"], "UDDS whole cycle")

    def test_missing_required_input_names_it(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d)
            os.remove(os.path.join(d, "job2", "summary.json"))
            p = run(d, os.path.join(d, "r.json"))
            self.assertEqual(p.returncode, 1)
            self.assertIn("job2/summary.json", p.stderr)
            self.assertFalse(os.path.exists(os.path.join(d, "r.json")))

    def test_missing_benchmark_names_it(self):
        with tempfile.TemporaryDirectory() as d:
            make_raw(d)
            k = json.load(open(f"{d}/kernels.json"))
            k["benchmarks"] = [b for b in k["benchmarks"] if b["name"] != "BM_FitColdStall"]
            write(f"{d}/kernels.json", json.dumps(k))
            p = run(d, os.path.join(d, "r.json"))
            self.assertEqual(p.returncode, 1)
            self.assertIn("BM_FitColdStall", p.stderr)


if __name__ == "__main__":
    unittest.main()
