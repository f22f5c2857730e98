"""Benchmark of sweeps (issue 11): one warm re-optimised point, one kept point, and a stiffness x
length grid, beside today's `vaultopt optimise` of the reference problem.

    python bench/bench_sweep.py [--repeats 5] [--stiffness 2200:3200:11] [--length 4.3:5.0:8]
                                [--workers 2] [--no-grid] [--json bench/sweep_results.json]

In one process, one after the other:

1. Baseline: ``vaultopt optimise problems/reijne2016.toml --quiet`` through the CLI's ``main``
   (problem file read, guess simulated, NLP built, Ipopt, re-simulation, result directory
   written), ``--repeats`` times.
2. One re-optimised sweep point, warm: ``solve_point`` of the reference problem with
   B = 2600 N m^2, started from the reference optimum (a neighbour 78 N m^2 away), ``--repeats``
   times; with the NLP build time (``stats["history"]``) beside it.
3. One kept point: ``solve_point(..., "kept")`` (the problem's own torques simulated).
4. The grid: ``vaultopt.sweep`` of pole.stiffness x pole.length (default 2200:3200:11 x
   4.3:5.0:8 = 88 points, steps 100 N m^2 and 0.1 m), re-optimised, ``--workers`` local
   processes, written into a temporary sweep directory. With fewer points (a block of the same
   spacing, say) the 88-point time is extrapolated from the wall time per point (labelled as
   such: it holds only if the 88 points cost what these did).

Targets (issue 11): one warm point <= 0.5 s; the 11 x 8 re-optimised sweep <= 60 s on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import _common as C
from _common import med

import vaultopt
from vaultopt.cli import main as cli_main
from vaultopt.problem.keys import set_keys
from vaultopt.results.writing import init_from_result
from vaultopt.solve import sweep as sw

TARGET_POINT_S = 0.5
TARGET_GRID_S = 60.0
FULL = (11, 8)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--stiffness", default="2200:3200:11", help="pole.stiffness START:STOP:N")
    ap.add_argument("--length", default="4.3:5.0:8", help="pole.length START:STOP:N")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-grid", action="store_true")
    ap.add_argument("--json", default=str(C.BENCH / "sweep_results.json"))
    a = ap.parse_args(argv)
    log = lambda *x: print(*x, flush=True)
    log(C.machine_line())
    log(C.versions_line())
    problem = vaultopt.load_problem(C.REF)
    out = dict(machine=C.machine_line(), versions=C.versions_line(), repeats=a.repeats)

    # -- 1. baseline: `vaultopt optimise problems/reijne2016.toml`
    with tempfile.TemporaryDirectory() as tmp:
        walls = []
        for i in range(a.repeats):
            t0 = time.perf_counter()
            rc = cli_main(["optimise", str(C.REF), "--out", f"{tmp}/ref", "--force", "--quiet"])
            walls.append(time.perf_counter() - t0)
            assert rc == 0
        ref_init = init_from_result(f"{tmp}/ref", problem)
    out["baseline_optimise_s"] = walls
    log(f"1. baseline `vaultopt optimise problems/reijne2016.toml --quiet`: "
        f"median {med(walls):.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)})")

    # -- 2. one warm re-optimised point
    point = set_keys(problem, {"pole.stiffness": 2600.0})
    walls, builds, iters = [], [], []
    for i in range(a.repeats):
        pr = sw.solve_point(point, "reoptimised", [("pole.stiffness=2522", ref_init)])
        walls.append(pr.wall_s)
        h = pr.result.stats["history"]
        builds.append(sum(x["build_time_s"] for x in h))
        iters.append(pr.result.stats["iterations"])
        assert pr.result.converged
    out["warm_point_s"], out["warm_point_build_s"], out["warm_point_iterations"] = (walls, builds,
                                                                                    iters)
    log(f"2. one re-optimised point, warm (B = 2600 from the B = 2522 optimum): median "
        f"{med(walls):.2f} s, of which NLP build {med(builds):.2f} s, {med(iters):.0f} Ipopt "
        f"iterations; target {TARGET_POINT_S} s: "
        + ("met" if med(walls) <= TARGET_POINT_S else
           f"NOT met ({med(walls) / TARGET_POINT_S:.1f}x the target; the build alone is "
           f"{med(builds) / TARGET_POINT_S:.1f}x)"))

    # -- 3. one kept point
    walls = [sw.solve_point(point, "kept").wall_s for _ in range(a.repeats)]
    out["kept_point_s"] = walls
    log(f"3. one kept point (simulation of the problem's torques): median {med(walls) * 1e3:.0f} ms")

    # -- 4. the grid
    if not a.no_grid:
        vary = {"pole.stiffness": a.stiffness, "pole.length": a.length}
        na, nb = (len(sw.parse_range(v)) for v in vary.values())
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            t = vaultopt.sweep(problem, vary=vary, technique="reoptimise", workers=a.workers,
                               out=f"{tmp}/grid")
            wall = time.perf_counter() - t0
        rows = t.rows
        n = len(rows)
        ok = [r for r in rows if sw.feasible(r)]
        bad = [r for r in rows if not sw.feasible(r)]
        cpu = sum(r["wall_s"] for r in rows)
        g = dict(vary=vary, grid=[na, nb], points=n, workers=a.workers, wall_s=wall,
                 point_s_sum=cpu, feasible=len(ok), infeasible=len(bad),
                 feasible_point_s_mean=(sum(r["wall_s"] for r in ok) / len(ok)) if ok else None,
                 infeasible_point_s_mean=(sum(r["wall_s"] for r in bad) / len(bad)) if bad else None,
                 best=t.best())
        log(f"4. pole.stiffness={a.stiffness} x pole.length={a.length}: {na} x {nb} = {n} points "
            f"re-optimised, {a.workers} workers: {wall:.1f} s wall "
            f"({cpu:.1f} s of point time, {wall * a.workers / max(cpu, 1e-9):.2f} "
            f"worker-seconds per point-second); {len(ok)} valid, {len(bad)} infeasible")
        if ok:
            log(f"   per point: valid {g['feasible_point_s_mean']:.2f} s mean"
                + (f", infeasible {g['infeasible_point_s_mean']:.2f} s mean" if bad else ""))
        best = t.best()
        if best:
            log(f"   best: B = {best['pole.stiffness']:g}, L = {best['pole.length']:g} -> "
                f"{best['peak_height_m']:.3f} m")
        if n == FULL[0] * FULL[1]:
            log(f"   11 x 8 target {TARGET_GRID_S:.0f} s: "
                + ("met" if wall <= TARGET_GRID_S else f"NOT met ({wall / TARGET_GRID_S:.1f}x)"))
        else:
            full = FULL[0] * FULL[1]
            ext = wall / n * full
            g["extrapolated_88_s"] = ext
            log(f"   EXTRAPOLATED to 11 x 8 = {full} points (wall per point x {full}; holds only if "
                f"they cost what these did): "
                f"{ext:.0f} s, target {TARGET_GRID_S:.0f} s "
                + ("met" if ext <= TARGET_GRID_S else f"NOT met ({ext / TARGET_GRID_S:.1f}x)"))
        out["grid"] = g
    Path(a.json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    log(f"wrote {a.json}")


if __name__ == "__main__":
    main()
