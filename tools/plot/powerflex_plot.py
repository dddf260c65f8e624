#!/usr/bin/python3
"""powerflex plot RUN_DIR... [--out DIR]: the paper's figures from powerflex run directories.
powerflex plot --suite SUITE_DIR [--out DIR]: the benchmark suite's figures (results.json).

A run directory is what `powerflex solve --out DIR` writes (trajectory.csv, summary.json,
reach.csv, fits.csv for ADP), a controller's --out directory (trajectory.csv, summary.json) or a
coordinator's job directory (fits.csv, reach.csv, summary.json). Figures, each as PNG and SVG:

  speed          reference speed v and actual speed v + dv over time         (trajectory.csv)
  deviation      position and speed deviations dx, dv over time              (trajectory.csv)
  soc            battery state of charge over time                           (trajectory.csv)
  engine_power   engine power P_e over time                                  (trajectory.csv)
  fuel           cumulative fuel over time                                   (trajectory.csv)
  reach          size of the reachable set R(k) per step (dx-dv area, SoC band)  (reach.csv)
  fit_error      training and hold-out RMSE of the fitted value network per step  (fits.csv)

Several run directories are overlaid, one line each (e.g. fixed against flexible demand),
labelled "<mode>, <method>" from summary.json (the directory name when that is missing or not
unique). A figure whose file no run directory has is skipped with a note on stderr.
Default --out: RUN_DIR/plots for one run directory, ./powerflex-plots for several.

Suite mode (`--suite SUITE_DIR`, or one directory holding results.json and no run files), from
the results.json that `powerflex experiment --suite` writes; default --out SUITE_DIR/plots:

  suite_fuel     Fuel_comp per window, method and demand mode (ADP: the mean over seeds with
                 min-max whiskers), in g (log scale) and relative to the window's fixed DP (%)
  suite_spread   the ADP seed spread (max - min) per window, % of the mean, fixed and flexible
                 demand, with the quality gate's tolerance max(1 % of the mean, 0.05 g)

Exit codes: 0 figures written, 2 bad usage or input (the message names the file and line), 1
other failures (e.g. matplotlib missing: apt-get install python3-matplotlib).
"""

import argparse
import csv
import json
import math
import os
import sys


class InputError(Exception):
    pass


TRAJECTORY_COLUMNS = ("t_s", "v_mps", "dx_m", "dv_mps", "soc", "P_e_W", "fuel_cum_g")
REACH_COLUMNS = ("step", "cells", "area_m_mps", "soc_min", "soc_max")
FITS_COLUMNS = ("step", "train_rmse_g", "holdout_rmse_g")


def read_csv(path, required):
    """{column: [float]} of the required columns; InputError naming file, line and column."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise InputError("%s: empty file, expected a header line" % path)
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError("%s:1: missing column(s) %s (header: %s)"
                         % (path, ", ".join(missing), ",".join(header)))
    idx = {c: header.index(c) for c in required}
    out = {c: [] for c in required}
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not x.strip() for x in row):
            continue
        if len(row) != len(header):
            raise InputError("%s:%d: %d fields, expected %d" % (path, line, len(row), len(header)))
        for c in required:
            text = row[idx[c]].strip()
            try:
                value = float(text)
            except ValueError:
                raise InputError("%s:%d: column %s: %r is not a number" % (path, line, c, text))
            out[c].append(value)
    if not out[required[0]]:
        return None  # a header only (e.g. a controller's reach.csv): nothing to draw
    return out


class Run:
    def __init__(self, path):
        self.path = path
        self.name = os.path.basename(os.path.normpath(path)) or path
        self.summary = {}
        self.trajectory = self.reach = self.fits = None
        if not os.path.isdir(path):
            raise InputError("%s: not a directory" % path)
        spath = os.path.join(path, "summary.json")
        if os.path.exists(spath):
            try:
                with open(spath, encoding="utf-8") as f:
                    self.summary = json.load(f)
            except ValueError as e:
                raise InputError("%s: not valid JSON: %s" % (spath, e))
            if not isinstance(self.summary, dict):
                raise InputError("%s: expected a JSON object" % spath)
        for attr, fname, cols in (("trajectory", "trajectory.csv", TRAJECTORY_COLUMNS),
                                  ("reach", "reach.csv", REACH_COLUMNS),
                                  ("fits", "fits.csv", FITS_COLUMNS)):
            fpath = os.path.join(path, fname)
            if os.path.exists(fpath):
                setattr(self, attr, read_csv(fpath, cols))
                if getattr(self, attr) is None:
                    print("powerflex plot: %s has no data rows; not drawn" % fpath,
                          file=sys.stderr)
        if self.trajectory is None and self.reach is None and self.fits is None:
            raise InputError("%s: no trajectory.csv, reach.csv or fits.csv with data: not a run "
                             "directory" % path)
        mode = self.summary.get("mode")
        method = self.summary.get("method")
        parts = [str(p) for p in (mode, method.upper() if isinstance(method, str) else method)
                 if p]
        self.label = ", ".join(parts) if parts else self.name
        dt = self.summary.get("dt_s")
        self.dt_s = float(dt) if isinstance(dt, (int, float)) and dt > 0 else None


def unique_labels(runs):
    labels = [r.label for r in runs]
    for r in runs:
        if labels.count(r.label) > 1:
            r.label = "%s (%s)" % (r.label, r.name)


def cycle_title(runs):
    names = {r.summary.get("cycle") for r in runs if r.summary.get("cycle")}
    return names.pop() if len(names) == 1 else None


SUITE_SERIES = (("dp", "fixed"), ("dp", "flexible"), ("ecms", "fixed"), ("adp", "fixed"),
                ("adp", "flexible"))
SUITE_STYLE = {("dp", "fixed"): ("C0", "s"), ("dp", "flexible"): ("C1", "s"),
               ("ecms", "fixed"): ("C4", "D"), ("adp", "fixed"): ("C2", "o"),
               ("adp", "flexible"): ("C3", "o")}


def number(x):
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def load_suite(suite_dir):
    """[(label, {(method, mode): aggregate})] and the suite object of SUITE_DIR/results.json."""
    path = os.path.join(suite_dir, "results.json")
    if not os.path.isfile(path):
        raise InputError("%s: no results.json (not a `powerflex experiment --suite` directory)"
                         % suite_dir)
    try:
        with open(path, encoding="utf-8") as f:
            results = json.load(f)
    except ValueError as e:
        raise InputError("%s: not valid JSON: %s" % (path, e))
    if not isinstance(results, dict) or not isinstance(results.get("windows"), list):
        raise InputError("%s: expected an object with a \"windows\" array" % path)
    windows = []
    for i, w in enumerate(results["windows"]):
        if not isinstance(w, dict) or not isinstance(w.get("aggregates"), list):
            raise InputError("%s: windows[%d]: expected an object with an \"aggregates\" array"
                             % (path, i))
        aggs = {}
        for a in w["aggregates"]:
            if isinstance(a, dict):
                aggs[(a.get("method"), a.get("mode"))] = a
        windows.append(("%s (%s s)" % (w.get("label", "window %d" % i), w.get("steps", "?")),
                        aggs))
    if not windows:
        raise InputError("%s: no window" % path)
    return windows, results.get("suite", {}), bool(results.get("partial"))


def suite_main(suite_dir, out, quiet):
    try:
        windows, suite, partial = load_suite(suite_dir)
    except (InputError, OSError) as e:
        print("powerflex plot: %s" % e, file=sys.stderr)
        return 2
    out = out or os.path.join(suite_dir, "plots")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except ImportError as e:
        print("powerflex plot: matplotlib is missing (%s); on Debian: apt-get install "
              "python3-matplotlib" % e, file=sys.stderr)
        return 1
    matplotlib.rcParams.update({
        "figure.dpi": 100, "savefig.dpi": 150, "axes.grid": True, "grid.alpha": 0.3,
        "font.size": 9, "legend.fontsize": 8, "svg.fonttype": "none",
        "svg.hashsalt": "powerflex"})
    os.makedirs(out, exist_ok=True)
    written = []
    title = "Benchmark suite" + (" (--quick)" if suite.get("quick") else "") + \
        (" - partial" if partial else "")

    def save(fig, name, bottom=0.0):
        fig.tight_layout(rect=(0.0, bottom, 1.0, 1.0))
        for ext in ("png", "svg"):
            path = os.path.join(out, "%s.%s" % (name, ext))
            fig.savefig(path, metadata={"Date": None} if ext == "svg" else {})
            written.append(path)
        plt.close(fig)

    n = len(windows)
    labels = [label for label, _ in windows]
    series = [s for s in SUITE_SERIES if any(s in aggs for _, aggs in windows)]
    height = max(3.2, 1.6 + 0.42 * n)
    fig, (ax1, ax2) = plt.subplots(1, 2, sharey=True, figsize=(11.0, height))
    step = 0.8 / max(len(series), 1)
    for j, key in enumerate(series):
        color, marker = SUITE_STYLE[key]
        ys, xs, lo, hi, rel, rlo, rhi, rys = [], [], [], [], [], [], [], []
        for i, (_, aggs) in enumerate(windows):
            a = aggs.get(key)
            if a is None or number(a.get("mean_g")) is None:
                continue
            y = i - 0.4 + step * (j + 0.5)
            mean = number(a["mean_g"])
            mn = number(a.get("min_g")) if number(a.get("min_g")) is not None else mean
            mx = number(a.get("max_g")) if number(a.get("max_g")) is not None else mean
            # The mean of equal seeds can round a hair outside [min, max]: whiskers >= 0.
            ys.append(y)
            xs.append(mean)
            lo.append(max(0.0, mean - mn))
            hi.append(max(0.0, mx - mean))
            ref = aggs.get(("dp", "fixed"), {}).get("mean_g")
            # Relative figures only where the suite's table has them (n/a below 0.5 g: near
            # 0 g a relative error is a division by almost nothing, -740 % on NGSIM lane 3).
            if number(ref) is not None and number(ref) >= 0.5:
                ref = number(ref)
                rys.append(y)
                rel.append(100.0 * (mean - ref) / ref)
                rlo.append(100.0 * max(0.0, mean - mn) / ref)
                rhi.append(100.0 * max(0.0, mx - mean) / ref)
        label = "%s, %s" % (key[0].upper(), key[1]) + (" (mean, min-max over seeds)"
                                                       if key[0] == "adp" else "")
        if xs:
            ax1.errorbar(xs, ys, xerr=[lo, hi], fmt=marker, color=color, ms=4, capsize=2,
                         lw=1.0, label=label)
        if rel:
            ax2.errorbar(rel, rys, xerr=[rlo, rhi], fmt=marker, color=color, ms=4, capsize=2,
                         lw=1.0, label=label)
    positive = [number(a.get("min_g")) for _, aggs in windows for a in aggs.values()
                if number(a.get("min_g")) is not None]
    if positive and min(positive) > 0:
        ax1.set_xscale("log")
        plain = matplotlib.ticker.FuncFormatter(lambda x, _: "%g" % x)
        ax1.xaxis.set_major_formatter(plain)
        ax1.xaxis.set_minor_formatter(plain)
    ax1.set_yticks(range(n))
    ax1.set_yticklabels(labels)
    ax1.invert_yaxis()
    ax1.set_xlabel("Fuel_comp (g)")
    ax1.set_title(title + ": compensated fuel")
    ax2.axvline(0.0, color="k", lw=0.8)
    ax2.set_xlabel("Fuel_comp relative to fixed-demand DP (%)")
    ax2.set_title("relative to the window's fixed DP")
    handles, names = ax1.get_legend_handles_labels()
    legend_in = 0.45  # inches below the axes for the legend
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 5), frameon=False)
    save(fig, "suite_fuel", bottom=legend_in / height)

    # The spread against the gate's own tolerance, max(1 % of the mean, 0.05 g): 1 is the limit
    # on every window alike (in % of the mean, windows whose Fuel_comp is near 0 or negative
    # dwarf or hide the rest).
    fig, ax = plt.subplots(figsize=(8.0, height))
    drawn = False
    for j, mode in enumerate(("fixed", "flexible")):
        color = SUITE_STYLE[("adp", mode)][0]
        ys, ratio = [], []
        for i, (_, aggs) in enumerate(windows):
            a = aggs.get(("adp", mode))
            if a is None or a.get("runs", 0) < 2:
                continue
            spread, mean = number(a.get("spread_g")), number(a.get("mean_g"))
            if spread is None or mean is None:
                continue
            ys.append(i - 0.2 + 0.4 * j)
            ratio.append(spread / max(0.01 * abs(mean), 0.05))  # as the gate (EvaluateGate)
        if ys:
            drawn = True
            ax.barh(ys, ratio, height=0.38, color=color, label="ADP, %s demand" % mode)
    if drawn:
        ax.axvline(1.0, color="k", lw=1.2, ls="--", label="gate tolerance")
        ax.set_xlim(0.0, max(1.1, ax.get_xlim()[1]))
    else:
        ax.text(0.5, 0.5, "fewer than 2 seeds: no spread", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_yticks(range(n))
    ax.set_yticklabels(labels)
    ax.invert_yaxis()
    ax.set_xlabel("seed spread (max - min) / gate tolerance (max of 1 % of mean, 0.05 g)")
    seeds = suite.get("seeds")
    ax.set_title(title + ": ADP seed spread" +
                 (" (seeds %s)" % ", ".join(str(x) for x in seeds) if isinstance(seeds, list)
                  else ""))
    if drawn:
        handles, names = ax.get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
    save(fig, "suite_spread", bottom=0.45 / height if drawn else 0.0)
    if not quiet:
        for p in written:
            print(p)
    return 0


def main(argv):
    if "--suite" in argv:
        sp = argparse.ArgumentParser(prog="powerflex plot --suite",
                                     description="The benchmark suite's figures from "
                                     "SUITE_DIR/results.json.")
        sp.add_argument("--suite", required=True, metavar="SUITE_DIR")
        sp.add_argument("--out", help="output directory (default: SUITE_DIR/plots)")
        sp.add_argument("--quiet", action="store_true", help="no list of written files")
        a = sp.parse_args(argv)
        return suite_main(a.suite, a.out, a.quiet)
    ap = argparse.ArgumentParser(
        prog="powerflex plot",
        description="The paper's figures (PNG and SVG) from powerflex run directories; several "
        "directories are overlaid (e.g. fixed against flexible demand).")
    ap.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    ap.add_argument("--out", help="output directory (default: RUN_DIR/plots for one run "
                    "directory, ./powerflex-plots for several)")
    ap.add_argument("--quiet", action="store_true", help="no list of written files")
    a = ap.parse_args(argv)
    if (len(a.run_dirs) == 1 and os.path.isfile(os.path.join(a.run_dirs[0], "results.json"))
            and not any(os.path.exists(os.path.join(a.run_dirs[0], f))
                        for f in ("summary.json", "trajectory.csv", "reach.csv", "fits.csv"))):
        return suite_main(a.run_dirs[0], a.out, a.quiet)
    try:
        runs = [Run(p) for p in a.run_dirs]
    except (InputError, OSError) as e:
        print("powerflex plot: %s" % e, file=sys.stderr)
        return 2
    unique_labels(runs)
    out = a.out or (os.path.join(a.run_dirs[0], "plots") if len(runs) == 1 else "powerflex-plots")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        print("powerflex plot: matplotlib is missing (%s); on Debian: apt-get install "
              "python3-matplotlib" % e, file=sys.stderr)
        return 1
    matplotlib.rcParams.update({
        "figure.figsize": (7.0, 4.0), "figure.dpi": 100, "savefig.dpi": 150,
        "axes.grid": True, "grid.alpha": 0.3, "font.size": 10, "legend.fontsize": 9,
        "svg.fonttype": "none",  # SVG text stays text (searchable, editable)
        "svg.hashsalt": "powerflex",  # reproducible SVG ids
    })
    os.makedirs(out, exist_ok=True)
    title = cycle_title(runs)
    written = []

    def save(fig, name):
        fig.tight_layout()
        for ext in ("png", "svg"):
            path = os.path.join(out, "%s.%s" % (name, ext))
            meta = {"Date": None} if ext == "svg" else {}
            fig.savefig(path, metadata=meta)
            written.append(path)
        plt.close(fig)

    def skip(name, fname):
        print("powerflex plot: skipping %s: no run directory has %s" % (name, fname),
              file=sys.stderr)

    def titled(ax, text):
        ax.set_title(text + (" - " + title if title else ""))

    with_traj = [r for r in runs if r.trajectory is not None]
    if with_traj:
        # Speed: the reference (planned) speed of each distinct cycle, then the actual speed.
        fig, ax = plt.subplots()
        refs = []
        for r in with_traj:
            v = r.trajectory["v_mps"]
            if v not in refs:
                refs.append(v)
                ax.plot(r.trajectory["t_s"], v, "k--", lw=1.0, zorder=5,
                        label="reference v" + ("" if len(refs) == 1 else " (%s)" % r.name))
        for r in with_traj:
            t = r.trajectory
            ax.plot(t["t_s"], [v + dv for v, dv in zip(t["v_mps"], t["dv_mps"])],
                    lw=1.5, label="actual v + dv, " + r.label)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("speed (m/s)")
        titled(ax, "Speed profile")
        ax.legend()
        save(fig, "speed")

        fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.5))
        for r in with_traj:
            t = r.trajectory
            ax1.plot(t["t_s"], t["dx_m"], lw=1.5, label=r.label)
            ax2.plot(t["t_s"], t["dv_mps"], lw=1.5, label=r.label)
        ax1.set_ylabel("position deviation dx (m)")
        ax2.set_ylabel("speed deviation dv (m/s)")
        ax2.set_xlabel("time t (s)")
        titled(ax1, "Deviations from the planned motion")
        ax1.legend()
        save(fig, "deviation")

        for name, col, scale, ylabel, what in (
                ("soc", "soc", 100.0, "state of charge SoC (%)", "Battery state of charge"),
                ("engine_power", "P_e_W", 1e-3, "engine power P_e (kW)", "Engine power"),
                ("fuel", "fuel_cum_g", 1.0, "cumulative fuel (g)", "Cumulative fuel")):
            fig, ax = plt.subplots()
            for r in with_traj:
                t = r.trajectory
                lab = r.label
                if name == "fuel":
                    lab += " (%.1f g)" % t[col][-1]
                ax.plot(t["t_s"], [x * scale for x in t[col]], lw=1.5, label=lab,
                        drawstyle="steps-post" if name == "engine_power" else "default")
            ax.set_xlabel("time t (s)")
            ax.set_ylabel(ylabel)
            titled(ax, what)
            ax.legend()
            save(fig, name)
    else:
        for name in ("speed", "deviation", "soc", "engine_power", "fuel"):
            skip(name, "trajectory.csv")

    with_reach = [r for r in runs if r.reach is not None]
    if with_reach:
        fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.5))
        for i, r in enumerate(with_reach):
            c = "C%d" % i
            k = r.reach["step"]
            ax1.plot(k, r.reach["area_m_mps"], color=c, lw=1.5, label=r.label)
            lo = [100.0 * x for x in r.reach["soc_min"]]
            hi = [100.0 * x for x in r.reach["soc_max"]]
            ax2.fill_between(k, lo, hi, color=c, alpha=0.25, label=r.label + " (SoC range)")
            ax2.plot(k, lo, color=c, lw=1.0)
            ax2.plot(k, hi, color=c, lw=1.0)
        ax1.set_ylabel("dx-dv area of R(k) (m x m/s)")
        ax2.set_ylabel("SoC range of R(k) (%)")
        dts = {r.dt_s for r in with_reach}
        ax2.set_xlabel("step k" + (" (x %g s)" % dts.pop() if len(dts) == 1 and None not in dts
                                   else ""))
        titled(ax1, "Reachable set size")
        ax1.legend()
        save(fig, "reach")
    else:
        skip("reach", "reach.csv")

    with_fits = [r for r in runs if r.fits is not None]
    if with_fits:
        fig, ax = plt.subplots()
        for i, r in enumerate(with_fits):
            c = "C%d" % i
            k = r.fits["step"]
            ax.plot(k, r.fits["train_rmse_g"], color=c, lw=1.5, marker=".",
                    label="training, " + r.label)
            hold = r.fits["holdout_rmse_g"]
            if any(math.isfinite(h) for h in hold):
                ax.plot(k, hold, color=c, lw=1.0, ls="--", marker="x", ms=4,
                        label="hold-out, " + r.label)
        values = [v for r in with_fits for col in ("train_rmse_g", "holdout_rmse_g")
                  for v in r.fits[col] if math.isfinite(v)]
        if values and min(values) > 0:
            ax.set_yscale("log")
        ax.set_xlabel("step k")
        ax.set_ylabel("RMSE of the value fit (g)")
        titled(ax, "Fit error of phi_k per step")
        ax.legend()
        save(fig, "fit_error")
    else:
        skip("fit_error", "fits.csv")

    if not a.quiet:
        for p in written:
            print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
