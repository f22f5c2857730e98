"""The pole grid's costly points, solved as the sweep solves them, beside a baseline in one process.

    python bench/grid_points.py SWEEP_DIR [--points B/L ...] [--baseline not-closer|refined]

SWEEP_DIR: a finished 11 x 8 pole grid (``vaultopt sweep problems/reijne2016.toml --vary
pole.stiffness=2200:3200:11 --vary pole.length=4.3:5.0:8 --technique reoptimise``). Each point
(B N m^2 / L m) gets the starts the sweep's walk gives it, from the optima of its converged
parents in SWEEP_DIR, then the problem's own guess (``sweep.solve_point``, as a worker runs it).
Each point is solved twice, alternately, in this process: with the code as it is and with the
baseline:

- ``not-closer`` (default; points: the border points with several starts): a retry is refined
  unless its first-mesh least violation is no smaller at all (``optimise.NOT_CLOSER_RTOL`` = 0,
  the code before "The grid, eleventh round");
- ``refined`` (points: the valid points refined to verify): the refined meshes solved to Ipopt's
  default acceptable level, as the first mesh (``optimise.REFINED_OPTIONS`` empty).

Printed per point and run: the wall time, the Ipopt iterations summed over the attempts, the
verdict (meshes, least violations, why it stopped) or the height and whether it verified; then
the sums. A first, discarded solve of the first point builds the NLPs. Iterations do not
depend on the machine's load; the times here vary by about 20 % from run to run.
docs/benchmarks.md, "The grid, eleventh round".
"""
from __future__ import annotations

import argparse
import csv
import os
import time

import _common as C

import vaultopt
from vaultopt.problem.keys import set_keys
from vaultopt.results.writing import init_from_result
from vaultopt.solve import optimise as op
from vaultopt.solve import sweep as sw

BORDER = ("2600/5.0", "2700/4.5", "2700/4.6", "2700/4.7", "2700/4.8", "2700/4.9", "2800/4.3",
          "2800/4.4", "2600/4.8")
REFINED = ("2200/4.9", "2300/4.7", "2300/4.9", "2300/5.0")
STIFFNESS, LENGTH = "2200:3200:11", "4.3:5.0:8"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir")
    ap.add_argument("--points", nargs="*", default=None)
    ap.add_argument("--baseline", choices=("not-closer", "refined"), default="not-closer")
    a = ap.parse_args(argv)
    print(C.machine_line())
    print(C.versions_line())
    pts = a.points or (BORDER if a.baseline == "not-closer" else REFINED)
    base = vaultopt.load_problem(C.REF)
    grid = sw.Grid(sw.as_axes({"pole.stiffness": sw.parse_range(STIFFNESS),
                               "pole.length": sw.parse_range(LENGTH)}))
    seed = grid.seed(base)
    with open(os.path.join(a.sweep_dir, "sweep.csv"), newline="") as f:
        rows = {(float(r["pole.stiffness"]), round(float(r["pole.length"]), 3)): r
                for r in csv.DictReader(f) if r["technique"] == "reoptimised"}
    vb, vl = (list(map(float, ax.values)) for ax in grid.axes)

    def point(idx):
        return vb[idx[0]], round(vl[idx[1]], 3)

    def index(B, L):
        return (min(range(len(vb)), key=lambda i: abs(vb[i] - B)),
                min(range(len(vl)), key=lambda i: abs(vl[i] - L)))

    now = dict(rtol=op.NOT_CLOSER_RTOL, refined=dict(op.REFINED_OPTIONS))
    old = dict(now)
    if a.baseline == "not-closer":
        old["rtol"] = 0.0
    else:
        old["refined"] = {}

    def run(B, L, variant):
        op.NOT_CLOSER_RTOL, op.REFINED_OPTIONS = variant["rtol"], variant["refined"]
        idx = index(B, L)
        p = set_keys(base, {"pole.stiffness": B, "pole.length": L})
        starts = []
        for par in grid.parents(idx, seed):
            r = rows[point(par)]
            if r["converged"] == "true":
                starts.append((grid.label(par),
                               init_from_result(os.path.join(a.sweep_dir, r["result_dir"]), p)))
        starts.append((sw.OWN_GUESS, None))
        t0 = time.perf_counter()
        pr = sw.solve_point(p, "reoptimised", starts, idx, own_guess_verdict=idx != seed)
        s = time.perf_counter() - t0
        its = sum(x["iterations"] for x in pr.attempts)
        res = pr.result
        v = res.stats.get("verdict") or {}
        if res.converged:
            what = (f"{'valid' if res.valid else 'not valid'}, {res.peak_height_m:.5f} m, meshes "
                    + " -> ".join(str(x["mesh_intervals"]) for x in res.stats["solves"]))
        else:
            what = (f"{res.stats.get('solved')}, meshes {v.get('meshes')}, least violation "
                    + " -> ".join(f"{x:.6g}" for x in v.get("least_violation", []))
                    + f", {v.get('stopped')}")
        return s, its, what

    B0, L0 = map(float, pts[0].split("/"))
    run(B0, L0, old)     # builds the NLPs
    tot = {"baseline": [0.0, 0], "this tree": [0.0, 0]}
    for pt in pts:
        B, L = map(float, pt.split("/"))
        for name, var in (("baseline", old), ("this tree", now)):
            s, its, what = run(B, L, var)
            tot[name][0] += s
            tot[name][1] += its
            print(f"B {B:.0f}, L {L}: {name}: {s:.1f} s, {its} iterations; {what}", flush=True)
    for name, (s, its) in tot.items():
        print(f"all {len(pts)} points, {name}: {s:.1f} s, {its} iterations")
    op.NOT_CLOSER_RTOL, op.REFINED_OPTIONS = now["rtol"], now["refined"]


if __name__ == "__main__":
    main()
