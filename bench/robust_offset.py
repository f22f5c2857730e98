"""Robustness of an optimum to perturbations not in the robust scenario set (issue 12).

    python bench/robust_offset.py RESULT_DIR [RESULT_DIR ...] [--csv FILE]

Each result's torque profile (torques.csv), with its pole and take-off, re-simulated with the
torques x (1 -/+ s) for s = 3 % and 8 % (each joint and all joints) and shifted by -/+ 10 ms,
release as the pole straightens (as the report's robustness table); every limit checked at
every instant (limits_check.VERIFY_REL). Prints, per result and case, the height, the change
from the result's own nominal re-simulation and the outcome; "thrown back" is the loss that is
not graceful. The robust optimum's scenario set is +-5 %, +-20 ms (problems/reijne2016-robust.toml).
"""
from __future__ import annotations

import argparse
import csv
import sys

from vaultopt.problem.types import Robust
from vaultopt.reporting.runs import load_run
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import Run
from vaultopt.solve.robust import robustness_of, scenarios

SETS = [Robust(torque_scale=0.03, time_shift=0.01), Robust(torque_scale=0.08, time_shift=0.0)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+")
    ap.add_argument("--csv")
    a = ap.parse_args(argv)
    rows = []
    for path in a.results:
        r = load_run(path)     # a fixed pole and take-off: the problem's (as the shipped ones)
        prob = r.problem
        T = float(r.summary["release_time_s"])
        run = Run(prob, None, 600.0, 500)
        names = wf.model_for(prob).joint_names
        seen = set()
        base = None
        for s in SETS:
            for e in robustness_of(run, prob, r.torques, scenarios(s, names), T):
                if e["case"] in seen:
                    continue
                seen.add(e["case"])
                h = e["resimulated_peak_height_m"]
                if e["case"] == "nominal":
                    base = h
                rows.append(dict(result=path, case=e["case"], peak_height_m=h,
                                 change_m=None if h is None or base is None else h - base,
                                 outcome=e["outcome"], valid=e["valid"],
                                 limits_broken="; ".join(e["limits_broken"])))
    for x in rows:
        h = "  --  " if x["peak_height_m"] is None else f"{x['peak_height_m']:.3f}"
        c = "" if x["change_m"] is None else f"{x['change_m']:+.3f}"
        print(f"{x['result']:<32} {x['case']:<14} {h:>7} m {c:>7}  {x['outcome']:<22} "
              f"{'valid' if x['valid'] else 'breaks: ' + x['limits_broken'][:90]}")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
