#!/usr/bin/python3
"""`powerflex plot` on small hand-made run directories: every figure is written as a valid PNG
(signature, IHDR chunk with a plausible size) and a valid SVG (parses, <svg> root); several run
directories overlay (every run's label in the legend); missing files skip their figures; bad
input exits 2 naming the file and line.

  plot_test.py POWERFLEX_BINARY SOURCE_DIR
"""

import json
import os
import struct
import subprocess
import sys
import tempfile
import unittest
import xml.etree.ElementTree as ET
import zlib

BIN = SRC = None
TRAJ_FIGS = ["speed", "deviation", "soc", "engine_power", "fuel"]
ALL_FIGS = TRAJ_FIGS + ["reach", "fit_error"]
TRAJ_HEADER = "t_s,v_mps,dx_m,dv_mps,soc,w_e_rad_s,T_e_Nm,P_e_W,P_batt_W,dT_Nm,fuel_cum_g\n"


def write_run(d, mode, method, traj=True, reach=True, fits=True):
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "summary.json"), "w") as f:
        json.dump({"mode": mode, "method": method, "cycle": "tiny[0-3s]", "dt_s": 1.0}, f)
    if traj:
        with open(os.path.join(d, "trajectory.csv"), "w") as f:
            f.write(TRAJ_HEADER)
            f.write("0,5,0,0,0.6,0,0,0,0,0,0\n")
            f.write("1,6,-0.5,-0.2,0.598,200,80,16000,-2000,0,1.2\n")
            f.write("2,7,-0.3,0.1,0.601,0,0,0,1500,0,1.2\n")
            f.write("3,7,0,0,0.600,0,0,0,0,0,1.2\n")
    if reach:
        with open(os.path.join(d, "reach.csv"), "w") as f:
            f.write("step,cells,area_m_mps,mean_soc_width,volume,soc_min,soc_max\n")
            for k in range(4):
                f.write("%d,%d,%g,0.1,1,0.5,0.7\n" % (k, 100 - k, 10.0 - k))
    if fits:
        with open(os.path.join(d, "fits.csv"), "w") as f:
            f.write("step,samples,dropped,iterations,termination,train_rmse_g,holdout_rmse_g,"
                    "effective_params,target_min_g,target_mean_g,target_max_g,targets_s,fit_s\n")
            f.write("2,1000,0,30,param_change,0.5,0.6,40,0,1,2,0.1,0.2\n")
            f.write("1,1000,0,30,param_change,0.4,nan,40,0,1,2,0.1,0.2\n")
            f.write("0,1000,0,30,param_change,0.3,0.35,40,0,1,2,0.1,0.2\n")


def png_size(path):
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "%s: no PNG signature" % path
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13, "%s: first chunk is not IHDR" % path
    body = data[16:16 + 13]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(b"IHDR" + body) == crc, "%s: IHDR CRC mismatch" % path
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82", "%s: no IEND chunk" % path
    return struct.unpack(">II", body[:8])


def svg_text(path):
    root = ET.parse(path).getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg", "%s: root is %s" % (path, root.tag)
    return " ".join(t.strip() for t in root.itertext())


def plot(*args):
    return subprocess.run([BIN, "plot", *args], capture_output=True, text=True, timeout=240)


class PlotTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="deploy-plot-")
        self.dir = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def test_one_run_dir_gives_every_figure_as_png_and_svg(self):
        run = os.path.join(self.dir, "run")
        write_run(run, "flexible", "adp")
        p = plot(run)  # default --out: RUN_DIR/plots
        self.assertEqual(p.returncode, 0, p.stderr)
        for name in ALL_FIGS:
            w, h = png_size(os.path.join(run, "plots", name + ".png"))
            self.assertGreater(w, 300, name)
            self.assertGreater(h, 200, name)
            text = svg_text(os.path.join(run, "plots", name + ".svg"))
            self.assertIn("flexible, ADP", text, name)  # the legend names the run
        self.assertIn("(%)", svg_text(os.path.join(run, "plots", "soc.svg")))
        self.assertIn("(kW)", svg_text(os.path.join(run, "plots", "engine_power.svg")))
        self.assertIn("(g)", svg_text(os.path.join(run, "plots", "fit_error.svg")))

    def test_several_run_dirs_overlay(self):
        a, b = os.path.join(self.dir, "fixed"), os.path.join(self.dir, "flex")
        write_run(a, "fixed", "dp", fits=False)
        write_run(b, "flexible", "dp", fits=False)
        out = os.path.join(self.dir, "out")
        p = plot(a, b, "--out", out)
        self.assertEqual(p.returncode, 0, p.stderr)
        for name in TRAJ_FIGS + ["reach"]:
            text = svg_text(os.path.join(out, name + ".svg"))
            self.assertIn("fixed, DP", text, name)
            self.assertIn("flexible, DP", text, name)
        # Neither has fits.csv: that figure is skipped with a note.
        self.assertFalse(os.path.exists(os.path.join(out, "fit_error.png")))
        self.assertIn("skipping fit_error", p.stderr)

    def test_job_dir_without_trajectory_skips_the_time_series(self):
        job = os.path.join(self.dir, "job")
        write_run(job, "flexible", "adp", traj=False)
        out = os.path.join(self.dir, "out")
        p = plot(job, "--out", out)
        self.assertEqual(p.returncode, 0, p.stderr)
        for name in TRAJ_FIGS:
            self.assertFalse(os.path.exists(os.path.join(out, name + ".png")), name)
            self.assertIn("skipping %s" % name, p.stderr)
        for name in ("reach", "fit_error"):
            png_size(os.path.join(out, name + ".png"))
            svg_text(os.path.join(out, name + ".svg"))

    def test_suite_whose_mean_rounds_below_its_min_plots(self):
        # Five equal seeds: their mean can round one ulp below min_g (measured: NGSIM lane 1
        # leader, 6.8442877174524295 against 6.84428771745243), which made matplotlib refuse
        # the negative whisker and the whole plot fail.
        suite = os.path.join(self.dir, "suite")
        os.makedirs(suite)
        lo, mean = 6.84428771745243, 6.8442877174524295
        self.assertLess(mean, lo)
        agg = lambda method, mode, m, a, b: {
            "method": method, "mode": mode, "runs": 5, "mean_g": m, "min_g": a, "max_g": b,
            "spread_g": b - a, "spread_percent": 100.0 * (b - a) / m}
        with open(os.path.join(suite, "results.json"), "w") as f:
            json.dump({"suite": {"quick": False}, "partial": False, "windows": [{
                "label": "NGSIM I-80 lane 1, leader", "steps": 23, "aggregates": [
                    agg("adp", "flexible", mean, lo, lo), agg("adp", "fixed", 8.28, 8.28, 8.28),
                    agg("dp", "flexible", 6.844, 6.844, 6.844),
                    agg("dp", "fixed", 8.283, 8.283, 8.283)]}]}, f)
        p = plot("--suite", suite)
        self.assertEqual(p.returncode, 0, p.stderr)
        for name in ("suite_fuel", "suite_spread"):
            w, h = png_size(os.path.join(suite, "plots", name + ".png"))
            self.assertGreater(w, 300, name)
            self.assertGreater(h, 200, name)
        # The spread is drawn against the gate's tolerance, which the legend names.
        self.assertIn("gate tolerance", svg_text(os.path.join(suite, "plots", "suite_spread.svg")))

    def test_bad_input_names_file_and_line(self):
        run = os.path.join(self.dir, "bad")
        write_run(run, "fixed", "dp", reach=False, fits=False)
        with open(os.path.join(run, "trajectory.csv"), "a") as f:
            f.write("4,7,0,zero,0.6,0,0,0,0,0,1.2\n")
        p = plot(run)
        self.assertEqual(p.returncode, 2)
        self.assertIn("trajectory.csv:6: column dv_mps", p.stderr)
        p = plot(os.path.join(self.dir, "missing"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a directory", p.stderr)
        empty = os.path.join(self.dir, "empty")
        os.makedirs(empty)
        p = plot(empty)
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a run directory", p.stderr)
        p = plot()
        self.assertEqual(p.returncode, 2)  # argparse: RUN_DIR required

    def test_header_only_file_is_skipped(self):
        # A controller's reach.csv holds only the header.
        run = os.path.join(self.dir, "ctl")
        write_run(run, "flexible", "adp", fits=False)
        with open(os.path.join(run, "reach.csv"), "w") as f:
            f.write("step,cells,area_m_mps,mean_soc_width,volume,soc_min,soc_max\n")
        out = os.path.join(self.dir, "out")
        p = plot(run, "--out", out)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("reach.csv has no data rows", p.stderr)
        self.assertFalse(os.path.exists(os.path.join(out, "reach.png")))
        png_size(os.path.join(out, "speed.png"))


if __name__ == "__main__":
    BIN, SRC = sys.argv[1], sys.argv[2]
    unittest.main(argv=[sys.argv[0], "-v"])
