"""Benchmark of fast repeated solves (issue 11): the NLP built once per structure and process,
its derivative functions cached on disk, beside the NLP built anew every time (today's code).

    python bench/bench_fast.py [--repeats 5] [--baseline-tree DIR] [--no-cli] [--no-point]
                               [--cache DIR] [--baseline-cache DIR] [--json bench/fast_results.json]

In one run, one after the other:

1. The whole CLI, ``vaultopt optimise problems/reijne2016.toml --out DIR --force --quiet``, as a
   new process each time (wall time and the process's CPU time, user + system):
   (``--time-limit 600``: the default 60 s cap is a wall-clock cap and can bind on a loaded
   machine.)
   (a) from ``--baseline-tree DIR`` if given -- a checkout of the code before this change, e.g.
       ``git archive 2dace27 | tar -x -C /tmp/base`` -- run with ``PYTHONPATH=DIR``;
   (b) this tree, compiled NLP cache warm (one run first fills it, in ``--cache DIR`` or a
       temporary ``VAULTOPT_CACHE``, compiling in the run itself: ``VAULTOPT_NLP_COMPILE=wait``,
       ~7 min (both stages, -O0 and -O1) once per structure and source version);
   (c) this tree with the NLP cache off (``VAULTOPT_NLP_CACHE=0``): the NLP generated.
   Then where the time of one warm run goes: a driver process times the imports, reading the
   problem, the initial guess (one simulation), the NLP (transcription + derivative functions
   + solver), Ipopt, the verification (re-simulation, every-instant limit check) and writing
   the result directory.
2. One re-optimised sweep point, warm (``solve_point`` of B = 2600 N m^2 from the B = 2522
   optimum, as bench_sweep.py): with the NLP reused (``--repeats`` times after a first call
   that builds it), and with the NLP built anew for every point (``STRUCTURES.clear()`` before
   each call: today's behaviour), and with the NLP reused but MUMPS's automatic
   ordering (``optimise.IPOPT_ORDERING`` off), interleaved.

Targets (issue 11): one warm point <= 0.5 s; the CLI with the cache warm <= 1.0 s wall. The
11 x 8 grid: ``python bench/bench_sweep.py`` (its point 4).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as C
from _common import med

TARGET_POINT_S = 0.5
TARGET_CLI_S = 1.0

DRIVER = r"""
import time, json, sys
T = {}
t0 = time.perf_counter()
import vaultopt.cli as cli_mod
from vaultopt.solve import optimise as so
from vaultopt.solve import collocation as co
from vaultopt.results import writing
T["import"] = time.perf_counter() - t0
acc = {"simulate": 0.0, "check_limits": 0.0, "nlp": 0.0, "ipopt": 0.0, "transcription": 0.0}
def wrap(obj, name, key):
    f = getattr(obj, name)
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t
    setattr(obj, name, g)
wrap(so._Run, "simulate", "simulate")
from vaultopt.solve import workflows as wf
wrap(wf, "check_limits", "check_limits")   # inside each simulation (workflows.simulate_problem)
wrap(so._Run, "transcription", "transcription")
t = time.perf_counter()
p = cli_mod.load_problem(sys.argv[1]) if hasattr(cli_mod, "load_problem") else None
from vaultopt.problem.parse import load_problem
p = load_problem(sys.argv[1])
T["read problem"] = time.perf_counter() - t
t = time.perf_counter()
r = so.optimise(p, time_limit=600.0)
T["optimise"] = time.perf_counter() - t
s = r.stats["solves"][0]
T["NLP: transcription"] = acc["transcription"]
T["NLP: derivatives + solver (" + s.get("nlp", "?") + ")"] = sum(x["build_time_s"] for x in r.stats["solves"])
T["Ipopt"] = sum(x["solve_time_s"] for x in r.stats["solves"])
T["simulations (guess, verification)"] = acc["simulate"]
T["every-instant limit check (part of the simulations)"] = acc["check_limits"]
T["optimise: rest"] = T["optimise"] - sum(T[k] for k in list(T) if k.startswith(("NLP", "Ipopt", "simul")))
t = time.perf_counter()
writing.write_optimisation(p, r, sys.argv[2], force=True)
T["write result directory"] = time.perf_counter() - t
T["iterations"] = r.stats["iterations"]
T["peak_height_m"] = r.peak_height_m
print(json.dumps(T))
"""


def run_cli(env_extra, out, pythonpath=None):
    """(wall s, CPU s of the child, peak height line) of one `vaultopt optimise` process."""
    env = dict(os.environ, **env_extra)
    # compiled bytecode kept, as an installed package has it (without it every run compiles
    # ~50 vaultopt modules from source: ~0.1 s)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "vaultopt", "optimise", str(C.REF), "--out", out,
                        "--force", "--quiet", "--time-limit", "600"], capture_output=True, text=True, env=env,
                       cwd=pythonpath or C.ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    assert r.returncode == 0, r.stdout + r.stderr
    return wall, cpu, r.stdout.splitlines()[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline-tree", help="a checkout of the code before this change")
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--no-point", action="store_true")
    ap.add_argument("--cache", help="the VAULTOPT_CACHE to use and keep (default: a temporary "
                    "one; its compiled NLP takes ~7 min to fill, both stages)")
    ap.add_argument("--baseline-cache", help="the VAULTOPT_CACHE of the baseline tree (default: a "
                    "temporary one); give a warm one for a baseline that has the NLP cache, or its "
                    "runs compile in the background while the others are measured")
    ap.add_argument("--json", default=str(C.BENCH / "fast_results.json"))
    a = ap.parse_args(argv)
    log = lambda *x: print(*x, flush=True)
    log(C.machine_line())
    log(C.versions_line())
    out = dict(machine=C.machine_line(), versions=C.versions_line(), repeats=a.repeats)
    with tempfile.TemporaryDirectory() as tmp:
        # the measured runs never start a compiler (the warm-up has compiled)
        cache = {"VAULTOPT_CACHE": a.cache or f"{tmp}/cache", "VAULTOPT_NLP_CACHE": "1",
                 "VAULTOPT_NLP_COMPILE": "off"}
        if not a.no_cli:
            cases = []
            if a.baseline_tree:
                cases.append(("baseline tree", {"VAULTOPT_CACHE": a.baseline_cache or f"{tmp}/base-cache"},
                              a.baseline_tree))
            cases += [("this tree, compiled NLP cache warm", cache, None),
                      ("this tree, NLP cache off", {**cache, "VAULTOPT_NLP_CACHE": "0"}, None)]
            t = time.perf_counter()
            run_cli({**cache, "VAULTOPT_NLP_COMPILE": "wait"}, f"{tmp}/warmup")   # fills it
            log(f"warm-up run (compiles the NLP if not in the cache): "
                f"{time.perf_counter() - t:.1f} s")
            if a.baseline_tree:
                run_cli(cases[0][1], f"{tmp}/warmup", a.baseline_tree)  # its integrators
            res = {}
            for i in range(a.repeats):                 # interleaved: the same load for each
                for name, env, tree in cases:
                    res.setdefault(name, []).append(run_cli(env, f"{tmp}/cli", tree))
            out["cli"] = {}
            for name, _, _ in cases:
                walls = [w for w, _, _ in res[name]]
                cpus = [c for _, c, _ in res[name]]
                out["cli"][name] = dict(wall_s=walls, cpu_s=cpus, first_line=res[name][0][2])
                log(f"1. CLI {name}: wall median {med(walls):.2f} s (runs "
                    f"{', '.join(f'{w:.2f}' for w in walls)}), CPU median {med(cpus):.2f} s")
                log(f"   {res[name][0][2]}")
            warm = med(out["cli"]["this tree, compiled NLP cache warm"]["wall_s"])
            log(f"   target {TARGET_CLI_S} s wall with the cache warm: "
                + ("met" if warm <= TARGET_CLI_S else f"NOT met ({warm / TARGET_CLI_S:.1f}x)"))
            # where the time of one warm run goes
            phases = []
            for i in range(a.repeats):
                env = dict(os.environ, **cache)
                env.pop("PYTHONDONTWRITEBYTECODE", None)
                r = subprocess.run([sys.executable, "-c", DRIVER, str(C.REF), f"{tmp}/drv"],
                                   capture_output=True, text=True, env=env, cwd=C.ROOT)
                assert r.returncode == 0, r.stderr
                phases.append(json.loads(r.stdout.strip().splitlines()[-1]))
            out["cli_phases"] = phases
            log("   one warm run, by phase (median of "
                f"{a.repeats}, wall s):")
            for k in phases[0]:
                if k in ("iterations", "peak_height_m"):
                    continue
                log(f"     {k:45s} {med([p.get(k, 0.0) for p in phases]):6.3f}")
            log(f"     Ipopt iterations {phases[0]['iterations']}, peak "
                f"{phases[0]['peak_height_m']:.9f} m")
        if not a.no_point:
            os.environ.update(cache)
            import vaultopt
            from vaultopt.problem.keys import set_keys
            from vaultopt.solve import sweep as sw
            from vaultopt.solve import optimise as solve_optimise
            from vaultopt.solve.collocation import STRUCTURES
            problem = vaultopt.load_problem(C.REF)
            r0 = solve_optimise.optimise(problem, time_limit=600.0)
            init = (r0.sim.columns, r0.profile, float(r0.T))
            point = set_keys(problem, {"pole.stiffness": 2600.0})
            starts = [("pole.stiffness=2522", init)]
            first = sw.solve_point(point, "reoptimised", starts)
            warm_opts = dict(solve_optimise.IPOPT_ORDERING)
            solve_optimise.IPOPT_ORDERING.clear()        # MUMPS's automatic ordering
            sw.solve_point(point, "reoptimised", starts)   # (its solver created once)
            solve_optimise.IPOPT_ORDERING.update(warm_opts)
            reused, rebuilt, cold_opts = [], [], []
            for i in range(a.repeats):
                solve_optimise.IPOPT_ORDERING.clear()
                c0 = time.process_time()
                pr = sw.solve_point(point, "reoptimised", starts)
                cpu = time.process_time() - c0
                solve_optimise.IPOPT_ORDERING.update(warm_opts)
                cold_opts.append((pr.wall_s, 0.0, pr.result.stats["iterations"],
                                  pr.result.stats["solves"][0]["nlp"], cpu,
                                  pr.result.peak_height_m))
                c0 = time.process_time()
                pr = sw.solve_point(point, "reoptimised", starts)
                cpu = time.process_time() - c0
                assert pr.result.converged
                reused.append((pr.wall_s, sum(x["build_time_s"] for x in pr.result.stats["solves"]),
                               pr.result.stats["iterations"], pr.result.stats["solves"][0]["nlp"],
                               cpu, pr.result.peak_height_m))
                STRUCTURES.clear()
                os.environ["VAULTOPT_NLP_CACHE"] = "0"
                c0 = time.process_time()
                pr = sw.solve_point(point, "reoptimised", starts)
                cpu = time.process_time() - c0
                os.environ["VAULTOPT_NLP_CACHE"] = "1"
                rebuilt.append((pr.wall_s, sum(x["build_time_s"] for x in pr.result.stats["solves"]),
                                pr.result.stats["iterations"], pr.result.stats["solves"][0]["nlp"],
                                cpu, pr.result.peak_height_m))
                # the NLP just built (interpreted, the cache off) is now the one in memory: the
                # next repeat's "reused" runs would reuse it (until 2026-12-24 they did, so
                # their median was mostly of the interpreted NLP); the compiled one back first
                STRUCTURES.clear()
                sw.solve_point(point, "reoptimised", starts)
            out["point"] = dict(first_s=first.wall_s, reused=reused, rebuilt=rebuilt,
                                cold_options=cold_opts, warm_options=warm_opts)
            for name, rows in (("NLP reused", reused), ("NLP built per point", rebuilt),
                               ("NLP reused, MUMPS's automatic ordering", cold_opts)):
                log(f"2. one re-optimised point, warm, {name}: median {med([r[0] for r in rows]):.3f} s"
                    f" (runs {', '.join(f'{r[0]:.2f}' for r in rows)}), of which NLP "
                    f"{med([r[1] for r in rows]):.3f} s, {med([r[2] for r in rows]):.0f} "
                    f"iterations, NLP {rows[0][3]}; CPU median {med([r[4] for r in rows]):.3f} s; "
                    f"peak {rows[0][5]:.9f} m")
            m = med([r[0] for r in reused])
            log(f"   target {TARGET_POINT_S} s: " + ("met" if m <= TARGET_POINT_S else
                                                    f"NOT met ({m / TARGET_POINT_S:.1f}x)"))
    Path(a.json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    log(f"wrote {a.json}")


if __name__ == "__main__":
    main()
