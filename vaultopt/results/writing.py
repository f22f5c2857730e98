"""The files of a result directory of ``simulate`` and ``optimise``, and reading one back as a
start for ``optimise --init``.

``simulate``: summary.json, trajectory.csv, torques.csv (when there are torques), problem.toml,
pole_envelope.csv (the pole's load envelope, docs/pole.md; also in ``optimise``).
``optimise``: solution.json, trajectory.csv (the re-simulated optimum), torques.csv,
problem.toml (as given) and optimal_problem.toml (pole, take-off and torques as optimised).
Every key and column is described in docs/results-format.md. :func:`replay` turns a result
directory back into the problem and torques that reproduce it; :func:`check_torques_origin`
refuses the torques of a result with another pole or take-off.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vaultopt.model.takeoff import plant_summary, unplant
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import state_names
from vaultopt.problem.parse import load_problem, problem_from_dict
from vaultopt.problem.tables import TAKEOFF_KEYS
from vaultopt.problem.toml_writer import dumps_toml
from vaultopt.problem.types import Problem
from vaultopt.problem.validate import ProblemError
from vaultopt.results import store
from vaultopt.solve.pole_curves import ENVELOPE_FILE, envelope_columns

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
    if problem.pole_catalogue is not None:
        s["pole_catalogue"] = problem.pole_catalogue.to_dict()
    s["plant"] = plant_dict(problem, [float(sim.columns[n][0]) for n in
                                      state_names(problem.athlete.n_segments)])
    return s


def plant_dict(problem: Problem, x0_after) -> dict:
    """The ``plant`` entry of summary.json and solution.json: the energy lost at the plant
    (``[takeoff] energy_loss``) from the state x0_after at the start of the pole phase
    (:func:`vaultopt.model.takeoff.plant_summary`)."""
    return plant_summary(problem.athlete.segments, x0_after, problem.takeoff.energy_loss)


def pole_dict(pole) -> dict:
    """The ``pole`` entry of summary.json and solution.json: ``stiffness_Nm2`` (N m^2),
    ``length_m`` (m), ``axial_stiffness_N`` (N, null for an inextensible pole); with a spring
    (thesis ch. 7) also ``spring_stiffness_Npm`` (N/m), ``spring_length_m`` (m, uncompressed),
    ``spring_placement`` and ``spring_min_length_m`` (m)."""
    out = {"stiffness_Nm2": pole.stiffness, "length_m": pole.length,
           "axial_stiffness_N": pole.axial_stiffness}
    sp = pole.spring
    if sp is not None:
        out.update(spring_stiffness_Npm=sp.stiffness, spring_length_m=sp.length,
                   spring_placement=sp.placement, spring_min_length_m=sp.min_length)
    return out


def _problem_text(problem: Problem) -> str:
    return problem.source_text if problem.source_text is not None else problem.to_toml()


def write_simulation(problem: Problem, sim, out_dir, force=False, argv=None,
                     torques: TorqueProfile | None = None, inputs=()):
    """Write the result directory of ``vaultopt simulate`` atomically.

    Parameters
    ----------
    problem : Problem
    sim : SimResult
        The simulated vault (``vaultopt.simulate``).
    out_dir : path
        The result directory; it must pass :func:`vaultopt.results.store.check_out_dir`.
    force : bool
        Replace an earlier result directory vaultopt wrote.
    argv : list of str, optional
        Recorded in result.json (default ``sys.argv``).
    torques : TorqueProfile, optional
        The profile simulated instead of the problem's (written as torques.csv).
    inputs : iterable of paths
        Further inputs never to be replaced (the problem's files are always among them).

    Returns
    -------
    Path
        The directory written.

    Raises
    ------
    ResultError
        ``out_dir`` may not be written (exists without ``force``, or is not a directory vaultopt
        wrote, or holds an input); nothing is touched.
    """
    files = {"summary.json": store.dumps_json(simulation_summary(problem, sim)),
             "trajectory.csv": store.csv_text(trajectory_columns(sim)),
             "problem.toml": _problem_text(problem),
             ENVELOPE_FILE: store.csv_text(envelope_columns(sim.columns, problem.pole))}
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
                  "peak_height_arms_m", "energy_balance_max_abs_J", "joint_names",
                  "bar_clearance"]


#: the spring's numbers of the re-simulated vault (solve.simulate summary), with a spring only
_SPRING_KEYS = ["min_spring_length_m", "max_spring_compression_m",
                "max_spring_compression_time_s", "max_spring_energy_J",
                "spring_energy_share_at_max_E_pole"]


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
               plant=plant_dict(problem, res.x0),
               objective={"kind": problem.optimisation.objective,
                          "free": list(problem.optimisation.free)},
               violations=res.violations)
    out.update({k: s.get(k) for k in per_joint + _SOLUTION_KEYS})
    if problem.pole_catalogue is not None:      # the given pole as bought (docs/pole.md)
        out["pole_catalogue"] = problem.pole_catalogue.to_dict()
    if getattr(res, "pole_suggestion", None) is not None:   # solve/pole_choice.py
        out["pole_suggestion"] = res.pole_suggestion
    # every joint's release angle by name (theta3+ included)
    out.update({k: v for k, v in s.items() if k.endswith("_angle_release_rad")})
    out.update({k: s[k] for k in _SPRING_KEYS if k in s})   # a pole with a spring
    out["solver"] = res.stats
    if getattr(res, "robust", None) is not None:   # a robust optimum (solve/robust.py)
        out["robust"] = res.robust
    out["versions"] = store.versions()
    return out


def optimal_problem_toml(problem: Problem, res) -> str:
    """The problem with the optimal pole, take-off and torques: `vaultopt simulate` of it
    reproduces the optimal vault."""
    d = problem.to_dict()
    d["pole"]["stiffness"], d["pole"]["length"] = res.pole.stiffness, res.pole.length
    if res.pole.spring is not None:   # spring.stiffness / spring.length may be free
        d["pole"]["spring"]["stiffness"] = res.pole.spring.stiffness
        d["pole"]["spring"]["length"] = res.pole.spring.length
    # res.x0 starts the pole phase, after the plant: the file gives the take-off before it
    nq = len(res.x0) // 2
    x0 = np.concatenate([res.x0[:nq], unplant(np.asarray(res.x0[nq:], float),
                                              problem.takeoff.energy_loss)])
    tk = takeoff_dict(x0, problem.athlete.n_segments)
    for k in ("x", "vx", "vy"):
        d["takeoff"][k] = tk[k]
    d["torques"] = {"time": [float(t) for t in res.profile.time]}
    for j in range(res.profile.n_joints):
        d["torques"][f"M{j + 1}"] = [float(v) for v in res.profile.M[:, j]]
    d.pop("optimisation", None)
    return ("# Optimal technique found by `vaultopt optimise` (pole, take-off and torques as "
            "optimised).\n" + dumps_toml(d))


def write_optimisation(problem: Problem, res, out_dir, force=False, argv=None, inputs=()):
    """Write the result directory of ``vaultopt optimise`` atomically.

    Parameters
    ----------
    problem : Problem
    res : OptimiseResult
        The optimum (``vaultopt.optimise``).
    out_dir : path
        The result directory; it must pass :func:`vaultopt.results.store.check_out_dir`.
    force : bool
        Replace an earlier result directory vaultopt wrote.
    argv : list of str, optional
        Recorded in result.json (default ``sys.argv``).
    inputs : iterable of paths
        Further inputs never to be replaced (``--init``; the problem's files are always among
        them).

    Returns
    -------
    Path
        The directory written.

    Raises
    ------
    ResultError
        ``out_dir`` may not be written (exists without ``force``, or is not a directory vaultopt
        wrote, or holds an input); nothing is touched.
    """
    files = {"solution.json": store.dumps_json(optimisation_solution(problem, res)),
             "trajectory.csv": store.csv_text(trajectory_columns(res.sim)),
             "torques.csv": store.csv_text(res.profile.columns()),
             "problem.toml": _problem_text(problem),
             "optimal_problem.toml": optimal_problem_toml(problem, res),
             ENVELOPE_FILE: store.csv_text(envelope_columns(res.sim.columns, res.pole))}
    if getattr(res, "solver_log", ""):   # what Ipopt and IDAS printed (never the terminal)
        files["solver.log"] = res.solver_log
    solver = {k: v for k, v in res.stats.items() if k != "history"}
    return store.write_result_dir(out_dir, files, force=force, kind="optimise", argv=argv,
                                  inputs=[*problem.input_files, *inputs],
                                  extra_meta={"solver": solver})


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


# ================================================================================ replays
def _result_pole(summary: dict) -> dict | None:
    """(stiffness, length, axial stiffness) of a summary's pole; both spellings of the keys
    (unit-suffixed, and the bare names that older solution.json files used)."""
    p = summary.get("pole")
    if not isinstance(p, dict):
        return None
    return {"stiffness": p.get("stiffness_Nm2", p.get("stiffness")),
            "length": p.get("length_m", p.get("length")),
            "axial_stiffness": p.get("axial_stiffness_N", p.get("axial_stiffness"))}


def replay(path) -> tuple[Problem, TorqueProfile | None]:
    """The problem and torques that reproduce a result directory.

    An ``optimise`` result replays with its own optimal problem (``optimal_problem.toml``:
    optimised pole, take-off and torques), released at the result's release time
    (``solution.json`` ``release_time_s``, with ``t_max`` at least 1.5 times it), as the
    optimiser's verification simulated it; its peak height is ``resimulated_peak_height_m``.
    A ``simulate`` result replays its ``problem.toml`` with its ``torques.csv``.

    Parameters
    ----------
    path : path
        A result directory of ``vaultopt optimise`` or ``vaultopt simulate``.

    Returns
    -------
    problem : Problem
    torques : TorqueProfile or None
        The profile to simulate instead of the problem's (None: the problem's own).
    """
    r = store.load_result(path)
    if r.kind == "optimise":
        f = r.path / "optimal_problem.toml"
        if not f.is_file():
            raise store.ResultError(f"{r.path}: incomplete result directory (missing "
                                    f"optimal_problem.toml)")
        T = r.summary.get("release_time_s")
        if not isinstance(T, (int, float)) or not T > 0:
            raise store.ResultError(f"{r.path}/solution.json: release_time_s: must be a number "
                                    f"> 0 (got {T!r})")
        text = f.read_text()
        d = load_problem(f).to_dict()
        sim = d.setdefault("simulation", {})
        sim["release_time"] = float(T)
        sim["t_max"] = max(float(sim.get("t_max", 0.0)), 1.5 * float(T))
        return problem_from_dict(d, str(f), source_text=text), None
    if r.problem is None:
        raise store.ResultError(f"{r.path}: cannot be replayed: " + "; ".join(r.notes))
    prof = None
    if r.torques is not None:
        names = [f"M{j + 1}_Nm" for j in range(r.problem.n_joints)]
        if all(n in r.torques for n in ["time_s", *names]):
            prof = TorqueProfile(np.asarray(r.torques["time_s"], float),
                                 np.column_stack([r.torques[n] for n in names]))
    return r.problem, prof


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        a = list(a) if isinstance(a, (list, tuple)) else [a]
        b = list(b) if isinstance(b, (list, tuple)) else [b]
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)


def check_torques_origin(problem: Problem, torques_path) -> None:
    """Refuse the torques of a result directory with a problem whose pole or take-off differ
    from the result's (the same torques on another pole are another vault).

    A torques CSV that does not lie in a result directory is not checked.

    Raises
    ------
    ResultError
        One line naming the CSV, the result and the differing values.
    """
    d = Path(torques_path).parent
    if not (d / store.MARKER).is_file():
        return
    try:
        r = store.load_result(d)
    except store.ResultError:
        return
    theirs_pole = _result_pole(r.summary)
    theirs_takeoff = r.summary.get("takeoff") if r.kind == "optimise" else None
    if r.problem is not None:
        if theirs_pole is None:
            theirs_pole = _result_pole({"pole": pole_dict(r.problem.pole)})
        if theirs_takeoff is None:
            theirs_takeoff = takeoff_dict(r.problem.takeoff_state, r.problem.athlete.n_segments)
    ours_pole = {"stiffness": problem.pole.stiffness, "length": problem.pole.length,
                 "axial_stiffness": problem.pole.axial_stiffness}
    ours_takeoff = takeoff_dict(problem.takeoff_state, problem.athlete.n_segments)
    diff = []
    for k, v in (theirs_pole or {}).items():
        if not _same(v, ours_pole[k]):
            diff.append(f"pole.{k} {_g(v)} (problem {_g(ours_pole[k])})")
    for k, v in (theirs_takeoff or {}).items():
        if k in ours_takeoff and not _same(v, ours_takeoff[k]):
            diff.append(f"takeoff.{k} {_g(v)} (problem {_g(ours_takeoff[k])})")
    if diff:
        more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
        raise store.ResultError(
            f"{torques_path}: torques of the result {r.path}, made with another pole or "
            f"take-off than {problem.path}: " + ", ".join(diff[:3]) + more
            + f"; to replay the result, run 'vaultopt simulate {r.path}'")


def _g(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_g(x) for x in v) + "]"
    return f"{float(v):.6g}"
