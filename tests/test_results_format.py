"""The files of result directories: one schema for summary.json and solution.json (unit-suffixed
pole keys, every key documented in docs/results-format.md), and replays of a result with its own
pole, take-off and release time (issue 9)."""
import json
import re
from pathlib import Path

import pytest

import vaultopt
from vaultopt.cli import main
from vaultopt.reporting.runs import load_run

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
FREE_POLE = ROOT / "problems" / "reijne2016-pole.toml"
POLE_KEYS = {"stiffness_Nm2", "length_m", "axial_stiffness_N"}


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    """A simulation of the reference problem and a free-pole optimisation (the optimum's pole
    differs from the file's)."""
    d = tmp_path_factory.mktemp("results")
    problem = vaultopt.load_problem(FREE_POLE)
    res = vaultopt.optimise(problem)
    assert res.converged
    vaultopt.write_optimisation(problem, res, d / "opt", argv=["test"])
    vaultopt.write_simulation(vaultopt.load_problem(REF),
                              vaultopt.simulate(vaultopt.load_problem(REF)), d / "sim",
                              argv=["test"])
    return d


def test_pole_keys_carry_their_units(dirs):
    """summary.json and solution.json name the pole the same way, with units; the readers
    (the reporting's Run) read both."""
    sol = json.loads((dirs / "opt" / "solution.json").read_text())
    summ = json.loads((dirs / "sim" / "summary.json").read_text())
    assert set(sol["pole"]) == POLE_KEYS == set(summ["pole"])
    opt = vaultopt.load_problem(dirs / "opt" / "optimal_problem.toml")
    assert sol["pole"]["stiffness_Nm2"] == opt.pole.stiffness != 2522.0
    assert load_run(dirs / "opt").pole_properties == opt.pole
    assert load_run(dirs / "sim").pole_properties == vaultopt.load_problem(REF).pole
