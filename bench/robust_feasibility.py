"""Does ANY torque profile keep all scenarios of [optimisation.robust] valid? (issue 12)

    python bench/robust_feasibility.py [PROBLEM] [--mesh N]

Re-simulates candidate profiles under every scenario (solve.robust.scenarios with the problem's
[optimisation.robust], else the defaults), release as the pole straightens, every limit checked
at every instant (limits_check.VERIFY_REL), and prints per candidate how many scenarios are
valid vaults, the worst height and what the invalid ones break. Candidates: the problem's own
(hand-tuned) profile, the plain optimum, the plain optimum x 0.97 and x 1.03, and any
torques.csv given with --profile (e.g. a robust optimum of smaller perturbations). A candidate keeping every scenario valid shows the
target is a question of the optimiser, not of the model.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from vaultopt.model.torques import TorqueProfile
from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.problem.torques_csv import load_torques_csv
from vaultopt.problem.types import Robust
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import Run, optimise
from vaultopt.solve.robust import robustness_of, scenarios


def show(name, run, prob, prof, scs, T):
    t0 = time.perf_counter()
    es = robustness_of(run, prob, prof, scs, T)
    hs = [e["resimulated_peak_height_m"] for e in es]
    nv = sum(e["valid"] for e in es)
    worst = min((h if h is not None else -np.inf) for h in hs)
    print(f"{name:<40} valid {nv}/{len(es)}  nominal {hs[0] or float('nan'):.3f} m  worst "
          f"{worst:.3f} m  ({time.perf_counter() - t0:.1f} s)")
    for e in es:
        if not e["valid"]:
            why = e["outcome"] if e["outcome"] != "valid" else ""
            print(f"    {e['case']:<14} {e['resimulated_peak_height_m'] or float('nan'):.3f}"
                  f" {why} {'; '.join(e['limits_broken'])[:300]}")
    return nv, worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default="problems/reijne2016-robust.toml")
    ap.add_argument("--mesh", type=int, default=None)
    ap.add_argument("--profile", action="append", default=[],
                    help="a torques.csv (time_s, M1_Nm, ...) to re-simulate too (repeatable)")
    a = ap.parse_args(argv)
    prob = load_problem(a.problem)
    if a.mesh:
        d = prob.to_dict()
        d["optimisation"]["mesh_intervals"] = a.mesh
        prob = problem_from_dict(d)
    rob = prob.optimisation.robust or Robust()
    scs = scenarios(rob, wf.model_for(prob).joint_names)
    run = Run(prob, None, 600.0, 500)
    show("problem's profile", run, prob, prob.torques, scs, 0.9)
    t0 = time.perf_counter()
    plain = optimise(prob, diagnose=False)
    print(f"plain optimum {plain.peak_height_m:.3f} m, {time.perf_counter() - t0:.1f} s")
    show("plain optimum", run, prob, plain.profile, scs, plain.T)
    for k in (0.97, 1.03):
        show(f"plain optimum x {k}", run, prob,
             TorqueProfile(plain.profile.time, np.asarray(plain.profile.M) * k), scs, plain.T)
    for path in a.profile:
        show(path, run, prob, load_torques_csv(path), scs, plain.T)
    return 0


if __name__ == "__main__":
    sys.exit(main())
