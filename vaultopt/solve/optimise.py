"""The optimise workflow: guess, solve by direct collocation, verify by re-simulation, refine.

1. Initial guess: forward simulation of the problem's hand-tuned profile (IDAS), its states,
   pole unknowns and powers interpolated onto the collocation points (or ``--init DIR``: a
   previous result's trajectory and torques).
2. Solve the NLP of collocation.py with Ipopt (MUMPS, exact Hessian from CasADi SX).
3. Verify: re-simulate the optimal piecewise-linear torques (and pole) with the accurate forward
   integrator, releasing at the optimal release time T (where the NLP has the chord at the
   release ratio); compare the peak heights.
4. If they differ by more than ``verify_tolerance``, split the half of the mesh intervals where
   the state error grows most and solve again, warm started, up to ``max_refinements`` times.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from vaultopt.model.pole import ELLIPTIC_F, PoleProperties
from vaultopt.model.takeoff import speed_angle
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import POLE_NAMES
from vaultopt.problem.parse import problem_from_dict
from vaultopt.problem.types import Problem
from vaultopt.solve import workflows as wf
from vaultopt.solve.collocation import Spec, Transcription
from vaultopt.solve.simulate import SimResult

log = logging.getLogger(__name__)


@dataclass
class OptimiseResult:
    converged: bool
    status: str
    message: str
    profile: TorqueProfile
    pole: PoleProperties
    x0: np.ndarray
    T: float
    peak_height_m: float
    peak_x_m: float
    sim: SimResult
    stats: dict
    violations: list
    nlp: dict = field(default_factory=dict)

    @property
    def resimulated_peak_height_m(self):
        return self.sim.summary["peak_height_m"]


def guess_from_trajectory(tr: Transcription, cols: dict, torques, T: float) -> np.ndarray:
    """Initial decision vector from a trajectory (columns as in trajectory.csv) and torques."""
    m = tr.m
    t = np.asarray(cols["time_s"])
    names = m.state_names
    tm = tr.mesh_t * T
    tc = tr.t_col * T

    def interp(name, tt):
        return np.interp(tt, t, np.asarray(cols[name]))

    Xm = np.array([[interp(n, tt) for n in names] for tt in tm])
    Xc = np.array([[interp(n, tt) for n in names] for tt in tc])
    zn = POLE_NAMES
    Zm = np.array([[interp(n, tt) for n in zn] for tt in tm])
    Zc = np.array([[interp(n, tt) for n in zn] for tt in tc])
    Wm = np.asarray(ELLIPTIC_F.map(len(tm))(Zm.T)).T
    Wc = np.asarray(ELLIPTIC_F.map(len(tc))(Zc.T)).T
    prof = torques if torques is not None else TorqueProfile.zeros(m.nu)
    U = np.array([prof.value(tt) for tt in tm]).reshape(len(tm), m.nu)
    Mmax = np.asarray(tr.spec.limits.M_max[:m.nu])
    U = np.clip(U, -0.999 * Mmax, 0.999 * Mmax)
    P = np.array([[interp(f"P{j + 1}_W", tt) for j in range(m.nu)] for tt in tc])
    vals = dict(T=[T], H=T * tr.frac, X_mesh=Xm, X_col=Xc, Z_mesh=Zm, Z_col=Zc, W_mesh=Wm,
                W_col=Wc, U=U,
                P_pos=np.maximum(P, 0), P_neg=np.maximum(-P, 0))
    o = tr.spec.opt
    if "stiffness" in o.free:
        vals["B"] = [tr.spec.stiffness]
    if "length" in o.free:
        vals["L"] = [tr.spec.length]
    x0 = tr.spec.x0
    speed, angle = speed_angle(x0[m.nq], x0[m.nq + 1])
    if "speed" in o.free:
        vals["speed"] = [speed]
    if "angle" in o.free:
        vals["angle"] = [angle]
    return tr.pack(vals)


@dataclass
class _Attempt:
    """One solve on one mesh, with its re-simulation: what the refinement loop keeps."""

    tr: Transcription
    out: dict               # Transcription.solve's result
    sol: dict               # the unpacked solution (physical values)
    T: float                # release time (s)
    prof: TorqueProfile     # the optimal torques
    pole: PoleProperties    # the pole used (optimised if free)
    x0: np.ndarray          # take-off state used
    sim: SimResult          # the re-simulation
    peak_height: float      # the collocation's peak height (m)
    peak_x: float           # its x (m)
    how: str                # "direct", "recovered" or "infeasible"


def _spec(problem: Problem, mesh=None, elastic=False) -> Spec:
    return Spec(model=wf.model_for(problem), stiffness=problem.pole.stiffness,
                length=problem.pole.length, inv_axial=problem.pole.inv_axial,
                x0=problem.takeoff_state, limits=problem.limits, opt=problem.optimisation,
                release_chord_ratio=problem.simulation.release_chord_ratio, mesh=mesh,
                elastic=elastic)


#: an elastic solution whose largest slack (scaled units) is below this meets every limit
FEASIBLE_SLACK = 1e-6


def _feasibility_phase(problem, mesh, tr, cols, prof0, T0, progress):
    """After a failed solve: the elastic problem (every limit with a slack, least weighted
    violation; collocation.ELASTIC_WEIGHTS), from the same guess.

    Returns (out, how): how = "recovered" if the elastic solution meets every limit and the
    original problem, solved again from it, converges ("out" is that solve); "infeasible" if
    the least violation found is not zero ("out" is the elastic solution, mapped onto ``tr``);
    None if the elastic solve fails too.
    """
    el = Transcription(_spec(problem, mesh, elastic=True))
    o = problem.optimisation
    oe = el.solve(guess_from_trajectory(el, cols, prof0, T0), progress=progress,
                  max_iter=o.max_iter, tol=o.tol)
    if not oe["success"]:
        log.info(f"feasibility phase: Ipopt {oe['status']} after {oe['iterations']} iterations")
        return None, None
    sl = el.slacks(oe["w"])
    worst = max(sl.values(), default=0.0)
    w_tr = tr.pack(el.unpack(oe["w"]))
    if worst <= FEASIBLE_SLACK:
        log.info(f"feasibility phase: every limit met after {oe['iterations']} iterations; "
            "solving again from there")
        out = tr.solve(w_tr, progress=progress, max_iter=o.max_iter, tol=o.tol)
        out["iterations"] += oe["iterations"]
        out["t_build_s"] += oe["t_build_s"]
        out["t_solve_s"] += oe["t_solve_s"]
        return out, ("recovered" if out["success"] else None)
    log.info(f"feasibility phase: no vault meets every limit (largest slack {worst:.3g})")
    return dict(oe, w=w_tr, success=False, status="Infeasible (least-violation vault)",
                constraint_violation=tr.max_violation(w_tr)), "infeasible"


def _profile_from(tr: Transcription, sol: dict) -> tuple:
    T = float(sol["T"][0])
    t = tr.mesh_t * T
    return T, TorqueProfile(t, sol["U"])


def _refine_mesh(tr: Transcription, sol: dict, problem: Problem, pole: PoleProperties,
                 prof: TorqueProfile, n_split: int) -> np.ndarray:
    """Split the ``n_split`` intervals with the largest local error.

    The local error of interval i: the forward integrator started from the collocation state at
    its start, over the interval alone, against the collocation state at its end (scaled: 1 m,
    0.3 rad, 3 m/s or rad/s). Measured against the error growth along the whole re-simulation
    (used before): on an unstable vault the accumulated error grows most in the last intervals,
    wherever it came from, and refining those did not help (heavy_fast_stiff with the pole free:
    12 -> 18 -> 27 -> 41 intervals, the height difference stayed 4.5 mm and the pole short of
    straight at T), whereas 24 uniform intervals verify.
    """
    T = float(sol["T"][0])
    scale = np.array([1.0, 1.0] + [0.3] * (tr.m.nq - 2) + [3.0] * tr.m.nq)
    simr = wf.simulator_for(problem)
    err = np.zeros(tr.N)
    for i in range(tr.N):
        out = simr.propagate(pole, sol["X_mesh"][i], sol["Z_mesh"][i], tr.mesh_t[i] * T,
                             tr.mesh_t[i + 1] * T, prof)
        err[i] = (np.inf if out is None
                  else np.max(np.abs(sol["X_mesh"][i + 1] - out[0]) / scale))
    worst = set(np.argsort(-err)[:n_split].tolist())
    frac = []
    for i, f in enumerate(tr.frac):
        frac += [f / 2, f / 2] if i in worst else [f]
    return np.array(frac)


def _verified(diff, sim: SimResult, success: bool, tol: float) -> bool:
    """The re-simulation verifies a solution if the heights agree within ``tol`` and, for a
    converged solution (which meets every limit), the re-simulated vault is valid too: a
    collocation error can leave the pole short of straight at T, or the peak a little outside the
    bar zone, with the heights still close. For a least-violation (infeasible) solution only the
    heights and a straight pole at T are asked."""
    if not diff <= tol:
        return False
    return sim.outcome == "valid" if success else sim.outcome != "no_release"


def _check_release_chord(sim: SimResult, ratio: float, tol: float = 1e-3) -> None:
    """Releasing at T does not check that the pole is straight there: a failed solve can stop
    short of it. Such a vault is not a valid release; say so in its outcome."""
    c = float(sim.columns["chord_ratio"][-1])
    if sim.released and c < ratio - tol:
        sim.set_outcome("no_release", f"at the release time the chord is {c:.4f} L, short of "
                        f"{ratio:.2f} L: the pole is not straight, this is not a valid release")


def _diagnose(problem: Problem, cols, prof0, T0, progress) -> str | None:
    """After a failed solve: is the muscle-work limit what makes the problem infeasible?

    Solves once more with twice the allowed work fraction; if that converges, says so in words.
    """
    lim = problem.limits
    d = problem.to_dict()
    frac = 2.0 * lim.work_fraction_max
    d.setdefault("limits", {})["work_fraction_max"] = frac
    d.setdefault("optimisation", {})["max_refinements"] = 0
    try:
        relaxed = problem_from_dict(d, path=problem.path)
    except Exception:  # pragma: no cover - the relaxed dict is the problem's own
        return None
    tr = Transcription(_spec(relaxed))
    out = tr.solve(guess_from_trajectory(tr, cols, prof0, T0), progress=progress,
                   max_iter=relaxed.optimisation.max_iter, tol=relaxed.optimisation.tol)
    if not out["success"]:
        return (f"still infeasible with the muscle-work limit doubled to {frac:.0%} of the "
                "take-off energy: the take-off, pole or other limits do not admit a valid vault")
    h = float(tr.report_f(out["w"])[0])
    return (f"a valid vault exists if the muscle-work limit is raised to {frac:.0%} of the "
            f"take-off energy (peak {h:.2f} m): the {lim.work_fraction_max:.0%} work limit is "
            "what this athlete, pole and take-off cannot meet")


def optimise(problem: Problem, init=None, progress=None, diagnose=True) -> OptimiseResult:
    """Optimal torques (and pole / take-off where free) for ``problem``; see module docstring.

    ``init``: None, or (trajectory columns, TorqueProfile, T) of an earlier result.
    ``progress(iteration, height, infeasibility)``: called every few Ipopt iterations.
    ``diagnose``: after a failure, solve once more with the work limit doubled and say whether
    that limit is what makes the problem infeasible.
    """
    o = problem.optimisation
    t_start = time.perf_counter()
    if init is None:
        sim0 = wf.simulate_problem(problem)
        cols, prof0, T0 = sim0.columns, problem.torques, float(sim0.release_time)
        log.info(f"initial guess: hand-tuned profile simulated ({sim0.outcome}, "
            f"peak {sim0.summary['peak_height_m']:.3f} m, release {T0:.3f} s)")
    else:
        cols, prof0, T0 = init
        log.info(f"initial guess: previous result (release {T0:.3f} s)")
    T0 = float(np.clip(T0, o.T_min, o.T_max))
    mesh = None
    stalled = False
    history = []
    w0 = None
    last = None
    for attempt in range(o.max_refinements + 1):
        tr = Transcription(_spec(problem, mesh))
        if w0 is None:
            w0 = guess_from_trajectory(tr, cols, prof0, T0)
        out = tr.solve(w0, progress=progress, max_iter=o.max_iter, tol=o.tol)
        how = "direct"
        if not out["success"]:
            log.info(f"mesh {tr.N} intervals: Ipopt {out['status']} after {out['iterations']} "
                "iterations; trying a feasibility phase")
            fo, fhow = _feasibility_phase(problem, mesh, tr, cols, prof0, T0, progress)
            if fhow is not None:
                fo["iterations"] += out["iterations"]
                out, how = fo, fhow
        sol = tr.unpack(out["w"])
        T, prof = _profile_from(tr, sol)
        pole = PoleProperties(float(sol["B"][0]), float(sol["L"][0]), problem.pole.axial_stiffness)
        x0 = np.asarray(sol["X_mesh"][0], float)
        # release at the optimal release time T (a decision variable): near the straight pole
        # the wrist rate rises steeply (psi_top ~ sqrt(L - l)), and releasing by the chord
        # criterion a few microseconds after T would report the state just past the NLP's
        sim = wf.simulate_problem(problem, torques=prof, pole=pole, x0=x0, release_time=T,
                                  t_max=max(problem.simulation.t_max, 1.5 * T))
        _check_release_chord(sim, problem.simulation.release_chord_ratio)
        ph, px = (float(v) for v in tr.report_f(out["w"])[:2])
        rh = sim.summary["peak_height_m"]
        diff = abs(ph - rh) if np.isfinite(rh) else float("inf")
        history.append(dict(mesh_intervals=tr.N, iterations=out["iterations"],
                            status=out["status"], solved=how, peak_height_m=ph,
                            resimulated_peak_height_m=rh, difference_m=diff,
                            solve_time_s=out["t_solve_s"], build_time_s=out["t_build_s"]))
        log.info(f"mesh {tr.N} intervals: {out['status']} after {out['iterations']} iterations "
            f"({out['t_solve_s']:.2f} s); height {ph:.4f} m, re-simulated {rh:.4f} m "
            f"(difference {diff * 100:.2f} cm)")
        last = _Attempt(tr, out, sol, T, prof, pole, x0, sim, ph, px, how)
        if not out["success"] or _verified(diff, sim, True, o.verify_tolerance):
            break
        if (len(history) >= 2 and diff <= o.verify_tolerance
                and history[-2]["difference_m"] <= o.verify_tolerance):
            # heights agree but the re-simulated vault is still not valid on a second mesh:
            # stop rather than refine on (a safety stop: with the refinement by accumulated
            # drift used before, heavy_fast_stiff went 12 -> 41 intervals without verifying;
            # by local error it verifies on the first refined mesh)
            stalled = True
            break
        if attempt < o.max_refinements:
            # split the worst half of the intervals (splitting only a few was measured not
            # to converge: the optimum moves with the mesh and the error with it)
            mesh = _refine_mesh(tr, sol, problem, pole, prof, max(2, (tr.N + 1) // 2))
            # warm start on the refined mesh from the current solution (as a trajectory)
            w0 = None
            cols = _solution_columns(tr, sol)
            prof0, T0 = prof, T
    tr, out, T, prof, pole, x0, sim = last.tr, last.out, last.T, last.prof, last.pole, last.x0, last.sim
    ph, px, how = last.peak_height, last.peak_x, last.how
    rh = sim.summary["peak_height_m"]
    verified = _verified(abs(ph - rh), sim, out["success"], o.verify_tolerance)
    converged = out["success"]
    viol = [] if converged else tr.violations(out["w"])
    msg = []
    if how == "infeasible":
        msg.append("no vault meets every limit: the closest found (least weighted violation of "
                   "the limits, the model's equations exact) misses")
        msg += viol
    elif not converged:
        msg.append(f"Ipopt did not converge ({out['status']})")
        msg += viol
    if converged and not verified:
        why = (f"its height differs from the collocation solution's by {abs(ph - rh) * 100:.1f} cm"
               f" (> {o.verify_tolerance * 100:.1f} cm)" if not abs(ph - rh) <= o.verify_tolerance
               else f"the re-simulated vault is {sim.outcome}, the collocation's valid")
        msg.append(f"the re-simulation does not verify the solution: {why}, after "
                   f"{len(history) - 1} refinements"
                   + ("; refining stopped, as the heights agree and a finer mesh did not "
                      "change the re-simulated outcome: the motion is very sensitive to small "
                      "differences" if stalled else ""))
    if sim.outcome != "valid":
        msg.append(f"re-simulated vault: {sim.outcome} ({sim.reason})")
    diagnosis = (_diagnose(problem, cols, prof0, T0, progress)
                 if not converged and diagnose and how == "infeasible" else None)
    if diagnosis:
        msg.append(diagnosis)
    stats = dict(iterations=sum(h["iterations"] for h in history), status=out["status"],
                 wall_time_s=time.perf_counter() - t_start,
                 constraint_violation=out["constraint_violation"], mesh_intervals=tr.N,
                 degree=tr.d, scheme=problem.optimisation.scheme,
                 n_variables=out["n_variables"], n_constraints=out["n_constraints"],
                 verified=bool(verified), solved=how, history=history)
    return OptimiseResult(converged=converged, status=out["status"], message="; ".join(msg),
                          profile=prof, pole=pole, x0=x0, T=T, peak_height_m=ph, peak_x_m=px,
                          sim=sim, stats=stats, violations=viol,
                          nlp=dict(Wpos=np.asarray(tr.report_f(out["w"])[2]).ravel().tolist()))


def _solution_columns(tr: Transcription, sol: dict) -> dict:
    """The collocation solution as trajectory columns (mesh + collocation points, sorted)."""
    m = tr.m
    T = float(sol["T"][0])
    t = np.concatenate([tr.mesh_t, tr.t_col]) * T
    X = np.vstack([sol["X_mesh"], sol["X_col"]])
    Z = np.vstack([sol["Z_mesh"], sol["Z_col"]])
    P = np.vstack([np.zeros((tr.N + 1, m.nu)), sol["P_pos"] - sol["P_neg"]])
    order = np.argsort(t, kind="stable")
    cols = {"time_s": t[order]}
    for i, n in enumerate(m.state_names):
        cols[n] = X[order, i]
    for i, n in enumerate(POLE_NAMES):
        cols[n] = Z[order, i]
    for j in range(m.nu):
        cols[f"P{j + 1}_W"] = P[order, j]
    return cols
