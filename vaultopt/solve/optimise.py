"""The optimise workflow: guess, solve by direct collocation, verify by re-simulation, refine;
and, when no solution is found, a verdict you can trust.

1. Initial guess: forward simulation of the problem's hand-tuned profile (IDAS), its states,
   pole unknowns and powers interpolated onto the collocation points (or ``--init DIR``: a
   previous result's trajectory and torques).
2. Solve the NLP of collocation.py with Ipopt (MUMPS, exact Hessian from CasADi SX); the first
   solve with Ipopt's heuristic for an expected infeasible problem (``FIRST_SOLVE_OPTIONS``),
   which gives up sooner when there is no vault meeting every limit.
3. Verify: re-simulate the optimal piecewise-linear torques (and pole) with the accurate forward
   integrator, releasing at the optimal release time T (where the NLP has the chord at the
   release ratio); compare the peak heights.
4. If they differ by more than ``verify_tolerance``, split the half of the mesh intervals where
   the state error grows most and solve again, warm started, up to ``max_refinements`` times.
5. If the first solve fails: the verdict (``_verdict``): the feasibility phase (least violation
   of the limits), on finer meshes while the least violation shrinks, then the least-work
   diagnosis (``_least_work``) on the finest mesh tried.

Caps (``_Run``): ``optimisation.max_iter`` Ipopt iterations per solve and
``optimisation.time_limit`` for the whole run (Ipopt's max_wall_time per solve, and a deadline
checked between solves); a cap that stops the run is reported like a verdict. Every CasADi and
IDAS call is followed by ``vaultopt._interrupt.check()``, and what they write on the C-level
stderr is kept in ``OptimiseResult.solver_log``, never shown. docs/optimisation.md.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

import vaultopt._interrupt as interrupt
from vaultopt._runtime import native_stderr
from vaultopt.model.pole import ELLIPTIC_F, PoleProperties
from vaultopt.model.takeoff import speed_angle
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import POLE_NAMES
from vaultopt.problem.tables import OPTIMISATION_DEFAULTS
from vaultopt.problem.types import Problem
from vaultopt.solve import workflows as wf
from vaultopt.solve.collocation import ELASTIC_WEIGHTS, Spec, Transcription
from vaultopt.solve.simulate import OUTCOMES, SimResult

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
    solver_log: str = ""     #: what IDAS / Ipopt wrote on the C-level stderr (never shown)
    #: which pole would work, when this one gives no valid vault (solve/pole_choice.py)
    pole_suggestion: dict | None = None
    robust: dict | None = None   #: the robust optimum's scenarios (solve/robust.py), or None

    @property
    def resimulated_peak_height_m(self):
        return self.sim.summary["peak_height_m"]

    @property
    def valid(self) -> bool:
        """A vault that meets every limit (converged) and re-simulates as a valid vault: the
        only kind whose height is an achieved height."""
        return bool(self.converged and self.sim.outcome == "valid")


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
    if "spring.stiffness" in o.free:
        vals["K"] = [tr.spec.spring.stiffness]
    if "spring.length" in o.free:
        vals["l0"] = [tr.spec.spring.length]
    x0 = tr.spec.x0
    speed, angle = speed_angle(x0[m.nq], x0[m.nq + 1])
    if "speed" in o.free:
        vals["speed"] = [speed]
    if "angle" in o.free:
        vals["angle"] = [angle]
    return tr.with_power_split(tr.pack(vals))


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


def _spec(problem: Problem, mesh=None, elastic=False, least_work=False) -> Spec:
    return Spec(model=wf.model_for(problem), stiffness=problem.pole.stiffness,
                length=problem.pole.length, inv_axial=problem.pole.inv_axial,
                x0=problem.takeoff_state_before_plant, limits=problem.limits,
                opt=problem.optimisation,
                release_chord_ratio=problem.simulation.release_chord_ratio, mesh=mesh,
                elastic=elastic, least_work=least_work,
                energy_loss=problem.takeoff.energy_loss, spring=problem.pole.spring,
                takeoff_torque=problem.takeoff_wrist_torque)


#: an elastic solution whose largest slack (scaled units) is below this meets every limit
FEASIBLE_SLACK = 1e-6
#: the verdict tries a finer mesh while the least violation on the last one fell below this
#: fraction of the coarser mesh's; otherwise it has stopped shrinking (docs/optimisation.md)
SHRINK = 0.7
#: share of the time left that the first solve may take: the rest is kept for a verdict
FIRST_SOLVE_SHARE = 0.5
#: MUMPS ordering of every solve of ``optimise`` (cold, warm, feasibility phase, least work;
#: not the robust NLP's, robust.IPOPT_OPTIONS):
#: QAMD. Measured on the 25 problems of bench/robustness.py and the shipped ones against MUMPS's
#: automatic choice: the same verdict for every problem, the solved ones in 16 % fewer
#: iterations (the reference 68 -> 53, the same optimum to 1e-12 m; angle+0.05 a 3.7 cm higher
#: optimum, mass_arms+15 0.07 mm lower), 20 % less CPU on six warm sweep points (less fill per
#: factorization); docs/benchmarks.md, "The CLI, fourth round"
IPOPT_ORDERING = {"mumps_pivot_order": 6}
#: Ipopt options of the first solve (the one a verdict follows when it fails): Ipopt's
#: heuristic for a problem expected to be infeasible calls the restoration phase sooner and
#: asks it for more reduction of the violation, so a locally infeasible problem is reported
#: sooner; the verdict itself (feasibility phases) is as before. Measured on the 25 problems of
#: bench/robustness.py against main 57956ef: the 16 solved ones reach the same optima
#: (15 in the same iterations, "light" 104 -> 116), the 9 others the same verdicts and closest
#: vaults in 24 % fewer iterations (5264 -> 4009); docs/benchmarks.md, "The grid, fifth round"
FIRST_SOLVE_OPTIONS = {"expect_infeasible_problem": "yes"}
#: Ipopt options of the solves on refined meshes (a converged solution refined to verify):
#: Ipopt's acceptable level looser, the constraints still to 1e-6: a scaled NLP error of 1e-4,
#: complementarity 1e-4 and a relative change of the objective of at most 1e-6 for 3
#: iterations in a row ("Solved_To_Acceptable_Level"; the result is re-simulated and checked at
#: every instant as any other). On a refined mesh the optimum creeps: B 2300 N m^2, L 4.9 m
#: (a pole-grid point) took 434 iterations on 27 intervals, the height rising from 6.5237 m at
#: iteration 75 to 6.5251 m, the barrier going down to 1e-11 and back up to 1e-7; it now stops
#: at iteration 80, 6.5238 m, verified. Measured (docs/benchmarks.md, "The grid, eleventh
#: round"): the 4 refined valid points of the 11 x 8 pole grid 1429 -> 962 iterations, their
#: heights the same or up to 1.4 mm lower; the grid's other solves and bench/robustness.py
#: unchanged; problems/reijne2016-spring-free.toml, whose 27-interval solve had hit the
#: iteration cap (its 18-interval optimum not verified), verifies on 41 intervals
REFINED_OPTIONS = {"acceptable_tol": 1e-4, "acceptable_iter": 3,
                   "acceptable_constr_viol_tol": 1e-6, "acceptable_compl_inf_tol": 1e-4,
                   "acceptable_obj_change_tol": 1e-6}
#: Ipopt options of the feasibility phases on finer meshes, warm started from the coarser
#: mesh's least-violation vault: the monotone barrier from mu = 1e-4, which keeps Ipopt near
#: that start (the adaptive barrier took a step of norm 27 from it on B 2800 N m^2, L 4.6 m and
#: ran into the ill-conditioned end of the pole's compressive branch: 58 iterations in 49 s on
#: 48 intervals). Measured (docs/benchmarks.md, "The grid, sixth round"): the 11 x 8 grid
#: 208 -> 159 s with the same verdict category at every point (one borderline point proven on
#: 24 intervals that had stopped at the time limit) and the same valid heights; the 9 problems
#: of bench/robustness.py without a valid vault: the same verdicts, meshes and least
#: violations (to 2-3 digits), 4138 -> 3482 iterations. From mu = 1e-3 the light, slow
#: athlete's 24-interval phase stalled instead (34 iterations in 52 s).
FINER_ELASTIC_OPTIONS = {"mu_strategy": "monotone", "mu_init": 1e-4}
#: Ipopt options of the feasibility phase on the first mesh (from the start the optimisation
#: was given: the hand-tuned vault simulated, or a neighbour's optimum): the monotone barrier
#: from Ipopt's initial mu = 0.1. The adaptive barrier ran, from the hand-tuned vault on
#: B 2700 N m^2, L 5.0 m (and 2600, 5.0), into a nearly singular KKT system: regularisation up
#: to 1e15, 0.3-0.6 s per iteration in MUMPS (98 % of the time; function evaluations 1 %), the
#: 60 s time limit hit after 99-248 iterations, no verdict. Measured (docs/benchmarks.md, "The
#: grid, ninth round"): from the hand-tuned vault on the 56 points B 2600-3200 x L 4.3-5.0 the
#: monotone phase converges at every point (the adaptive one at 54), in 3871 against 3681
#: iterations, the same least violation at 45, at the 9 others within 2.2 % (lower at 7, one of
#: them by 14 %; higher at 2); bench/robustness.py: the same verdict for all 25 problems,
#: 4904 against 5253 iterations, the least violation the same or smaller (speed_8.5
#: 0.35 -> 0.12 on 12 intervals, light 0.22 -> 0.12)
FIRST_ELASTIC_OPTIONS = {"mu_strategy": "monotone", "mu_init": 0.1}
#: why a verdict's search stopped when it is conclusive (``info["stopped"]``)
NOT_SHRINKING = "no longer shrinking"
#: why a verdict's search stopped after its first mesh when an earlier start of the same
#: problem came closer there (``optimise``'s ``refine_below``; ``info["stopped"]``)
NOT_CLOSER = "no closer than an earlier start"
#: a first-mesh least violation within this fraction of an earlier start's is "no closer": the
#: same least-violation vault, whose refinement would repeat the earlier one's. Measured on the
#: 11 x 8 pole grid (docs/benchmarks.md, "The grid, eleventh round"): at each of the border
#: points the later starts reached the earlier start's first-mesh least violation to 13-14
#: digits (B 2700 N m^2, L 4.8 m: 1.0737727491800888 and ...0577), a round-off smaller, and
#: so went on to repeat its 24- and 48-interval phases, ending at the same least violations
NOT_CLOSER_RTOL = 1e-4
#: how a result's message begins when no vault meets every limit (a conclusive verdict)
PROVEN_WORDS = "no valid vault: no vault meets every limit"
#: what the closest vault of a failed optimisation does when its re-simulation is a valid vault
FLIES_VALID = "flies as a valid vault would but misses a limit"
#: Ipopt statuses that mean a cap stopped the solve (not an answer about the problem)
CAP_STATUSES = {"Maximum_Iterations_Exceeded": "iterations",
                "Maximum_WallTime_Exceeded": "time", "Maximum_CpuTime_Exceeded": "time"}


def _call(f, *a, **k):
    """A CasADi or IDAS call, then :func:`vaultopt._interrupt.check`: nothing runs after an
    interrupt (CasADi can turn the signal's exception into its own error, or swallow it)."""
    try:
        r = f(*a, **k)
    except Exception:
        interrupt.check()
        raise
    interrupt.check()
    return r


class _Run:
    """What one optimise() call shares between its solves: the problem, the caps (time limit,
    iterations per solve), the progress callback, the record of every Ipopt solve and what the
    integrator and the solver wrote on the C-level stderr (kept for the result, never shown)."""

    def __init__(self, problem: Problem, progress, time_limit, max_iter):
        o = problem.optimisation
        self.problem, self.progress, self.tol = problem, progress, o.tol
        self.max_iter = int(o.max_iter if max_iter is None else max_iter)
        self.time_limit = float(o.time_limit if time_limit is None else time_limit)
        self.t0 = time.perf_counter()
        self.end = self.t0 + self.time_limit
        self.cap = None          # "time" or "iterations" once a cap stopped a solve
        self.solves = []
        self.stderr = []
        # further Ipopt options of every solve: [optimisation] mumps_pivtol when not Ipopt's
        # default (1e-3 spares the four-segment NLP's inertia corrections: 202 -> 115
        # iterations, docs/benchmarks.md); optimise() adds IPOPT_ORDERING
        self.options = ({} if o.mumps_pivtol == OPTIMISATION_DEFAULTS["mumps_pivtol"]
                        else {"mumps_pivtol": float(o.mumps_pivtol)})

    def left(self) -> float:
        return self.end - time.perf_counter()

    def expired(self) -> bool:
        if self.left() <= 0.0:
            self.cap = "time"
            return True
        return False

    @contextlib.contextmanager
    def quiet(self):
        """What SUNDIALS, Ipopt and CasADi write to stderr (``_runtime.native_stderr``) kept in
        ``self.stderr`` (the result's solver.log)."""
        cap = native_stderr()
        try:
            with cap:
                yield
        finally:
            if cap.text.strip():
                self.stderr.append(cap.text)

    def transcription(self, mesh, **kw) -> Transcription:
        return _call(Transcription, _spec(self.problem, mesh, **kw))

    def solve(self, tr: Transcription, w0, what: str, share: float = 1.0,
              options=None) -> dict:
        """One Ipopt solve within the caps: ``max_iter`` iterations and the time left (``share``
        of it); ``options``: Ipopt options of this solve only. Ipopt's default start options
        also for warm starts: a start kept close to the bounds (bound_push, bound_frac 1e-6) was
        measured to cost 137 s against 12 s (light athlete, elastic, 12 -> 24 intervals: MUMPS
        on a nearly singular system)."""
        deadline = time.perf_counter() + share * max(self.left(), 0.0)
        with self.quiet():
            out = _call(tr.solve, w0, progress=self.progress, max_iter=self.max_iter,
                        tol=self.tol, deadline=deadline,
                        options={**self.options, **(options or {})})
        self.end += out.get("compile_s", 0.0)   # VAULTOPT_NLP_COMPILE=wait: not in the limit
        cap = CAP_STATUSES.get(out["status"])
        if cap and not out["success"] and self.cap != "time":
            self.cap = cap     # the time limit, once hit, is what stopped the run
        out["what"] = what
        # where the NLP came from: "built", "memory" (this process) or "compiled" (nlp_cache)
        self.solves.append(dict(what=what, mesh_intervals=tr.N, status=out["status"],
                                iterations=out["iterations"], build_time_s=out["t_build_s"],
                                solve_time_s=out["t_solve_s"], nlp=out["nlp"]))
        if out["cache_note"] and out["cache_note"] + "\n" not in self.stderr:
            self.stderr.append(out["cache_note"] + "\n")    # into solver.log
            log.warning(out["cache_note"])
        log.info(f"mesh {tr.N} intervals, {what}: {out['status']} after {out['iterations']} "
                 f"iterations ({out['t_build_s'] + out['t_solve_s']:.1f} s)")
        return out

    def simulate(self, **kw) -> SimResult:
        with self.quiet():
            return _call(wf.simulate_problem, self.problem, **kw)


def _elastic(run: _Run, mesh, guess, options=None):
    """The elastic problem (every limit with a slack, least weighted violation;
    collocation.ELASTIC_WEIGHTS) on ``mesh`` from ``guess`` = (columns, torques, T); returns
    (transcription, solve output) or (transcription, None) if out of time."""
    el = run.transcription(mesh, elastic=True)
    if run.expired():
        return el, None
    w0 = _call(guess_from_trajectory, el, *guess)
    return el, run.solve(el, w0, "feasibility phase (least violation of the limits)",
                         options=options)


def _least_violation(el: Transcription, w) -> float:
    """The elastic objective's violation part: the weighted sum of the slacks (scaled)."""
    return float(sum(ELASTIC_WEIGHTS.get(n, 1.0) * x for n, x in _call(el.slacks, w).items()))


def _warm(tr: Transcription, w) -> tuple:
    """(columns, torques, T) of a solution, to start another mesh from."""
    sol = _call(tr.unpack, w)
    T, prof = _profile_from(tr, sol)
    return _solution_columns(tr, sol), prof, T


def _finer(tr: Transcription) -> np.ndarray:
    """Every interval of the mesh split in two."""
    return np.repeat(tr.frac / 2.0, 2)


def _verdict(run: _Run, tr: Transcription, first: dict, guess, diagnose: bool,
             refine_below: float | None = None):
    """After a failed first solve on ``tr``: is there a vault meeting every limit?

    1. The feasibility phase on the same mesh (elastic problem). All slacks zero: the problem
       is solved again from there ("recovered").
    2. Otherwise, before any "infeasible" verdict, the elastic problem again on finer meshes
       (every interval split in two), each warm started from the last least-violation vault,
       while the least violation keeps shrinking (below ``SHRINK`` times the coarser mesh's), up
       to ``optimisation.verdict_max_mesh`` intervals and within the time limit. A mesh that
       meets every limit is solved again from there ("recovered").
    3. Still infeasible: the least-work diagnosis on the finest mesh (``_least_work``), which
       may find a vault within the work limit ("recovered") or gives the work threshold.

    ``refine_below``: the least violation an earlier start of the same problem reached on this
    first mesh (and refined from). A least violation here no smaller (to ``NOT_CLOSER_RTOL``)
    stops the search after the first mesh (``NOT_CLOSER``): this start is no closer to a valid
    vault, and its refinement would repeat the earlier one's.

    Returns (transcription, solve output, how, info): how is "recovered", "infeasible" (the
    output is the least-violation vault of the finest mesh, mapped onto a transcription of the
    original problem) or "failed" (no elastic solution: the first solve's last iterate).
    """
    o = run.problem.optimisation
    info = dict(meshes=[], least_violation=[], misses=[], stopped="", least_work=None)
    if run.expired():
        info["stopped"] = "time limit"
        return tr, first, "failed", info
    el, oe = _elastic(run, tr.frac, guess, FIRST_ELASTIC_OPTIONS)
    prev = None
    while True:
        if oe is None or not oe["success"]:
            info["stopped"] = ("time limit" if oe is None or CAP_STATUSES.get(oe["status"])
                               == "time" else f"failure of the feasibility phase ({oe['status']})")
            if not info["meshes"]:
                return tr, first, "failed", info
            break
        total = _least_violation(el, oe["w"])
        worst = max(_call(el.slacks, oe["w"]).values(), default=0.0)
        info["meshes"].append(el.N)
        info["least_violation"].append(total)
        info["misses"] = _call(el.slack_words, oe["w"])
        last = (el, oe)
        if worst <= FEASIBLE_SLACK:
            log.info(f"mesh {el.N} intervals: every limit met by the feasibility phase; solving "
                     "again from there")
            trN = tr if el.N == tr.N else run.transcription(el.frac)
            out = run.solve(trN, _call(trN.pack, _call(el.unpack, oe["w"])),
                            "from the feasibility phase's vault")
            if out["success"]:
                return trN, out, "recovered", info
            info["stopped"] = f"the solve from a vault meeting every limit failed ({out['status']})"
            return trN, out, "failed", info
        log.info(f"mesh {el.N} intervals: least violation {total:.3g} ("
                 + "; ".join(info["misses"]) + ")")
        if prev is not None and total > SHRINK * prev:
            info["stopped"] = NOT_SHRINKING
            break
        if (prev is None and refine_below is not None
                and total >= refine_below * (1.0 - NOT_CLOSER_RTOL)):
            info["stopped"] = NOT_CLOSER
            break
        if 2 * el.N > o.verdict_max_mesh:
            info["stopped"] = f"mesh cap ({o.verdict_max_mesh} intervals)"
            break
        if run.expired():
            info["stopped"] = "time limit"
            break
        prev = total
        el, oe = _elastic(run, _finer(el), _warm(el, oe["w"]), FINER_ELASTIC_OPTIONS)
    el, oe = last
    trF = tr if el.N == tr.N else run.transcription(el.frac)
    w = _call(trF.pack, _call(el.unpack, oe["w"]))
    out = dict(oe, w=w, success=False, status="Infeasible (least-violation vault)",
               constraint_violation=_call(trF.max_violation, w))
    if diagnose:
        rec = _least_work(run, trF, _warm(el, oe["w"]), info)
        if rec is not None:
            return trF, rec, "recovered", info
    return trF, out, "infeasible", info


def _least_work(run: _Run, tr: Transcription, guess, info: dict):
    """The least-work diagnosis of an infeasible problem, on the mesh of ``tr``: the work limit
    removed, every other limit kept, the positive joint work minimised (collocation.Spec
    least_work). Its optimum is the work a valid vault needs: above the limit, the work limit is
    what cannot be met, and by how much (``info["least_work"]``, in words); within the limit,
    that vault meets every limit and the problem is solved again from it (the solve output is
    returned: the verdict was wrong). Returns None otherwise."""
    lim = run.problem.limits
    if run.expired():
        info["least_work"] = dict(text="the least-work diagnosis was not run (time limit)")
        return None
    lw = run.transcription(tr.frac, least_work=True)
    if run.expired():
        info["least_work"] = dict(text="the least-work diagnosis was not run (time limit)")
        return None
    out = run.solve(lw, _call(guess_from_trajectory, lw, *guess),
                    "least-work diagnosis (no work limit)")
    if not out["success"]:
        info["least_work"] = dict(
            status=out["status"],
            text=("even without the muscle-work limit no vault meeting the other limits was "
                  f"found ({out['status']}): the take-off, the pole or the other limits are "
                  "what cannot be met"))
        return None
    rep = _call(lw.report_f, out["w"])
    W, E0 = float(np.sum(np.asarray(rep[2]))), float(rep[5])
    frac = W / E0
    info["least_work"] = dict(work_J=W, takeoff_energy_J=E0, fraction=frac,
                              limit=lim.work_fraction_max)
    if W <= lim.work_fraction_max * E0 + 1e-3:
        log.info(f"least-work diagnosis: a vault with {frac:.1%} work meets every limit; "
                 "solving again from it")
        out2 = run.solve(tr, _call(tr.pack, _call(lw.unpack, out["w"])),
                         "from the least-work vault")
        if out2["success"]:
            info["least_work"]["text"] = (
                f"the least-work solve found a vault with {_pct(frac)} of the take-off energy "
                "as muscle work, within the limit: the problem was solved from it")
            return out2
        info["least_work"]["text"] = (
            f"the least-work solve found a vault with {_pct(frac)} of the take-off energy as "
            f"muscle work, within the limit, but the solve from it failed ({out2['status']})")
        return None
    info["least_work"]["text"] = (
        f"a valid vault needs at least {_pct(frac)} of the take-off energy as muscle work "
        f"({W:.0f} J of {E0:.0f} J); the limit is {_pct(lim.work_fraction_max)}")
    log.info("least-work diagnosis: " + info["least_work"]["text"])
    return None


def _pct(f: float) -> str:
    """A fraction as a percentage with one decimal, without a trailing .0 ("20 %", "20.1 %")."""
    s = f"{100 * f:.1f}"
    return (s[:-2] if s.endswith(".0") else s) + " %"


def _profile_from(tr: Transcription, sol: dict) -> tuple:
    T = float(sol["T"][0])
    t = tr.mesh_t * T
    return T, TorqueProfile(t, sol["U"])


def _refine_mesh(run, tr: Transcription, sol: dict, pole: PoleProperties,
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
    simr = wf.simulator_for(run.problem)
    err = np.zeros(tr.N)
    for i in range(tr.N):
        with run.quiet():
            out = _call(simr.propagate, pole, sol["X_mesh"][i], sol["Z_mesh"][i],
                        tr.mesh_t[i] * T, tr.mesh_t[i + 1] * T, prof)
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


def _broken_limits(attempt: _Attempt) -> list[str]:
    """The limits the re-simulated vault of an attempt breaks at any instant, in words (checked
    by the simulation itself: ``workflows.simulate_problem``, limits_check)."""
    return list(attempt.sim.summary["limits_broken"])


def _check_release_chord(sim: SimResult, ratio: float, tol: float = 1e-3) -> None:
    """Releasing at T does not check that the pole is straight there: a failed solve can stop
    short of it. Such a vault is not a valid release; say so in its outcome."""
    c = float(sim.columns["chord_ratio"][-1])
    if sim.released and c < ratio - tol:
        sim.set_outcome("no_release", f"at the release time the chord is {c:.4f} L, short of "
                        f"{ratio:.2f} L: the pole is not straight, this is not a valid release")


def _evaluate(run: _Run, tr: Transcription, out: dict, how: str) -> _Attempt:
    """Unpack a solve and re-simulate it (release at its T)."""
    problem = run.problem
    sol = _call(tr.unpack, out["w"])
    T, prof = _profile_from(tr, sol)
    sp = problem.pole.spring
    if sp is not None:   # the spring of the solution (its stiffness and length may be free)
        sp = dataclasses.replace(sp, stiffness=float(sol["K"][0]), length=float(sol["l0"][0]))
    pole = PoleProperties(float(sol["B"][0]), float(sol["L"][0]), problem.pole.axial_stiffness,
                          sp)
    x0 = np.asarray(_call(tr.x0_f, out["w"]), float).ravel()
    # release at the optimal release time T (a decision variable): near the straight pole
    # the wrist rate rises steeply (psi_top ~ sqrt(L - l)), and releasing by the chord
    # criterion a few microseconds after T would report the state just past the NLP's
    sim = run.simulate(torques=prof, pole=pole, x0=x0, release_time=T,
                       t_max=max(problem.simulation.t_max, 1.5 * T))
    _check_release_chord(sim, problem.simulation.release_chord_ratio)
    if not out["success"] and not np.isfinite(sim.summary["peak_height_m"]):
        # an invalid iterate whose vault does not last until its T: what the same torques do
        # when the athlete lets go as the pole straightens (the chord criterion)
        alt = run.simulate(torques=prof, pole=pole, x0=x0)
        if alt.released:
            alt.reason = (f"{alt.reason}; re-simulated with release as the pole straightens "
                          f"(t = {alt.release_time:.3f} s), as the vault does not last until "
                          f"the iterate's release time {T:.3f} s ({sim.outcome}: {sim.reason})")
            alt.summary["outcome_reason"] = alt.reason
            sim = alt
    rep = _call(tr.report_f, out["w"])
    ph, px = float(rep[0]), float(rep[1])
    return _Attempt(tr, out, sol, T, prof, pole, x0, sim, ph, px, how)


def _mesh_words(info: dict) -> str:
    """The verdict's meshes in words: "least violation 0.068 on 12 -> 0.035 on 24 intervals"."""
    steps = " -> ".join(f"{v:.2g} on {n}" for n, v in zip(info["meshes"],
                                                           info["least_violation"]))
    return (f"least violation (weighted sum of the limits' slacks, scaled units) {steps} "
            "intervals")


def conclusive(info: dict | None) -> bool:
    """An infeasible verdict (``result.stats["verdict"]``) is conclusive when the least
    violation stopped shrinking with a finer mesh."""
    return bool(info) and info.get("stopped") == NOT_SHRINKING


def stop_words(stop: str, time_limit_s: float, verdict_max_mesh=None) -> str:
    """What stopped an inconclusive verdict's search (``info["stopped"]``), in words: "the time
    limit of 60 s", "the finest mesh allowed (optimisation.verdict_max_mesh = 48)", "the failure
    of the feasibility phase (...) on the next finer mesh"."""
    if stop == "time limit":
        return f"the time limit of {time_limit_s:g} s"
    if stop == NOT_CLOSER:
        return "an earlier start that came closer on the first mesh"
    if stop.startswith("mesh cap"):
        return ("the finest mesh allowed (optimisation.verdict_max_mesh"
                + (f" = {verdict_max_mesh})" if verdict_max_mesh is not None else ")"))
    return f"the {stop} on the next finer mesh"


def optimise(problem: Problem, init=None, progress=None, diagnose=True, time_limit=None,
             max_iter=None, feasibility_first=False,
             refine_below: float | None = None) -> OptimiseResult:
    """Optimal torques (and pole / take-off where free) for ``problem``; see module docstring.

    ``init``: None, or (trajectory columns, TorqueProfile, T) of an earlier result.
    ``progress(iteration, height, infeasibility)``: called every few Ipopt iterations.
    ``diagnose``: for an infeasible problem, the least-work solve (the muscle work a valid vault
    needs) on the finest mesh tried.
    ``time_limit`` (s), ``max_iter`` (Ipopt iterations per solve): instead of
    ``optimisation.time_limit`` / ``max_iter``. Hitting either is reported like an infeasible
    verdict: the closest vault found and what it misses.
    ``feasibility_first``: start with the verdict's feasibility phase instead of the first
    solve, for a problem that is expected to have no valid vault (a sweep point none of whose
    neighbours has one). The verdict rests on the same feasibility phases from the same start;
    a feasibility phase that meets every limit is solved again from there ("recovered"), and
    if no feasibility phase converges the ordinary first solve runs after all.
    ``refine_below``: for a retry from another start (a sweep point), the least violation an
    earlier start reached on the first mesh; a verdict from this start no closer there is not
    refined (``_verdict``; ``stats["verdict"]["stopped"]`` is ``NOT_CLOSER``).
    """
    o = problem.optimisation
    run = _Run(problem, progress, time_limit, max_iter)
    run.options = {**run.options, **IPOPT_ORDERING}
    if init is None:
        sim0 = run.simulate()
        guess = (sim0.columns, problem.torques, float(sim0.release_time))
        nb = len(sim0.summary.get("limits_broken") or [])
        log.info(f"initial guess: hand-tuned profile simulated ({sim0.outcome}"
                 + (f", breaks {nb} limit{'s' if nb > 1 else ''} of the problem" if nb else "")
                 + f", peak {sim0.summary['peak_height_m']:.3f} m, release {guess[2]:.3f} s)")
    else:
        guess = tuple(init)
        log.info(f"initial guess: previous result (release {guess[2]:.3f} s)")
    guess = (guess[0], guess[1], float(np.clip(guess[2], o.T_min, o.T_max)))
    mesh = None
    stalled = False
    history = []
    verdict = None
    notes = []
    last = None       # the last attempt (a re-simulated solve)
    for attempt in range(o.max_refinements + 1):
        tr = run.transcription(mesh)
        out = None
        if attempt == 0 and feasibility_first:
            tr, out, how, verdict = _verdict(run, tr, None, guess, diagnose, refine_below)
            if out is None:        # no feasibility phase converged: the first solve after all
                verdict = None
        decided = out is not None
        if out is None:
            w0 = _call(guess_from_trajectory, tr, *guess)
            out = run.solve(tr, w0, "first solve" if attempt == 0 else "refined mesh",
                            share=FIRST_SOLVE_SHARE if attempt == 0 else 1.0,
                            options=FIRST_SOLVE_OPTIONS if attempt == 0 else REFINED_OPTIONS)
            # a refinement keeps the label of how the first mesh was solved
            how = "direct" if last is None else last.how
        if not out["success"] and not decided:
            if attempt == 0:
                tr, out, how, verdict = _verdict(run, tr, out, guess, diagnose, refine_below)
            else:
                # a refined mesh failed where the coarser one converged: its feasibility phase
                # only; otherwise the coarser mesh's solution stays the answer
                el, oe = _elastic(run, tr.frac, guess, FIRST_ELASTIC_OPTIONS)
                if (oe is not None and oe["success"]
                        and max(_call(el.slacks, oe["w"]).values(), default=0) <= FEASIBLE_SLACK):
                    o2 = run.solve(tr, _call(tr.pack, _call(el.unpack, oe["w"])),
                                   "from the feasibility phase's vault")
                    if o2["success"]:
                        out, how = o2, "recovered"
                if not out["success"]:
                    notes.append(f"the solve on the refined mesh of {tr.N} intervals failed "
                                 f"({out['status']}); the solution on {last.tr.N} intervals "
                                 "is kept")
                    break
        last = _evaluate(run, tr, out, how)
        mesh = tr.frac
        ph, rh = last.peak_height, last.sim.summary["peak_height_m"]
        diff = abs(ph - rh) if np.isfinite(rh) else float("inf")
        history.append(dict(mesh_intervals=tr.N, iterations=out["iterations"],
                            status=out["status"], solved=how, peak_height_m=ph,
                            resimulated_peak_height_m=rh, difference_m=diff,
                            solve_time_s=out["t_solve_s"], build_time_s=out["t_build_s"]))
        log.info(f"mesh {tr.N} intervals: {out['status']}; height {ph:.4f} m, re-simulated "
                 f"{rh:.4f} m (difference {diff * 100:.2f} cm)")
        if not out["success"]:
            break
        if (_verified(diff, last.sim, True, o.verify_tolerance)
                and not _broken_limits(last)):
            break
        if (len(history) >= 2 and diff <= o.verify_tolerance
                and history[-2]["difference_m"] <= o.verify_tolerance
                and last.sim.outcome != "valid"):
            # (a valid vault whose re-simulation only breaks limits between the collocation
            # points is refined on: the finer mesh is what removes those excursions, measured
            # on four segments, where the legs move fast at release)
            # heights agree but the re-simulated vault is still not valid on a second mesh:
            # stop rather than refine on (a safety stop: with the refinement by accumulated
            # drift used before, heavy_fast_stiff went 12 -> 41 intervals without verifying;
            # by local error it verifies on the first refined mesh)
            stalled = True
            break
        if attempt < o.max_refinements:
            if run.expired():
                notes.append("not refined further: time limit reached")
                break
            # split the worst half of the intervals (splitting only a few was measured not
            # to converge: the optimum moves with the mesh and the error with it)
            mesh = _refine_mesh(run, tr, last.sol, last.pole, last.prof,
                                max(2, (tr.N + 1) // 2))
            # warm start on the refined mesh from the current solution (as a trajectory)
            guess = (_solution_columns(tr, last.sol), last.prof, last.T)
    tr, out, T, prof, pole, x0, sim = last.tr, last.out, last.T, last.prof, last.pole, last.x0, last.sim
    ph, px, how = last.peak_height, last.peak_x, last.how
    rh = sim.summary["peak_height_m"]
    verified = _verified(abs(ph - rh), sim, out["success"], o.verify_tolerance)
    converged = bool(out["success"])
    # every limit at every instant of the re-simulated vault (limits_check.py): a converged
    # solution that breaks one between its collocation points is not verified
    broken = _broken_limits(last) if converged else []
    if broken:
        verified = False
    viol = [] if converged else _call(tr.violations, out["w"])
    cap_words = {"time": f"the time limit of {run.time_limit:g} s",
                 "iterations": f"the iteration limit of {run.max_iter} per solve"}
    msg = []
    if how == "infeasible":
        if conclusive(verdict):
            msg.append(f"{PROVEN_WORDS} ({_mesh_words(verdict)}: "
                       "no longer shrinking with a finer mesh)")
        elif verdict["stopped"] == NOT_CLOSER:
            msg.append(f"no valid vault found from this start: {_mesh_words(verdict)}, no "
                       "smaller than from an earlier start, whose search went on to finer "
                       "meshes")
        else:
            why = stop_words(verdict["stopped"], run.time_limit, o.verdict_max_mesh)
            msg.append(f"no valid vault found, not proven infeasible: {_mesh_words(verdict)}, "
                       f"still shrinking when the search was stopped by {why}; a finer mesh "
                       "may find a valid vault")
        msg.append(f"the closest vault found on {tr.N} intervals (least weighted violation of "
                   "the limits, the model's equations exact) misses")
        msg += viol
    elif not converged:
        if run.cap:
            msg.append(f"no valid vault: stopped by {cap_words[run.cap]} before a verdict "
                       f"({out['status']})")
        else:
            msg.append(f"no valid vault: Ipopt did not converge ({out['status']}) and the "
                       "feasibility phase found no vault either")
        msg.append("the solver's last iterate (not a solution of the model's equations "
                   "either) misses")
        msg += viol
        if verdict and verdict["meshes"]:
            msg.append(_mesh_words(verdict))
    if broken:
        msg.append(f"the re-simulated vault breaks limits between the collocation points, after "
                   f"{len(history) - 1} refinements: " + "; ".join(broken))
    elif converged and not verified:
        why = (f"its height differs from the collocation solution's by {abs(ph - rh) * 100:.1f} cm"
               f" (> {o.verify_tolerance * 100:.1f} cm)" if not abs(ph - rh) <= o.verify_tolerance
               else f"the re-simulated vault is {sim.outcome}, the collocation's valid")
        msg.append(f"the re-simulation does not verify the solution: {why}, after "
                   f"{len(history) - 1} refinements"
                   + ("; refining stopped, as the heights agree and a finer mesh did not "
                      "change the re-simulated outcome: the motion is very sensitive to small "
                      "differences" if stalled else ""))
    msg += notes
    if sim.outcome != "valid":
        msg.append(f"re-simulated vault: {sim.outcome}, {OUTCOMES.get(sim.outcome, '')} "
                   f"({sim.reason})")
    if verdict and verdict.get("least_work") and how == "infeasible":
        msg.append(verdict["least_work"]["text"])
    history_iters = sum(s["iterations"] for s in run.solves)
    stats = dict(iterations=history_iters, status=out["status"],
                 wall_time_s=time.perf_counter() - run.t0,
                 constraint_violation=out["constraint_violation"], mesh_intervals=tr.N,
                 degree=tr.d, scheme=o.scheme,
                 n_variables=out["n_variables"], n_constraints=out["n_constraints"],
                 verified=bool(verified), solved=how, history=history,
                 limits_broken=broken,
                 limit_violations=(list(last.sim.summary.get("limit_violations") or [])
                                   if broken else []),
                 time_limit_s=run.time_limit, max_iter=run.max_iter, cap=run.cap,
                 solves=run.solves)
    if verdict is not None:
        stats["verdict"] = {k: v for k, v in verdict.items()}
    return OptimiseResult(converged=converged, status=out["status"], message="; ".join(msg),
                          profile=prof, pole=pole, x0=x0, T=T, peak_height_m=ph, peak_x_m=px,
                          sim=sim, stats=stats, violations=viol,
                          nlp=dict(Wpos=np.asarray(_call(tr.report_f, out["w"])[2])
                                   .ravel().tolist()),
                          solver_log="".join(run.stderr))


def _solution_columns(tr: Transcription, sol: dict) -> dict:
    """The collocation solution as trajectory columns (mesh + collocation points, sorted)."""
    m = tr.m
    T = float(sol["T"][0])
    t = np.concatenate([tr.mesh_t, tr.t_col]) * T
    X = np.vstack([sol["X_mesh"], sol["X_col"]])
    Z = np.vstack([sol["Z_mesh"], sol["Z_col"]])
    # every joint's power at the mesh points is read off the collocation points' linear
    # interpolation (was 0: a warm start from these columns started the power split of a finer
    # mesh far from its solution; guess_from_trajectory then sets the mesh and between points'
    # split from the torques and speeds)
    Pc = sol["P_pos"] - sol["P_neg"]
    Pm = np.column_stack([np.interp(tr.mesh_t, tr.t_col, Pc[:, j]) for j in range(m.nu)])
    P = np.vstack([Pm.reshape(tr.N + 1, m.nu), Pc])
    order = np.argsort(t, kind="stable")
    cols = {"time_s": t[order]}
    for i, n in enumerate(m.state_names):
        cols[n] = X[order, i]
    for i, n in enumerate(POLE_NAMES):
        cols[n] = Z[order, i]
    for j in range(m.nu):
        cols[f"P{j + 1}_W"] = P[order, j]
    return cols


# public names for solve/robust.py: the robust optimum reuses this module's run (caps, the
# captured stderr), its interrupt-checked calls and its re-simulation checks
Run = _Run
call = _call
solution_columns = _solution_columns
check_release_chord = _check_release_chord
