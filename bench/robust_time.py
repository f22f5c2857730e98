"""Where the time of a robust optimum goes (issue 12: solve + verify <= 30 s on 2 cores).

    python bench/robust_time.py [PROBLEM.toml] [--runs N] [--json FILE]

Runs ``robust.optimise_robust`` on the problem (default problems/reijne2016-robust-half.toml)
N times and prints, per run, the wall time (``wall_time_s``: from the start of optimise_robust
to the verified result, the time the issue's target counts), the time in each phase (the
plain optimum, the re-simulations, building the robust NLPs, Ipopt), each Ipopt solve's
iterations and seconds, the heights and whether every scenario is verified; then the median.
The phases are measured by wrapping the module's functions (no change to the code measured).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections import defaultdict

os.environ.setdefault("OMP_NUM_THREADS", "1")
from _common import ROOT  # noqa: E402

from vaultopt.problem.parse import load_problem  # noqa: E402
from vaultopt.solve import optimise as opt  # noqa: E402
from vaultopt.solve import robust  # noqa: E402

PHASES = {"plain optimum": (robust, "optimise"),
          "re-simulations": (robust, "_simulate_scenario"),
          "NLP build": (robust, "RobustNLP"),
          "Ipopt (incl. solver creation)": (opt.Run, "solve")}


def _wrap(acc, name, owner, attr):
    f = getattr(owner, attr)

    def g(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[name] += time.perf_counter() - t0
            acc[name + " (calls)"] += 1
    setattr(owner, attr, g)
    return f


def one(problem) -> dict:
    acc = defaultdict(float)
    orig = {k: _wrap(acc, k, *v) for k, v in PHASES.items()}
    try:
        t0 = time.perf_counter()
        r = robust.optimise_robust(problem)
        t = time.perf_counter() - t0
    finally:
        for k, (owner, attr) in PHASES.items():
            setattr(owner, attr, orig[k])
    b = r.robust
    return dict(call_s=t, wall_time_s=r.stats["wall_time_s"], phases=dict(acc),
                solves=[(s["what"], s["iterations"], round(s["solve_time_s"], 2))
                        for s in r.stats["solves"]],
                iterations=r.stats["iterations"], converged=r.converged,
                verified=b["verified"], nominal_m=b["nominal_height_m"],
                worst_m=b["worst_height_m"], worst_case=b["worst_case"],
                all_valid=b["all_valid"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?",
                    default=str(ROOT / "problems" / "reijne2016-robust-half.toml"))
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    problem = load_problem(a.problem)
    out = []
    for i in range(a.runs):
        la = os.getloadavg()[0]
        x = one(problem)
        x["load_before"] = la
        x["load_after"] = os.getloadavg()[0]
        out.append(x)
        print(f"run {i + 1}: wall_time_s {x['wall_time_s']:.1f} s (load {la:.2f} -> "
              f"{x['load_after']:.2f}); {x['iterations']} iterations; nominal "
              f"{x['nominal_m']:.3f} m, worst {x['worst_m']:.3f} m ({x['worst_case']}); "
              f"valid {x['all_valid']}, verified {x['verified']}")
        for k, v in x["phases"].items():
            if not k.endswith("(calls)"):
                print(f"    {k:<32} {v:6.2f} s in {int(x['phases'][k + ' (calls)'])} calls")
        for s in x["solves"]:
            print(f"    solve {s[0]:<44} {s[1]:4d} it {s[2]:6.2f} s")
        sys.stdout.flush()
    if a.runs > 1:
        print(f"median wall_time_s {statistics.median(x['wall_time_s'] for x in out):.1f} s "
              f"over {a.runs} runs")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
