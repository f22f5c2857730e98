"""The settings of a problem file, declared once: name, default, unit, valid range and words.

Every optional key of ``[simulation]``, ``[limits]`` and ``[optimisation]`` is one
:class:`Setting` in a table below. The problem loader validates from these tables
(``parse.py``), the collocation names its limit blocks and words its diagnostics from
``LIMITS`` (``solve/collocation.py``), and the coach report words the limits from them
(``reporting/report.py``). A new limit or objective is one row here plus its expression in the
NLP (docs/architecture.md). Sources of the defaults: docs/optimisation.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from vaultopt.model.constants import BAR_ZONE, MAX_TAKEOFF_SPEED
from vaultopt.model.pole_catalogue import FLEX_LOAD_DEFAULT


@dataclass(frozen=True)
class Setting:
    """One key of a problem-file section.

    Parameters
    ----------
    key : str
        The TOML key; per-joint keys carry ``{k}`` (1-based joint number, 1 = wrist).
    default : Any
        Default value (None: not set).
    unit : str
        SI unit of the value ("" for dimensionless or text).
    kind : str
        "number", "integer", "bool", "choice", "bounds", "per_joint" or "list".
    words : str
        What it limits, in the words of diagnostics and the report ("largest pole bending
        moment").
    rng : dict
        Valid range for validation: any of gt, ge, lt, le.
    choices : tuple
        Allowed values of a "choice".
    """

    key: str
    default: Any
    unit: str = ""
    kind: str = "number"
    words: str = ""
    rng: dict = field(default_factory=dict)
    choices: tuple = ()


SIMULATION_METHODS = ("idas", "rk4")
COLLOCATION_SCHEMES = ("radau", "legendre")
FREE_PARAMETERS = ("stiffness", "length", "speed", "angle", "spring.stiffness", "spring.length")


@dataclass(frozen=True)
class Objective:
    """One objective of ``optimisation.objective``: its name, words and required keys."""

    name: str
    words: str
    requires: tuple = ()


#: objectives; the NLP expression of each is in solve/collocation.py (OBJECTIVE_TERMS)
OBJECTIVE_TABLE = (
    Objective("max_height", "the highest peak of the centre of mass"),
    Objective("height_at_bar", "the highest centre of mass over the bar at optimisation.bar_x",
              ("bar_x",)),
    Objective("min_work", "the least positive joint work that reaches "
                          "optimisation.target_height", ("target_height",)),
    Objective("bar_clearance", "the highest bar every body point passes above after release "
                               "(posture frozen), at optimisation.bar_x or anywhere in the bar "
                               "zone"),
)
OBJECTIVES = tuple(o.name for o in OBJECTIVE_TABLE)

S = Setting
#: [simulation]
SIMULATION = (
    S("release_chord_ratio", 0.99, "", words="chord ratio at release", rng=dict(gt=0, le=1)),
    S("release_time", None, "s", words="release time", rng=dict(gt=0)),
    S("t_max", 2.5, "s", words="longest simulated pole-support phase", rng=dict(gt=0)),
    S("method", "idas", kind="choice", choices=SIMULATION_METHODS),
    S("rk4_step", 0.02, "s", words="RK4 step (thesis 6.3)", rng=dict(gt=0)),
    S("rtol", 1e-10, words="IDAS relative tolerance", rng=dict(gt=0)),
    S("atol", 1e-10, words="IDAS absolute tolerance", rng=dict(gt=0)),
    S("output_rate", 500.0, "Hz", words="output samples per second", rng=dict(gt=0)),
    S("compiled", False, kind="bool", words="IDAS with compiled functions"),
)

#: [limits] of the optimiser. Per-joint rows: joints k >= 3 default to the shoulder (k = 2).
LIMITS = (
    S("M{k}_max", (500.0, 500.0), "N m", "per_joint", "torque", dict(gt=0)),
    S("dM{k}_max", (5000.0, 5000.0), "N m/s", "per_joint", "torque rate", dict(gt=0)),
    S("omega_max", 10.0, "rad/s", words="angular velocity", rng=dict(gt=0)),
    S("M{k}_omega0", (20.0, 15.0), "rad/s", "per_joint",
      "torque above its torque-velocity limit", dict(gt=0)),
    S("theta_min", -0.5, "rad", "joint_range", "joint angle"),
    S("theta_max", 3.6, "rad", "joint_range", "joint angle"),
    S("beta_min", -0.8, "rad", words="wrist angle change from take-off"),
    S("beta_max", 0.8, "rad", words="wrist angle change from take-off"),
    S("pole_moment_max", 3000.0, "N m", words="largest pole bending moment", rng=dict(gt=0)),
    S("pole_force_max", 4000.0, "N", words="pole normal force", rng=dict(gt=0)),
    S("Rn_min", 50.0, "N", words="pole normal force", rng=dict(ge=0)),
    S("ground_clearance", 0.0, "m", words="lowest body point above ground", rng=dict(ge=0)),
    S("release_pole_angle_max", 0.35, "rad", words="pole angle from vertical at release",
      rng=dict(gt=0)),
    S("release_phi_max", 0.6, "rad", words="arm angle at release", rng=dict(gt=0)),
    S("release_body_min", 2.4, "rad", words="body angle at release (inverted)"),
    S("bar_x_min", BAR_ZONE[0], "m", words="peak position (bar zone)"),
    S("bar_x_max", BAR_ZONE[1], "m", words="peak position (bar zone)"),
    S("work_fraction_max", 0.20, "", words="total positive joint work, as a fraction of the "
                                           "take-off energy", rng=dict(gt=0)),
    S("takeoff_pole_energy_max", None, "J", words="strain energy stored in the pole (and its "
      "spring) at take-off", rng=dict(ge=0)),
)

#: optional keys of [takeoff] (the state keys TAKEOFF_KEYS are required); source of the loss:
#: docs/model.md "Energy lost at the plant" (model.takeoff.plant)
TAKEOFF = (
    S("energy_loss", 0.0, "", words="fraction of the athlete's kinetic energy at take-off lost "
                                    "at the plant", rng=dict(ge=0, lt=1)),
    S("wrist_torque", None, "N m", words="wrist torque M1 at take-off (with the chord it sets "
                                         "the pole's bend and strain energy at take-off)"),
)

#: [optimisation]; bounds are required only for parameters listed in ``free``
OPTIMISATION = (
    S("mesh_intervals", 12, kind="integer", words="collocation intervals", rng=dict(ge=1)),
    S("degree", 3, kind="integer", words="collocation polynomial degree", rng=dict(ge=1, le=9)),
    S("scheme", "radau", kind="choice", choices=COLLOCATION_SCHEMES),
    S("objective", "max_height", kind="choice", choices=OBJECTIVES),
    S("bar_x", None, "m", words="bar position"),
    S("target_height", None, "m", words="target peak height above ground", rng=dict(gt=0)),
    S("free", (), kind="list", choices=FREE_PARAMETERS),
    S("stiffness_bounds", None, "N m^2", "bounds", rng=dict(gt=0)),
    S("length_bounds", None, "m", "bounds", rng=dict(gt=0)),
    S("speed_bounds", None, "m/s", "bounds", rng=dict(gt=0, le=MAX_TAKEOFF_SPEED)),
    S("angle_bounds", None, "rad", "bounds", rng=dict(gt=-1.5707963267948966,
                                                    lt=1.5707963267948966)),
    S("spring_stiffness_bounds", None, "N/m", "bounds", rng=dict(gt=0)),
    S("spring_length_bounds", None, "m", "bounds", rng=dict(gt=0)),
    S("T_min", 0.5, "s", words="shortest pole-support phase", rng=dict(gt=0)),
    S("T_max", 2.0, "s", words="longest pole-support phase", rng=dict(gt=0)),
    S("max_iter", 500, kind="integer", words="Ipopt iterations per solve", rng=dict(ge=1)),
    S("time_limit", 60.0, "s", words="wall-clock time of one optimisation run",
      rng=dict(gt=0)),
    S("verdict_max_mesh", 48, kind="integer", words="finest mesh tried before an infeasible "
      "verdict", rng=dict(ge=1)),
    S("tol", 1e-8, words="Ipopt tolerance", rng=dict(gt=0)),
    S("verify_tolerance", 0.01, "m", words="re-simulated height agreement", rng=dict(gt=0)),
    S("max_refinements", 3, kind="integer", words="mesh-refinement passes", rng=dict(ge=0)),
    S("torque_smoothing", 1e-3, "m", words="weight of the torques' smoothness term in the "
      "objective", rng=dict(ge=0)),
    S("mumps_pivtol", 1e-6, "", words="pivot tolerance of MUMPS, Ipopt's linear solver "
      "(Ipopt's default 1e-6)", rng=dict(gt=0, lt=1)),
)

ROBUST_OBJECTIVES = ("worst", "mean")
#: [optimisation.robust] (solve/robust.py, docs/optimisation.md): the perturbations of the
#: scenarios a robust optimum must survive; a perturbation of 0 is not a scenario
ROBUST = (
    S("torque_scale", 0.05, "", words="relative torque change of a scenario (each joint, then "
      "all joints, by 1 - this and 1 + this)", rng=dict(ge=0, lt=0.5)),
    S("time_shift", 0.02, "s", words="time shift of the whole torque profile (earlier and "
      "later)", rng=dict(ge=0, le=0.2)),
    S("stiffness_scale", 0.0, "", words="relative pole-stiffness change of a scenario",
      rng=dict(ge=0, lt=0.5)),
    S("speed_shift", 0.0, "m/s", words="take-off speed change of a scenario",
      rng=dict(ge=0, le=2.0)),
    S("objective", "worst", kind="choice", choices=ROBUST_OBJECTIVES,
      words="worst: the lowest height over the scenarios maximised; mean: their mean"),
)

#: [pole] described as bought (docs/pole.md); converted to length / stiffness by
#: model/pole_catalogue.py. Each is an alternative to, or a check on, pole.length / stiffness.
POLE_CATALOGUE = (
    S("catalogue_length", None, "m", words="catalogue length of the pole", rng=dict(gt=0)),
    S("grip_below_top", None, "m", words="top hand below the top of the pole", rng=dict(ge=0)),
    S("flex", None, "m", words="flex number: mid-span deflection in the flex test",
      rng=dict(gt=0)),
    S("flex_span", None, "m", words="distance between the supports of the flex test",
      rng=dict(gt=0)),
    S("flex_load", FLEX_LOAD_DEFAULT, "N", words="load hung at mid-span in the flex test",
      rng=dict(gt=0)),
    S("weight_rating", None, "kg", words="manufacturer's weight rating", rng=dict(gt=0)),
)
del S

_BY_KEY = {s.key: s for table in (SIMULATION, LIMITS, OPTIMISATION, TAKEOFF) for s in table}


def setting(key: str) -> Setting:
    """The row of a key (per-joint keys as patterns, e.g. ``"M{k}_max"``)."""
    return _BY_KEY[key]


def limit_words(key: str) -> tuple[str, str]:
    """(words, unit) of a ``[limits]`` key, for diagnostics and the report."""
    s = _BY_KEY[key]
    return s.words, s.unit


def _flat(table) -> dict:
    out = {}
    for s in table:
        if s.kind == "per_joint":
            for k, v in enumerate(s.default, 1):
                out[s.key.format(k=k)] = v
        else:
            out[s.key] = s.default
    return out


#: defaults as flat dicts (per-joint keys for joints 1 and 2; joints >= 3 as joint 2)
SIMULATION_DEFAULTS: dict[str, Any] = _flat(SIMULATION)
LIMITS_DEFAULTS: dict[str, Any] = _flat(LIMITS)
OPTIMISATION_DEFAULTS: dict[str, Any] = _flat(OPTIMISATION)
ROBUST_DEFAULTS: dict[str, Any] = _flat(ROBUST)
TAKEOFF_DEFAULTS: dict[str, Any] = _flat(TAKEOFF)
DEFAULTS: dict[str, dict[str, Any]] = {"simulation": SIMULATION_DEFAULTS,
                                       "limits": LIMITS_DEFAULTS,
                                       "optimisation": OPTIMISATION_DEFAULTS}
PER_JOINT_LIMITS = tuple(s.key for s in LIMITS if s.kind == "per_joint")


def limit_keys(n_joints: int) -> list[str]:
    """Allowed ``[limits]`` keys: the scalar ones, then the per-joint ones for joints 1..n."""
    keys = [s.key for s in LIMITS if s.kind != "per_joint"]
    for p in PER_JOINT_LIMITS:
        keys += [p.format(k=j) for j in range(1, n_joints + 1)]
    return keys


TAKEOFF_KEYS = ("x", "y", "phi", "theta", "vx", "vy", "dphi", "dtheta")
