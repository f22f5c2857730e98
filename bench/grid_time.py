"""Where a finished sweep's point time went: Ipopt, NLP builds and the rest, by kind of point.

    python bench/grid_time.py SWEEP_DIR

SWEEP_DIR: a finished sweep (e.g. the 11 x 8 pole grid, ``vaultopt sweep
problems/reijne2016.toml --vary pole.stiffness=2200:3200:11 --vary pole.length=4.3:5.0:8
--technique reoptimise``). From its re-optimised rows (``wall_s``, ``attempts``,
``iterations``) and each point's ``result.json`` (the solves of the attempt the row reports:
``solve_time_s``, ``build_time_s``), printed per kind of point -- valid, without a valid
vault after one start, without one after several starts -- the points, their time, its
Ipopt and build parts, the rest (re-simulations, the evaluation, the other attempts of a
point with several) and the iterations; then the NLP builds by solve and mesh. The builds
are those of the reported attempts (a sweep worker builds each structure once; a build in
an unreported attempt is in "rest"). docs/benchmarks.md, "The grid, twelfth round".
"""
from __future__ import annotations

import argparse
import collections
import csv
import json
import os


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir")
    a = ap.parse_args(argv)
    with open(os.path.join(a.sweep_dir, "sweep.csv"), newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["technique"] == "reoptimised"]
    kinds = collections.OrderedDict((k, [0, 0.0, 0.0, 0.0, 0]) for k in (
        "valid", "no valid vault, one start", "no valid vault, several starts"))
    builds = collections.defaultdict(list)
    for r in rows:
        with open(os.path.join(a.sweep_dir, r["result_dir"], "result.json")) as f:
            solves = json.load(f)["solver"].get("solves", [])
        solve = sum(s.get("solve_time_s", 0.0) for s in solves)
        build = sum(s.get("build_time_s", 0.0) for s in solves)
        for s in solves:
            if s.get("nlp") == "built":
                builds[(s["what"].split(" (")[0], s["mesh_intervals"])].append(s["build_time_s"])
        k = ("valid" if r["outcome"] == "valid" and r["converged"] == "true" else
             "no valid vault, several starts" if int(r["attempts"] or 0) > 1 else
             "no valid vault, one start")
        c = kinds[k]
        c[0] += 1
        c[1] += float(r["wall_s"])
        c[2] += solve
        c[3] += build
        c[4] += int(r["iterations"] or 0)
    total = sum(c[1] for c in kinds.values())
    print(f"{len(rows)} re-optimised points, point time {total:.1f} s")
    for k, (n, wall, solve, build, its) in kinds.items():
        print(f"  {k}: {n} points, {wall:.1f} s: Ipopt {solve:.1f} s, builds {build:.1f} s, "
              f"rest {wall - solve - build:.1f} s; {its} iterations"
              + (f" ({1000 * solve / its:.1f} ms each in the reported attempts)" if its else ""))
    print("NLP builds (reported attempts):")
    for (what, n), ts in sorted(builds.items(), key=lambda x: (x[0][1], x[0][0])):
        print(f"  {what}, {n} intervals: " + ", ".join(f"{t:.2f}" for t in ts)
              + f" s (sum {sum(ts):.1f} s)")
    print(f"  all: {sum(sum(t) for t in builds.values()):.1f} s")


if __name__ == "__main__":
    main()
