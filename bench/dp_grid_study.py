#!/usr/bin/env python3
"""Grid study of the flexible-demand DP on every window of a suite (issue 12, item 1): the DP
at the config's grid and with each grid axis halved in turn (dx, dv, SoC), its Fuel_comp, time
and peak memory, and whether the default is within max(0.2 %, 0.02 g) of every refinement.

    bench/dp_grid_study.py [--suite configs/suite.toml] [--config configs/powerflex.toml]
        [--kappa-from DIR] [--out out/dp_grid_study] [--powerflex build/tools/powerflex]
        [--data-dir data] [--threads 2] [--windows N,M,...]

--kappa-from: a suite's output directory; each window takes kappa from <DIR>/<slug>/kappa.json
(the suite's, so the figures compare with its tables); without it `powerflex solve` fits kappa
per run, and the default grid's run is the suite's own flexible DP (<DIR>/<slug>/flexible-dp)
when it is there. Runs whose summary.json exists in --out are not run again (an interrupted
study resumes). Writes <out>/study.md and study.json; progress on stderr.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time
import tomllib

TOL_REL, TOL_ABS = 0.002, 0.02  # issue 12: within 0.2 % (or 0.02 g, the larger)


def slug(label):
    out = ""
    for c in label:
        if c.isalnum():
            out += c.lower()
        elif out and out[-1] != "-":
            out += "-"
    return out.rstrip("-")


def set_key(text, section, key, value):
    """The config text with [section] key = value (the key must be there)."""
    lines = text.splitlines()
    cur = None
    for i, line in enumerate(lines):
        m = re.match(r"^\s*\[([^\]]+)\]\s*$", line)
        if m:
            cur = m.group(1).strip()
            continue
        if cur == section and re.match(rf"^\s*{re.escape(key)}\s*=", line):
            lines[i] = f"{key} = {value!r}"
            return "\n".join(lines) + "\n"
    if section == "fuel_comp":  # kappa is usually left out (fitted)
        for i, line in enumerate(lines):
            if line.strip() == "[fuel_comp]":
                lines.insert(i + 1, f"{key} = {value!r}")
                return "\n".join(lines) + "\n"
    sys.exit(f"dp_grid_study.py: no [{section}] {key} in the config")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="configs/suite.toml")
    ap.add_argument("--config", default="configs/powerflex.toml")
    ap.add_argument("--kappa-from")
    ap.add_argument("--out", default="out/dp_grid_study")
    ap.add_argument("--powerflex", default="build/tools/powerflex")
    ap.add_argument("--data-dir", default="data")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--windows", help="indices into the suite's windows, e.g. 0,5,10")
    a = ap.parse_args()
    try:
        suite = tomllib.load(open(a.suite, "rb"))
        base = open(a.config).read()
        cfg = tomllib.loads(base)
    except (OSError, tomllib.TOMLDecodeError) as e:
        sys.exit(f"dp_grid_study.py: {e}")
    dp = cfg.get("dp", {})
    try:
        dx, dv, soc = float(dp["dx_step_m"]), float(dp["dv_step_mps"]), float(dp["soc_step"])
    except KeyError as e:
        sys.exit(f"dp_grid_study.py: {a.config}: no [dp] {e}")
    grids = [("default", {}), ("dx/2", {"dx_step_m": dx / 2}), ("dv/2", {"dv_step_mps": dv / 2}),
             ("soc/2", {"soc_step": soc / 2})]
    windows = suite.get("windows", [])
    pick = range(len(windows)) if not a.windows else [int(i) for i in a.windows.split(",")]
    os.makedirs(a.out, exist_ok=True)
    rows = []
    t0 = time.time()
    total = len(pick) * len(grids)
    done = 0
    for wi in pick:
        w = windows[wi]
        s = slug(w["label"])
        text = base
        kappa = None
        if a.kappa_from:
            kp = os.path.join(a.kappa_from, s, "kappa.json")
            try:
                kappa = json.load(open(kp))["kappa_g_per_unit_soc"]
            except (OSError, ValueError, KeyError) as e:
                sys.exit(f"dp_grid_study.py: {kp}: {e}")
            text = set_key(text, "fuel_comp", "kappa_g_per_unit_soc", kappa)
        row = {"window": w["label"], "slug": s, "kappa_g_per_unit_soc": kappa, "grids": {}}
        for name, change in grids:
            t = text
            for key, value in change.items():
                t = set_key(t, "dp", key, value)
            d = os.path.join(a.out, s, name.replace("/", "_"))
            summary = os.path.join(d, "summary.json")
            from_suite = None
            if name == "default" and a.kappa_from:
                # The suite's own flexible DP is this run (same config, kappa and window).
                from_suite = os.path.join(a.kappa_from, s, "flexible-dp", "summary.json")
                if os.path.exists(from_suite):
                    summary = from_suite
                else:
                    from_suite = None
            if not os.path.exists(summary):
                os.makedirs(d, exist_ok=True)
                with open(os.path.join(d, "config.toml"), "w") as f:
                    f.write(t)
                cmd = [a.powerflex, "solve", "--config", os.path.join(d, "config.toml"),
                       "--cycle", os.path.join(a.data_dir, w["file"]), "--mode", "flexible",
                       "--method", "dp", "--out", d, "--quiet", "--threads", str(a.threads),
                       "--data-dir", a.data_dir]
                for opt, key in (("--from", "from_s"), ("--to", "to_s"), ("--vehicle", "vehicle"),
                                 ("--resample-dt", "resample_dt_s")):
                    if key in w:
                        cmd += [opt, str(w[key])]
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode not in (0, 3):
                    sys.exit(f"dp_grid_study.py: {' '.join(cmd)} failed ({r.returncode}): "
                             f"{r.stderr.strip()[-500:]}")
            sm = json.load(open(summary))
            row["grids"][name] = {"fuel_comp_g": sm["fuel_comp_g"], "fuel_g": sm["fuel_g"],
                                  "terminal_soc": sm["terminal_soc"], "wall_s": sm["wall_s"],
                                  "peak_rss_bytes": sm["peak_rss_bytes"],
                                  "feasible": sm["feasible"], "summary": summary}
            done += 1
            el = time.time() - t0
            print(f"dp grid study: {done}/{total} {el:.0f} s; {w['label']}, {name}: Fuel_comp "
                  f"{sm['fuel_comp_g']:.4f} g, {sm['wall_s']:.0f} s", file=sys.stderr)
        j0 = row["grids"]["default"]["fuel_comp_g"]
        tol = max(TOL_REL * abs(j0), TOL_ABS)
        dev = max(abs(g["fuel_comp_g"] - j0) for g in row["grids"].values())
        # Every figure is the cost of a run of the plant (a feasible trajectory), so the best
        # of them bounds the optimum from above; default - best is how far the default's
        # trajectory is from the best one found.
        best = min(g["fuel_comp_g"] for g in row["grids"].values())
        row.update({"max_abs_change_g": dev, "tolerance_g": tol, "pass": dev <= tol,
                    "best_g": best, "default_above_best_g": j0 - best,
                    "default_within_best": j0 - best <= tol})
        rows.append(row)
        write(a, rows, grids, dx, dv, soc)
    print(f"dp grid study: {sum(r['pass'] for r in rows)} of {len(rows)} windows within "
          f"tolerance; {a.out}/study.md", file=sys.stderr)


def write(a, rows, grids, dx, dv, soc):
    with open(os.path.join(a.out, "study.json"), "w") as f:
        json.dump({"config": a.config, "suite": a.suite, "kappa_from": a.kappa_from,
                   "grid": {"dx_step_m": dx, "dv_step_mps": dv, "soc_step": soc},
                   "tolerance": {"relative": TOL_REL, "absolute_g": TOL_ABS},
                   "windows": rows}, f, indent=1)
    names = [n for n, _ in grids]
    lines = [f"Flexible DP, `{a.config}` (grid dx {dx} m, dv {dv} m/s, SoC {soc}); each axis "
             f"halved in turn. Fuel_comp in g; tolerance max({TOL_REL * 100:.1f} %, "
             f"{TOL_ABS} g) of the default.", "",
             "| window | " + " | ".join(names) + " | max change | default - best | tolerance | "
             "within | time default / refined (s) | peak RSS default / max (MB) |",
             "|---" * (len(names) + 7) + "|"]
    for r in rows:
        g = r["grids"]
        lines.append(
            f"| {r['window']} | " + " | ".join(f"{g[n]['fuel_comp_g']:.4f}" for n in names) +
            f" | {r['max_abs_change_g']:.4f} | {r['default_above_best_g']:.4f} | "
            f"{r['tolerance_g']:.4f} | "
            f"{'yes' if r['pass'] else 'NO'} | {g['default']['wall_s']:.0f} / "
            f"{max(g[n]['wall_s'] for n in names[1:]):.0f} | "
            f"{g['default']['peak_rss_bytes'] / 1e6:.0f} / "
            f"{max(g[n]['peak_rss_bytes'] for n in names) / 1e6:.0f} |")
    lines.append("")
    lines.append(f"{sum(r['pass'] for r in rows)} of {len(rows)} windows within tolerance of "
                 f"every refinement; on {sum(r['default_within_best'] for r in rows)} the "
                 "default is within tolerance of the best run found (every figure is a run of "
                 "the plant, so the best bounds the optimum from above).")
    with open(os.path.join(a.out, "study.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
