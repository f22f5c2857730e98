"""Ipopt options of the verdict's feasibility phases, compared by iterations on 7 pole-grid points.

    python bench/verdict_options.py [--first JSON] [--finer JSON] [--self JSON]

The points (B N m^2, L m) of the 11 x 8 pole grid without a valid vault: 3000/4.9, 2900/4.3,
3200/4.7 and 2800/5.0 (one start in the grid), 2700/4.7, 2700/4.5 and 2600/5.0 (border points).
Each is ``optimise``d from the problem's own guess straight into the feasibility phases
(``feasibility_first``, as the sweep's walk does), no least-work diagnosis. ``--first`` and
``--finer``: Ipopt options added to ``optimise.FIRST_ELASTIC_OPTIONS`` (the first mesh) and
``FINER_ELASTIC_OPTIONS`` (the finer meshes). ``--self``: every converged phase is also solved
again from its own solution with these options added, and its iterations printed (what a
perfect primal start would save). Printed per point: the iterations of each phase by mesh, the
least violations, why the search stopped, the phases' solve time; then the sums. Iterations
are the figure to compare: they do not depend on the machine's load (the times vary by about
20 % between runs here). docs/benchmarks.md, "The grid, tenth round".
"""
from __future__ import annotations

import argparse
import json

import _common as C

import vaultopt
from vaultopt.problem.keys import set_keys
from vaultopt.solve import optimise as op

POINTS = ((3000, 4.9), (2900, 4.3), (3200, 4.7), (2800, 5.0), (2700, 4.7), (2700, 4.5),
          (2600, 5.0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first", default="{}", help="JSON: options added to the first mesh's phase")
    ap.add_argument("--finer", default="{}", help="JSON: options added to the finer phases")
    ap.add_argument("--self", dest="again", default=None,
                    help="JSON: also solve each phase again from its own solution with these")
    a = ap.parse_args(argv)
    print(C.machine_line())
    print(C.versions_line())
    first, finer = json.loads(a.first), json.loads(a.finer)
    op.FIRST_ELASTIC_OPTIONS = {**op.FIRST_ELASTIC_OPTIONS, **first}
    op.FINER_ELASTIC_OPTIONS = {**op.FINER_ELASTIC_OPTIONS, **finer}
    print(f"first mesh: {op.FIRST_ELASTIC_OPTIONS}; finer meshes: {op.FINER_ELASTIC_OPTIONS}")
    if a.again is not None:
        again, elastic = json.loads(a.again), op._elastic

        def _elastic(run, mesh, guess, options=None):
            el, out = elastic(run, mesh, guess, options)
            if out is not None and out["success"]:
                o2 = run.solve(el, out["w"], "the same phase from its own solution",
                               options={**(options or {}), **again})
                print(f"    {el.N} intervals: {out['iterations']} iterations from the guess, "
                      f"{o2['iterations']} from its own solution with {again}")
            return el, out

        op._elastic = _elastic
    base = vaultopt.load_problem(C.REF)
    total_it, total_s = 0, 0.0
    for B, L in POINTS:
        p = set_keys(base, {"pole.stiffness": float(B), "pole.length": float(L)})
        r = op.optimise(p, diagnose=False, feasibility_first=True)
        ph = [s for s in r.stats["solves"] if s["what"].startswith("feasibility phase")]
        its = sum(s["iterations"] for s in ph)
        t = sum(s["solve_time_s"] for s in ph)
        total_it, total_s = total_it + its, total_s + t
        v = r.stats.get("verdict") or {}
        print(f"B {B}, L {L}: {its} iterations ("
              + ", ".join(f"{s['mesh_intervals']}: {s['iterations']}" for s in ph)
              + f"), {t:.1f} s; least violation "
              + " -> ".join(f"{x:.6g}" for x in v.get("least_violation", []))
              + f"; {v.get('stopped', '')}")
    print(f"all {len(POINTS)} points: {total_it} iterations, {total_s:.1f} s in the phases")


if __name__ == "__main__":
    main()
