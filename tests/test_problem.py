"""Problem files: the shipped reference case, every validation rule, round trips, torque profiles
and CSV torque files (vaultopt/problem.py, docs/problem-format.md)."""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

from vaultopt.model.pole import PoleProperties
from vaultopt.problem import (DEFAULTS, LIMITS_DEFAULTS, OPTIMISATION_DEFAULTS,
                              SIMULATION_DEFAULTS, Limits, Optimisation, ProblemError,
                              Simulation, TorqueProfile, load_problem, load_torques_csv,
                              problem_from_dict)
from vaultopt.results.store import csv_text

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "reijne2016.toml"
FILE = "problems/x.toml"
DELETE = object()


@pytest.fixture(scope="module")
def shipped():
    return load_problem(SHIPPED)


def base() -> dict:
    """A fresh dict of the shipped file."""
    d = tomllib.loads(SHIPPED.read_text())
    # a short torque profile of its own, so the mutations below do not depend on the shipped one
    d["torques"] = {"time": [0.0, 0.5, 1.0], "M1": [0.0, 0.0, 0.0], "M2": [0.0, 0.0, 0.0]}
    return d


def _parts(path: str):
    out = []
    for name, idx in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path):
        out.append(int(idx) if idx else name)
    return out


def mutate(d: dict, path: str, value=DELETE) -> dict:
    *head, last = _parts(path)
    node = d
    for p in head:
        node = node.setdefault(p, {}) if isinstance(p, str) else node[p]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return d


def error_of(d, path=FILE) -> ProblemError:
    with pytest.raises(ProblemError) as ei:
        problem_from_dict(d, path)
    return ei.value


def assert_msg(err: ProblemError, key: str | None, fragment: str, file: str = FILE):
    msg = str(err)
    assert "\n" not in msg and "Traceback" not in msg, msg
    prefix = f"{file}: {key}: " if key else f"{file}: "
    assert msg.startswith(prefix), msg
    assert fragment in msg, msg
    assert err.file == file and err.key == key
    assert isinstance(err, ValueError)


# ============================================================================ shipped file
def test_shipped_values(shipped):
    p = shipped
    assert p.name == "reijne2016" and p.path == str(SHIPPED)
    arms, body = p.athlete.segments
    assert (arms.name, arms.mass, arms.inertia, arms.length, arms.com) == ("arms", 20, 2.96,
                                                                         0.75, 0.40)
    assert (body.name, body.mass, body.inertia, body.length, body.com) == ("body", 50, 5.67,
                                                                         1.10, 0.40)
    assert arms.com_distal == pytest.approx(0.35)  # l2, arms CoM to shoulder
    assert p.athlete.mass == 70 and p.athlete.n_joints == 2
    assert isinstance(p.pole, PoleProperties)
    assert (p.pole.length, p.pole.stiffness, p.pole.axial_stiffness) == (4.57, 2522, None)
    tk = p.takeoff
    assert (tk.x, tk.y, tk.phi, tk.theta, tk.vx, tk.vy, tk.dphi, tk.dtheta) == (
        3.57, 1.72, 0.4, 0.0, -8.7, 1.2, 0.2, 0.0)
    np.testing.assert_array_equal(tk.q, [3.57, 1.72, 0.4, 0.0])
    np.testing.assert_array_equal(tk.qd, [-8.7, 1.2, 0.2, 0.0])
    assert p.source_text == SHIPPED.read_text()
    # placeholder profile
    assert p.torques.n_knots == 11 and p.torques.n_joints == 2
    assert p.torques.time[0] == 0.0 and np.all(np.diff(p.torques.time) > 0)
    assert np.max(np.abs(p.torques.M)) <= 500.0   # the hand-tuned profile respects the limits
    # defaults everywhere else
    assert p.simulation == Simulation() and p.optimisation == Optimisation()
    assert p.limits == Limits.default(2)


def test_shipped_chord_and_com(shipped):
    p = shipped
    assert p.takeoff_chord_ratio == pytest.approx(0.9346, abs=5e-5)
    hx, hy = p.takeoff_hands
    assert (hx, hy) == pytest.approx((3.57 + 0.4 * math.sin(0.4), 1.72 + 0.4 * math.cos(0.4)))
    # whole-body CoM of the reference case (docs/model.md (Reference numbers)): (3.361, 1.227) m
    arms, body = p.athlete.segments
    s, c = math.sin(p.takeoff.phi), math.cos(p.takeoff.phi)
    sh = (p.takeoff.x - arms.com_distal * s, p.takeoff.y - arms.com_distal * c)
    cm2 = (sh[0] - body.com * s, sh[1] - body.com * c)  # theta = 0
    com = [(arms.mass * a + body.mass * b) / p.athlete.mass
           for a, b in zip((p.takeoff.x, p.takeoff.y), cm2)]
    assert com == pytest.approx([3.361, 1.227], abs=5e-4)


def test_defaults_are_the_module_constants():
    d = base()
    del d["torques"]
    p = problem_from_dict(d)
    assert p.torques is None and p.description == d["description"]
    assert DEFAULTS == {"simulation": SIMULATION_DEFAULTS, "limits": LIMITS_DEFAULTS,
                        "optimisation": OPTIMISATION_DEFAULTS}
    for k, v in SIMULATION_DEFAULTS.items():
        assert getattr(p.simulation, k) == v
    for k, v in OPTIMISATION_DEFAULTS.items():
        assert getattr(p.optimisation, k) == v
    lim = p.limits
    for k, v in LIMITS_DEFAULTS.items():
        assert getattr(lim, k) == v, k
    assert lim.M_max == (500, 500) and lim.M_omega0 == (20, 15) and lim.theta_range() == (-0.5,
                                                                                          3.6)


# ============================================================================ validation rules
CASES = [
    # unknown keys, at every level
    ("unknown-top", "colour", "red", "colour", "unknown key"),
    ("unknown-pole", "pole.stifness", 1.0, "pole.stifness", "unknown key (did you mean 'stiffness'?)"),
    ("unknown-segment", "athlete.segments[1].colour", 1.0, "athlete.segments[1].colour", "unknown key"),
    ("unknown-athlete", "athlete.weight", 78.0, "athlete.weight", "unknown key"),
    ("athlete-height-with-segments", "athlete.height", 1.8, "athlete.height",
     "not used together with athlete.segments"),
    ("unknown-takeoff", "takeoff.z", 0.0, "takeoff.z", "unknown key"),
    ("unknown-torques-M3", "torques.M3", [0, 0, 0], "torques.M3", "unknown key"),
    ("unknown-simulation", "simulation.dt", 0.1, "simulation.dt", "unknown key"),
    ("unknown-limits-M3", "limits.M3_max", 100.0, "limits.M3_max", "unknown key"),
    ("unknown-optimisation", "optimisation.solver", "ipopt", "optimisation.solver", "unknown key"),
    # wrong types
    ("type-string", "pole.stiffness", "2522", "pole.stiffness", "must be a number (got string '2522')"),
    ("type-bool", "athlete.segments[1].mass", True, "athlete.segments[1].mass", "must be a number (got boolean true)"),
    ("type-array", "takeoff.x", [1.0], "takeoff.x", "must be a number (got array"),
    ("type-name", "name", 3, "name", "must be a string (got integer 3)"),
    ("type-empty-name", "name", " ", "name", "must not be empty"),
    ("type-description", "description", 1.0, "description", "must be a string"),
    ("type-section", "pole", 3, "pole", "must be a table [pole] (got integer 3)"),
    ("type-segments", "athlete.segments", {"a": 1}, "athlete.segments", "must be an array"),
    ("type-segment", "athlete.segments[1]", 5, "athlete.segments[1]", "must be a table"),
    ("type-torque-elem", "torques.M1", [0, "a", 0], "torques.M1[1]", "must be a number (got string 'a')"),
    ("type-torque-scalar", "torques.M1", 0.0, "torques.M1", "must be an array of numbers"),
    ("type-int", "optimisation.mesh_intervals", 40.0, "optimisation.mesh_intervals", "must be an integer (got float 40.0)"),
    ("type-int-bool", "optimisation.max_iter", False, "optimisation.max_iter", "must be an integer (got boolean false)"),
    ("type-enum", "simulation.method", 4, "simulation.method", "must be a string (got integer 4)"),
    # missing sections / keys
    ("missing-athlete", "athlete", DELETE, "athlete", "required section missing"),
    ("missing-pole", "pole", DELETE, "pole", "required section missing"),
    ("missing-takeoff", "takeoff", DELETE, "takeoff", "required section missing"),
    ("missing-name", "name", DELETE, "name", "required key missing"),
    ("missing-segments", "athlete.segments", DELETE, "athlete", "needs either segments or mass"),
    ("missing-stiffness", "pole.stiffness", DELETE, "pole.stiffness", "required key missing"),
    ("missing-com", "athlete.segments[1].com", DELETE, "athlete.segments[1].com", "required key missing"),
    ("missing-seg-name", "athlete.segments[0].name", DELETE, "athlete.segments[0].name", "required key missing"),
    ("missing-dtheta", "takeoff.dtheta", DELETE, "takeoff.dtheta", "required key missing"),
    ("missing-M2", "torques.M2", DELETE, "torques.M2", "required key missing"),
    ("missing-time", "torques.time", DELETE, "torques.time", "required key missing"),
    # non-physical values
    ("mass", "athlete.segments[1].mass", -5.0, "athlete.segments[1].mass", "must be > 0 (got -5.0)"),
    ("mass-int", "athlete.segments[0].mass", 0, "athlete.segments[0].mass", "must be > 0 (got 0.0)"),
    ("inertia", "athlete.segments[0].inertia", 0.0, "athlete.segments[0].inertia", "must be > 0 (got 0.0)"),
    ("length", "athlete.segments[1].length", -1.1, "athlete.segments[1].length", "must be > 0 (got -1.1)"),
    ("com-zero", "athlete.segments[0].com", 0.0, "athlete.segments[0].com", "must be > 0 (got 0.0)"),
    ("com-at-end", "athlete.segments[0].com", 0.75, "athlete.segments[0].com", "must be < the segment length 0.75 (got 0.75)"),
    ("com-beyond", "athlete.segments[1].com", 2.0, "athlete.segments[1].com", "must be < the segment length 1.1 (got 2.0)"),
    ("stiffness", "pole.stiffness", -5.0, "pole.stiffness", "must be > 0 (got -5.0)"),
    ("pole-length", "pole.length", 0.0, "pole.length", "must be > 0 (got 0.0)"),
    ("axial", "pole.axial_stiffness", -1.0, "pole.axial_stiffness", "must be > 0 (got -1.0)"),
    ("pole-short", "pole.length", 4.0, "pole.length", "4.0 m is shorter than the take-off chord 4.2712 m"),
    ("one-segment", "athlete.segments", [{"name": "a", "mass": 1.0, "inertia": 1.0, "length": 1.0, "com": 0.5}],
     "athlete.segments", "must have at least 2 segments (got 1)"),
    ("dup-name", "athlete.segments[1].name", "arms", "athlete.segments[1].name", "duplicate segment name 'arms'"),
    ("theta-list", "takeoff.theta", [0.0, 0.1], "takeoff.theta", "must have 1 element(s), one per joint (got 2)"),
    # NaN / inf
    ("nan", "takeoff.vx", float("nan"), "takeoff.vx", "must be finite (got nan)"),
    # a stiffness typed in kN m^2, a run-up typed with the wrong sign: errors, not vaults
    # (they ran: a result of nan; a vault with a peak power of -2822 W)
    ("kN", "pole.stiffness", 2.522, "pole.stiffness", "2.522 N m^2 is far below any vaulting pole's (about 1000-6000 N m^2; at least 100 here): the stiffness is in N m^2 (for 2.522 kN m^2 write 2522)"),
    ("vx-sign", "takeoff.vx", 8.7, "takeoff.vx", "must be < 0 (got 8.7): the athlete runs towards the mat, along -x (docs/model.md); for a run-up of 8.7 m/s write -8.7"),
    # a take-off speed typed in km/h (-8.7 m/s = -31.3 km/h): an error, not a vault
    ("kmh", "takeoff.vx", -31.3, "takeoff.vx", "a take-off speed of 31.3 m/s (takeoff.vx = -31.3, takeoff.vy = 1.2) is beyond any human"),
    ("kmh-hint", "takeoff.vx", -31.3, "takeoff.vx", "(for -31.3 km/h write -8.69); the limit is 13 m/s"),
    ("inf", "pole.stiffness", float("inf"), "pole.stiffness", "must be finite (got inf)"),
    ("inf-torque", "torques.M1", [0.0, float("-inf"), 0.0], "torques.M1[1]", "must be finite (got -inf)"),
    ("nan-time", "torques.time", [0.0, float("nan"), 1.0], "torques.time[1]", "must be finite (got nan)"),
    # torque arrays
    ("unequal", "torques.M2", [0.0, 0.0], "torques.M2", "must have the same length as torques.time (3) (got 2)"),
    ("non-increasing", "torques.time", [0.0, 0.5, 0.5], "torques.time", "must be strictly increasing (element 2 = 0.5 follows 0.5)"),
    ("decreasing", "torques.time", [0.0, 0.6, 0.5], "torques.time", "must be strictly increasing"),
    ("negative-time", "torques.time", [-0.1, 0.5, 1.0], "torques.time", "must start at >= 0 (got -0.1)"),
    ("empty-time", "torques.time", [], "torques.time", "must not be empty"),
    ("torques-not-table", "torques", [1, 2], "torques", "must be a table [torques]"),
    # bounds with min > max
    ("theta-range", "limits.theta_min", 4.0, "limits.theta_min", "must be <= limits.theta_max (got 4.0 > 3.6)"),
    ("beta-range", "limits.beta_max", -0.9, "limits.beta_min", "must be <= limits.beta_max (got -0.8 > -0.9)"),
    ("bar-range", "limits.bar_x_min", 0.5, "limits.bar_x_min", "must be <= limits.bar_x_max"),
    ("T-range", "optimisation.T_min", 3.0, "optimisation.T_min", "must be <= optimisation.T_max (got 3.0 > 2.0)"),
    ("stiffness-bounds", "optimisation.stiffness_bounds", [3000.0, 2000.0], "optimisation.stiffness_bounds",
     "min must be <= max (got [3000.0, 2000.0])"),
    ("bounds-shape", "optimisation.speed_bounds", [8.0], "optimisation.speed_bounds", "must be an array [min, max]"),
    ("bounds-sign", "optimisation.speed_bounds", [-1.0, 9.0], "optimisation.speed_bounds[0]", "must be > 0"),
    ("bounds-kmh", "optimisation.speed_bounds", [8.0, 31.0], "optimisation.speed_bounds[1]", "must be <= 13 (got 31.0)"),
    ("angle-bounds", "optimisation.angle_bounds", [0.0, 2.0], "optimisation.angle_bounds[1]", "must be < 1.5708"),
    ("length-bounds-chord", "optimisation.length_bounds", [4.0, 5.0], "optimisation.length_bounds",
     "lower bound 4.0 m is shorter than the take-off chord 4.2712 m"),
    # unknown enum values
    ("method", "simulation.method", "euler", "simulation.method", "must be one of 'idas', 'rk4' (got 'euler')"),
    ("scheme", "optimisation.scheme", "gauss", "optimisation.scheme", "must be one of 'radau', 'legendre' (got 'gauss')"),
    ("objective", "optimisation.objective", "height", "optimisation.objective", "must be one of 'max_height'"),
    ("free-unknown", "optimisation.free", ["stiffness", "mass"], "optimisation.free[1]", "must be one of 'stiffness'"),
    ("free-dup", "optimisation.free", ["speed", "speed"], "optimisation.free[1]", "duplicate entry 'speed'"),
    ("free-type", "optimisation.free", "speed", "optimisation.free", "must be an array (got string 'speed')"),
    # other ranges / consistency
    ("release-ratio", "simulation.release_chord_ratio", 1.2, "simulation.release_chord_ratio", "must be <= 1 (got 1.2)"),
    ("release-time", "simulation.release_time", 3.0, "simulation.release_time", "must be <= simulation.t_max (2.5) (got 3.0)"),
    ("rk4-step", "simulation.rk4_step", 0.0, "simulation.rk4_step", "must be > 0 (got 0.0)"),
    ("rtol", "simulation.rtol", -1e-9, "simulation.rtol", "must be > 0"),
    ("compiled", "simulation.compiled", "yes", "simulation.compiled", "must be true or false (got string 'yes')"),
    ("M1-max", "limits.M1_max", 0.0, "limits.M1_max", "must be > 0 (got 0.0)"),
    ("hill", "limits.M2_omega0", 0.0, "limits.M2_omega0", "must be > 0 (got 0.0)"),
    ("Rn-min", "limits.Rn_min", -1.0, "limits.Rn_min", "must be >= 0 (got -1.0)"),
    ("mesh", "optimisation.mesh_intervals", 0, "optimisation.mesh_intervals", "must be >= 1 (got 0)"),
    ("degree", "optimisation.degree", 12, "optimisation.degree", "must be <= 9 (got 12)"),
    ("target-height", "optimisation.target_height", -1.0, "optimisation.target_height", "must be > 0"),
]


@pytest.mark.parametrize("path, value, key, fragment", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_validation_rule(path, value, key, fragment):
    assert_msg(error_of(mutate(base(), path, value)), key, fragment)


@pytest.mark.parametrize("opt, key, fragment", [
    ({"objective": "height_at_bar"}, "optimisation.bar_x", "required when optimisation.objective is 'height_at_bar'"),
    ({"objective": "height_at_bar", "bar_x": 0.3}, "optimisation.bar_x", "must lie in [limits.bar_x_min, limits.bar_x_max]"),
    ({"objective": "min_work"}, "optimisation.target_height", "required when optimisation.objective is 'min_work'"),
    ({"free": ["stiffness"]}, "optimisation.stiffness_bounds", "required when 'stiffness' is in optimisation.free"),
    ({"free": ["angle", "length"], "angle_bounds": [0.1, 0.3]}, "optimisation.length_bounds", "required when 'length'"),
])
def test_optimisation_consistency(opt, key, fragment):
    d = base()
    d["optimisation"] = opt
    assert_msg(error_of(d), key, fragment)


def test_valid_optimisation_settings():
    d = base()
    d["optimisation"] = {"objective": "height_at_bar", "bar_x": -0.4, "free": ["stiffness", "speed"],
                         "stiffness_bounds": [2000, 3000], "speed_bounds": [8.0, 9.5],
                         "length_bounds": [4.3, 4.9]}
    o = problem_from_dict(d).optimisation
    assert o.bar_x == -0.4 and o.free == ("stiffness", "speed")
    assert o.stiffness_bounds == (2000.0, 3000.0) and isinstance(o.stiffness_bounds[0], float)


def test_first_error_only_and_unknown_before_values():
    d = mutate(mutate(base(), "pole.stiffness", -1.0), "pole.colour", "red")
    assert_msg(error_of(d), "pole.colour", "unknown key")
    d = mutate(mutate(base(), "athlete.segments[0].mass", -1.0), "pole.stiffness", -1.0)
    assert_msg(error_of(d), "athlete.segments[0].mass", "must be > 0")


def test_not_a_table():
    assert_msg(error_of([1, 2]), None, "must be a table (the whole file)")


def test_numpy_inputs_accepted():
    d = base()
    d["torques"]["time"] = np.array([0.0, 0.5, 1.0])
    d["torques"]["M1"] = (np.float64(1.0), 2, 3.0)
    d["athlete"]["segments"][0]["mass"] = np.float64(20.0)
    p = problem_from_dict(d)
    np.testing.assert_array_equal(p.torques.M1, [1, 2, 3])
    assert p.athlete.segments[0].mass == 20.0
    d["athlete"]["segments"][0]["mass"] = np.bool_(True)
    assert_msg(error_of(d), "athlete.segments[0].mass", "must be a number (got boolean true)")


# ---------------------------------------------------------------------------- file-level errors
def test_missing_file(tmp_path):
    f = tmp_path / "nope.toml"
    with pytest.raises(ProblemError) as ei:
        load_problem(f)
    assert_msg(ei.value, None, "file not found", file=str(f))


def test_syntax_error(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "x"\n[pole]\nlength = \n')
    with pytest.raises(ProblemError) as ei:
        load_problem(f)
    assert_msg(ei.value, None, "TOML syntax error", file=str(f))
    assert "line 3" in str(ei.value)


def test_not_utf8(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ProblemError) as ei:
        load_problem(f)
    assert_msg(ei.value, None, "not UTF-8", file=str(f))


def test_file_error_names_file(tmp_path):
    f = tmp_path / "x.toml"
    f.write_text(SHIPPED.read_text().replace("stiffness = 2522.0", "stiffness = -5.0"))
    with pytest.raises(ProblemError) as ei:
        load_problem(f)
    assert str(ei.value) == f"{f}: pole.stiffness: must be > 0 (got -5.0)"
    assert ei.value.__suppress_context__


def test_array_of_tables_syntax(tmp_path):
    text = SHIPPED.read_text()
    start = text.index("segments = [")
    end = text.index("]\n", text.index("name = \"body\"")) + 2
    text = text[:start] + text[end:]
    text += ('\n[[athlete.segments]]\nname = "arms"\nmass = 20.0\ninertia = 2.96\nlength = 0.75\n'
             'com = 0.40\n\n[[athlete.segments]]\nname = "body"\nmass = 50\ninertia = 5.67\n'
             'length = 1.10\ncom = 0.40\n')
    f = tmp_path / "aot.toml"
    f.write_text(text)
    assert load_problem(f) == load_problem(SHIPPED)


# ============================================================================ take-off sanity
CHORD = 4.271227  # m, the take-off chord of the shipped file (0.9346 L)


def test_straight_pole_at_takeoff_refused():
    """A pole already straighter than the release chord at take-off 'released at t = 0.000 s':
    the take-off chord must be below simulation.release_chord_ratio x pole.length."""
    d = mutate(base(), "pole.length", CHORD / 0.995)            # chord 0.995 L
    assert_msg(error_of(d), "takeoff", "the take-off chord 4.2712 m (0.9950 L) must be below the "
               "release chord simulation.release_chord_ratio x pole.length = 0.99 x")
    d = mutate(base(), "simulation.release_chord_ratio", 0.93)  # chord 0.9346 L
    assert_msg(error_of(d), "simulation.release_chord_ratio", "must be below the release chord")
    assert problem_from_dict(mutate(base(), "pole.length", CHORD / 0.985)).pole.length > CHORD


def test_the_wrist_torque_at_take_off_is_part_of_the_take_off():
    """``[takeoff] wrist_torque`` (N m): the M1 every optimum starts with (with the chord it
    fixes the pole's bend and strain energy at take-off). Default: the [torques] profile's M1
    at t = 0, else 0; given with a profile that starts elsewhere: an error naming the key."""
    assert load_problem(SHIPPED).takeoff_wrist_torque == -11.0          # the hand-tuned M1(0)
    d = base()
    assert problem_from_dict(d).takeoff_wrist_torque == 0.0
    del d["torques"]
    assert problem_from_dict(d).takeoff_wrist_torque == 0.0
    p = problem_from_dict(mutate(d, "takeoff.wrist_torque", 25.0))
    assert p.takeoff_wrist_torque == 25.0
    assert problem_from_dict(p.to_dict()) == p                          # written and read back
    d = mutate(base(), "takeoff.wrist_torque", 25.0)
    assert_msg(error_of(d), "takeoff.wrist_torque", "25.0 N m, but [torques] starts at M1 = 0.0 "
               "N m: both are the wrist torque at take-off")
    assert problem_from_dict(mutate(base(), "takeoff.wrist_torque", 0.0)).takeoff_wrist_torque == 0
    d = mutate(base(), "torques", DELETE)
    assert_msg(error_of(mutate(d, "takeoff.wrist_torque", 900.0)), "takeoff.wrist_torque",
               "900.0 N m, is beyond the wrist's torque bound limits.M1_max")


@pytest.mark.parametrize("y, part", [
    (1.2, "the distal end of segment 'body' (athlete.segments[1]) is at y = -0.136 m"),
    (0.5, "the distal end of segment 'body' (athlete.segments[1]) is at y = -0.836 m"),
])
def test_athlete_below_ground_refused(y, part):
    """Every segment end and centre of mass at take-off at or above ground (y = 0.20 m)."""
    d = mutate(base(), "takeoff.y", y)
    d["pole"]["length"] = 6.0   # the chord checks pass, only the ground fails
    assert_msg(error_of(d), "takeoff", "the athlete is below ground at take-off: " + part)
    assert "below ground level y = 0.20 m" in str(error_of(d))


def test_feet_just_above_ground_accepted():
    # body distal end of the shipped take-off at y = 0.384 m; lowering by 0.18 m keeps it above
    p = problem_from_dict(mutate(base(), "takeoff.y", 1.72 - 0.18))
    assert p.takeoff.y == pytest.approx(1.54)


@pytest.mark.parametrize("path, value, key", [
    ("takeoff.phi", 23.0, "takeoff.phi"),
    ("takeoff.phi", -7.0, "takeoff.phi"),
    ("takeoff.theta", 180.0, "takeoff.theta"),
])
def test_angles_in_degrees_refused(path, value, key):
    assert_msg(error_of(mutate(base(), path, value)), key, "angles are in radians")


def test_angles_in_degrees_refused_per_joint():
    d = three_segments()
    d["takeoff"]["theta"] = [0.0, 90.0]
    assert_msg(error_of(d), "takeoff.theta[1]", "90.0 rad is more than a full turn: angles are "
               "in radians (for 90.0 degrees write 1.5708)")


# ============================================================================ chains (> 2 segments)
def three_segments() -> dict:
    d = base()
    d["athlete"]["segments"] = [
        {"name": "arms", "mass": 20.0, "inertia": 2.96, "length": 0.75, "com": 0.40},
        {"name": "trunk", "mass": 30.0, "inertia": 1.5, "length": 0.7, "com": 0.35},
        {"name": "legs", "mass": 20.0, "inertia": 1.8, "length": 0.6, "com": 0.40},
    ]
    d["takeoff"]["theta"] = [0.0, 0.1]
    d["takeoff"]["dtheta"] = [0.0, -0.2]
    d["torques"]["M3"] = [1.0, 2.0, 3.0]
    return d


def test_three_segment_chain():
    d = three_segments()
    d["limits"] = {"M3_max": 300.0, "theta_min": [-0.5, -0.3]}
    p = problem_from_dict(d)
    assert p.n_joints == 3 and p.takeoff.theta == (0.0, 0.1)
    np.testing.assert_array_equal(p.takeoff.q, [3.57, 1.72, 0.4, 0.0, 0.1])
    np.testing.assert_array_equal(p.takeoff.qd, [-8.7, 1.2, 0.2, 0.0, -0.2])
    assert p.torques.M.shape == (3, 3)
    lim = p.limits
    assert lim.M_max == (500.0, 500.0, 300.0) and lim.dM_max == (5000.0,) * 3
    assert lim.M_omega0 == (20.0, 15.0, 15.0)  # joints >= 3 default to the shoulder values
    assert lim.theta_range(0) == (-0.5, 3.6) and lim.theta_range(1) == (-0.3, 3.6)
    assert problem_from_dict(p.to_dict()) == p


@pytest.mark.parametrize("path, value, key, fragment", [
    ("takeoff.theta", 0.0, "takeoff.theta", "must be an array of 2 numbers, one per joint, for 3 segments"),
    ("takeoff.dtheta", [0.0], "takeoff.dtheta", "must have 2 element(s)"),
    ("torques.M3", DELETE, "torques.M3", "required key missing"),
    ("limits.M4_max", 1.0, "limits.M4_max", "unknown key"),
    ("limits.theta_max", [3.0], "limits.theta_max", "must have 2 element(s)"),
    ("limits.theta_max", [3.0, -1.0], "limits.theta_min[1]", "must be <= limits.theta_max[1]"),
])
def test_three_segment_errors(path, value, key, fragment):
    assert_msg(error_of(mutate(three_segments(), path, value)), key, fragment)


# ============================================================================ round trips
def test_round_trip_dict(shipped):
    d = shipped.to_dict()
    p = problem_from_dict(d)
    assert p == shipped and p.path == "<dict>" and p.source_text is None
    assert problem_from_dict(copy.deepcopy(d)).to_dict() == d


def test_round_trip_all_options(tmp_path):
    d = base()
    d["pole"]["axial_stiffness"] = 2.0e5
    d["simulation"] = {"method": "rk4", "release_time": 1.3, "output_rate": 250}
    d["limits"] = {"M1_max": 450.0, "theta_min": -0.2, "ground_clearance": 0.05}
    d["optimisation"] = {"objective": "min_work", "target_height": 5.2, "free": ["length"],
                         "length_bounds": [4.4, 4.8], "degree": 4, "scheme": "legendre"}
    p = problem_from_dict(d, "a.toml")
    assert p.simulation.release_time == 1.3 and p.simulation.output_rate == 250.0
    assert p.optimisation.free == ("length",) and p.limits.M1_max == 450.0
    assert problem_from_dict(p.to_dict()) == p
    f = tmp_path / "rt.toml"
    f.write_text(p.to_toml())
    q = load_problem(f)
    assert q == p and q.path == str(f) and q.source_text == p.to_toml()


def test_problem_equality_ignores_path(shipped):
    other = dataclasses.replace(shipped, path="elsewhere.toml", source_text=None)
    assert other == shipped and hash(other) == hash(shipped)
    with pytest.raises(dataclasses.FrozenInstanceError):
        shipped.name = "x"


# ============================================================================ TorqueProfile
@pytest.fixture
def profile():
    return TorqueProfile(time=[0.2, 0.5, 1.0], M=[[0.0, 10.0], [100.0, 20.0], [-50.0, 30.0]])


def test_torque_value_interpolates_and_holds(profile):
    np.testing.assert_allclose(profile.value(0.35), [50.0, 15.0])
    np.testing.assert_allclose(profile.value(0.75), [25.0, 25.0])
    np.testing.assert_allclose(profile.value(0.5), [100.0, 20.0])       # at a knot
    np.testing.assert_allclose(profile.value(0.0), [0.0, 10.0])         # held before
    np.testing.assert_allclose(profile.value(7.0), [-50.0, 30.0])       # held after
    v = profile.value(np.array([0.0, 0.35, 2.0]))
    assert v.shape == (3, 2)
    np.testing.assert_allclose(v[:, 0], [0.0, 50.0, -50.0])
    np.testing.assert_array_equal(profile.M1, [0, 100, -50])
    np.testing.assert_array_equal(profile.M2, [10, 20, 30])
    assert profile.n_knots == 3 and profile.n_joints == 2


def test_torque_single_knot_and_readonly(profile):
    one = TorqueProfile([0.0], [[5.0, -5.0]])
    np.testing.assert_array_equal(one.value(3.0), [5.0, -5.0])
    with pytest.raises(ValueError):
        profile.time[0] = 1.0
    with pytest.raises(ValueError):
        profile.M[0, 0] = 1.0
    with pytest.raises(ValueError):
        TorqueProfile([0.0, 1.0], [[1.0, 2.0]])
    assert profile == TorqueProfile(np.array([0.2, 0.5, 1.0]),
                                    np.array([[0, 10], [100, 20], [-50, 30]]))
    assert profile != one and hash(profile) == hash(TorqueProfile(profile.time, profile.M))


# ============================================================================ CSV torques
def write(tmp_path, name, text) -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


def test_csv_load(tmp_path, profile):
    f = write(tmp_path, "t.csv", "# fig 6.3\ntime_s,M1_Nm,M2_Nm\n0.2,0,10\n\n0.5, 100 ,20\n"
                                 "1.0,-50,30\n")
    assert load_torques_csv(f) == profile
    assert load_torques_csv(f, n_joints=2) == profile
    g = tmp_path / "out.csv"
    g.write_text(csv_text(profile.columns()))
    assert g.read_text().splitlines()[0] == "time_s,M1_Nm,M2_Nm"
    assert load_torques_csv(g) == profile
    three = write(tmp_path, "3.csv", "time_s,M1_Nm,M2_Nm,M3_Nm\n0,1,2,3\n")
    assert load_torques_csv(three).n_joints == 3


@pytest.mark.parametrize("text, key, fragment", [
    ("time,M1,M2\n0,0,0\n", "header", "expected 'time_s,M1_Nm,M2_Nm' (got 'time,M1,M2')"),
    ("time_s,M2_Nm,M1_Nm\n0,0,0\n", "header", "expected 'time_s,M1_Nm,M2_Nm'"),
    ("", "header", "missing"),
    ("time_s,M1_Nm,M2_Nm\n", None, "no data rows"),
    ("time_s,M1_Nm,M2_Nm\n0,0\n", "line 2", "expected 3 values (got 2)"),
    ("time_s,M1_Nm,M2_Nm\n0,0,0\n0.5,abc,0\n", "M1_Nm (line 3)", "must be a number (got 'abc')"),
    ("time_s,M1_Nm,M2_Nm\n0,0,nan\n", "M2_Nm (line 2)", "must be finite (got nan)"),
    ("time_s,M1_Nm,M2_Nm\n0,0,0\n0,1,1\n", "time_s", "must be strictly increasing"),
    ("time_s,M1_Nm,M2_Nm\n-1,0,0\n", "time_s", "must start at >= 0 (got -1.0)"),
])
def test_csv_errors(tmp_path, text, key, fragment):
    f = write(tmp_path, "bad.csv", text)
    with pytest.raises(ProblemError) as ei:
        load_torques_csv(f)
    assert_msg(ei.value, key, fragment, file=str(f))


def test_csv_joint_count_and_missing(tmp_path):
    f = write(tmp_path, "t.csv", "time_s,M1_Nm,M2_Nm\n0,0,0\n")
    with pytest.raises(ProblemError) as ei:
        load_torques_csv(f, n_joints=3)
    assert_msg(ei.value, "header", "expected 'time_s,M1_Nm,M2_Nm,M3_Nm'", file=str(f))
    with pytest.raises(ProblemError) as ei:
        load_torques_csv(tmp_path / "none.csv")
    assert_msg(ei.value, None, "file not found", file=str(tmp_path / "none.csv"))


def test_torques_file_in_problem(tmp_path, profile):
    write(tmp_path, "fig.csv", "time_s,M1_Nm,M2_Nm\n0.2,0,10\n0.5,100,20\n1.0,-50,30\n")
    d = base()
    d["torques"] = {"file": "fig.csv"}
    p = problem_from_dict(d, tmp_path / "case.toml")
    assert p.torques == profile
    # the files it was read from: never replaced by an output directory (--force)
    assert p.input_files == (str(tmp_path / "case.toml"), str(tmp_path / "fig.csv"))
    assert problem_from_dict(base()).input_files == ()
    d["torques"] = {"file": "fig.csv", "time": [0.0]}
    assert_msg(error_of(d, str(tmp_path / "case.toml")), "torques.time",
               "not allowed together with torques.file", file=str(tmp_path / "case.toml"))
    write(tmp_path, "bad.csv", "time_s,M1_Nm,M2_Nm\n0.5,0,0\n0.2,0,0\n")
    d["torques"] = {"file": "bad.csv"}
    err = error_of(d, str(tmp_path / "case.toml"))
    assert_msg(err, "torques.file", f"{tmp_path / 'bad.csv'}: time_s: must be strictly increasing",
               file=str(tmp_path / "case.toml"))
