"""What building the collocation NLP of one structure costs, by part and mesh.

    python bench/nlp_build.py [--meshes 12 24 48] [--elastic | --no-elastic]

For the reference problem's NLP on uniform meshes (the feasibility phase's elastic NLP by
default, which a sweep worker builds on 12, 24 and 48 intervals): the symbolic NLP
(``Transcription`` with ``reuse=False``), the SX functions of ``Transcription._generate`` (the
expanded NLP, its gradient, the constraint Jacobian by blocks, the exact Hessian of the
Lagrangian) and Ipopt's solver object (``casadi.nlpsol``); then the instructions of the NLP,
its Jacobian and its Hessian, which an Ipopt iteration evaluates. One run each (a build does not
vary by more than the machine's ~20 %). docs/benchmarks.md, "The grid, twelfth round".
"""
from __future__ import annotations

import argparse
import os
import time

import _common as C

import casadi as ca
import numpy as np

import vaultopt
from vaultopt.solve import collocation as co
from vaultopt.solve import optimise as op


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, nargs="*", default=[12, 24, 48])
    ap.add_argument("--elastic", action=argparse.BooleanOptionalAction, default=True)
    a = ap.parse_args(argv)
    os.environ.setdefault("VAULTOPT_NLP_CACHE", "0")
    print(C.machine_line())
    print(C.versions_line())
    p = vaultopt.load_problem(C.REF)
    for n in a.meshes:
        spec = op._spec(p, np.full(n, 1.0 / n), elastic=a.elastic)
        t0 = time.perf_counter()
        tr = co.Transcription(spec, reuse=False)
        t1 = time.perf_counter()
        fns = tr._generate()
        t2 = time.perf_counter()
        s = ca.nlpsol("bench", "ipopt", fns["nlp"],
                      {"print_time": False, "grad_f": fns["grad_f"], "jac_g": fns["jac_g"],
                       "hess_lag": fns["hess_lag"], "ipopt": {"print_level": 0, "sb": "yes"}})
        t3 = time.perf_counter()
        del s
        ins = {k: fns[k].n_instructions() for k in ("nlp", "jac_g", "hess_lag")}
        print(f"{n} intervals ({'elastic' if a.elastic else 'plain'}; {tr.w.shape[0]} variables, "
              f"{tr.g.shape[0]} constraints): symbolic NLP {t1 - t0:.2f} s, SX functions "
              f"{t2 - t1:.2f} s, nlpsol {t3 - t2:.2f} s, together {t3 - t0:.2f} s; instructions: "
              + ", ".join(f"{k} {v}" for k, v in ins.items()))


if __name__ == "__main__":
    main()
