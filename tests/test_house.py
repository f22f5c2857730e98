"""One copy of every definition: the settings tables, the names from the model, the columns."""
import dataclasses

import numpy as np
import pytest

from vaultopt.model.athlete import REIJNE2016_SEGMENTS, Chain, Segment
from vaultopt.model.vault import VaultModel, state_names
from vaultopt.problem import Limits, Optimisation, Simulation, problem_from_dict
from vaultopt.problem.tables import (LIMITS, OBJECTIVE_TABLE, OPTIMISATION, ROBUST, SIMULATION,
                                     limit_keys)
from vaultopt.problem.types import Robust
from vaultopt.problem.validate import ProblemError
from vaultopt.results.writing import takeoff_dict
from vaultopt.solve.collocation import OBJECTIVE_TERMS

FOUR = (Segment("arms", 8.0, 0.3, 0.6, 0.3), Segment("trunk", 35.0, 1.5, 0.6, 0.3),
        Segment("thighs", 20.0, 0.4, 0.45, 0.2), Segment("shanks", 9.0, 0.15, 0.5, 0.25))


def test_every_table_row_is_a_field_and_back():
    """The settings tables and the dataclasses hold the same settings with the same defaults."""
    # Optimisation.robust is the sub-table [optimisation.robust] (its own table, ROBUST)
    for table, cls, sub in ((SIMULATION, Simulation, set()),
                            (OPTIMISATION, Optimisation, {"robust"}), (ROBUST, Robust, set())):
        fields = {f.name: f.default for f in dataclasses.fields(cls)}
        assert set(fields) == {s.key for s in table} | sub
        for s in table:
            assert fields[s.key] == s.default, s.key
    lim_fields = {f.name for f in dataclasses.fields(Limits)}
    assert lim_fields == {s.key.replace("{k}", "") for s in LIMITS}
    assert Limits.default(3).M_max == (500.0, 500.0, 500.0)


def test_every_objective_has_an_nlp_term():
    assert {o.name for o in OBJECTIVE_TABLE} == set(OBJECTIVE_TERMS)


def test_validation_comes_from_the_table(reference_dict):
    """A range of the table is what the loader enforces (rows changed here, nowhere else)."""
    d = reference_dict
    d.setdefault("limits", {})["pole_moment_max"] = -1.0
    with pytest.raises(ProblemError, match=r"limits.pole_moment_max: must be > 0"):
        problem_from_dict(d)
    assert "M3_max" in limit_keys(3) and "M3_max" not in limit_keys(2)


def test_joint_names_from_the_segments():
    assert Chain(REIJNE2016_SEGMENTS).joint_names == ["wrist", "shoulder"]
    assert Chain(FOUR).joint_names == ["wrist", "shoulder", "hip", "knee"]
    odd = (Segment("a", 1, 1, 1, 0.5), Segment("b", 1, 1, 1, 0.5))
    assert Chain(odd).joint_names == ["wrist", "a-b"]


def test_state_names_are_the_models_order():
    m = VaultModel(FOUR)
    names = state_names(4)
    assert names == m.state_names and len(names) == m.nx
    assert names[:6] == ["x1_m", "y1_m", "phi_rad", "theta_rad", "theta3_rad", "theta4_rad"]
    assert m.output_names[:m.nx] == names


def test_takeoff_of_more_segments_keeps_every_angle():
    """solution.json's take-off keeps theta3+ (it dropped them before)."""
    x0 = np.arange(12, dtype=float)     # 4 segments: nq = 6
    d = takeoff_dict(x0, 4)
    assert d["theta"] == [3.0, 4.0, 5.0] and d["dtheta"] == [9.0, 10.0, 11.0]
    assert d["vx"] == 6.0 and d["dphi"] == 8.0
    two = takeoff_dict(np.arange(8, dtype=float), 2)
    assert two["theta"] == 3.0 and two["dtheta"] == 7.0


@pytest.fixture
def reference_dict():
    from pathlib import Path

    from vaultopt.problem import load_problem
    return load_problem(Path(__file__).resolve().parents[1] / "problems/reijne2016.toml").to_dict()
