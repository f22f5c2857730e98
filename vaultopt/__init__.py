"""vaultopt: trajectory optimisation of pole-vault technique.

The model is that of Reijne (2016), TU Delft MSc thesis, with the deviations from the printed
thesis listed in ``docs/model.md``. Layers (``docs/architecture.md``): ``model`` (physics) <
``problem`` (problem files) < ``solve`` (simulation, collocation, optimisation) < ``results``
(result directories) < ``reporting`` (compare, figures, report, export) < ``cli``.

The working set of the Python API (``docs/api.md``)::

    import vaultopt
    problem = vaultopt.load_problem("problems/reijne2016.toml")
    sim = vaultopt.simulate(problem)             # the problem's own torques
    res = vaultopt.optimise(problem)             # the optimal technique, verified
    vaultopt.write_optimisation(problem, res, "out/reijne2016")
    result = vaultopt.load_result("out/reijne2016")
    table = vaultopt.sweep(problem, vary={"pole.stiffness": "2400:2650:3"})   # docs/sweeps.md
"""
from vaultopt._version import __version__
from vaultopt.model.pole import PoleProperties
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem import Problem, ProblemError, load_problem, problem_from_dict
from vaultopt.problem.keys import get_key, set_keys
from vaultopt.reporting.sweep_report import sweep
from vaultopt.results import (Result, ResultError, load_result, write_optimisation,
                              write_simulation)
from vaultopt.results.sweep_store import load_sweep
from vaultopt.solve.optimise import OptimiseResult, optimise
from vaultopt.solve.simulate import SimResult
from vaultopt.solve.sweep import SweepTable
from vaultopt.solve.workflows import simulate_problem as simulate

__all__ = ["__version__", "PoleProperties", "TorqueProfile", "Problem", "ProblemError",
           "load_problem", "problem_from_dict", "Result", "ResultError", "load_result",
           "write_optimisation", "write_simulation", "OptimiseResult", "optimise", "SimResult",
           "simulate", "sweep", "SweepTable", "load_sweep", "get_key", "set_keys"]
