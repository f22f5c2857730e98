"""Parameter sweeps: what one problem parameter is worth, with the technique re-optimised or kept.

Thesis 6.4 and 9: with the technique fixed, a stiffer pole or a slower run-up throws the
athlete back, so the model alone cannot say what a parameter is worth; with the torques
optimised again for every value it can. A sweep varies numeric keys of the problem file
(dotted form, ``vaultopt.problem.keys``) over a grid and, at every point,

* ``reoptimised``: :func:`vaultopt.solve.optimise.optimise` of the point's problem, warm
  started from a solved neighbour's optimum;
* ``kept``: the problem's own torques re-simulated (:func:`vaultopt.solve.workflows.
  simulate_problem`), as in thesis figs 6.8/6.9.

The walk. The seed is the grid point nearest to the problem's own values; it starts from the
problem's own guess (the hand-tuned profile simulated). Every other point is at index (Manhattan)
distance k >= 1 from the seed and has one or more *parents*, its grid neighbours at distance
k - 1; it is submitted once its parents are finished, with their optima as starts (converged
parents first, in axis order), then the problem's own guess, which away from the seed goes
straight to the verdict's feasibility phase (``optimise``'s ``feasibility_first``: the walk
reaches it only when no parent's optimum was there or those starts failed). A point that fails
from one start is tried from the next before it is reported as infeasible; a later start whose
verdict comes no closer on the first mesh than an earlier one's (its least violation no
smaller) is not refined further (``optimise``'s ``refine_below``: its finer meshes would repeat
the earlier search), and the most telling attempt is reported. The starts of a
point depend only on the grid, never on which worker finished first, so a sweep gives the same
table on one worker or many, and when resumed.

The second pass. A walk from one neighbour can end in a poorer local optimum than the
neighbours' (measured on the 11 x 8 pole map: B 2700 N m^2, L 4.8 m at 6.462 m between 6.536
and 6.597 m). After the walk, a valid point more than ``DIP_M`` below the mean of its two
neighbours along an axis (both valid) is solved again from the higher of them that is not its
own start (the same start gives the same optimum) and not yet tried (``dips``); a valid,
verified vault higher than the point's is kept (its row's ``start`` says "second
pass"), else the point keeps its optimum; the time of either is added to the row. Up to
``DIP_ROUNDS`` rounds, each from the heights the round before left (``second_pass=False``
skips it).

The engines (no scheduler of our own): ``workers`` local processes through
:class:`concurrent.futures.ProcessPoolExecutor` (forkserver, else spawn; one BLAS/OpenMP thread
each), ``scheduler=ADDRESS`` a Dask distributed cluster (``dask.distributed.Client``), or
``workers=0`` in this process (for debugging). CasADi objects are not picklable: a task carries
the point's problem as a dict and its starts as arrays; the worker builds everything.

:func:`solve_point` solves one point. A worker process keeps the NLPs it built
(``collocation.STRUCTURES``): the points' numbers (pole, take-off, limits) are NLP parameters, so
every point of the same structure reuses the NLP and the Ipopt solver built by the worker's first
point (``docs/optimisation.md``); only a point that changes the structure (the athlete, the mesh
...) builds another.
"""
from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import contextlib
import logging
import math
import multiprocessing
import os
import signal
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from vaultopt.problem.keys import get_key, set_keys
from vaultopt.problem.parse import problem_from_dict
from vaultopt.problem.types import Problem
from vaultopt.problem.validate import ProblemError
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import NOT_CLOSER, OptimiseResult, optimise
from vaultopt.solve.simulate import SimResult

log = logging.getLogger(__name__)

#: --technique choices and the techniques (row values) they run
TECHNIQUE_CHOICES = {"reoptimise": ("reoptimised",), "kept": ("kept",),
                     "both": ("reoptimised", "kept")}
TECHNIQUES = ("reoptimised", "kept")
#: the row value "reoptimised" also names the choice (the CLI's --technique and the API)
TECHNIQUE_ALIASES = {"reoptimised": "reoptimise"}


def techniques_of(technique: str) -> tuple:
    """The techniques (row values) a ``technique`` choice runs ("reoptimise", or its row value
    "reoptimised"; "kept"; "both"); a SweepError naming the choices for anything else."""
    choice = TECHNIQUE_ALIASES.get(technique, technique)
    if choice not in TECHNIQUE_CHOICES:
        raise SweepError(f"technique: must be one of {', '.join(TECHNIQUE_CHOICES)} "
                         f"(got {technique!r})")
    return TECHNIQUE_CHOICES[choice]

#: the columns of a row after the varied keys (sweep.csv)
COLUMNS = ("technique", "converged", "verified", "outcome", "peak_height_m", "peak_x_m",
           "release_time_s", "work_fraction", "min_chord_ratio", "max_bending_moment_Nm",
           "status", "missed", "wall_s", "result_dir", "start", "attempts", "iterations")
#: the start label of the problem's own initial guess
OWN_GUESS = "problem's guess"
#: the least-work diagnosis (optimise's ``diagnose``) for sweep points without a valid vault:
#: off (``vaultopt sweep --diagnose`` turns it on). Measured on the 11 x 8 pole grid (main
#: d770f5c): 346 s of the 640 s its 40 such points spent in their last start, and it found a
#: valid vault for none of them (nor for any of the 32 of the earlier grid, docs/benchmarks.md)
SWEEP_DIAGNOSE = False
#: m: a valid re-optimised point this far below the mean of its two valid neighbours along an
#: axis is solved again from them (the second pass, module docstring)
DIP_M = 0.01
#: rounds of the second pass at most
DIP_ROUNDS = 3
#: how the start label of a point solved again in the second pass ends
SECOND_PASS = " (second pass)"
#: environment of local worker processes: one thread each (the cores are the workers), and the
#: compiled-NLP disk cache (solve/nlp_cache.py) off: a worker builds each NLP structure once
#: and reuses it for all its points, and the compiled libraries made a sweep slower, not
#: faster. Measured on the 11 x 8 pole grid (docs/benchmarks.md, "The grid, eleventh round"):
#: with the cache's libraries (the 12-interval NLPs at -O1, the 24-interval feasibility NLP at
#: -O0, too large for -O1) 114.7 and 123.3 s, with the 12-interval ones only 103.5 s, with none
#: 97.2-121.6 s; the -O0 library took 43 ms per Ipopt iteration on 24 intervals against 25 ms
#: interpreted, and the -O1 ones about the same as interpreted (12.0 against 10.5 ms, the
#: machine 12 % slower in that run). Nor does a worker start a compiler beside the sweep
WORKER_ENV = {**{v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                  "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")},
              "VAULTOPT_NLP_CACHE": "0"}

#: an outcome of a vault in the words of a sweep row
OUTCOME_WORDS = {
    "thrown_back": "throws the athlete back",
    "pole_past_vertical": "the pole passes vertical before it straightens",
    "below_ground": "the athlete goes below ground",
    "no_pole_solution": "the pole would pull on the box",
    "no_release": "the pole does not straighten",
    "integration_failure": "the integrator fails",
    "error": "the computation failed",
}


#: why a point's computation failed when its worker process ended under it (a signal, the
#: out-of-memory killer): what happened, and that a rerun computes it
WORKER_DIED = ("its worker process ended abruptly (killed, or out of memory); rerun into the "
               "same directory to compute the point")


#: why a sweep stops when its worker processes die before any point finished: most often a
#: script whose call of vaultopt.sweep is not guarded (each worker process imports the script
#: again: multiprocessing, "Safe importing of main module"), else the processes were killed
NO_POINT_FINISHED = (
    "the worker processes ended before any point finished: a script that calls vaultopt.sweep "
    "with worker processes must guard the call with `if __name__ == \"__main__\":` (each "
    "worker imports the script again), or else they were killed (out of memory?); no point was "
    "computed")
#: what a worker process importing an unguarded script says instead of sweeping again
UNGUARDED = (
    "vaultopt.sweep was called while a worker process was importing the script: guard the "
    "script's call with `if __name__ == \"__main__\":` (docs/sweeps.md)")


def _check_not_in_a_worker_import():
    """Raise ``SweepError(UNGUARDED)`` in a worker process that is still starting, importing
    the user's script (multiprocessing's own test, ``current_process()._inheriting``, as in
    ``multiprocessing.spawn``): an unguarded call would start a sweep of its own there."""
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise SweepError(UNGUARDED)


def failure_words(exc: BaseException) -> str:
    """Why a point's computation failed, for its row's ``missed`` (after "the computation
    failed: "): a worker that died in words, any other exception as ``Type: message``."""
    if isinstance(exc, BrokenProcessPool):
        return WORKER_DIED
    return f"{type(exc).__name__}: {exc}"


class SweepError(ValueError):
    """A sweep that cannot be set up (a bad --vary, an unknown technique); one line."""


# ============================================================================ the grid
@dataclass(frozen=True)
class Axis:
    """One varied key and its values (SI units, radians), in increasing order (``2800:2400:3``
    is the grid of ``2400:2800:3``: the same table, the same sweep directory)."""

    key: str
    values: tuple

    def __post_init__(self):
        object.__setattr__(self, "values", tuple(sorted(float(v) for v in self.values)))


def parse_range(text: str, key: str = "") -> tuple:
    """The values of ``START:STOP:N`` (N equally spaced values, ends included) or of a
    comma-separated list ``v1,v2,...``."""
    where = f"{key}=" if key else ""
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), parts[2].strip()
            if not (math.isfinite(a) and math.isfinite(b)):
                raise SweepError(f"{where}{text}: the values must be finite numbers")
            if not n.isdigit():
                raise SweepError(f"{where}{text}: N must be a whole number >= 1 (got {n!r})")
            n = int(n)
            if n < 1:
                raise SweepError(f"{where}{text}: N must be >= 1 (got {n})")
            if n == 1 and a != b:
                raise SweepError(f"{where}{text}: one value (N = 1) needs START = STOP")
            # rounded to 12 digits: 4.55, not linspace's 4.550000000000001
            vals = tuple(float(f"{v:.12g}") for v in np.linspace(a, b, n))
        else:
            vals = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        if isinstance(exc, SweepError):
            raise
        raise SweepError(f"{where}{text}: expected START:STOP:N (e.g. 2400:2650:3) or a list "
                         "v1,v2,... of numbers") from None
    if not all(math.isfinite(v) for v in vals):
        raise SweepError(f"{where}{text}: the values must be finite numbers")
    if len(set(vals)) != len(vals):
        raise SweepError(f"{where}{text}: the values must be distinct")
    return vals


def parse_vary(spec: str) -> Axis:
    """``KEY=START:STOP:N`` (or ``KEY=v1,v2,...``) as an :class:`Axis`."""
    key, sep, rng = spec.partition("=")
    key = key.strip()
    if not sep or not key or not rng.strip():
        raise SweepError(f"{spec!r}: expected KEY=START:STOP:N (e.g. pole.stiffness=2400:2650:3)")
    return Axis(key, parse_range(rng.strip(), key))


def as_axes(vary) -> tuple:
    """Axes from ``{key: values}``: a sequence of numbers or a ``"START:STOP:N"`` string;
    or a sequence of ``"KEY=START:STOP:N"`` strings / :class:`Axis`."""
    if isinstance(vary, Mapping):
        out = [Axis(k, parse_range(v, k) if isinstance(v, str) else v)
               for k, v in vary.items()]
    else:
        out = [a if isinstance(a, Axis) else parse_vary(a) for a in vary]
    if not out:
        raise SweepError("nothing to vary: give at least one KEY=START:STOP:N")
    keys = [a.key for a in out]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise SweepError(f"{', '.join(dup)}: varied more than once")
    for a in out:
        if not a.values:
            raise SweepError(f"{a.key}: no values")
    return tuple(out)


@dataclass(frozen=True)
class Grid:
    """The points of a sweep: index tuples over the axes, in C order."""

    axes: tuple

    @property
    def keys(self) -> tuple:
        return tuple(a.key for a in self.axes)

    @property
    def shape(self) -> tuple:
        return tuple(len(a.values) for a in self.axes)

    @property
    def points(self) -> list:
        return [tuple(int(i) for i in ix) for ix in np.ndindex(*self.shape)]

    def values(self, idx) -> dict:
        return {a.key: a.values[i] for a, i in zip(self.axes, idx)}

    def label(self, idx) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.values(idx).items())

    def dirname(self, idx) -> str:
        """The name of a point's result directory: its indices, e.g. ``03_05``."""
        return "_".join(f"{i:0{len(str(n - 1))}d}" for i, n in zip(idx, self.shape))

    def neighbours(self, idx) -> list:
        out = []
        for ax, n in enumerate(self.shape):
            for step in (-1, 1):
                j = idx[ax] + step
                if 0 <= j < n:
                    out.append(idx[:ax] + (j,) + idx[ax + 1:])
        return out

    def seed(self, base: Problem) -> tuple:
        """The point nearest to the problem's own values (each axis scaled by its span; the
        middle of an axis whose key the problem does not set)."""
        idx = []
        for a in self.axes:
            v0 = get_key(base, a.key)
            vals = np.asarray(a.values)
            if v0 is None:
                idx.append((len(vals) - 1) // 2)
            else:
                idx.append(int(np.argmin(np.abs(vals - float(v0)))))
        return tuple(idx)

    def parents(self, idx, seed) -> list:
        """The neighbours one step nearer to the seed (empty for the seed)."""
        d = _dist(idx, seed)
        return [n for n in self.neighbours(idx) if _dist(n, seed) == d - 1]


def _dist(a, b) -> int:
    return sum(abs(i - j) for i, j in zip(a, b))


def point_problems(base: Problem, grid: Grid) -> dict:
    """The problem of every point (validated up front: a value the problem format rejects is a
    ProblemError naming the point and the key before anything runs: the bad value came from
    ``vary``, not from the file)."""
    out = {}
    for idx in grid.points:
        vals = grid.values(idx)
        try:
            out[idx] = set_keys(base, vals)
        except ProblemError as exc:
            at = ", ".join(f"{k} = {v:g}" for k, v in vals.items())
            raise ProblemError(f"{exc.file} at the sweep point {at}", exc.key,
                               exc.reason) from None
    return out


# ============================================================================ one point
@dataclass
class PointResult:
    """What one point gave: the optimisation or simulation, how it was started, its time."""

    technique: str
    idx: tuple
    result: OptimiseResult | SimResult | None
    wall_s: float
    start: str = ""
    attempts: list = field(default_factory=list)
    error: str | None = None


def solve_point(problem: Problem, technique: str, starts: Sequence = ((OWN_GUESS, None),),
                idx: tuple = (), diagnose: bool = False,
                own_guess_verdict: bool = False) -> PointResult:
    """Solve one point of a sweep.

    Parameters
    ----------
    problem : Problem
        The point's problem.
    technique : {"reoptimised", "kept"}
        Optimise the torques again, or simulate the problem's own torques.
    starts : sequence of (label, init)
        For "reoptimised": the starts to try in turn until one converges; ``init`` is None (the
        problem's own guess) or (trajectory columns, TorqueProfile, release time s) of a
        neighbour's optimum, as :func:`vaultopt.results.writing.init_from_result` gives.
    idx : tuple
        The point's grid indices (carried into the result).
    diagnose : bool
        Run the least-work diagnosis of :func:`~vaultopt.solve.optimise.optimise` (on the last
        start only) for a point without a valid vault. Off by default (``SWEEP_DIAGNOSE``): it
        explains a verdict, the feasibility phases on the refined meshes make it, and it took
        54 % of the time of the points without a valid vault of the 11 x 8 pole grid.
    own_guess_verdict : bool
        Start the problem's own guess with the verdict's feasibility phase instead of the first
        solve (``optimise``'s ``feasibility_first``). The walk sets it for every point but the
        seed: it reaches that start only when no neighbour's optimum was there to start from
        (no neighbour has a valid vault) or when those starts failed, and for such a point the
        first solve only takes Ipopt to where it gives up (30-200 iterations) before the
        feasibility phases that make the verdict.

    Returns
    -------
    PointResult
        The converged attempt, or if none converged the most telling failure (a
        least-violation vault before a failed solve, a refined verdict before one stopped as
        no closer than an earlier start, then the smallest constraint violation). A start
        after the first gets ``refine_below`` = the least violation on the first mesh of the
        starts before it (``optimise``).

    Notes
    -----
    The collocation NLP of the point's structure is reused when this process built it before
    (``collocation.STRUCTURES``), with the point's numbers as parameters; each solve's record
    (``result.stats["solves"][i]["nlp"]``) says "built" or "memory".
    """
    t0 = time.perf_counter()
    if technique == "kept":
        sim = wf.simulate_problem(problem)
        return PointResult(technique, tuple(idx), sim, time.perf_counter() - t0,
                           start="problem's torques", attempts=[])
    if technique != "reoptimised":
        raise SweepError(f"unknown technique {technique!r}")
    starts = list(starts) or [(OWN_GUESS, None)]
    tried = []
    best = None
    closest = None       # the least violation on the first mesh of the starts so far
    for k, (label, init) in enumerate(starts):
        ta = time.perf_counter()
        res = optimise(problem, init=init, diagnose=diagnose and k == len(starts) - 1,
                       feasibility_first=own_guess_verdict and label == OWN_GUESS,
                       refine_below=closest)
        tried.append(dict(start=label, converged=bool(res.converged), status=res.status,
                          iterations=int(res.stats.get("iterations", 0)),
                          wall_s=time.perf_counter() - ta))
        if res.converged:
            best = (label, res)
            break
        lv = first_mesh_violation(res)
        if lv is not None and (closest is None or lv < closest):
            closest = lv
        log.info(f"{problem.name}: not converged from {label} ({res.status}); "
                 + ("trying the next start" if k < len(starts) - 1 else "no start left"))
        if best is None or _better_failure(res, best[1]):
            best = (label, res)
    return PointResult(technique, tuple(idx), best[1], time.perf_counter() - t0,
                       start=best[0], attempts=tried)


def first_mesh_violation(res: OptimiseResult) -> float | None:
    """The least violation of a failed optimisation's verdict on its first mesh (None: no
    feasibility phase converged there)."""
    v = res.stats.get("verdict") or {}
    lv = v.get("least_violation") or []
    return float(lv[0]) if lv else None


def _better_failure(a: OptimiseResult, b: OptimiseResult) -> bool:
    """A least-violation vault says more than a failed solve, one whose search was refined more
    than one stopped as no closer than an earlier start; then the smaller violation."""
    def key(r):
        stopped = (r.stats.get("verdict") or {}).get("stopped")
        return (r.stats.get("solved") != "infeasible", stopped == NOT_CLOSER,
                r.stats.get("constraint_violation", math.inf))
    return key(a) < key(b)


@dataclass
class Task:
    """One point to solve in a worker (picklable: no CasADi object)."""

    technique: str
    idx: tuple
    problem: dict            # the point's problem as a TOML-shaped dict (picklable)
    path: str
    starts: list             # [(label, init or None)]
    diagnose: bool = False   # the least-work diagnosis of a point without a valid vault
    own_guess_verdict: bool = False   # the own guess straight to the feasibility phase


def _work(task: Task) -> PointResult:
    """Run one task in a worker: build the problem, solve, never raise."""
    t0 = time.perf_counter()
    try:
        problem = problem_from_dict(task.problem, path=task.path)
        return solve_point(problem, task.technique, task.starts, task.idx, task.diagnose,
                           task.own_guess_verdict)
    except Exception as exc:  # a failed point is a row, not a crash of the sweep
        log.exception("sweep point failed")
        return PointResult(task.technique, task.idx, None, time.perf_counter() - t0,
                           error=failure_words(exc))


def _init_worker():
    # Ctrl-C in a terminal reaches the whole process group: the main process decides
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.update(WORKER_ENV)


# ============================================================================ rows
def _outcome_words(outcome: str, peak_x: float, problem: Problem) -> str:
    if outcome == "peak_outside_bar_zone":
        lim = problem.limits
        return ("peak beyond the bar zone" if peak_x < lim.bar_x_min
                else "peak short of the bar zone" if peak_x > lim.bar_x_max
                else "peak outside the bar zone")
    return OUTCOME_WORDS.get(outcome, outcome)


def _f(v) -> float:
    return float("nan") if v is None else float(v)


def work_fraction(problem: Problem, summary: dict) -> float:
    """Total positive joint work as a fraction of the take-off energy above ground (the
    quantity of ``limits.work_fraction_max``)."""
    W = sum(_f(summary.get(f"W{k}_pos_J")) for k in range(1, problem.n_joints + 1))
    E0 = _f(summary.get("energy_takeoff_J"))   # above ground (simulate.summarise)
    return W / E0 if E0 > 0 else float("nan")


#: the opening of a valid kept vault's ``missed`` when its torques break limits of the problem
BREAKS_LIMITS = "valid vault, breaks limits of the problem: "


def make_row(grid: Grid, pr: PointResult, problem: Problem) -> dict:
    """The sweep.csv row of a point (``result_dir`` empty: the writer fills it)."""
    row = dict(grid.values(pr.idx))
    row.update(technique=pr.technique, result_dir="", start=pr.start,
               attempts=len(pr.attempts), wall_s=float(pr.wall_s))
    if pr.result is None:
        row.update(converged=False, verified=False, outcome="error", peak_height_m=math.nan,
                   peak_x_m=math.nan, release_time_s=math.nan, work_fraction=math.nan,
                   min_chord_ratio=math.nan, max_bending_moment_Nm=math.nan, status="error",
                   missed=f"{OUTCOME_WORDS['error']}: {pr.error}", iterations=0)
        return {c: row[c] for c in grid.keys + COLUMNS}
    if isinstance(pr.result, SimResult):
        sim = pr.result
        ok = sim.outcome == "valid"
        what = _outcome_words(sim.outcome, _f(sim.summary.get("peak_x_m")), problem)
        missed = "" if ok else f"{what}: {sim.reason}"
        broken = sim.summary.get("limits_broken") or []
        if ok and broken:             # valid, but beyond the athlete's limits: said in words
            missed = BREAKS_LIMITS + "; ".join(broken)
        elif broken:
            missed += "; it also breaks limits of the problem: " + "; ".join(broken)
        row.update(converged=ok, verified=None, status="simulated", missed=missed,
                   release_time_s=float(sim.release_time) if sim.released else math.nan,
                   iterations=0)
    else:
        res = pr.result
        sim = res.sim
        words = []
        if sim.outcome != "valid":
            words.append(_outcome_words(sim.outcome, _f(sim.summary.get("peak_x_m")), problem))
        if not res.converged or not res.stats.get("verified") or sim.outcome != "valid":
            words.append(res.message or res.status)
        row.update(converged=bool(res.converged), verified=bool(res.stats.get("verified")),
                   status=res.status, missed="; ".join(w for w in words if w),
                   release_time_s=float(res.T), iterations=int(res.stats.get("iterations", 0)))
    s = sim.summary
    row.update(outcome=sim.outcome, peak_height_m=_f(s.get("peak_height_m")),
               peak_x_m=_f(s.get("peak_x_m")), work_fraction=work_fraction(problem, s),
               min_chord_ratio=_f(s.get("min_chord_ratio")),
               max_bending_moment_Nm=_f(s.get("max_bending_moment_Nm")))
    return {c: row[c] for c in grid.keys + COLUMNS}


def feasible(row: Mapping) -> bool:
    """A point that gives a valid vault: converged (kept: a valid simulated vault) and, when
    re-optimised, verified by the re-simulation."""
    return (bool(row.get("converged")) and row.get("outcome") == "valid"
            and row.get("verified") is not False)


@dataclass
class SweepTable:
    """The result of a sweep: one row per point and technique (``rows``, as in sweep.csv).

    ``complete`` is false when the sweep was stopped before every point was done.
    """

    axes: tuple
    rows: list
    techniques: tuple = TECHNIQUES
    complete: bool = True

    @property
    def keys(self) -> tuple:
        return tuple(a.key for a in self.axes)

    @property
    def columns(self) -> tuple:
        return self.keys + COLUMNS

    def of(self, technique: str) -> list:
        """The rows of one technique ("reoptimised" or "kept"; "reoptimise" too), in grid
        order; a SweepError for another name."""
        technique = {v: k for k, v in TECHNIQUE_ALIASES.items()}.get(technique, technique)
        if technique not in TECHNIQUES:
            raise SweepError(f"technique: must be one of {', '.join(TECHNIQUES)} "
                             f"(got {technique!r})")
        return [r for r in self.rows if r["technique"] == technique]

    def best(self, technique: str | None = None) -> dict | None:
        """The feasible row with the highest peak (re-optimised rows if there are any)."""
        if technique is None:
            technique = "reoptimised" if self.of("reoptimised") else "kept"
        ok = [r for r in self.of(technique) if feasible(r)]
        return max(ok, key=lambda r: r["peak_height_m"]) if ok else None

    def counts(self) -> dict:
        out = {}
        for t in TECHNIQUES:
            rows = self.of(t)
            if rows:
                out[t] = dict(points=len(rows), feasible=sum(feasible(r) for r in rows),
                              converged=sum(bool(r["converged"]) for r in rows),
                              infeasible=sum(not feasible(r) for r in rows),
                              errors=sum(r["outcome"] == "error" for r in rows))
        return out


def sort_rows(grid: Grid, rows) -> list:
    order = {idx: i for i, idx in enumerate(grid.points)}

    def key(r):
        idx = point_index(grid, r)
        return (order.get(idx, len(order)), TECHNIQUES.index(r["technique"]))
    return sorted(rows, key=key)


def point_index(grid: Grid, row: Mapping) -> tuple | None:
    """The grid indices of a row (by its values of the varied keys), or None."""
    idx = []
    for a in grid.axes:
        try:
            idx.append(a.values.index(float(row[a.key])))
        except (KeyError, ValueError, TypeError):
            return None
    return tuple(idx)


# ============================================================================ engines
class _Inline:
    """In this process, one point after the other (workers = 0)."""

    name = "in this process"

    def submit(self, task):
        f = cf.Future()
        f.set_result(_work(task))
        return f

    def wait(self, pending):
        return set(pending), set()

    def close(self, cancel=False):
        pass


@contextlib.contextmanager
def _environment(env: dict):
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Local:
    """Local processes: concurrent.futures.ProcessPoolExecutor (forkserver, else spawn)."""

    #: new pools after worker processes died, before the sweep gives up
    MAX_RESTARTS = 3

    def __init__(self, workers: int):
        methods = multiprocessing.get_all_start_methods()
        self.ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods
                                               else "spawn")
        if self.ctx.get_start_method() == "forkserver":
            self.ctx.set_forkserver_preload(["vaultopt.solve.sweep"])
        self.workers = workers
        self.restarts = 0
        self._env = _environment(WORKER_ENV)
        self._env.__enter__()     # the workers (started on demand) inherit it
        self.ex = self._pool()
        self.name = f"{workers} local process{'es' if workers > 1 else ''}"

    def _pool(self):
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self.ctx,
                                      initializer=_init_worker)

    def submit(self, task):
        try:
            return self.ex.submit(_work, task)
        except BrokenProcessPool:
            # a worker died (its points are error rows); go on with a new pool
            self.restarts += 1
            if self.restarts > self.MAX_RESTARTS:
                raise SweepError(
                    "the worker processes keep dying (a script that calls vaultopt.sweep with "
                    "workers must guard it with `if __name__ == '__main__':`)") from None
            log.warning("a worker process died; starting new ones")
            self.ex.shutdown(wait=False, cancel_futures=True)
            self.ex = self._pool()
            return self.ex.submit(_work, task)

    def wait(self, pending):
        done, rest = cf.wait(pending, timeout=1.0, return_when=cf.FIRST_COMPLETED)
        return done, rest

    def close(self, cancel=False):
        try:
            if cancel:
                # a running point cannot be cancelled: stop its process. Python >= 3.14 has
                # ProcessPoolExecutor.terminate_workers; before, the processes are taken
                # before shutdown (which forgets them) and terminated
                stop = getattr(self.ex, "terminate_workers", None)
                if stop is not None:
                    stop()
                else:
                    procs = list((getattr(self.ex, "_processes", None) or {}).values())
                    self.ex.shutdown(wait=False, cancel_futures=True)
                    for p in procs:
                        p.terminate()
                    for p in procs:
                        p.join(5.0)
            self.ex.shutdown(wait=True, cancel_futures=cancel)
        finally:
            self._env.__exit__(None, None, None)


class _Dask:
    """A Dask distributed cluster: ``dask.distributed.Client(address)``."""

    def __init__(self, scheduler):
        try:
            import distributed
        except ImportError:  # pragma: no cover - depends on the installation
            raise SweepError("--scheduler needs Dask: pip install 'vaultopt[dask]'") from None
        self.dist = distributed
        self.own = not isinstance(scheduler, distributed.Client)
        try:
            self.client = distributed.Client(scheduler) if self.own else scheduler
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        self.name = f"Dask cluster at {self.client.scheduler.address}"
        self.live = set()

    def submit(self, task):
        fut = self.client.submit(_work, task, pure=False,
                                 key=f"vaultopt-sweep-{os.getpid()}-{time.time_ns()}")
        self.live.add(fut)
        return fut

    def wait(self, pending):
        try:
            r = self.dist.wait(list(pending), timeout=1.0, return_when="FIRST_COMPLETED")
        except self.dist.TimeoutError:
            return set(), set(pending)
        self.live -= set(r.done)
        return set(r.done), set(r.not_done)

    def close(self, cancel=False):
        # a point already running on a worker runs to its end there; the queued ones go
        if cancel and self.live:
            with contextlib.suppress(Exception):
                self.client.cancel(list(self.live))
        if self.own:
            self.client.close()


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def open_engine(workers: int | None = None, scheduler=None):
    """The engine that runs the points: a Dask client (``scheduler``), local processes
    (``workers``, default the cores) or this process (``workers=0``). Connecting to a
    scheduler happens here, so a wrong address fails before anything is written."""
    _check_not_in_a_worker_import()
    if scheduler is not None:
        return _Dask(scheduler)
    n = default_workers() if workers is None else int(workers)
    if n < 0:
        raise SweepError(f"--workers: must be >= 0 (got {n})")
    return _Inline() if n == 0 else _Local(n)


# ============================================================================ the walk
@dataclass
class Done:
    """A point finished earlier (a resumed sweep): its row and, for a converged re-optimised
    point, a loader of its optimum as a start."""

    row: dict
    init: Callable | None = None


def run(base: Problem, vary, technique: str = "both", workers: int | None = None,
        scheduler=None, done: Mapping | None = None, on_result: Callable | None = None,
        progress: Callable | None = None, engine=None,
        diagnose: bool = SWEEP_DIAGNOSE, second_pass: bool = True) -> SweepTable:
    """Run a sweep; the rows in memory (``vaultopt.sweep`` and ``vaultopt sweep`` write them).

    Parameters
    ----------
    base : Problem
        The problem; its values of the varied keys pick the seed point.
    vary : mapping or sequence
        ``{key: values or "START:STOP:N"}`` or ``["KEY=START:STOP:N", ...]`` (see
        :func:`as_axes`); several keys make a grid.
    technique : {"both", "reoptimise", "kept"}
    workers : int, optional
        Local worker processes (default: the cores of this machine; 0: in this process).
    scheduler : str or dask.distributed.Client, optional
        The address of a Dask distributed scheduler; the points run on its cluster instead.
    done : mapping, optional
        ``{(technique, idx): Done}`` of points finished earlier: kept, not recomputed.
    on_result : callable, optional
        ``on_result(point_result, problem, row) -> row`` after every point (in the calling
        process, in order of completion): writes it; may return the row with ``result_dir``.
    progress : callable, optional
        ``progress(row, n_done, n_total)`` after every point (also once with ``row=None`` at the
        start, ``n_done`` = the points already done, and with ``row=None`` when the second pass
        adds to ``n_total``); a second-pass row carries ``second_pass``, its outcome in words.
    engine : optional
        An engine of :func:`open_engine` to use instead of ``workers`` / ``scheduler``; ``run``
        closes it.
    diagnose : bool
        The least-work diagnosis for the points without a valid vault (``solve_point``).
    second_pass : bool
        Solve the dips again from their higher neighbours (module docstring).

    Returns
    -------
    SweepTable
    """
    try:
        techs = techniques_of(technique)
        grid = vary if isinstance(vary, Grid) else Grid(as_axes(vary))
        problems = point_problems(base, grid)
    except BaseException:
        if engine is not None:
            engine.close()
        raise
    done = dict(done or {})
    seed = grid.seed(base)
    rows = {k: d.row for k, d in done.items() if k[0] in techs}
    finished = set(rows)
    todo = [(t, idx) for t in techs for idx in grid.points if (t, idx) not in finished]
    total = len(todo) + len(finished)
    inits = {}       # idx -> init tuple of a converged re-optimised point (this run)
    conv = {idx: bool(d.row.get("converged")) for (t, idx), d in done.items()
            if t == "reoptimised"}

    def init_of(idx):
        if idx not in inits:      # a point finished earlier: read its optimum once
            d = done.get(("reoptimised", idx))
            inits[idx] = d.init() if d is not None and d.init is not None else None
        return inits[idx]

    def starts_for(idx):
        out = []
        for p in grid.parents(idx, seed):
            if conv.get(p):
                init = init_of(p)
                if init is not None:
                    out.append((grid.label(p), init))
        return out + [(OWN_GUESS, None)]

    def ready(t, idx):
        return t == "kept" or all(("reoptimised", p) in finished
                                  for p in grid.parents(idx, seed))

    if progress:
        progress(None, len(finished), total)
    log.info(f"sweep of {grid.label(seed)} (seed) over {' x '.join(map(str, grid.shape))} "
             f"points, {', '.join(techs)}: {len(todo)} to do, {len(finished)} done")
    pending = {}
    ok = False
    computed = False     # a point's computation came back from the engine in this run
    eng = engine
    try:
        if eng is None:
            eng = open_engine(workers, scheduler) if todo else _Inline()
        # the re-optimised seed first (the longest chain), then the kept points fill the workers
        todo.sort(key=lambda k: (k[0] != "reoptimised", _dist(k[1], seed)
                                 if k[0] == "reoptimised" else 0))
        while todo or pending:
            for k in [k for k in todo if ready(*k)]:
                todo.remove(k)
                t, idx = k
                task = Task(t, idx, problems[idx].to_dict(), problems[idx].path,
                             starts_for(idx) if t == "reoptimised" else [], diagnose,
                             own_guess_verdict=idx != seed)
                pending[eng.submit(task)] = k
            if not pending:    # nothing ready and nothing running: cannot happen
                raise RuntimeError("sweep walk stalled")  # pragma: no cover
            fin, _ = eng.wait(set(pending))
            for fut in fin:
                t, idx = pending.pop(fut)
                try:
                    pr = fut.result()
                    computed = True
                except Exception as exc:   # a worker died, the cluster went away ...
                    if isinstance(exc, BrokenProcessPool) and not computed:
                        # no worker ever finished a point: say why, stop
                        raise SweepError(NO_POINT_FINISHED) from None
                    pr = PointResult(t, idx, None, math.nan, error=failure_words(exc))
                row = make_row(grid, pr, problems[idx])
                if on_result is not None:
                    row = on_result(pr, problems[idx], row) or row
                rows[(t, idx)] = row
                finished.add((t, idx))
                if t == "reoptimised":
                    conv[idx] = bool(pr.result is not None and row["converged"])
                    if conv[idx]:
                        res = pr.result
                        inits[idx] = (res.sim.columns, res.profile, float(res.T))
                log.info(f"{grid.label(idx)} {t}: {row['outcome']}, "
                         f"{row['peak_height_m']:.3f} m ({row['wall_s']:.1f} s)")
                if progress:
                    progress(row, len(finished), total)
        if second_pass and "reoptimised" in techs:
            _second_pass(grid, rows, problems, eng, init_of, inits, on_result, progress,
                         total)
        ok = True
    finally:
        if eng is not None:
            eng.close(cancel=not ok)
    return SweepTable(axes=grid.axes, rows=sort_rows(grid, rows.values()), techniques=techs,
                      complete=True)


def dips(grid: Grid, rows: Mapping, tried=(), improved=()) -> dict:
    """The second pass's points: ``{idx: neighbour idx}`` for every valid re-optimised point
    more than ``DIP_M`` below the mean of its two neighbours along an axis (both valid), with
    the highest of those neighbours that is higher than the point, not the start the point
    was solved from (the same start gives the same optimum, unless that neighbour is in
    ``improved``) and not in ``tried`` (pairs (idx, neighbour))."""
    h = {idx: r["peak_height_m"] for (t, idx), r in rows.items()
         if t == "reoptimised" and feasible(r)}
    out = {}
    for idx, hp in h.items():
        # (a point the second pass solved again was solved from that neighbour: the same)
        start = str(rows[("reoptimised", idx)].get("start", "")).removesuffix(SECOND_PASS)
        cands = set()
        for ax in range(len(grid.shape)):
            a, b = (idx[:ax] + (idx[ax] + step,) + idx[ax + 1:] for step in (-1, 1))
            if a in h and b in h and hp < 0.5 * (h[a] + h[b]) - DIP_M:
                cands |= {n for n in (a, b) if h[n] > hp and (idx, n) not in tried
                          and (grid.label(n) != start or n in improved)}
        if cands:
            out[idx] = max(sorted(cands), key=lambda n: h[n])
    return out


def _second_pass(grid, rows, problems, eng, init_of, inits, on_result, progress, total):
    """The second pass of ``run`` (module docstring): rows updated in place."""
    tried, improved = set(), set()
    n_done = total
    for _ in range(DIP_ROUNDS):
        todo = {idx: nb for idx, nb in dips(grid, rows, tried, improved).items()
                if init_of(nb) is not None}
        if not todo:
            return
        total += len(todo)
        if progress:
            progress(None, n_done, total)
        log.info(f"second pass: {len(todo)} point(s) more than {DIP_M * 100:g} cm below their "
                 "neighbours, solved again from the higher one")
        pending = {}
        for idx, nb in todo.items():
            tried.add((idx, nb))
            task = Task("reoptimised", idx, problems[idx].to_dict(), problems[idx].path,
                        [(grid.label(nb) + SECOND_PASS, init_of(nb))])
            pending[eng.submit(task)] = (idx, nb)
        while pending:
            fin, _ = eng.wait(set(pending))
            for fut in fin:
                idx, nb = pending.pop(fut)
                try:
                    pr = fut.result()
                except Exception as exc:   # the point keeps its optimum
                    pr = PointResult("reoptimised", idx, None, math.nan,
                                     error=failure_words(exc))
                old = rows[("reoptimised", idx)]
                wall = pr.wall_s if math.isfinite(pr.wall_s) else 0.0
                new = make_row(grid, pr, problems[idx]) if pr.result is not None else None
                better = (new is not None and feasible(new)
                          and new["peak_height_m"] > old["peak_height_m"] + 1e-4)
                if better:
                    new.update(wall_s=old["wall_s"] + wall,
                               attempts=old["attempts"] + len(pr.attempts))
                    words = (f"{old['peak_height_m']:.3f} -> {new['peak_height_m']:.3f} m "
                             f"from {grid.label(nb)}")
                    res = pr.result
                    inits[idx] = (res.sim.columns, res.profile, float(res.T))
                    improved.add(idx)
                else:      # nothing new to write: the row's time and attempts only
                    new = dict(old, wall_s=old["wall_s"] + wall,
                               attempts=old["attempts"] + max(len(pr.attempts), 1))
                    pr = PointResult("reoptimised", idx, None, wall)
                    words = (f"no higher valid vault from {grid.label(nb)} (kept "
                             f"{old['peak_height_m']:.3f} m)")
                if on_result is not None:
                    new = on_result(pr, problems[idx], new) or new
                rows[("reoptimised", idx)] = new
                n_done += 1
                log.info(f"second pass, {grid.label(idx)}: {words}")
                if progress:
                    progress(dict(new, second_pass=words), n_done, total)


def check_vary(base: Problem, vary) -> Grid:
    """The grid of ``vary`` with every point's problem validated (ProblemError / SweepError
    before anything runs)."""
    grid = Grid(as_axes(vary))
    for a in grid.axes:
        try:
            get_key(base, a.key)      # unknown or non-numeric key: named, as a key to vary
        except ProblemError as exc:
            raise ProblemError(f"{exc.file} (a key to vary)", exc.key, exc.reason) from None
    point_problems(base, grid)
    return grid


__all__ = ["Axis", "Grid", "Done", "PointResult", "Task", "SweepTable", "SweepError", "COLUMNS",
           "TECHNIQUES", "TECHNIQUE_CHOICES", "techniques_of", "OWN_GUESS", "parse_vary",
           "parse_range",
           "as_axes", "point_problems", "solve_point", "make_row", "feasible", "run",
           "check_vary", "default_workers", "BREAKS_LIMITS", "open_engine", "work_fraction", "point_index", "sort_rows"]
