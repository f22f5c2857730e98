"""Benchmark of the optimiser on the reference problem, against a SciPy vault and single shooting.

    python bench/bench_optimise.py [--repeats 3] [--shooting-minutes 20] [--shooting-max-sims 30000]
                                   [--mesh-intervals N] [--shooting-intervals N] [--no-shooting]
                                   [--json bench/optimise_results.json]

In one process, one after the other:

1. ``vaultopt.optimise`` on problems/reijne2016.toml with the pole fixed, ``--repeats`` times:
   wall time (stats["wall_time_s"]: guess simulation + NLP build + Ipopt + re-simulations),
   Ipopt iterations, and from stats["history"] the build (CasADi nlpsol construction) and solve
   (Ipopt) times of every mesh; heights (collocation and re-simulated), outcome, verification.
2. The same with the pole free: free = ["stiffness", "length"], stiffness_bounds [2000, 3200],
   length_bounds [4.3, 5.0].
3. (a) one forward simulation of the reference vault by bench/scipy_vault.simulate (median of
   5): the unit of "under ten SciPy single-vault simulations".
4. (b) single shooting of the fixed-pole problem (bench/shooting.py: the same torque grid, limits
   and objective, vaultopt's Simulator inside scipy.optimize.minimize SLSQP with forward-difference
   gradients), capped at ``--shooting-minutes`` of wall time or ``--shooting-max-sims``
   simulations; reports the height reached, feasibility, simulations and time.

Targets (issue): reference problem solved and verified in <= 3 s wall, under ten SciPy
single-vault simulations; >= 100x faster than single shooting at an equal or greater height.
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np

import _common as C
from _common import med, repeat, timed

import scipy_vault as sv
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import optimise
from vaultopt.problem import load_problem, problem_from_dict

TARGET_WALL_S = 3.0
TARGET_SCIPY_SIMS = 10.0
TARGET_SPEEDUP = 100.0


def free_pole_problem(problem):
    d = problem.to_dict()
    o = d.setdefault("optimisation", {})
    o["free"] = ["stiffness", "length"]
    o["stiffness_bounds"] = [2000.0, 3200.0]
    o["length_bounds"] = [4.3, 5.0]
    return problem_from_dict(d, path=str(C.REF))


def plausibility(res, problem):
    """Numbers that reveal implausible optima (huge powers, arms swinging round the hands...)."""
    c, s = res.sim.columns, res.sim.summary
    nu = wf.model_for(problem).nu
    E0 = s["energy_takeoff_J"]   # above ground
    out = dict(peak_x_m=s["peak_x_m"], release_time_s=res.T,
               P1_peak_W=s["P1_peak_W"], P2_peak_W=s["P2_peak_W"],
               P_min_W=[float(np.min(c[f"P{j + 1}_W"])) for j in range(nu)],
               M1_peak_Nm=s["M1_peak_Nm"], M2_peak_Nm=s["M2_peak_Nm"],
               W_pos_J=sum(s[f"W{j + 1}_pos_J"] for j in range(nu)),
               W_net_J=sum(s[f"W{j + 1}_net_J"] for j in range(nu)),
               work_fraction=sum(s[f"W{j + 1}_pos_J"] for j in range(nu)) / E0,
               phi_range_rad=[float(np.min(c["phi_rad"])), float(np.max(c["phi_rad"]))],
               theta_range_rad=[float(np.min(c["theta_rad"])), float(np.max(c["theta_rad"]))],
               beta_change_range_rad=[float(np.min(c["beta_rad"] - c["beta_rad"][0])),
                                      float(np.max(c["beta_rad"] - c["beta_rad"][0]))],
               max_abs_dphi=float(np.max(np.abs(c["dphi_radps"]))),
               max_abs_dtheta=float(np.max(np.abs(c["dtheta_radps"]))),
               max_abs_dbeta=float(np.max(np.abs(c["dbeta_radps"]))),
               max_abs_dbeta_at_s=float(c["time_s"][int(np.argmax(np.abs(c["dbeta_radps"])))]),
               time_dbeta_over_s=float(np.sum(np.diff(c["time_s"])[
                   (np.abs(c["dbeta_radps"][1:]) > problem.limits.omega_max)])),
               min_Rn_N=float(np.min(c["Rn_N"])), max_Rn_N=s["max_Rn_N"],
               max_bending_Nm=s["max_bending_moment_Nm"], min_chord_ratio=s["min_chord_ratio"],
               body_angle_release_rad=s["body_angle_release_rad"],
               phi_release_rad=s["phi_release_rad"],
               pole_angle_release_from_vertical_rad=s["pole_angle_release_rad"] - math.pi / 2,
               energy_balance_max_abs_J=s["energy_balance_max_abs_J"],
               efficiency_ratio=s["efficiency_ratio"],
               pole=[res.pole.stiffness, res.pole.length])
    flags = []
    if res.peak_height_m > 7.0:
        flags.append(f"height {res.peak_height_m:.2f} m > 7 m")
    if max(out["P1_peak_W"], out["P2_peak_W"]) > 3000:
        flags.append(f"joint power peak {max(out['P1_peak_W'], out['P2_peak_W']):.0f} W > 3 kW")
    if out["phi_range_rad"][1] - out["phi_range_rad"][0] > math.pi:
        flags.append("arms rotate by more than pi (swing round the hands)")
    if out["max_abs_dbeta"] > 1.01 * problem.limits.omega_max:  # 1 % beyond the bound
        flags.append(f"wrist rate {out['max_abs_dbeta']:.1f} rad/s above omega_max on the "
                     f"re-simulated trajectory (at t = {out['max_abs_dbeta_at_s']:.3f} s, release "
                     f"{res.sim.release_time:.3f} s; above the bound for "
                     f"{out['time_dbeta_over_s'] * 1e3:.0f} ms)")
    if out["work_fraction"] > problem.limits.work_fraction_max + 0.005:
        flags.append(f"positive work {out['work_fraction']:.1%} of take-off energy on the "
                     "re-simulated trajectory")
    out["flags"] = flags
    return out


def run_optimise(problem, label, repeats, log):
    runs = []
    for k in range(repeats):
        res, wall_outer = timed(optimise, problem)
        st = res.stats
        h = st["history"]
        runs.append(dict(wall_s=st["wall_time_s"], wall_outer_s=wall_outer,
                         iterations=st["iterations"],
                         build_s=sum(x["build_time_s"] for x in h),
                         solve_s=sum(x["solve_time_s"] for x in h),
                         meshes=[x["mesh_intervals"] for x in h],
                         iterations_per_mesh=[x["iterations"] for x in h],
                         status=st["status"], converged=res.converged,
                         verified=bool(st["verified"]), height_m=res.peak_height_m,
                         resim_height_m=res.resimulated_peak_height_m,
                         outcome=res.sim.outcome, message=res.message,
                         n_variables=st["n_variables"], n_constraints=st["n_constraints"]))
        r = runs[-1]
        log(f"  {label} run {k + 1}/{repeats}: {r['wall_s']:.2f} s wall (build {r['build_s']:.2f} s, "
            f"Ipopt {r['solve_s']:.2f} s), {r['iterations']} iterations on meshes {r['meshes']}, "
            f"{r['status']}, height {r['height_m']:.4f} m, re-simulated {r['resim_height_m']:.4f} m, "
            f"{r['outcome']}, verified {r['verified']}")
    summ = {key: med([r[key] for r in runs]) for key in
            ("wall_s", "wall_outer_s", "iterations", "build_s", "solve_s")}
    summ["other_s"] = summ["wall_s"] - summ["build_s"] - summ["solve_s"]
    last = runs[-1]
    summ.update({k: last[k] for k in ("status", "converged", "verified", "height_m",
                                       "resim_height_m", "outcome", "message", "meshes",
                                       "n_variables", "n_constraints")})
    summ["runs"] = runs
    summ["plausibility"] = plausibility(res, problem)
    return summ


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="optimise runs per case (median)")
    ap.add_argument("--shooting-minutes", type=float, default=20.0)
    ap.add_argument("--shooting-max-sims", type=int, default=30000)
    ap.add_argument("--mesh-intervals", type=int, default=None,
                    help="override optimisation.mesh_intervals of the problem (both methods)")
    ap.add_argument("--shooting-intervals", type=int, default=None,
                    help="torque grid intervals (default: the problem's mesh_intervals, i.e. the "
                    "collocation's first mesh)")
    ap.add_argument("--no-shooting", action="store_true")
    ap.add_argument("--json", default=str(C.BENCH / "optimise_results.json"))
    a = ap.parse_args(argv)
    log = lambda *x: print(*x, flush=True)
    problem = load_problem(C.REF)
    if a.mesh_intervals:
        d = problem.to_dict()
        d.setdefault("optimisation", {})["mesh_intervals"] = a.mesh_intervals
        problem = problem_from_dict(d, path=str(C.REF))
    log(C.machine_line())
    log(C.versions_line())
    log(f"problem: {C.REF} (mesh_intervals {problem.optimisation.mesh_intervals}, degree "
        f"{problem.optimisation.degree}, {problem.optimisation.scheme}; verify_tolerance "
        f"{problem.optimisation.verify_tolerance} m)")
    hand = wf.simulate_problem(problem)
    log(f"hand-tuned profile: {hand.outcome}, peak {hand.summary['peak_height_m']:.4f} m, "
        f"release {hand.release_time:.3f} s")
    out = dict(machine=C.machine_line(), versions=C.versions_line(),
               mesh_intervals=problem.optimisation.mesh_intervals,
               hand_height_m=hand.summary["peak_height_m"], hand_outcome=hand.outcome)

    # -- (a) SciPy single-vault simulation (the unit)
    prof = problem.torques
    x0 = tuple(float(v) for v in problem.takeoff_state)
    tk, M1, M2 = list(prof.time), list(prof.M[:, 0]), list(prof.M[:, 1])
    sargs = dict(rtol=problem.simulation.rtol, atol=problem.simulation.atol,
                 B=problem.pole.stiffness, L=problem.pole.length, x0=x0)
    sv.simulate(tk, M1, M2, **sargs)
    t_sp = med(repeat(lambda: sv.simulate(tk, M1, M2, **sargs), 5))
    out["scipy_sim_s"] = t_sp
    log(f"(a) SciPy single-vault simulation: {t_sp * 1e3:.0f} ms (median of 5)")

    # -- optimise, fixed and free pole
    log("optimise, pole fixed:")
    fixed = run_optimise(problem, "fixed", a.repeats, log)
    log("optimise, pole free (stiffness [2000, 3200], length [4.3, 5.0]):")
    free = run_optimise(free_pole_problem(problem), "free", a.repeats, log)
    out["fixed"], out["free"] = fixed, free

    # -- (b) single shooting
    sh = None
    if not a.no_shooting:
        from shooting import Shooting
        log(f"(b) single shooting, SLSQP, capped at {a.shooting_minutes:.0f} min / "
            f"{a.shooting_max_sims} simulations:")
        s = Shooting(problem, max_wall_s=60.0 * a.shooting_minutes,
                     max_sims=a.shooting_max_sims, log=log, intervals=a.shooting_intervals)
        log(f"  torque grid: {s.N} intervals over T (T free), {s.N + 1} knots per joint")
        sh = s.run()
        v = sh.pop("best_feasible_v")
        sh["best_feasible_worst"] = [] if v is None else s.worst(v)
        sh["final_worst"] = s.worst(s.final_v)
        out["shooting"] = sh

    # -- report
    def line(label, r):
        log(f"  {label:<12} wall {r['wall_s']:6.2f} s (build {r['build_s']:5.2f} s, Ipopt "
            f"{r['solve_s']:5.2f} s, other {r['other_s']:4.2f} s), {r['iterations']:.0f} iterations, "
            f"meshes {r['meshes']}, {r['status']}, height {r['height_m']:.4f} m, re-simulated "
            f"{r['resim_height_m']:.4f} m, {r['outcome']}, verified {r['verified']}"
            f"; = {r['wall_s'] / t_sp:.1f} SciPy simulations")
    log("")
    log(f"summary (medians of {a.repeats} runs; {problem.optimisation.mesh_intervals} intervals "
        f"initially, {fixed['n_variables']} variables / {fixed['n_constraints']} constraints on "
        "the last mesh, fixed pole)")
    log(f"  hand-tuned   height {hand.summary['peak_height_m']:.4f} m ({hand.outcome})")
    line("fixed pole", fixed)
    line("free pole", free)
    fp = free["plausibility"]["pole"]
    log(f"  free pole optimum: B = {fp[0]:.1f} N m^2, L = {fp[1]:.4f} m")
    for lab, r in (("fixed", fixed), ("free", free)):
        p = r["plausibility"]
        log(f"  {lab} optimum: peak x {p['peak_x_m']:+.3f} m, release {p['release_time_s']:.3f} s, "
            f"P1/P2 peak {p['P1_peak_W']:.0f}/{p['P2_peak_W']:.0f} W, M1/M2 peak "
            f"{p['M1_peak_Nm']:.0f}/{p['M2_peak_Nm']:.0f} N m, positive work {p['W_pos_J']:.0f} J "
            f"({p['work_fraction']:.1%} of take-off energy), phi {p['phi_range_rad'][0]:+.2f}.."
            f"{p['phi_range_rad'][1]:+.2f} rad, theta {p['theta_range_rad'][0]:+.2f}.."
            f"{p['theta_range_rad'][1]:+.2f} rad, max |dphi|/|dtheta|/|dbeta| "
            f"{p['max_abs_dphi']:.1f}/{p['max_abs_dtheta']:.1f}/{p['max_abs_dbeta']:.1f} rad/s, "
            f"Rn {p['min_Rn_N']:.0f}..{p['max_Rn_N']:.0f} N, efficiency {p['efficiency_ratio']:.3f}"
            f"; flags: {', '.join(p['flags']) or 'none'}")
    ok_wall = fixed["wall_s"] <= TARGET_WALL_S and fixed["verified"]
    log(f"  target 'solved and verified in <= {TARGET_WALL_S:.0f} s': "
        f"{'met' if ok_wall else 'NOT met'} ({fixed['wall_s']:.2f} s, verified {fixed['verified']})")
    ns = fixed["wall_s"] / t_sp
    log(f"  target 'under {TARGET_SCIPY_SIMS:.0f} SciPy single-vault simulations': "
        f"{'met' if ns < TARGET_SCIPY_SIMS else 'NOT met'} ({ns:.1f} x {t_sp * 1e3:.0f} ms)")
    if sh is not None:
        hb = sh["best_feasible_height_m"]
        log(f"  single shooting: {sh['stop']}; {sh['iterations']} SLSQP iterations, "
            f"{sh['n_sims']} simulations, {sh['wall_time_s']:.0f} s; {sh['n_variables']} "
            f"variables, {sh['n_constraints']} constraints")
        log(f"    start (hand-tuned on the grid) {sh['start_height_m']:.4f} m; final iterate "
            f"{sh['final_height_m']:.4f} m, max scaled violation {sh['final_violation']:.2e}, "
            f"{sh['final_outcome']}; best feasible (violation <= 1e-4) "
            + (f"{hb:.4f} m ({sh['best_feasible_outcome']})" if np.isfinite(hb) else "none"))
        for tol, b in sh["best_within"].items():
            log(f"    best iterate with max scaled violation <= {tol}: "
                + ("none" if b is None else
                   f"{b['height_m']:.4f} m (iteration {b['iteration']}, violation "
                   f"{b['violation']:.1e}, after {b['n_sims']} simulations / {b['time_s']:.0f} s)"))
        if sh["final_violation"] > 1e-4:
            log(f"    final iterate's largest violations: {'; '.join(sh['final_worst'])}")
        ratio = sh["wall_time_s"] / fixed["wall_s"]
        log(f"  time ratio shooting / collocation (fixed pole) {ratio:.0f}x "
            f"(shooting {'capped' if sh['stop'].startswith('stopped') else 'finished'}); heights: "
            f"collocation {fixed['resim_height_m']:.4f} m vs shooting best feasible "
            + (f"{hb:.4f} m" if np.isfinite(hb) else "none"))
        eq = np.isfinite(hb) and fixed["resim_height_m"] >= hb - 1e-3
        log(f"  target '>= {TARGET_SPEEDUP:.0f}x faster than single shooting at an equal or "
            f"greater height': {'met' if (ratio >= TARGET_SPEEDUP and (eq or not np.isfinite(hb))) else 'NOT met'}"
            f" ({ratio:.0f}x; collocation height {'>=' if eq or not np.isfinite(hb) else '<'} "
            "shooting's best feasible)")
        out["shooting_time_ratio"] = ratio
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist")
                      else str(o))
        log(f"written {a.json}")
    return out


if __name__ == "__main__":
    main()
