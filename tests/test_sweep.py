"""Sweeps (issue 11): the key setter, the grid and its walk, the sweep directory (resume,
Ctrl-C, --force), infeasible points as rows, figures, the CLI and the Dask path.

One re-optimised point of the reference problem takes ~2 s; the tests keep to a few points and
run the expensive sweep once per module.
"""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import vaultopt
from vaultopt.model.takeoff import arms_x_for_length
from vaultopt.problem.keys import get_key, parse_key, set_keys

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"


@pytest.fixture(scope="module")
def ref():
    return vaultopt.load_problem(REF)


# ============================================================================ the key setter
def test_parse_key():
    assert parse_key("athlete.segments[1].mass") == ["athlete", "segments", 1, "mass"]
    assert parse_key("torques.M1[2]") == ["torques", "M1", 2]
    for bad in ("", "pole..x", "pole.", "a[b]", "pole stiffness"):
        with pytest.raises(ValueError):
            parse_key(bad)


def test_get_and_set_numeric_keys(ref):
    assert get_key(ref, "pole.stiffness") == 2522.0
    assert get_key(ref, "athlete.segments[1].mass") == 50.0
    assert get_key(ref, "limits.work_fraction_max") == 0.2
    assert get_key(ref, "optimisation.max_iter") == 3000
    assert get_key(ref, "pole.axial_stiffness") is None         # optional, not set
    p = set_keys(ref, {"pole.stiffness": 2600, "athlete.segments[1].mass": 55.0,
                       "limits.work_fraction_max": 0.25, "optimisation.max_iter": 50.0,
                       "pole.axial_stiffness": 2e5})
    assert p.pole.stiffness == 2600.0 and p.athlete.segments[1].mass == 55.0
    assert p.limits.work_fraction_max == 0.25 and p.optimisation.max_iter == 50
    assert p.pole.axial_stiffness == 2e5
    assert ref.pole.stiffness == 2522.0                          # the original is unchanged


@pytest.mark.parametrize("key,value,fragment", [
    ("pole.stifness", 1.0, "pole.stifness: unknown key (did you mean 'stiffness'?)"),
    ("polee.stiffness", 1.0, "polee: unknown key (did you mean 'pole'?)"),
    ("athlete.segments[4].mass", 1.0, "athlete.segments[4].mass: index 4 out of range"),
    ("optimisation.scheme", 1.0, "optimisation.scheme: does not hold a number (it is string"),
    ("name", 1.0, "name: does not hold a number"),
    ("limits.nothing", 1.0, "limits.nothing: unknown key"),
    ("pole.stiffness", -5.0, "pole.stiffness: must be > 0 (got -5.0)"),
    ("optimisation.max_iter", 2.5, "optimisation.max_iter: must be an integer"),
    ("pole.stiffness", float("nan"), "pole.stiffness: must be a finite number"),
])
def test_set_key_errors_name_the_key(ref, key, value, fragment):
    with pytest.raises(vaultopt.ProblemError) as e:
        set_keys(ref, {key: value})
    msg = str(e.value)
    assert fragment in msg and msg.startswith(str(REF)) and "\n" not in msg


def test_get_key_errors(ref):
    with pytest.raises(vaultopt.ProblemError, match="pole.lenght: unknown key"):
        get_key(ref, "pole.lenght")
    with pytest.raises(vaultopt.ProblemError, match="does not hold a number"):
        get_key(ref, "optimisation.objective")


def test_pole_length_moves_the_takeoff(ref):
    p = set_keys(ref, {"pole.length": 4.8})
    seg = ref.athlete.segments[0]
    x = arms_x_for_length(ref.takeoff.x, ref.takeoff.y, ref.takeoff.phi, seg.com, 4.57, 4.8)
    assert p.takeoff.x == pytest.approx(float(x), abs=1e-12)
    assert p.takeoff.x > ref.takeoff.x
    assert p.takeoff_chord_ratio == pytest.approx(ref.takeoff_chord_ratio, abs=1e-12)
    assert p.takeoff_hands[1] == pytest.approx(ref.takeoff_hands[1], abs=1e-12)
    assert p.takeoff.y == ref.takeoff.y and p.takeoff.vx == ref.takeoff.vx
    # an explicit takeoff.x wins over the move
    q = set_keys(ref, {"takeoff.x": 3.9, "pole.length": 4.8})
    assert q.takeoff.x == 3.9
