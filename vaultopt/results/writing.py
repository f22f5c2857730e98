"""The files of a result directory of ``simulate`` and ``optimise``, and reading one back as a
start for ``optimise --init``.

``simulate``: summary.json, trajectory.csv, torques.csv (when there are torques), problem.toml.
``optimise``: solution.json, trajectory.csv (the re-simulated optimum), torques.csv,
problem.toml (as given) and optimal_problem.toml (pole, take-off and torques as optimised).
Every key and column is described in docs/results-format.md.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import state_names
from vaultopt.problem.parse import load_problem
from vaultopt.problem.tables import TAKEOFF_KEYS
from vaultopt.problem.toml_writer import dumps_toml
from vaultopt.problem.types import Problem
from vaultopt.problem.validate import ProblemError
from vaultopt.results import store

#: after the state and the torques, these trajectory columns come first (all others follow)
_LEADING = ["chord_m", "chord_ratio", "Rn_N", "Rt_N", "Fx_N", "Fy_N", "com_x_m", "com_y_m",
            "com_vx_mps", "com_vy_mps", "beta_rad", "E_kin_J", "E_pot_J", "E_pole_J"]


def _n_joints(cols) -> int:
    n = 0
    while f"M{n + 1}_Nm" in cols:
        n += 1
    return n


def trajectory_columns(sim) -> dict:
    """The columns of trajectory.csv in their order: time, state, torques, pole and CoM,
    energies, work, then every other column of the simulation."""
    cols = sim.columns
    nu = _n_joints(cols)
    first = (["time_s"] + state_names(nu) + [f"M{k}_Nm" for k in range(1, nu + 1)] + _LEADING
             + [f"W{k}_J" for k in range(1, nu + 1)])
    names = first + [n for n in cols if n not in first]
    return {n: cols[n] for n in names}


def simulation_summary(problem: Problem, sim) -> dict:
    """summary.json of a simulated vault: outcome, flight, work, pole loads, energies."""
    s = dict(name=problem.name, outcome=sim.outcome, outcome_reason=sim.reason)
    s.update(sim.summary)
    s["pole"] = pole_dict(problem.pole)
    return s


def pole_dict(pole) -> dict:
    """The ``pole`` entry of summary.json and solution.json: ``stiffness_Nm2`` (N m^2),
    ``length_m`` (m), ``axial_stiffness_N`` (N, null for an inextensible pole)."""
    return {"stiffness_Nm2": pole.stiffness, "length_m": pole.length,
            "axial_stiffness_N": pole.axial_stiffness}


def _problem_text(problem: Problem) -> str:
    return problem.source_text if problem.source_text is not None else problem.to_toml()


def write_simulation(problem: Problem, sim, out_dir, force=False, argv=None,
                     torques: TorqueProfile | None = None, inputs=()):
    """Write the result directory of ``vaultopt simulate`` atomically; returns its path."""
    files = {"summary.json": store.dumps_json(simulation_summary(problem, sim)),
             "trajectory.csv": store.csv_text(trajectory_columns(sim)),
             "problem.toml": _problem_text(problem)}
    prof = torques if torques is not None else problem.torques
    if prof is not None:
        files["torques.csv"] = store.csv_text(prof.columns())
    return store.write_result_dir(out_dir, files, force=force, kind="simulate", argv=argv,
                                  inputs=[*problem.input_files, *inputs])


def init_from_result(path, problem: Problem):
    """(trajectory columns, TorqueProfile, release time) of an earlier result, for --init."""
    r = store.load_result(path)
    if r.torques is None:
        raise store.ResultError(f"{path}: has no torques.csv to start from")
    t = r.torques
    names = [f"M{j + 1}_Nm" for j in range(problem.n_joints)]
    missing = [n for n in ["time_s"] + names if n not in t]
    if missing:
        raise store.ResultError(f"{path}/torques.csv: missing columns {', '.join(missing)}")
    prof = TorqueProfile(np.asarray(t["time_s"]), np.column_stack([t[n] for n in names]))
    T = float(r.summary.get("release_time_s") or r.trajectory["time_s"][-1])
    return r.trajectory, prof, T


def takeoff_dict(x0, n_segments: int) -> dict:
    """A take-off state x0 = (q, qd) as the keys of [takeoff] (theta, dtheta as lists for
    more than two segments)."""
    nq = n_segments + 2
    x0 = [float(v) for v in x0]
    th, dth = x0[3:nq], x0[nq + 3:2 * nq]
    vals = [x0[0], x0[1], x0[2], th[0] if len(th) == 1 else th, x0[nq], x0[nq + 1],
            x0[nq + 2], dth[0] if len(dth) == 1 else dth]
    return dict(zip(TAKEOFF_KEYS, vals))


_SOLUTION_KEYS = ["min_chord_ratio", "max_Rn_N", "max_pole_force_N", "max_bending_moment_Nm",
                  "max_E_pole_J", "energy_takeoff_J", "E_kin_release_J", "E_pot_release_J",
                  "E_pole_release_J", "phi_release_rad", "body_angle_release_rad",
                  "pole_angle_release_rad", "chord_ratio_release", "com_vx_release_mps",
                  "com_vy_release_mps", "efficiency_ratio", "decathlon_points", "in_bar_zone",
                  "peak_height_arms_m", "energy_balance_max_abs_J"]


def optimisation_solution(problem: Problem, res) -> dict:
    """solution.json of an :class:`~vaultopt.solve.optimise.OptimiseResult`."""
    sim = res.sim
    s = sim.summary
    nj = problem.n_joints
    per_joint = []
    for k in range(1, nj + 1):
        per_joint += [f"W{k}_net_J", f"W{k}_pos_J"]
    per_joint += [f"P{k}_peak_W" for k in range(1, nj + 1)]
    for k in range(1, nj + 1):
        per_joint += [f"M{k}_peak_Nm", f"M{k}_peak_time_s"]
    out = dict(name=problem.name, converged=bool(res.converged), status=res.status,
               message=res.message, verified=bool(res.stats.get("verified")),
               peak_height_m=res.peak_height_m,
               resimulated_peak_height_m=s["peak_height_m"], peak_x_m=res.peak_x_m,
               resimulated_peak_x_m=s["peak_x_m"], release_time_s=res.T,
               outcome=sim.outcome, outcome_reason=sim.reason,
               pole=pole_dict(res.pole),
               takeoff=takeoff_dict(res.x0, problem.athlete.n_segments),
               objective={"kind": problem.optimisation.objective,
                          "free": list(problem.optimisation.free)},
               violations=res.violations)
    out.update({k: s.get(k) for k in per_joint + _SOLUTION_KEYS})
    out["solver"] = res.stats
    out["versions"] = store.versions()
    return out


def optimal_problem_toml(problem: Problem, res) -> str:
    """The problem with the optimal pole, take-off and torques: `vaultopt simulate` of it
    reproduces the optimal vault."""
    d = problem.to_dict()
    d["pole"]["stiffness"], d["pole"]["length"] = res.pole.stiffness, res.pole.length
    tk = takeoff_dict(res.x0, problem.athlete.n_segments)
    for k in ("x", "vx", "vy"):
        d["takeoff"][k] = tk[k]
    d["torques"] = {"time": [float(t) for t in res.profile.time]}
    for j in range(res.profile.n_joints):
        d["torques"][f"M{j + 1}"] = [float(v) for v in res.profile.M[:, j]]
    d.pop("optimisation", None)
    return ("# Optimal technique found by `vaultopt optimise` (pole, take-off and torques as "
            "optimised).\n" + dumps_toml(d))


def write_optimisation(problem: Problem, res, out_dir, force=False, argv=None, inputs=()):
    """Write the result directory of ``vaultopt optimise`` atomically; returns its path."""
    files = {"solution.json": store.dumps_json(optimisation_solution(problem, res)),
             "trajectory.csv": store.csv_text(trajectory_columns(res.sim)),
             "torques.csv": store.csv_text(res.profile.columns()),
             "problem.toml": _problem_text(problem),
             "optimal_problem.toml": optimal_problem_toml(problem, res)}
    return store.write_result_dir(out_dir, files, force=force, kind="optimise", argv=argv,
                                  inputs=[*problem.input_files, *inputs], extra_meta={"solver": {k: v for k, v in res.stats.items()
                                                         if k != "history"}})


def input_files(paths) -> list[str]:
    """The files and directories a command reads from its inputs (result directories or
    problem files, with a problem's ``[torques] file``), for :func:`store.check_out_dir`."""
    out = []
    for p in paths:
        out.append(str(p))
        if Path(p).is_file() and Path(p).suffix.lower() == ".toml":
            try:
                out += load_problem(p).input_files
            except ProblemError:   # reported when the command reads it
                pass
    return out
