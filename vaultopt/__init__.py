"""vaultopt: trajectory optimisation of pole-vault technique.

The model is that of Reijne (2016), TU Delft MSc thesis, with the deviations from the printed
thesis listed in ``docs/model.md``. Layers (``docs/architecture.md``): ``model`` (physics) <
``problem`` (problem files) < ``solve`` (simulation, collocation, optimisation) < ``results``
(result directories) < ``reporting`` (compare, figures, report, export) < ``cli``.

The Python API (``docs/api.md``; ``dir(vaultopt)`` lists it)::

    import vaultopt
    problem = vaultopt.load_problem("problems/reijne2016.toml")
    sim = vaultopt.simulate(problem)             # the problem's own torques
    res = vaultopt.optimise(problem)             # the optimal technique, verified
    vaultopt.write_optimisation(problem, res, "out/reijne2016")
    vaultopt.write_simulation(problem, sim, "out/reijne2016-handtuned")
    result = vaultopt.load_result("out/reijne2016")      # result.problem, .summary, ...
    cmp = vaultopt.compare(["out/reijne2016", "out/reijne2016-handtuned"])
    print(cmp.text)
    vaultopt.export("out/reijne2016", "out/reijne2016-export")   # coach CSV, report, figures
    table = vaultopt.sweep(problem, vary={"pole.stiffness": "2400:2650:3"})   # docs/sweeps.md
"""
from __future__ import annotations

# first the signal handling (standard-library modules only, the light ones), so that a Ctrl-C
# during every later import ends it with one line (measured on a slow day: a SIGINT at start
# landed in dataclasses' import of inspect, before the block, and printed its traceback)
from vaultopt._interrupt import interruptible_imports

# a Ctrl-C during these imports (CasADi functions are built at import) always ends them
with interruptible_imports():
    import vaultopt._runtime  # noqa: F401  (one BLAS/OpenMP thread before numpy, casadi load)

    import importlib
    import os
    from dataclasses import dataclass, field
    from pathlib import Path

    from vaultopt._version import __version__
    from vaultopt.model.pole import PoleProperties, Spring
    from vaultopt.model.torques import TorqueProfile
    from vaultopt.problem import Problem, ProblemError, load_problem, problem_from_dict
    from vaultopt.problem.keys import get_key, set_keys
    from vaultopt.reporting.runs import Run, load_runs
    from vaultopt.results import (Result, ResultError, check_out_dir, init_from_result,
                                  input_files, load_result, replay, write_optimisation,
                                  write_simulation)
    from vaultopt.solve import optimise as solve_optimise
    from vaultopt.solve import robust as solve_robust
    from vaultopt.solve import pole_choice
    from vaultopt.solve.optimise import OptimiseResult
    from vaultopt.solve.simulate import SimResult
    from vaultopt.solve.workflows import simulate_problem


__all__ = ["__version__", "load_problem", "problem_from_dict", "simulate", "optimise", "replay",
           "write_simulation", "write_optimisation", "load_result", "compare", "export",
           "Problem", "TorqueProfile", "PoleProperties", "Spring", "SimResult", "OptimiseResult",
           "Result", "Comparison", "Run", "ProblemError", "ResultError",
           "sweep", "SweepTable", "load_sweep", "get_key", "set_keys"]


#: API names whose modules draw (they import matplotlib, ~0.5 s) or run sweeps (multiprocessing,
#: concurrent.futures: 12 ms): imported on first use (PEP 562 ``__getattr__``), so that
#: ``import vaultopt`` and the commands that draw nothing (``optimise``, ``simulate``) load
#: neither. With ``cli.COMMANDS`` the one exception to "module-level imports only"
#: (docs/architecture.md; tests/test_layers.py checks both).
LAZY = {"sweep": ("vaultopt.reporting.sweep_report", "sweep"),
        "SweepTable": ("vaultopt.solve.sweep", "SweepTable"),
        "load_sweep": ("vaultopt.results.sweep_store", "load_sweep"),
        "reporting_compare": ("vaultopt.reporting.compare", None),
        "reporting_export": ("vaultopt.reporting.export", None)}


def __getattr__(name):
    if name not in LAZY:
        raise AttributeError(f"module 'vaultopt' has no attribute {name!r}")
    module, attr = LAZY[name]
    value = importlib.import_module(module)
    value = getattr(value, attr) if attr else value
    globals()[name] = value
    return value


def _reporting(name):
    """A module of ``LAZY`` (imported on first use)."""
    return __getattr__(name)


def __dir__():
    """The API and the layer packages, for ``dir(vaultopt)``."""
    return sorted(set(__all__) | {"model", "problem", "solve", "results", "reporting"})


def simulate(problem: Problem, torques: TorqueProfile | None = None, **kwargs) -> SimResult:
    """Forward-simulate a problem's vault (pole-support phase and flight).

    Parameters
    ----------
    problem : Problem
        From :func:`load_problem` or :func:`problem_from_dict`.
    torques : TorqueProfile, optional
        Simulate these torques instead of the problem's ``[torques]`` (none: zero torques).
    **kwargs
        ``pole`` (PoleProperties), ``x0`` (take-off state), ``settings`` (Simulation) instead of
        the problem's, and changes of ``[simulation]`` such as ``release_time=0.9`` (s);
        see :func:`vaultopt.solve.workflows.simulate_problem`.

    Returns
    -------
    SimResult
        ``outcome`` ("valid", ...), ``reason``, ``columns`` (the trajectory: column name ->
        array, SI units in every name, as trajectory.csv), ``summary`` (the keys of
        summary.json, docs/results-format.md: ``peak_height_m``, ``release_time_s``, ...).

    Examples
    --------
    >>> sim = vaultopt.simulate(vaultopt.load_problem("problems/reijne2016.toml"))
    >>> sim.outcome, round(sim.summary["peak_height_m"], 3)
    ('valid', 6.472)
    """
    return simulate_problem(problem, torques, **kwargs)


def optimise(problem: Problem, init=None, progress=None, diagnose: bool = True,
             choose_pole: bool = False, robust: bool = False) -> OptimiseResult:
    """The optimal technique: torques (and pole, take-off where ``[optimisation] free``) that
    give the highest vault within the problem's ``[limits]``, by direct collocation (Ipopt),
    verified by a forward re-simulation and refined where they disagree.

    Parameters
    ----------
    problem : Problem
    init : Result, path or tuple, optional
        A warm start: an earlier result (a :class:`Result` or its directory), or the tuple
        (trajectory columns, TorqueProfile, release time in s). Default: the problem's own
        torques, simulated.
    progress : callable, optional
        ``progress(iteration, height_m, infeasibility)``, called every few Ipopt iterations.
    diagnose : bool
        After a failure, solve once more with the work limit doubled and say whether that limit
        is what makes the problem infeasible.
    choose_pole : bool
        As ``vaultopt optimise`` does: when no verified valid vault is found with the given
        pole, solve again with the pole free near it and say which pole works, in
        ``result.pole_suggestion`` (``vaultopt.solve.pole_choice``; docs/optimisation.md).
    robust : bool
        The robust optimum over the scenarios of ``[optimisation.robust]`` (its defaults when the
        problem has none; always when it has one): ``OptimiseResult.robust`` holds every
        scenario (docs/optimisation.md, "The robust optimum").

    Returns
    -------
    OptimiseResult
        ``converged``, ``status`` (Ipopt's), ``message`` (limits missed, in words),
        ``profile`` (the optimal TorqueProfile), ``pole`` (PoleProperties), ``x0`` (take-off
        state), ``T`` (release time, s), ``peak_height_m`` (the collocation's),
        ``resimulated_peak_height_m``, ``sim`` (the re-simulated SimResult), ``stats``
        (solver statistics), ``violations`` (in words).
    """
    if isinstance(init, Result):
        init = init.path
    if isinstance(init, (str, os.PathLike)):
        init = init_from_result(init, problem)
    if robust or problem.optimisation.robust is not None:
        return solve_robust.optimise_robust(problem, init=init, progress=progress)
    if choose_pole:
        return pole_choice.optimise_choosing_pole(problem, init=init, progress=progress,
                                                  diagnose=diagnose)
    return solve_optimise.optimise(problem, init=init, progress=progress, diagnose=diagnose)


@dataclass
class Comparison:
    """Vaults side by side (:func:`compare`).

    Attributes
    ----------
    runs : list of Run
        The vaults (``vaultopt.reporting.runs.Run``): ``label``, ``summary``, ``trajectory``,
        ``problem``, ...
    table : dict
        ``header`` and ``rows`` (strings, as comparison.csv) and ``values`` (metric key ->
        one raw number per run).
    differences : dict
        Label of each other run -> sentences on how the first run differs from it.
    text : str
        The table and the differences as ``vaultopt compare`` prints them.
    path : Path or None
        The directory written, if any.
    """

    runs: list
    table: dict
    differences: dict
    text: str
    path: Path | None = None
    notes: list = field(default_factory=list)


def compare(paths, out=None, labels=None, force: bool = False, vector: str | None = "svg"
            ) -> Comparison:
    """Compare vaults: result directories, or problem files simulated with their own torques.

    Parameters
    ----------
    paths : list of path
        At least two result directories (simulate or optimise) or problem files; the first is
        the one the differences are stated for.
    out : path, optional
        Also write comparison.csv / .md / .txt, differences.json and figures/ here (a new
        directory, or with ``force`` one vaultopt wrote; never an input).
    labels : list of str, optional
        Names of the inputs (default: the directory or file names).
    force : bool
        Replace ``out`` if it is an earlier result directory of vaultopt.
    vector : {"svg", "pdf", None}
        Vector format written beside each PNG figure.

    Returns
    -------
    Comparison
    """
    paths = [os.fspath(p) for p in paths]
    if len(paths) < 2:
        raise ValueError("compare needs at least two results (or problem files)")
    if out is not None:
        check_out_dir(out, force, inputs=input_files(paths))
    runs = load_runs(paths, labels)
    reporting_compare = _reporting("reporting_compare")
    table = reporting_compare.comparison_table(runs)
    diffs = {b.label: reporting_compare.differences(runs[0], b) for b in runs[1:]}
    text = reporting_compare.compare_text(runs, table)
    written = None
    if out is not None:
        written = reporting_compare.write_compare(runs, out, force=force, vector=vector)
    return Comparison(runs=runs, table=table, differences=diffs, text=text, path=written,
                      notes=[n for r in runs for n in r.notes])


def export(results, out=None, *, rate: float = 100.0, labels=None, robustness: bool = True,
           animation: bool = True, vector: str | None = "svg", force: bool = False) -> Path:
    """The coach export of a result: technique CSV at ``rate``, phase events, a one-page HTML
    report with figures, robustness re-simulations and an animated GIF (``docs/reports.md``).

    Parameters
    ----------
    results : path or list of path
        The result directory (or problem file) the report describes, optionally followed by
        others it is compared with.
    out : path, optional
        Output directory (default ``<RESULT>-export`` beside the first result).
    rate : float
        Samples per second of the technique CSV (Hz).
    labels : list of str, optional
        Names of the inputs.
    robustness : bool
        Re-simulate with torques scaled by ±5 % and shifted by ±20 ms.
    animation : bool
        Write animation.gif.
    vector : {"svg", "pdf", None}
        Vector format beside each PNG figure.
    force : bool
        Replace ``out`` if it is an earlier result directory of vaultopt.

    Returns
    -------
    Path
        The directory written.
    """
    paths = ([os.fspath(results)] if isinstance(results, (str, os.PathLike))
             else [os.fspath(p) for p in results])
    if not rate > 0:
        raise ValueError(f"rate must be > 0 Hz (got {rate})")
    runs = load_runs(paths, labels)
    reporting_export = _reporting("reporting_export")
    target = Path(out) if out is not None else reporting_export.default_out(runs[0])
    check_out_dir(target, force, inputs=input_files(paths))
    return reporting_export.write_export(runs, target, force=force, rate=rate,
                                         robustness=robustness, animation=animation,
                                         vector=vector)
