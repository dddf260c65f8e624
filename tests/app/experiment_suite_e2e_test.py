#!/usr/bin/python3
"""End to end: `powerflex experiment --suite configs/suite.toml --quick --config configs/test_small.toml`,
then `--resume --gate`.

Checks what can be justified independently of the code under test:
  - every quick window of suite.toml (read here with tomllib) is in results.json, in order, with
    exactly the runs the suite asks for (DP and ADP fixed/flexible, ADP per quick seed, ECMS
    fixed) and no other window;
  - per window one kappa, the same in every run, and the same cycle digest; per ADP seed a
    different config digest and model digest (the seed is applied);
  - every run's fuel_comp_g == fuel_g - kappa (terminal_soc - initial_soc) from its own fields,
    fuel_g and terminal_soc equal the last row of its trajectory.csv, summary.json on disk equals
    the copy in results.json, "terminal_met" equals feasible plus the terminal box of the config;
  - the aggregates (mean, min <= mean <= max, spread) recomputed from the runs;
  - the quality gate recomputed here from the runs with the criteria as specified, check by check,
    and the summary line of results.md;
  - --resume after one summary.json was tampered with re-runs exactly that run (to the same
    fuel) and takes every other from disk; --gate exits 4 exactly when a criterion fails;
  - the figures are PNG files when /usr/bin/python3 has matplotlib.

  experiment_suite_e2e_test.py POWERFLEX_BINARY SOURCE_DIR
"""

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib

BIN, SRC = sys.argv[1], sys.argv[2]
SUITE = os.path.join(SRC, "configs", "suite.toml")
SMALL = os.path.join(SRC, "configs", "test_small.toml")
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL: " + what, file=sys.stderr)


def close(a, b, tol=1e-9):
    return a is not None and b is not None and abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def slug(label):
    out = ""
    for c in label:
        if c.isascii() and c.isalnum():
            out += c.lower()
        elif out and out[-1] != "-":
            out += "-"
    return out.rstrip("-")


def run_suite(out, *extra, config=SMALL):
    t0 = time.monotonic()
    # The small problem of configs/test_small.toml: this checks the suite's machinery (runs,
    # aggregates, gate, resume), not the quality of the defaults, and keeps the default test
    # run short (the quick suite at the defaults takes several minutes on 2 cores).
    p = subprocess.run([BIN, "experiment", "--suite", SUITE, "--quick", "--config", config,
                        "--out", out, "--json", *extra],
                       capture_output=True, text=True, timeout=1800)
    dt = time.monotonic() - t0
    lines = [l for l in p.stdout.splitlines() if l.strip()]
    events = []
    for l in lines:
        try:
            events.append(json.loads(l))
        except ValueError:
            check(False, "stdout line is not JSON: %r" % l[:200])
    return p, events, dt


def expected_runs(methods, seeds):
    names = []
    for m in methods:
        if m == "dp":
            names += ["fixed-dp", "flexible-dp"]
        elif m == "ecms":
            names += ["fixed-ecms"]
        elif m == "adp":
            for s in seeds:
                names += ["fixed-adp-seed%d" % s, "flexible-adp-seed%d" % s]
    return names


def last_row(path):
    with open(path) as f:
        rows = [l.strip().split(",") for l in f if l.strip()]
    head = rows[0]
    return {k: float(v) for k, v in zip(head, rows[-1])}


def gate(windows, seeds, methods):
    """The criteria as specified, from the runs: {(window, criterion): pass} (evaluated only)."""
    out = {}
    adp_means, dp_vals, suite_ok = [], [], True
    for w in windows:
        runs = {r["name"]: r for r in w["runs"]}

        def val(name):
            r = runs.get(name)
            return r["summary"]["fuel_comp_g"] if r and r["terminal_met"] else None

        label = w["label"]
        fx = [val("fixed-adp-seed%d" % s) for s in seeds]
        fl = [val("flexible-adp-seed%d" % s) for s in seeds]
        dfx, dfl = val("fixed-dp"), val("flexible-dp")
        if "adp" in methods:
            out[(label, "flexible_adp_le_fixed_adp")] = all(
                a is not None and b is not None and b <= a + max(0.005 * abs(a), 0.05)
                for a, b in zip(fx, fl))
            for crit, vals in (("seed_spread_fixed_adp", fx), ("seed_spread_flexible_adp", fl)):
                if len(seeds) < 2:
                    continue
                if any(v is None for v in vals):
                    out[(label, crit)] = False
                else:
                    mean = sum(vals) / len(vals)
                    out[(label, crit)] = max(vals) - min(vals) <= max(0.01 * abs(mean), 0.05)
        if "adp" in methods and "dp" in methods:
            out[(label, "flexible_adp_vs_dp")] = dfl is not None and all(
                v is not None and abs(v - dfl) <= max(0.03 * abs(dfl), 0.1) for v in fl)
            out[(label, "fixed_adp_vs_dp")] = dfx is not None and all(
                v is not None and abs(v - dfx) <= 0.01 * abs(dfx) for v in fx)
            if dfl is None or any(v is None for v in fl):
                suite_ok = False
            else:
                adp_means.append(sum(fl) / len(fl))
                dp_vals.append(dfl)
        out[(label, "terminal_set_met")] = all(r["terminal_met"] for r in w["runs"])
    if "adp" in methods and "dp" in methods:
        if suite_ok:
            a = sum(adp_means) / len(adp_means)
            d = sum(dp_vals) / len(dp_vals)
            out[("suite", "flexible_adp_vs_dp_suite_mean")] = abs(a - d) <= 0.01 * abs(d)
        else:
            out[("suite", "flexible_adp_vs_dp_suite_mean")] = False
    return out


def main():
    with open(SUITE, "rb") as f:
        suite = tomllib.load(f)
    quick = [w for w in suite["windows"] if w.get("quick")]
    seeds = suite["quick_seeds"]
    methods = suite["methods"]
    tmp = tempfile.mkdtemp(prefix="suite-e2e-")  # honours TMPDIR
    try:
        out = os.path.join(tmp, "out")
        p, events, dt = run_suite(out)
        print("quick suite: %.1f s, exit %d" % (dt, p.returncode))
        check(p.returncode == 0, "exit code %d (stderr: %s)" % (p.returncode, p.stderr[-2000:]))
        check(events and events[-1].get("event") == "summary",
              "last JSON line is the summary")
        progress = [e for e in events if e.get("event") == "progress" and e.get("phase") == "suite"]
        check(progress and all("run " in e["message"] and " of " in e["message"]
                               for e in progress[:-1]), "suite progress says run i of n")
        check(all(e["done"] <= e["total"] for e in progress), "progress done <= total")
        with open(os.path.join(out, "results.json")) as f:
            res = json.load(f)
        with open(os.path.join(out, "results.md")) as f:
            md = f.read()
        check(res["suite"]["quick"] is True and res["partial"] is False, "quick, complete")
        check(res["suite"]["seeds"] == seeds, "seeds are quick_seeds")
        check(res["suite"]["methods"] == methods, "methods as in suite.toml")
        labels = [w["label"] for w in res["windows"]]
        check(labels == [w["label"] for w in quick],
              "windows are the quick ones in order: %s" % labels)
        cfg = res["suite"]["config_json"]
        tb = cfg["bounds"]
        soc0 = cfg["initial_state"][2]
        names = expected_runs(methods, seeds)
        for w in res["windows"]:
            lab = w["label"]
            runs = w["runs"]
            check([r["name"] for r in runs] == names, "%s: runs %s" % (lab, [r["name"] for r in runs]))
            kappa = w["kappa_g_per_unit_soc"]
            check(w["kappa_source"] == "fitted" and kappa > 0, "%s: kappa fitted" % lab)
            check(w["slug"] == slug(lab), "%s: directory %s" % (lab, w["slug"]))
            digests = {r["summary"]["cycle_digest"] for r in runs}
            check(digests == {w["cycle_digest"]}, "%s: one cycle digest" % lab)
            for r in runs:
                s = r["summary"]
                where = "%s / %s" % (lab, r["name"])
                check(s["kappa_g_per_unit_soc"] == kappa, where + ": same kappa as the window")
                check(s["mode"] == r["mode"] and s["method"] == r["method"], where + ": mode/method")
                check(s["initial_soc"] == soc0, where + ": initial SoC")
                recomputed = s["fuel_g"] - kappa * (s["terminal_soc"] - s["initial_soc"])
                check(close(s["fuel_comp_g"], recomputed), where + ": fuel_comp_g %.12g vs %.12g"
                      % (s["fuel_comp_g"], recomputed))
                d = os.path.join(out, r["dir"])
                with open(os.path.join(d, "summary.json")) as f:
                    check(json.load(f) == s, where + ": summary.json on disk == results.json")
                row = last_row(os.path.join(d, "trajectory.csv"))
                check(close(row["fuel_cum_g"], s["fuel_g"], 1e-8), where + ": trajectory fuel")
                check(close(row["soc"], s["terminal_soc"], 1e-8), where + ": trajectory SoC")
                met = (s["feasible"] and
                       tb["terminal_dx_m"][0] - 1e-9 <= s["terminal_dx_m"] <= tb["terminal_dx_m"][1] + 1e-9
                       and tb["terminal_dv_mps"][0] - 1e-9 <= s["terminal_dv_mps"] <= tb["terminal_dv_mps"][1] + 1e-9
                       and tb["terminal_soc"][0] - 1e-9 <= s["terminal_soc"] <= tb["terminal_soc"][1] + 1e-9)
                check(r["terminal_met"] == met, where + ": terminal_met")
                check(r["seed"] == (int(r["name"].split("seed")[1]) if "seed" in r["name"] else None),
                      where + ": seed")
                check(r["resumed"] is False, where + ": not resumed on a fresh run")
            adp = [r for r in runs if r["method"] == "adp"]
            for mode in ("fixed", "flexible"):
                m = [r["summary"] for r in adp if r["mode"] == mode]
                check(len({x["config_digest"] for x in m}) == len(seeds),
                      "%s: one config digest per seed (%s)" % (lab, mode))
                check(len({x["model_digest"] for x in m}) == len(seeds),
                      "%s: one model per seed (%s)" % (lab, mode))
            for a in w["aggregates"]:
                vals = [r["summary"]["fuel_comp_g"] for r in runs
                        if r["method"] == a["method"] and r["mode"] == a["mode"] and r["terminal_met"]]
                where = "%s / %s %s" % (lab, a["method"], a["mode"])
                check(a["runs"] == len([r for r in runs if r["method"] == a["method"]
                                        and r["mode"] == a["mode"]]), where + ": runs")
                if not vals:
                    check(a["mean_g"] is None, where + ": no mean without runs")
                    continue
                mean = sum(vals) / len(vals)
                check(close(a["mean_g"], mean), where + ": mean")
                check(a["min_g"] == min(vals) and a["max_g"] == max(vals), where + ": min/max")
                check(a["min_g"] <= a["mean_g"] <= a["max_g"], where + ": min <= mean <= max")
                check(close(a["spread_g"], max(vals) - min(vals)), where + ": spread")
            check(len(w["aggregates"]) == 2 * ("adp" in methods) + 2 * ("dp" in methods)
                  + ("ecms" in methods), "%s: aggregate rows" % lab)
            check(os.path.isfile(os.path.join(out, w["slug"], "kappa.json")), lab + ": kappa.json")
        # The gate, recomputed.
        mine = gate(res["windows"], seeds, methods)
        theirs = {(c["window"], c["criterion"]): c["pass"] for c in res["gate"]["checks"]
                  if c["evaluated"]}
        check(mine == theirs, "gate recomputed: %s vs %s" % (
            sorted(k for k in mine if mine.get(k) != theirs.get(k)),
            sorted(k for k in theirs if k not in mine)))
        passed = sum(1 for v in theirs.values() if v)
        check(res["gate"]["passed"] == passed and res["gate"]["evaluated"] == len(theirs),
              "gate counts")
        check("**Quality gate: %d of %d criteria pass.**" % (passed, len(theirs)) in md,
              "results.md summary line")
        table_rows = [l for l in md.splitlines() if l.startswith("| ") and " (" in l.split("|")[1]
                      and l.split("|")[2].strip() in ("ADP", "DP", "ECMS")]
        check(len(table_rows) == sum(len(w["aggregates"]) for w in res["windows"]),
              "results.md: one row per window and method/mode (%d)" % len(table_rows))
        check("## Quality gate" in md, "results.md: quality gate table")
        if subprocess.run(["/usr/bin/python3", "-c", "import matplotlib"],
                          capture_output=True).returncode == 0:
            for name in ("suite_fuel", "suite_spread"):
                path = os.path.join(out, "plots", name + ".png")
                ok = os.path.isfile(path)
                if ok:
                    with open(path, "rb") as f:
                        ok = f.read(8) == b"\x89PNG\r\n\x1a\n"
                check(ok, "figure %s is a PNG" % path)
        else:
            print("note: /usr/bin/python3 has no matplotlib; figures not checked")

        # --resume --gate after tampering with one run: exactly that run is redone.
        first = res["windows"][0]
        tampered = os.path.join(out, first["slug"], "fixed-dp", "summary.json")
        with open(tampered) as f:
            s = json.load(f)
        s["method_config_digest"] = "0" * 64
        with open(tampered, "w") as f:
            json.dump(s, f)
        p2, events2, dt2 = run_suite(out, "--resume", "--gate")
        print("resume: %.1f s, exit %d" % (dt2, p2.returncode))
        with open(os.path.join(out, "results.json")) as f:
            res2 = json.load(f)
        want = 0 if res2["gate"]["all_pass"] else 4
        check(p2.returncode == want, "--gate exit %d, expected %d" % (p2.returncode, want))
        for w1, w2 in zip(res["windows"], res2["windows"]):
            check(w2["kappa_reused"] is True and
                  w2["kappa_g_per_unit_soc"] == w1["kappa_g_per_unit_soc"], "kappa reused")
            for r1, r2 in zip(w1["runs"], w2["runs"]):
                redo = w1 is first and r1["name"] == "fixed-dp"
                check(r2["resumed"] is (not redo), "%s / %s resumed = %s" % (
                    w1["label"], r1["name"], r2["resumed"]))
                check(r2["summary"]["fuel_comp_g"] == r1["summary"]["fuel_comp_g"],
                      "%s / %s: same fuel after resume" % (w1["label"], r1["name"]))
        check(res2["resumed"] == res["runs"] - 1, "resumed count %d" % res2["resumed"])

        # --resume with an ADP setting changed: the DP and ECMS runs (which read none of
        # [adp]) are kept, every ADP run is redone.
        with open(SMALL) as f:
            small = f.read()
        changed = small.replace("stall_window = 10", "stall_window = 7")
        check(changed != small, "test_small.toml has stall_window = 10")
        adp_changed = os.path.join(tmp, "adp_changed.toml")
        with open(adp_changed, "w") as f:
            f.write(changed)
        p3, _, _ = run_suite(out, "--resume", config=adp_changed)
        check(p3.returncode == 0, "--resume with an ADP change: exit %d: %s" % (
            p3.returncode, p3.stderr[-500:]))
        with open(os.path.join(out, "results.json")) as f:
            res3 = json.load(f)
        for w in res3["windows"]:
            for r in w["runs"]:
                check(r["resumed"] is (r["method"] != "adp"), "%s / %s after the ADP change: "
                      "resumed = %s" % (w["label"], r["name"], r["resumed"]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if failures:
        print("%d check(s) failed" % len(failures), file=sys.stderr)
        return 1
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
