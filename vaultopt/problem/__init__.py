"""Problem files: one pole-vault case (athlete, pole, take-off, torques, settings) in TOML.

The format is documented key by key in ``docs/problem-format.md``; the settings of the optional
sections are declared once in ``tables.py``. Modules: ``types`` (the validated dataclasses),
``tables`` (settings: default, unit, range, words), ``validate`` (one-line errors), ``parse``
(TOML -> Problem), ``toml_writer`` (Problem -> TOML), ``torques_csv`` (torque profiles as CSV).
Nothing here integrates or optimises.
"""
from vaultopt.model.athlete import Segment
from vaultopt.model.pole import PoleProperties
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.parse import load_problem, parse_limits, problem_from_dict
from vaultopt.problem.tables import (COLLOCATION_SCHEMES, DEFAULTS, FREE_PARAMETERS,
                                     LIMITS_DEFAULTS, OBJECTIVES, OPTIMISATION_DEFAULTS,
                                     SIMULATION_DEFAULTS, SIMULATION_METHODS)
from vaultopt.problem.torques_csv import csv_header, load_torques_csv
from vaultopt.problem.types import (Athlete, Limits, Optimisation, Problem, Simulation, Takeoff,
                                    hand_position)
from vaultopt.problem.validate import ProblemError

__all__ = [
    "ProblemError", "Segment", "Athlete", "Takeoff", "TorqueProfile", "Simulation", "Limits",
    "Optimisation", "Problem", "PoleProperties", "load_problem", "problem_from_dict",
    "parse_limits", "load_torques_csv", "csv_header", "hand_position",
    "SIMULATION_DEFAULTS", "LIMITS_DEFAULTS", "OPTIMISATION_DEFAULTS", "DEFAULTS",
    "SIMULATION_METHODS", "COLLOCATION_SCHEMES", "OBJECTIVES", "FREE_PARAMETERS",
]
