"""Workflows: what the commands do, between the CLI (parsing, printing) and the model.

Imports run one way: cli -> workflows -> (simulate, collocation) -> (vault, pole, athlete).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import results as res_io
from .pole import Pole, PoleProperties
from .problem import Problem, TorqueProfile
from .simulate import SimOptions, SimResult, Simulator
from .vault import VaultModel

#: columns of trajectory.csv, in this order (all trajectory columns follow)
TRAJECTORY_FIRST = ["time_s", "x1_m", "y1_m", "phi_rad", "theta_rad", "vx1_mps", "vy1_mps",
                    "dphi_radps", "dtheta_radps", "M1_Nm", "M2_Nm", "chord_m", "chord_ratio",
                    "Rn_N", "Rt_N", "Fx_N", "Fy_N", "com_x_m", "com_y_m", "com_vx_mps",
                    "com_vy_mps", "beta_rad", "E_kin_J", "E_pot_J", "E_pole_J", "W1_J", "W2_J"]


@lru_cache(maxsize=8)
def _model(segments):
    return VaultModel(segments)


@lru_cache(maxsize=8)
def _simulator(segments, rtol, atol, compiled=False):
    return Simulator(_model(segments), rtol=rtol, atol=atol, compiled=compiled)


def model_for(problem: Problem) -> VaultModel:
    return _model(tuple(problem.athlete.segments))


def simulator_for(problem: Problem) -> Simulator:
    s = problem.simulation
    return _simulator(tuple(problem.athlete.segments), s.rtol, s.atol, s.compiled)


def sim_options(problem: Problem) -> SimOptions:
    s, lim = problem.simulation, problem.limits
    return SimOptions(release_chord_ratio=s.release_chord_ratio, release_time=s.release_time,
                      t_max=s.t_max, method=s.method, rk4_step=s.rk4_step, rtol=s.rtol,
                      atol=s.atol, output_rate=s.output_rate,
                      bar_x=(lim.bar_x_min, lim.bar_x_max))


def takeoff_state(problem: Problem) -> np.ndarray:
    t = problem.takeoff
    return np.concatenate([np.atleast_1d(t.q), np.atleast_1d(t.qd)]).astype(float)


def simulate_problem(problem: Problem, torques: TorqueProfile | None = None,
                     pole: PoleProperties | None = None, x0=None,
                     options: SimOptions | None = None) -> SimResult:
    """Forward-simulate a problem with its own (or the given) torque profile."""
    prof = torques if torques is not None else problem.torques
    return simulator_for(problem).run(pole or problem.pole,
                                      takeoff_state(problem) if x0 is None else x0,
                                      prof, options or sim_options(problem))


def trajectory_columns(sim: SimResult) -> dict:
    cols = sim.columns
    names = TRAJECTORY_FIRST + [n for n in cols if n not in TRAJECTORY_FIRST]
    return {n: cols[n] for n in names}


def simulation_summary(problem: Problem, sim: SimResult) -> dict:
    s = dict(name=problem.name, outcome=sim.outcome, outcome_reason=sim.reason)
    s.update(sim.summary)
    s["pole"] = {"stiffness_Nm2": problem.pole.stiffness, "length_m": problem.pole.length,
                 "axial_stiffness_N": problem.pole.axial_stiffness}
    return s


def write_simulation(problem: Problem, sim: SimResult, out_dir, force=False, argv=None,
                     torques: TorqueProfile | None = None):
    files = {"summary.json": res_io.dumps_json(simulation_summary(problem, sim)),
             "trajectory.csv": res_io.csv_text(trajectory_columns(sim))}
    if problem.source_text is not None:
        files["problem.toml"] = problem.source_text
    else:
        files["problem.toml"] = problem.to_toml()
    prof = torques if torques is not None else problem.torques
    if prof is not None:
        cols = {"time_s": prof.time}
        for j in range(prof.M.shape[1]):
            cols[f"M{j + 1}_Nm"] = prof.M[:, j]
        files["torques.csv"] = res_io.csv_text(cols)
    return res_io.write_result_dir(out_dir, files, force=force, kind="simulate", argv=argv)


def pole_calculator(stiffness, length, chord, moment, axial_stiffness=None) -> dict:
    """One pole state: forces (N), strain energy (J), largest bending moment (N m), shape."""
    props = PoleProperties(stiffness, length, axial_stiffness)
    sol = Pole(props).solve(chord, moment)
    out = dict(stiffness_Nm2=stiffness, length_m=length, chord_m=chord,
               chord_ratio=chord / length, moment_Nm=moment, euler_load_N=props.euler_load,
               ok=sol.ok)
    out.update(sol.as_dict())
    if sol.ok:
        prof = Pole(props).profile(sol, n=101)
        i = int(np.argmax(np.abs(prof["eta"])))
        out["max_deflection_m"] = float(prof["eta"][i])
        out["max_deflection_at_s_m"] = float(prof["s"][i])
        out["max_bending_at_s_m"] = float(prof["s"][int(np.argmax(np.abs(prof["m"])))])
    return out


# ------------------------------------------------------------------------------- optimise
def init_from_result(path, problem: Problem):
    """(trajectory columns, TorqueProfile, release time) of an earlier result, for --init."""
    r = res_io.load_result(path)
    if r.torques is None:
        raise res_io.ResultError(f"{path}: has no torques.csv to start from")
    t = r.torques
    names = [f"M{j + 1}_Nm" for j in range(problem.n_joints)]
    missing = [n for n in ["time_s"] + names if n not in t]
    if missing:
        raise res_io.ResultError(f"{path}/torques.csv: missing columns {', '.join(missing)}")
    prof = TorqueProfile(np.asarray(t["time_s"]), np.column_stack([t[n] for n in names]))
    T = float(r.summary.get("release_time_s") or r.trajectory["time_s"][-1])
    return r.trajectory, prof, T


def optimisation_solution(problem: Problem, res) -> dict:
    """solution.json content of an OptimiseResult."""
    sim = res.sim
    s = sim.summary
    x0 = res.x0
    m = model_for(problem)
    nq = m.nq
    takeoff = dict(zip(["x", "y", "phi", "theta", "vx", "vy", "dphi", "dtheta"],
                       [float(v) for v in np.concatenate([x0[:4], x0[nq:nq + 4]])]))
    keys = ["W1_net_J", "W1_pos_J", "W2_net_J", "W2_pos_J", "P1_peak_W", "P2_peak_W",
            "M1_peak_Nm", "M1_peak_time_s", "M2_peak_Nm", "M2_peak_time_s", "min_chord_ratio",
            "max_Rn_N", "max_pole_force_N", "max_bending_moment_Nm", "max_E_pole_J",
            "energy_takeoff_J", "E_kin_release_J", "E_pot_release_J", "E_pole_release_J",
            "phi_release_rad", "body_angle_release_rad", "pole_angle_release_rad",
            "chord_ratio_release", "com_vx_release_mps", "com_vy_release_mps",
            "efficiency_ratio", "decathlon_points", "in_bar_zone", "peak_height_arms_m",
            "energy_balance_max_abs_J"]
    out = dict(name=problem.name, converged=bool(res.converged), status=res.status,
               message=res.message, verified=bool(res.stats.get("verified")),
               peak_height_m=res.peak_height_m,
               resimulated_peak_height_m=s["peak_height_m"], peak_x_m=res.peak_x_m,
               resimulated_peak_x_m=s["peak_x_m"], release_time_s=res.T,
               outcome=sim.outcome, outcome_reason=sim.reason,
               pole={"stiffness": res.pole.stiffness, "length": res.pole.length,
                     "axial_stiffness": res.pole.axial_stiffness},
               takeoff=takeoff,
               objective={"kind": problem.optimisation.objective,
                          "free": list(problem.optimisation.free)},
               violations=res.violations)
    out.update({k: s.get(k) for k in keys})
    out["solver"] = res.stats
    out["versions"] = res_io.versions()
    return out


def optimal_problem_toml(problem: Problem, res) -> str:
    """The problem with the optimal pole, take-off and torques: `vaultopt simulate` of it
    reproduces the optimal vault."""
    d = problem.to_dict()
    d["pole"]["stiffness"], d["pole"]["length"] = res.pole.stiffness, res.pole.length
    sol = optimisation_solution(problem, res)["takeoff"]
    for k in ("x", "vx", "vy"):
        d["takeoff"][k] = sol[k]
    d["torques"] = {"time": [float(t) for t in res.profile.time]}
    for j in range(res.profile.M.shape[1]):
        d["torques"][f"M{j + 1}"] = [float(v) for v in res.profile.M[:, j]]
    d.pop("optimisation", None)
    from .problem import _dumps_toml
    return ("# Optimal technique found by `vaultopt optimise` (pole, take-off and torques as "
            "optimised).\n" + _dumps_toml(d))


def write_optimisation(problem: Problem, res, out_dir, force=False, argv=None):
    prof = res.profile
    tcols = {"time_s": prof.time}
    for j in range(prof.M.shape[1]):
        tcols[f"M{j + 1}_Nm"] = prof.M[:, j]
    files = {"solution.json": res_io.dumps_json(optimisation_solution(problem, res)),
             "trajectory.csv": res_io.csv_text(trajectory_columns(res.sim)),
             "torques.csv": res_io.csv_text(tcols),
             "problem.toml": problem.source_text if problem.source_text is not None
             else problem.to_toml(),
             "optimal_problem.toml": optimal_problem_toml(problem, res)}
    return res_io.write_result_dir(out_dir, files, force=force, kind="optimise", argv=argv,
                                   extra_meta={"solver": {k: v for k, v in res.stats.items()
                                                          if k != "history"}})
