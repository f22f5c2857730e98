"""The verdict's feasibility phases of a point without a valid vault, started from a neighbour's.

    python bench/verdict_neighbour.py

For 4 pairs of neighbouring points of the 11 x 8 pole grid that have no valid vault (A, then
its neighbour B, as the sweep's walk reaches B: from the problem's own guess, straight into the
feasibility phases), B's phases are solved three more ways, each started from A's least-violation
vault *on the same mesh* (the NLP's own variables, as no sweep start carries them today): with
the verdict's options (``optimise.FIRST_ELASTIC_OPTIONS``, ``FINER_ELASTIC_OPTIONS``), with the
barrier started lower (mu_init 1e-4 on 12 intervals, 1e-5 on 24) and with it at 1e-6 and the
bound pushes 1e-6. Printed per run: the iterations of each phase by mesh, the least violations,
why the search stopped, the wall time. Iterations are the figure to compare (the times vary by
about 20 % between runs here). docs/benchmarks.md, "The grid, twelfth round".
"""
from __future__ import annotations

import os
import time

import _common as C

import vaultopt
from vaultopt.problem.keys import set_keys
from vaultopt.solve import optimise as op

PAIRS = (((3000, 4.9), (3100, 4.9)), ((3000, 4.9), (3000, 5.0)), ((2900, 4.5), (3000, 4.5)),
         ((3100, 4.6), (3100, 4.7)))
VARIANTS = (("A's vault, the verdict's options", {}),
            ("A's vault, mu_init 1e-4 / 1e-5", {12: {"mu_init": 1e-4}, 24: {"mu_init": 1e-5}}),
            ("A's vault, mu_init and bound pushes 1e-6",
             {n: {"mu_init": 1e-6, "bound_push": 1e-6, "bound_frac": 1e-6} for n in (12, 24)}))


def main():
    os.environ.setdefault("VAULTOPT_NLP_CACHE", "0")
    print(C.machine_line())
    print(C.versions_line())
    base = vaultopt.load_problem(C.REF)
    last, start = {}, {"w": None, "options": {}}
    elastic = op._elastic

    def _elastic(run, mesh, guess, options=None):
        n = len(mesh)
        if start["w"] is not None and n in start["w"]:
            el = run.transcription(mesh, elastic=True)
            out = run.solve(el, start["w"][n], "feasibility phase (least violation of the limits)",
                            options={**(options or {}), **start["options"].get(n, {})})
        else:
            el, out = elastic(run, mesh, guess, options)
        if out is not None:
            last[n] = out["w"]
        return el, out

    op._elastic = _elastic

    def verdict(B, L):
        p = set_keys(base, {"pole.stiffness": float(B), "pole.length": float(L)})
        t0 = time.perf_counter()
        r = op.optimise(p, diagnose=False, feasibility_first=True)
        ph = [s for s in r.stats["solves"] if s["what"].startswith("feasibility phase")]
        v = r.stats.get("verdict") or {}
        its = sum(s["iterations"] for s in ph)
        return its, (f"{its} iterations (" + ", ".join(f"{s['mesh_intervals']}: {s['iterations']}"
                                                        for s in ph)
                     + "); least violation " + " -> ".join(f"{x:.6g}" for x in
                                                          v.get("least_violation", []))
                     + f"; {v.get('stopped', '')}; {time.perf_counter() - t0:.1f} s")

    verdict(*PAIRS[0][0])            # builds the NLPs (not counted)
    sums = {"own guess": 0, **{name: 0 for name, _ in VARIANTS}}
    for A, B in PAIRS:
        start["w"] = None
        last.clear()
        _, text = verdict(*A)
        print(f"A = B {A[0]}, L {A[1]}: {text}")
        wA = dict(last)
        its, text = verdict(*B)
        sums["own guess"] += its
        print(f"  B = B {B[0]}, L {B[1]}, the own guess: {text}")
        for name, opts in VARIANTS:
            start["w"], start["options"] = wA, opts
            its, text = verdict(*B)
            sums[name] += its
            print(f"  B, {name}: {text}")
        start["w"] = None
    print("sums over the 4 points B: " + "; ".join(f"{k} {v}" for k, v in sums.items()))


if __name__ == "__main__":
    main()
