#!/usr/bin/env python3
"""Adds the offline yardsticks to an online drive's summary.json (deploy/local/up.sh --online).

    online_summary.py ONLINE_SUMMARY RUN_DIR...
    online_summary.py --config-with-kappa CONFIG ONLINE_SUMMARY   (prints CONFIG with the
        drive's kappa set under [fuel_comp], unless it sets one itself)

RUN_DIRs are `powerflex solve` outputs named offline-fixed-adp, offline-flexible-adp and
offline-fixed-dp-<soc step> (two or more grids: the DP's figure is the finest grid's, quoted
with the change from the coarser one). Every run must have the online drive's kappa (the same
config and cycle give the same fit): Fuel_comp of runs with different kappa do not compare.
Adds offline_fixed_adp_fuel_comp_g, offline_flexible_adp_fuel_comp_g,
offline_fixed_dp_fuel_comp_g, offline_fixed_dp_grid, offline_fixed_dp_grid_change_g and
online_vs_offline_flexible_adp_pct; rewrites the file in place.
"""
import json
import os
import re
import sys


def config_with_kappa(config_path, summary_path):
    text = open(config_path).read()
    kappa = json.load(open(summary_path))["kappa_g_per_unit_soc"]
    line = f"kappa_g_per_unit_soc = {kappa!r}  # the online drive's (online_summary.py)"
    if re.search(r"^\s*kappa_g_per_unit_soc\s*=", text, re.M):
        return text
    if re.search(r"^\[fuel_comp\]\s*$", text, re.M):
        return re.sub(r"^\[fuel_comp\]\s*$", "[fuel_comp]\n" + line, text, count=1, flags=re.M)
    return text.rstrip("\n") + "\n\n[fuel_comp]\n" + line + "\n"


def main(argv):
    if len(argv) == 4 and argv[1] == "--config-with-kappa":
        sys.stdout.write(config_with_kappa(argv[2], argv[3]))
        return
    if len(argv) < 3:
        sys.exit(__doc__)
    path = argv[1]
    online = json.load(open(path))
    kappa = online["kappa_g_per_unit_soc"]
    dp = []
    for run in argv[2:]:
        s = json.load(open(os.path.join(run, "summary.json")))
        name = os.path.basename(run.rstrip("/"))
        if abs(s["kappa_g_per_unit_soc"] - kappa) > 1e-9 * max(1.0, abs(kappa)):
            sys.exit(f"{run}: kappa {s['kappa_g_per_unit_soc']} differs from the online drive's "
                     f"{kappa}: the Fuel_comp figures would not compare")
        value = s["fuel_comp_g"] if s.get("feasible") else None
        if name.startswith("offline-fixed-dp-"):
            dp.append((float(name[len("offline-fixed-dp-"):]), value))
        elif name in ("offline-fixed-adp", "offline-flexible-adp"):
            key = name.replace("-", "_") + "_fuel_comp_g"
            online[key] = value
        else:
            sys.exit(f"{run}: not an offline run this script knows")
    if dp:
        dp.sort(reverse=True)  # coarse to fine
        online["offline_fixed_dp_grid"] = [{"fixed_soc_step": st, "fuel_comp_g": v} for st, v in dp]
        online["offline_fixed_dp_fuel_comp_g"] = dp[-1][1]
        if len(dp) > 1 and dp[-1][1] is not None and dp[-2][1] is not None:
            online["offline_fixed_dp_grid_change_g"] = dp[-1][1] - dp[-2][1]
    flex = online.get("offline_flexible_adp_fuel_comp_g")
    if flex and online.get("feasible"):
        online["online_vs_offline_flexible_adp_pct"] = 100.0 * (online["fuel_comp_g"] - flex) / flex
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(online, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


if __name__ == "__main__":
    main(sys.argv)
