"""Benchmark of the model: one warm-started pole solve and one forward simulation of a vault.

    python bench/bench_model.py [--reps 7] [--solves 2000] [--runs 7]

(a) Pole: ``vaultopt.model.pole.PoleSolver.solve(chord, moment, z0=previous.z)`` (CasADi Newton, one call
    from Python) against ``bench/scipy_vault.solve_pole(l, M1, guess=previous z)``
    (``scipy.optimize.root``, hybr, analytic Jacobian), on the same sequence of slowly varying
    (chord, moment): chord/L = 0.85 + 0.08 cos(2 pi i / n), M = 150 sin(2 pi i / n) N m, i.e.
    a change of about 2.5e-4 L and 0.5 N m between solves (n = 2000). Reported: microseconds per
    solve, median over ``--reps`` repetitions of the whole sequence.
(b) Vault: the reference problem (problems/reijne2016.toml, its own torque profile, default
    simulation options: IDAS, rtol = atol = 1e-10, 500 Hz output, release at chord 0.99 L)
    simulated by ``vaultopt.simulate.Simulator.run`` against ``scipy_vault.simulate`` (DOP853,
    rtol = atol = 1e-10, 500 Hz output) with the same torques, pole and take-off state read from
    the problem. Reported: milliseconds per vault, median of ``--runs`` runs.

First-call (build) costs are reported separately: building the CasADi pole functions, the
VaultModel (symbolic model + functions) and the first run of a fresh Simulator (it creates its
IDAS integrators lazily, one per distinct output-grid size).
"""
from __future__ import annotations

import argparse
import os
import tempfile
import math

import numpy as np

import _common as C  # noqa: F401  (puts the repo root on sys.path)
from _common import med, repeat, timed

import scipy_vault as sv
from vaultopt.model import pole as vpole
from vaultopt.problem import load_problem
from vaultopt.solve.simulate import Simulator
from vaultopt.model.vault import VaultModel

TARGET_POLE_US = 50.0
TARGET_VAULT_MS = 30.0
MATLAB_VAULT_S = 17.0


def pole_sequence(L, n):
    i = np.arange(n)
    chord = L * (0.85 + 0.08 * np.cos(2 * math.pi * i / n))
    moment = 150.0 * np.sin(2 * math.pi * i / n)
    return chord, moment


def bench_pole(B, L, n, reps):
    chord, moment = pole_sequence(L, n)
    props = vpole.PoleProperties(B, L)

    # first-call costs
    _, t_build = timed(vpole._build_functions)
    p = vpole.PoleSolver(props)
    sol, t_first = timed(p.solve, float(chord[0]), float(moment[0]))
    assert sol.ok, sol.message
    _, t_first_sp = timed(sv.solve_pole, float(chord[0]), float(moment[0]), B, L)

    def run_vaultopt():
        pp = vpole.PoleSolver(props)
        s = pp.solve(float(chord[0]), float(moment[0]))
        z = s.z
        out = np.empty(n)
        for k in range(n):
            s = pp.solve(float(chord[k]), float(moment[k]), z0=z)
            z = s.z
            out[k] = s.normal_force
        return out

    def run_scipy():
        z = sv.solve_pole(float(chord[0]), float(moment[0]), B, L)[2]
        out = np.empty(n)
        for k in range(n):
            Rn, U, z = sv.solve_pole(float(chord[k]), float(moment[k]), B, L, guess=z)
            out[k] = Rn
        return out

    def run_raw():
        # the same CasADi function through CasADi's ordinary Python call (converts every
        # argument to DM), no Pole.solve wrapper; Pole.solve binds numpy buffers instead
        z = p.solve(float(chord[0]), float(moment[0])).z
        par = p.par(0.0, 0.0)
        for k in range(n):
            par[0], par[1] = chord[k], moment[k]
            z = vpole.SOLVE_F(z, par)[0]

    rn_v, rn_s = run_vaultopt(), run_scipy()
    agree = float(np.max(np.abs(rn_v - rn_s) / np.maximum(1.0, np.abs(rn_s))))
    tv = repeat(run_vaultopt, reps)
    ts = repeat(run_scipy, reps)
    tr = repeat(run_raw, reps)
    return dict(us_raw=1e6 * med(tr) / n, n=n, reps=reps, us_vaultopt=1e6 * med(tv) / n, us_scipy=1e6 * med(ts) / n,
                us_vaultopt_min=1e6 * min(tv) / n, us_scipy_min=1e6 * min(ts) / n,
                build_s=t_build, first_solve_ms=1e3 * t_first, first_solve_scipy_ms=1e3 * t_first_sp,
                max_rel_diff_Rn=agree)


def bench_vault(problem, runs):
    segs = tuple(problem.athlete.segments)
    s = problem.simulation
    opts = problem.simulation
    x0 = problem.takeoff_state
    prof = problem.torques
    _, t_model = timed(VaultModel, segs)
    model = VaultModel(segs)
    sim, t_ctor = timed(Simulator, model, s.rtol, s.atol)
    r0, t_first = timed(sim.run, problem.pole, x0, prof, opts)
    # compiled integrators (vaultopt.compiled): first with an empty cache (compiles), then a
    # fresh Simulator with the cache warm (loads)
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("VAULTOPT_CACHE")
        os.environ["VAULTOPT_CACHE"] = cache
        try:
            csim = Simulator(model, s.rtol, s.atol, compiled=True)
            rc0, t_compile = timed(csim.run, problem.pole, x0, prof, opts)
            csim = Simulator(model, s.rtol, s.atol, compiled=True)
            rc, t_load = timed(csim.run, problem.pole, x0, prof, opts)
        finally:
            if old is None:
                del os.environ["VAULTOPT_CACHE"]
            else:
                os.environ["VAULTOPT_CACHE"] = old

    B, L = problem.pole.stiffness, problem.pole.length
    tk = [float(t) for t in prof.time]
    M1 = [float(v) for v in prof.M[:, 0]]
    M2 = [float(v) for v in prof.M[:, 1]]
    args = dict(rtol=s.rtol, atol=s.atol, B=B, L=L, x0=tuple(float(v) for v in x0),
                t_max=s.t_max, output_rate=s.output_rate)
    rs, t_first_sp = timed(sv.simulate, tk, M1, M2, **args)
    # interleaved, so that a change in the machine's speed hits all three alike
    tv, tc, ts = [], [], []
    for _ in range(runs):
        tv.append(timed(sim.run, problem.pole, x0, prof, opts)[1])
        tc.append(timed(csim.run, problem.pole, x0, prof, opts)[1])
        ts.append(timed(sv.simulate, tk, M1, M2, **args)[1])
    r = sim.run(problem.pole, x0, prof, opts)
    rc = csim.run(problem.pole, x0, prof, opts)
    return dict(runs=runs, ms_vaultopt=1e3 * med(tv), ms_scipy=1e3 * med(ts),
                ms_vaultopt_min=1e3 * min(tv), ms_scipy_min=1e3 * min(ts),
                ms_compiled=1e3 * med(tc), ms_compiled_min=1e3 * min(tc),
                compiled_active=csim.compiled, compiled_error=csim.compiled_error,
                compile_first_run_s=t_compile, compiled_load_first_run_s=t_load,
                compiled_peak_diff_m=abs(rc.summary["peak_height_m"] - r.summary["peak_height_m"]),
                compiled_samples=len(rc.columns["time_s"]),
                model_build_s=t_model, simulator_ctor_s=t_ctor, first_run_s=t_first,
                first_run_scipy_s=t_first_sp,
                outcome=r.outcome, reason=r.reason,
                release_vaultopt=r.release_time, release_scipy=rs["release_time"],
                peak_vaultopt=r.summary["peak_height_m"], peak_scipy=rs["peak_height_m"],
                samples=len(r.columns["time_s"]), samples_scipy=int(rs["t"].size),
                scipy_nfev=rs["nfev"], scipy_pole_solves=rs["n_pole_solves"],
                first_outcome=r0.outcome)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7, help="repetitions of the pole sequence (>= 5)")
    ap.add_argument("--solves", type=int, default=2000, help="pole solves per repetition")
    ap.add_argument("--runs", type=int, default=7, help="simulations per implementation (>= 5)")
    ap.add_argument("--problem", default=str(C.REF))
    a = ap.parse_args(argv)
    problem = load_problem(a.problem)
    print(C.machine_line())
    print(C.versions_line())
    print(f"problem: {a.problem}")
    print()

    pb = bench_pole(problem.pole.stiffness, problem.pole.length, a.solves, a.reps)
    print(f"(a) warm-started pole solve, {pb['n']} solves x {pb['reps']} repetitions "
          f"(chord 0.77-0.93 L, |M| <= 150 N m, slowly varying)")
    print(f"    vaultopt Pole.solve(z0=previous) {pb['us_vaultopt']:8.1f} us/solve median "
          f"(min {pb['us_vaultopt_min']:.1f})")
    print(f"    scipy_vault.solve_pole(guess=previous) {pb['us_scipy']:8.1f} us/solve median "
          f"(min {pb['us_scipy_min']:.1f})")
    print(f"    the same Newton (vaultopt.pole.SOLVE_F) by CasADi's ordinary call (DM conversion) "
          f"{pb['us_raw']:8.1f} us/solve median")
    print(f"    ratio scipy / vaultopt            {pb['us_scipy'] / pb['us_vaultopt']:8.2f}x")
    print(f"    target <= {TARGET_POLE_US:.0f} us/solve: "
          f"{'met' if pb['us_vaultopt'] <= TARGET_POLE_US else 'NOT met'}")
    print(f"    agreement: max |Rn_vaultopt - Rn_scipy| / max(1, |Rn|) = {pb['max_rel_diff_Rn']:.1e}")
    print(f"    first call: CasADi pole functions build {pb['build_s'] * 1e3:.0f} ms "
          f"(at import), first vaultopt solve (cold: Euler start) {pb['first_solve_ms']:.2f} ms, "
          f"first scipy solve (cold: zero-moment start) {pb['first_solve_scipy_ms']:.2f} ms")
    print()

    vb = bench_vault(problem, a.runs)
    print(f"(b) forward simulation of the reference vault ({problem.name}, own torques, default "
          f"options), median of {vb['runs']} runs")
    print(f"    vaultopt Simulator.run (IDAS)      {vb['ms_vaultopt']:8.1f} ms/vault "
          f"(min {vb['ms_vaultopt_min']:.1f}), {vb['samples']} output samples")
    print(f"    scipy_vault.simulate (DOP853)      {vb['ms_scipy']:8.1f} ms/vault "
          f"(min {vb['ms_scipy_min']:.1f}), {vb['samples_scipy']} output samples, "
          f"{vb['scipy_nfev']} RHS calls, {vb['scipy_pole_solves']} pole solves")
    print(f"    vaultopt Simulator(compiled=True)  {vb['ms_compiled']:8.1f} ms/vault "
          f"(min {vb['ms_compiled_min']:.1f}), {vb['compiled_samples']} output samples"
          + ("" if vb["compiled_active"] else f" [NOT compiled: {vb['compiled_error']}]"))
    print(f"    ratio scipy / vaultopt             {vb['ms_scipy'] / vb['ms_vaultopt']:8.2f}x "
          f"(compiled {vb['ms_scipy'] / vb['ms_compiled']:.2f}x)")
    best = min(vb["ms_vaultopt"], vb["ms_compiled"])
    print(f"    target <= {TARGET_VAULT_MS:.0f} ms/vault: default "
          f"{'met' if vb['ms_vaultopt'] <= TARGET_VAULT_MS else 'NOT met'}, compiled "
          f"{'met' if vb['ms_compiled'] <= TARGET_VAULT_MS else 'NOT met'}; thesis MATLAB "
          f"{MATLAB_VAULT_S:.0f} s/vault = {MATLAB_VAULT_S * 1e3 / best:.0f}x slower")
    print(f"    compiled: same vault to {vb['compiled_peak_diff_m']:.1e} m in peak height; first "
          f"run with an empty cache (compiles) {vb['compile_first_run_s']:.2f} s, a fresh "
          f"Simulator with the cache warm {vb['compiled_load_first_run_s'] * 1e3:.0f} ms")
    print(f"    vault: outcome {vb['outcome']} ({vb['reason']})")
    print(f"    release {vb['release_vaultopt']:.9f} s vs {vb['release_scipy']:.9f} s, peak "
          f"{vb['peak_vaultopt']:.9f} m vs {vb['peak_scipy']:.9f} m "
          f"(difference {abs(vb['peak_vaultopt'] - vb['peak_scipy']):.1e} m)")
    print(f"    first call: VaultModel build {vb['model_build_s'] * 1e3:.0f} ms, Simulator() "
          f"{vb['simulator_ctor_s'] * 1e3:.0f} ms, first run of a fresh Simulator (creates the "
          f"IDAS integrators) {vb['first_run_s'] * 1e3:.0f} ms; first scipy run "
          f"{vb['first_run_scipy_s'] * 1e3:.0f} ms")
    return dict(pole=pb, vault=vb)


if __name__ == "__main__":
    main()
