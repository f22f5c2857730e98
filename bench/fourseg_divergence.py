"""Why the four-segment thesis optimum does not verify: the collocation solution against its
re-simulation, state by state, and how strongly the four-segment vault amplifies a small error.

    .venv/bin/python bench/fourseg_divergence.py [--mesh 12] [--degree 3] [--smoothing 1e-3]
                                                 [--out FILE]

(degree 3 and torque_smoothing 1e-3 are the defaults of vaultopt, not the problem's own degree 5
and 0.1, which it uses since this measurement; bench/fourseg_divergence_mesh12.txt was measured
with the problem's [simulation] at 1e-12)

1. Solves problems/reijne2016-4seg.toml on one uniform mesh (no refinement) from the hand-tuned
   start, as ``vaultopt optimise`` does first, and re-simulates the optimal torques (IDAS,
   released at the optimal T).
2. At every mesh point: the re-simulated state minus the collocation state (the global error),
   and the local error of each interval (IDAS from the collocation state at its start, over that
   interval alone, against the collocation state at its end; scaled: 1 m, 0.3 rad, 3 m/s or rad/s,
   as optimise._refine_mesh).
3. The gain from a few mesh points to release: the largest singular value of the finite-difference
   Jacobian of the state 1 ms before release with respect to the state there (scaled as above):
   how much an error made there is amplified by the open-loop vault by release.
4. The torque interpolation: the profile the simulator uses is the NLP's (piecewise linear through
   the mesh-point torques), compared at every collocation point.

Results of a run are in docs/benchmarks.md, "Four segments". Not part of the test suite (about
15 s quiet for mesh 12).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

import _common  # noqa: F401  (sys.path)
from vaultopt.problem import load_problem
from vaultopt.solve import optimise as op
from vaultopt.solve import workflows as wf
from vaultopt.solve.limits_check import VERIFY_REL, check_limits

FOUR = _common.ROOT / "problems" / "reijne2016-4seg.toml"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh", type=int, default=12)
    ap.add_argument("--degree", type=int, default=3)
    ap.add_argument("--smoothing", type=float, default=1e-3)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    lines = []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    p = load_problem(FOUR)
    p = dataclasses.replace(p, optimisation=dataclasses.replace(
        p.optimisation, mesh_intervals=a.mesh, degree=a.degree, max_refinements=0,
        torque_smoothing=a.smoothing))
    run = op._Run(p, None, 900.0, None)
    sim0 = run.simulate()
    guess = (sim0.columns, p.torques, float(sim0.release_time))
    t0 = time.perf_counter()
    tr = run.transcription(None)
    out = run.solve(tr, op.guess_from_trajectory(tr, *guess), "first solve")
    att = op._evaluate(run, tr, out, "direct")
    say(f"mesh {tr.N} intervals, degree {tr.d}: {out['status']} after {out['iterations']} "
        f"iterations (build {out['t_build_s']:.1f} s, Ipopt {out['t_solve_s']:.1f} s; "
        f"{time.perf_counter() - t0:.1f} s with the re-simulation)")
    say(f"peak height: collocation {att.peak_height:.5f} m, re-simulated "
        f"{att.sim.summary['peak_height_m']:.5f} m ({att.sim.outcome})")
    for v in check_limits(p, att.sim, torques=att.prof, rel=VERIFY_REL):
        say(f"  broken: {v.words}")
    sol, T, m = att.sol, att.T, tr.m
    names = m.state_names
    tm = tr.mesh_t * T
    cols = att.sim.columns
    scale = np.array([1.0, 1.0] + [0.3] * (m.nq - 2) + [3.0] * m.nq)
    Xs = np.array([np.interp(tm, cols["time_s"], cols[n]) for n in names]).T
    simr = wf.simulator_for(p)
    say("")
    say("t (s)   global error (scaled, largest state)      local error of the interval ending here")
    for i in range(tr.N + 1):
        g = (Xs[i] - sol["X_mesh"][i]) / scale
        k = int(np.argmax(np.abs(g)))
        loc = ""
        if i > 0:
            o = simr.propagate(att.pole, sol["X_mesh"][i - 1], sol["Z_mesh"][i - 1], tm[i - 1],
                               tm[i], att.prof)
            e = (sol["X_mesh"][i] - o[0]) / scale
            j = int(np.argmax(np.abs(e)))
            loc = f"{abs(e[j]):.2e} ({names[j]})"
        say(f"{tm[i]:.4f}  {abs(g[k]):.2e} ({names[k]}: {Xs[i][k] - sol['X_mesh'][i][k]:+.4f})"
            f"{'':8s}{loc}")
    say("")
    say("gain to 1 ms before release (largest singular value, scaled)")
    t_end = tm[-1] - 1e-3
    for i in sorted({0, tr.N // 4, tr.N // 2, (3 * tr.N) // 4, tr.N - 2}):
        x, z = sol["X_mesh"][i], sol["Z_mesh"][i]
        ref = simr.propagate(att.pole, x, z, tm[i], t_end, att.prof)[0]
        J = []
        for k in range(m.nx):
            e = np.zeros(m.nx)
            e[k] = 1e-6 * scale[k]
            o = simr.propagate(att.pole, x + e, z, tm[i], t_end, att.prof)[0]
            J.append((o - ref) / 1e-6 / scale)
        s = np.linalg.svd(np.array(J).T, compute_uv=False)
        say(f"  from t = {tm[i]:.3f} s: {s[0]:.3g} (next {s[1]:.3g}, {s[2]:.3g})")
    # the torques the simulator applies at the collocation points against the NLP's
    Ic = np.array([att.prof.value(t) for t in tr.t_col * T])
    Un = sol["U"]
    Uc = np.array([(1 - tau) * Un[i] + tau * Un[i + 1] for i in range(tr.N)
                   for tau in tr.tau[1:]])
    say("")
    say(f"torque interpolation, simulator against NLP at the collocation points: largest "
        f"difference {np.max(np.abs(Ic - Uc)):.2g} N m")
    if a.out:
        with open(a.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
