"""Problem files: load and validate a vault set-up (TOML, SI units, radians).

A problem file describes one pole-vault case: the athlete (a chain of rigid segments, the first
one being the arms), the pole, the take-off state, an optional hand-tuned torque profile and the
settings of the simulator and the optimiser. The format is documented key by key in
``docs/problem-format.md``; the defaults of the optional sections live in the module-level dicts
``SIMULATION_DEFAULTS``, ``LIMITS_DEFAULTS`` and ``OPTIMISATION_DEFAULTS`` (one place, to tune).

This module is pure I/O and validation: nothing here integrates or optimises. Every problem in a
file raises :class:`ProblemError` (a ``ValueError``) with a one-line message naming the file, the
dotted key and what is wrong, e.g. ``problems/x.toml: pole.stiffness: must be > 0 (got -5.0)``.
Only the first error found is reported. List indices in keys are 0-based
(``athlete.segments[1]`` is the second segment).

Geometry used for validation (thesis eq. 4.3 with erratum 1): the hands (pole top) are at
``(x + c1 sin(phi), y + c1 cos(phi))`` with (x, y) the arms' centre of mass and c1 the first
segment's ``com``; the take-off chord is their distance from the pin at the origin (erratum 9).
"""
from __future__ import annotations

import csv
import datetime
import difflib
import json
import math
import numbers
import os
import sys
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .athlete import Segment
from .pole import PoleProperties

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "ProblemError", "Segment", "Athlete", "Takeoff", "TorqueProfile", "Simulation", "Limits",
    "Optimisation", "Problem", "PoleProperties", "load_problem", "problem_from_dict",
    "load_torques_csv", "save_torques_csv", "hand_position",
    "SIMULATION_DEFAULTS", "LIMITS_DEFAULTS", "OPTIMISATION_DEFAULTS", "DEFAULTS",
    "SIMULATION_METHODS", "COLLOCATION_SCHEMES", "OBJECTIVES", "FREE_PARAMETERS",
]

# ============================================================================ defaults (tune here)
SIMULATION_METHODS = ("idas", "rk4")
COLLOCATION_SCHEMES = ("radau", "legendre")
OBJECTIVES = ("max_height", "height_at_bar", "min_work")
FREE_PARAMETERS = ("stiffness", "length", "speed", "angle")

#: [simulation]; None = "not set". Sources in docs/problem-format.md.
SIMULATION_DEFAULTS: dict[str, Any] = {
    "release_chord_ratio": 0.99,   # -, release when chord >= this * L
    "release_time": None,          # s, release at this time instead (None: chord criterion)
    "t_max": 2.5,                  # s, hard stop of the pole-support phase
    "method": "idas",              # "idas" (adaptive DAE/ODE) or "rk4" (thesis 4.6)
    "rk4_step": 0.02,              # s, thesis 6.3
    "rtol": 1e-10,                 # -, idas relative tolerance
    "atol": 1e-10,                 # -, idas absolute tolerance
    "output_rate": 500.0,          # Hz, output samples per second
    "compiled": False,             # idas with compiled functions (compiled.py), cached on disk
}

#: [limits] of the optimiser. Per-joint keys (M<k>_max, dM<k>_max, M<k>_omega0) exist for
#: k = 1 .. number of joints; joints k >= 3 default to the shoulder (k = 2) values.
LIMITS_DEFAULTS: dict[str, Any] = {
    "M1_max": 500.0, "M2_max": 500.0,          # N m, thesis 4.3.2 (McGinnis & Bergman 1986)
    "dM1_max": 5000.0, "dM2_max": 5000.0,      # N m/s, ~0.1 s from zero to full torque
    "omega_max": 10.0,                         # rad/s, bound on |dphi|, |dtheta|, |dbeta|
    "M1_omega0": 20.0, "M2_omega0": 15.0,      # rad/s, Hill concentric torque -> 0 at this speed
    "theta_min": -0.5, "theta_max": 3.6,       # rad, shoulder (inter-segment joint) range
    "beta_min": -0.8, "beta_max": 0.8,         # rad, wrist angle change from its take-off value
    "pole_moment_max": 3000.0,                 # N m, largest internal bending moment
    "pole_force_max": 4000.0,                  # N, axial (normal) force
    "Rn_min": 50.0,                            # N, the pole keeps pushing on the box
    "chord_margin": 0.0,                       # - (fraction of L), margin to compressive range
    "ground_clearance": 0.0,                   # m above ground for hands, shoulder, CoM
    "release_chord_min": 0.97,                 # -, chord / L at release
    "release_pole_angle_max": 0.35,            # rad, pole chord from vertical at release
    "release_phi_max": 0.6,                    # rad, |phi| at release
    "release_body_min": 2.4,                   # rad, phi + theta at release (body inverted)
    "bar_x_min": -0.80, "bar_x_max": 0.0,      # m, bar zone (erratum 9)
    "work_fraction_max": 0.20,                 # -, positive joint work / take-off energy
}

#: [optimisation]; None = "not set" (bounds are required only for parameters listed in `free`).
OPTIMISATION_DEFAULTS: dict[str, Any] = {
    "mesh_intervals": 12,          # -, collocation intervals (refined where needed)
    "degree": 3,                   # -, collocation polynomial degree
    "scheme": "radau",             # "radau" | "legendre"
    "objective": "max_height",     # "max_height" | "height_at_bar" | "min_work"
    "bar_x": None,                 # m, bar position (required for height_at_bar)
    "target_height": None,         # m above ground (required for min_work)
    "free": (),                    # subset of FREE_PARAMETERS
    "stiffness_bounds": None,      # (N m^2, N m^2)
    "length_bounds": None,         # (m, m)
    "speed_bounds": None,          # (m/s, m/s), take-off speed of the arms' CoM
    "angle_bounds": None,          # (rad, rad), take-off velocity direction above horizontal
    "T_min": 0.5,                  # s, shortest pole-support phase
    "T_max": 2.0,                  # s, longest pole-support phase
    "max_iter": 3000,              # -, Ipopt iterations
    "tol": 1e-8,                   # -, Ipopt tolerance
    "verify_tolerance": 0.01,      # m, re-simulation must reproduce the height to this
    "max_refinements": 3,          # -, mesh-refinement passes
}

DEFAULTS: dict[str, dict[str, Any]] = {
    "simulation": SIMULATION_DEFAULTS,
    "limits": LIMITS_DEFAULTS,
    "optimisation": OPTIMISATION_DEFAULTS,
}

_PER_JOINT_LIMITS = ("M{k}_max", "dM{k}_max", "M{k}_omega0")


# ============================================================================ errors
class ProblemError(ValueError):
    """An invalid or unreadable problem (or torque CSV) file.

    ``str(err)`` is one line ``"<file>: <key>: <reason>"`` (``"<file>: <reason>"`` for file-level
    errors such as a missing file or a TOML syntax error). The parts are kept as attributes
    ``file``, ``key`` (dotted path or None) and ``reason``.
    """

    def __init__(self, file: str, key: str | None, reason: str):
        self.file, self.key, self.reason = file, key, _one_line(reason)
        msg = f"{file}: {key}: {self.reason}" if key else f"{file}: {self.reason}"
        super().__init__(msg)


class _Bad(Exception):
    """Internal: an error at a key, before the file name is known."""

    def __init__(self, key: str | None, reason: str):
        super().__init__(key, reason)
        self.key, self.reason = key, reason


def _one_line(s: str) -> str:
    return " ".join(str(s).split())


def _short(s: str, n: int = 60) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


def _describe(v: Any) -> str:
    """TOML-flavoured type and value of v for messages."""
    if isinstance(v, (bool, np.bool_)):
        return f"boolean {'true' if v else 'false'}"
    if isinstance(v, str):
        return f"string {_short(repr(v))}"
    if isinstance(v, numbers.Integral):
        return f"integer {int(v)}"
    if isinstance(v, numbers.Real):
        return f"float {float(v)!r}"
    if isinstance(v, Mapping):
        return "table"
    if isinstance(v, (list, tuple, np.ndarray)):
        return f"array {_short(repr(list(v)))}"
    if isinstance(v, (datetime.date, datetime.time)):
        return f"datetime {v.isoformat()}"
    return type(v).__name__


def _fmt(x: float) -> str:
    return f"{x:g}"


# ============================================================================ dataclasses
@dataclass(frozen=True)
class Athlete:
    """Chain of segments from the hands outwards: segments[0] = arms (proximal end = hands),
    segments[1] = torso+head+legs (proximal end = shoulder), further segments continue the chain."""

    segments: tuple[Segment, ...]

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def n_joints(self) -> int:
        """Actuated joints: the wrist (hands on the pole) plus one between each pair of segments."""
        return len(self.segments)

    @property
    def mass(self) -> float:
        """Total mass (kg)."""
        return float(sum(s.mass for s in self.segments))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.segments)


@dataclass(frozen=True)
class Takeoff:
    """State at take-off (thesis table 6.2).

    x, y (m): arms' centre of mass; phi (rad): arms from vertical (positive clockwise, towards
    the runway when the athlete faces -X); theta (rad): each following segment relative to the
    previous one, a float for 2 segments, a tuple (one per inter-segment joint) for more;
    vx, vy (m/s), dphi, dtheta (rad/s): their rates (dtheta shaped like theta).
    """

    x: float
    y: float
    phi: float
    theta: float | tuple[float, ...]
    vx: float
    vy: float
    dphi: float
    dtheta: float | tuple[float, ...]

    @property
    def thetas(self) -> tuple[float, ...]:
        return self.theta if isinstance(self.theta, tuple) else (self.theta,)

    @property
    def dthetas(self) -> tuple[float, ...]:
        return self.dtheta if isinstance(self.dtheta, tuple) else (self.dtheta,)

    @property
    def q(self) -> np.ndarray:
        """Generalised coordinates (x, y, phi, theta...) as a float array."""
        return np.array([self.x, self.y, self.phi, *self.thetas], dtype=float)

    @property
    def qd(self) -> np.ndarray:
        """Generalised velocities (vx, vy, dphi, dtheta...) as a float array."""
        return np.array([self.vx, self.vy, self.dphi, *self.dthetas], dtype=float)

    @property
    def speed(self) -> float:
        """|v| (m/s) of the arms' centre of mass."""
        return math.hypot(self.vx, self.vy)

    @property
    def angle(self) -> float:
        """Direction (rad) of the arms' CoM velocity above the horizontal, in the direction of
        travel (-X): ``atan2(vy, -vx)``. This is the quantity of ``optimisation.angle_bounds``."""
        return math.atan2(self.vy, -self.vx)


@dataclass(frozen=True, eq=False)
class TorqueProfile:
    """Piecewise-linear joint torques.

    time (s): shape (n_knots,), strictly increasing, >= 0. M (N m): shape (n_knots, n_joints),
    column k-1 is M<k> (M1 wrist, M2 shoulder, ...). Both arrays are stored read-only.
    Direct construction only checks shapes; the loaders validate values.
    """

    time: np.ndarray
    M: np.ndarray

    def __post_init__(self):
        t = np.array(self.time, dtype=float).reshape(-1)
        m = np.array(self.M, dtype=float)
        if m.ndim == 1:
            m = m.reshape(-1, 1)
        if m.ndim != 2 or m.shape[0] != t.shape[0] or t.shape[0] == 0:
            raise ValueError(f"TorqueProfile: M must have shape (n_knots, n_joints) with "
                             f"n_knots = len(time) >= 1 (got time {t.shape}, M {m.shape})")
        t.flags.writeable = False
        m.flags.writeable = False
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "M", m)

    @property
    def n_knots(self) -> int:
        return self.time.shape[0]

    @property
    def n_joints(self) -> int:
        return self.M.shape[1]

    @property
    def M1(self) -> np.ndarray:
        """Wrist torque at the knots (N m)."""
        return self.M[:, 0]

    @property
    def M2(self) -> np.ndarray:
        """Shoulder torque at the knots (N m)."""
        return self.M[:, 1]

    def value(self, t) -> np.ndarray:
        """Torques at time(s) t (s): linear between knots, held constant before the first and
        after the last knot. Scalar t -> shape (n_joints,); array t -> shape t.shape + (n_joints,)."""
        ta = np.asarray(t, dtype=float)
        return np.stack([np.interp(ta, self.time, self.M[:, j]) for j in range(self.n_joints)],
                        axis=-1)

    def __eq__(self, other):
        if not isinstance(other, TorqueProfile):
            return NotImplemented
        return (self.time.shape == other.time.shape and self.M.shape == other.M.shape
                and bool(np.array_equal(self.time, other.time))
                and bool(np.array_equal(self.M, other.M)))

    def __hash__(self):
        return hash((self.time.tobytes(), self.M.shape, self.M.tobytes()))

    def __repr__(self):
        return (f"TorqueProfile(n_knots={self.n_knots}, n_joints={self.n_joints}, "
                f"time=[{self.time[0]:g} .. {self.time[-1]:g}] s)")


@dataclass(frozen=True)
class Simulation:
    """[simulation]: release_chord_ratio (-), release_time (s or None), t_max (s), method,
    rk4_step (s), rtol, atol (-), output_rate (Hz), compiled (bool). See
    docs/problem-format.md."""

    release_chord_ratio: float = SIMULATION_DEFAULTS["release_chord_ratio"]
    release_time: float | None = SIMULATION_DEFAULTS["release_time"]
    t_max: float = SIMULATION_DEFAULTS["t_max"]
    method: str = SIMULATION_DEFAULTS["method"]
    rk4_step: float = SIMULATION_DEFAULTS["rk4_step"]
    rtol: float = SIMULATION_DEFAULTS["rtol"]
    atol: float = SIMULATION_DEFAULTS["atol"]
    output_rate: float = SIMULATION_DEFAULTS["output_rate"]
    compiled: bool = SIMULATION_DEFAULTS["compiled"]


@dataclass(frozen=True)
class Limits:
    """[limits] of the optimiser. Per-joint torque limits are tuples indexed by joint
    (index 0 = M1 wrist, 1 = M2 shoulder, ...): M_max (N m), dM_max (N m/s), M_omega0 (rad/s).
    theta_min/theta_max (rad) are floats (same for every inter-segment joint) or tuples (one per
    joint). Other fields as in LIMITS_DEFAULTS; units in docs/problem-format.md."""

    M_max: tuple[float, ...]
    dM_max: tuple[float, ...]
    M_omega0: tuple[float, ...]
    omega_max: float = LIMITS_DEFAULTS["omega_max"]
    theta_min: float | tuple[float, ...] = LIMITS_DEFAULTS["theta_min"]
    theta_max: float | tuple[float, ...] = LIMITS_DEFAULTS["theta_max"]
    beta_min: float = LIMITS_DEFAULTS["beta_min"]
    beta_max: float = LIMITS_DEFAULTS["beta_max"]
    pole_moment_max: float = LIMITS_DEFAULTS["pole_moment_max"]
    pole_force_max: float = LIMITS_DEFAULTS["pole_force_max"]
    Rn_min: float = LIMITS_DEFAULTS["Rn_min"]
    chord_margin: float = LIMITS_DEFAULTS["chord_margin"]
    ground_clearance: float = LIMITS_DEFAULTS["ground_clearance"]
    release_chord_min: float = LIMITS_DEFAULTS["release_chord_min"]
    release_pole_angle_max: float = LIMITS_DEFAULTS["release_pole_angle_max"]
    release_phi_max: float = LIMITS_DEFAULTS["release_phi_max"]
    release_body_min: float = LIMITS_DEFAULTS["release_body_min"]
    bar_x_min: float = LIMITS_DEFAULTS["bar_x_min"]
    bar_x_max: float = LIMITS_DEFAULTS["bar_x_max"]
    work_fraction_max: float = LIMITS_DEFAULTS["work_fraction_max"]

    @classmethod
    def default(cls, n_joints: int = 2) -> "Limits":
        """The defaults of LIMITS_DEFAULTS for n_joints joints."""
        return _parse_limits(None, n_joints)

    M1_max = property(lambda self: self.M_max[0], doc="wrist torque bound (N m)")
    M2_max = property(lambda self: self.M_max[1], doc="shoulder torque bound (N m)")
    dM1_max = property(lambda self: self.dM_max[0], doc="wrist torque-rate bound (N m/s)")
    dM2_max = property(lambda self: self.dM_max[1], doc="shoulder torque-rate bound (N m/s)")
    M1_omega0 = property(lambda self: self.M_omega0[0], doc="wrist Hill zero-torque speed (rad/s)")
    M2_omega0 = property(lambda self: self.M_omega0[1],
                         doc="shoulder Hill zero-torque speed (rad/s)")

    def theta_range(self, j: int = 0) -> tuple[float, float]:
        """(min, max) (rad) of inter-segment joint j (0 = shoulder)."""
        lo = self.theta_min[j] if isinstance(self.theta_min, tuple) else self.theta_min
        hi = self.theta_max[j] if isinstance(self.theta_max, tuple) else self.theta_max
        return lo, hi


@dataclass(frozen=True)
class Optimisation:
    """[optimisation]: collocation mesh and scheme, objective, free design parameters and their
    bounds, phase-duration bounds (s), solver settings. See docs/problem-format.md."""

    mesh_intervals: int = OPTIMISATION_DEFAULTS["mesh_intervals"]
    degree: int = OPTIMISATION_DEFAULTS["degree"]
    scheme: str = OPTIMISATION_DEFAULTS["scheme"]
    objective: str = OPTIMISATION_DEFAULTS["objective"]
    bar_x: float | None = OPTIMISATION_DEFAULTS["bar_x"]
    target_height: float | None = OPTIMISATION_DEFAULTS["target_height"]
    free: tuple[str, ...] = OPTIMISATION_DEFAULTS["free"]
    stiffness_bounds: tuple[float, float] | None = OPTIMISATION_DEFAULTS["stiffness_bounds"]
    length_bounds: tuple[float, float] | None = OPTIMISATION_DEFAULTS["length_bounds"]
    speed_bounds: tuple[float, float] | None = OPTIMISATION_DEFAULTS["speed_bounds"]
    angle_bounds: tuple[float, float] | None = OPTIMISATION_DEFAULTS["angle_bounds"]
    T_min: float = OPTIMISATION_DEFAULTS["T_min"]
    T_max: float = OPTIMISATION_DEFAULTS["T_max"]
    max_iter: int = OPTIMISATION_DEFAULTS["max_iter"]
    tol: float = OPTIMISATION_DEFAULTS["tol"]
    verify_tolerance: float = OPTIMISATION_DEFAULTS["verify_tolerance"]
    max_refinements: int = OPTIMISATION_DEFAULTS["max_refinements"]


@dataclass(frozen=True)
class Problem:
    """A validated problem. ``path`` (the file, or "<dict>") and ``source_text`` (the TOML text,
    None when built from a dict) are not part of equality.

    To change a problem and re-validate it, edit ``problem.to_dict()`` and call
    ``problem_from_dict``; ``dataclasses.replace`` does not validate.
    """

    name: str
    description: str
    athlete: Athlete
    pole: PoleProperties
    takeoff: Takeoff
    torques: TorqueProfile | None
    simulation: Simulation
    limits: Limits
    optimisation: Optimisation
    path: str = field(default="<dict>", compare=False)
    source_text: str | None = field(default=None, compare=False, repr=False)

    @property
    def n_joints(self) -> int:
        return self.athlete.n_joints

    @property
    def takeoff_hands(self) -> tuple[float, float]:
        """Hands (pole top) at take-off (m)."""
        return hand_position(self.athlete, self.takeoff)

    @property
    def takeoff_chord(self) -> float:
        """Distance (m) from the pin (origin) to the hands at take-off."""
        return math.hypot(*self.takeoff_hands)

    @property
    def takeoff_chord_ratio(self) -> float:
        """Take-off chord / pole length (-)."""
        return self.takeoff_chord / self.pole.length

    def to_dict(self) -> dict:
        """The problem as a TOML-shaped dict (all sections, defaults filled in, unset optional
        keys omitted); ``problem_from_dict(p.to_dict()) == p``."""
        return _to_dict(self)

    def to_toml(self) -> str:
        """The problem as TOML text; ``load_problem`` of it gives an equal problem."""
        return _dumps_toml(self.to_dict())


def hand_position(athlete: Athlete, takeoff: Takeoff) -> tuple[float, float]:
    """Hands (m) for the take-off state: arms' CoM + com1 (sin phi, cos phi) (erratum 1)."""
    c1 = athlete.segments[0].com
    return (takeoff.x + c1 * math.sin(takeoff.phi), takeoff.y + c1 * math.cos(takeoff.phi))


# ============================================================================ reading helpers
_REQUIRED = object()


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _is_array(v) -> bool:
    return isinstance(v, (list, tuple, np.ndarray))


def _number(v, key: str) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise _Bad(key, f"must be a number (got {_describe(v)})")
    x = float(v)
    if not math.isfinite(x):
        raise _Bad(key, f"must be finite (got {x})")
    return x


def _integer(v, key: str) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise _Bad(key, f"must be an integer (got {_describe(v)})")
    return int(v)


def _check_range(x, key, gt=None, ge=None, lt=None, le=None):
    if gt is not None and not x > gt:
        raise _Bad(key, f"must be > {_fmt(gt)} (got {x!r})")
    if ge is not None and not x >= ge:
        raise _Bad(key, f"must be >= {_fmt(ge)} (got {x!r})")
    if lt is not None and not x < lt:
        raise _Bad(key, f"must be < {_fmt(lt)} (got {x!r})")
    if le is not None and not x <= le:
        raise _Bad(key, f"must be <= {_fmt(le)} (got {x!r})")


class _Table:
    """A table being read: rejects unknown keys up front, then hands out checked values."""

    def __init__(self, data, key: str, allowed, what="table"):
        if not isinstance(data, Mapping):
            raise _Bad(key or None, f"must be a {what} (got {_describe(data)})")
        self.data, self.key = data, key
        allowed = list(allowed)
        for k in data:
            if k not in allowed:
                hint = difflib.get_close_matches(str(k), allowed, n=1)
                raise _Bad(_join(key, str(k)),
                           "unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else ""))

    def k(self, name: str) -> str:
        return _join(self.key, name)

    def __contains__(self, name):
        return name in self.data

    def _get(self, name, default):
        if name in self.data:
            return True, self.data[name]
        if default is _REQUIRED:
            raise _Bad(self.k(name), "required key missing")
        return False, default

    def number(self, name, default=_REQUIRED, **rng):
        present, v = self._get(name, default)
        if not present:
            return v
        x = _number(v, self.k(name))
        _check_range(x, self.k(name), **rng)
        return x

    def integer(self, name, default=_REQUIRED, **rng):
        present, v = self._get(name, default)
        if not present:
            return v
        x = _integer(v, self.k(name))
        _check_range(x, self.k(name), **rng)
        return x

    def string(self, name, default=_REQUIRED, nonempty=False):
        present, v = self._get(name, default)
        if not present:
            return v
        if not isinstance(v, str):
            raise _Bad(self.k(name), f"must be a string (got {_describe(v)})")
        if nonempty and not v.strip():
            raise _Bad(self.k(name), "must not be empty")
        return v

    def boolean(self, name, default=_REQUIRED):
        present, v = self._get(name, default)
        if not present:
            return v
        if not isinstance(v, (bool, np.bool_)):
            raise _Bad(self.k(name), f"must be true or false (got {_describe(v)})")
        return bool(v)

    def choice(self, name, options, default=_REQUIRED):
        v = self.string(name, default)
        if v not in options:
            opts = ", ".join(f"'{o}'" for o in options)
            raise _Bad(self.k(name), f"must be one of {opts} (got {v!r})")
        return v

    def array(self, name, default=_REQUIRED):
        present, v = self._get(name, default)
        if not present:
            return v
        if not _is_array(v):
            raise _Bad(self.k(name), f"must be an array (got {_describe(v)})")
        return list(v)

    def numbers(self, name, default=_REQUIRED, min_len=0, **rng) -> tuple[float, ...] | Any:
        present, v = self._get(name, default)
        if not present:
            return v
        if not _is_array(v):
            raise _Bad(self.k(name), f"must be an array of numbers (got {_describe(v)})")
        out = []
        for i, e in enumerate(v):
            x = _number(e, f"{self.k(name)}[{i}]")
            _check_range(x, f"{self.k(name)}[{i}]", **rng)
            out.append(x)
        if len(out) < min_len:
            raise _Bad(self.k(name), f"must have at least {min_len} element(s) (got {len(out)})"
                       if min_len > 1 else "must not be empty")
        return tuple(out)

    def bounds(self, name, default=_REQUIRED, **rng):
        """[min, max] pair, min <= max, each within rng."""
        present, v = self._get(name, default)
        if not present:
            return v
        if not _is_array(v) or len(v) != 2:
            raise _Bad(self.k(name), f"must be an array [min, max] of 2 numbers "
                                     f"(got {_describe(v)})")
        lo, hi = (_number(e, f"{self.k(name)}[{i}]") for i, e in enumerate(v))
        _check_range(lo, f"{self.k(name)}[0]", **rng)
        _check_range(hi, f"{self.k(name)}[1]", **rng)
        if lo > hi:
            raise _Bad(self.k(name), f"min must be <= max (got [{lo!r}, {hi!r}])")
        return (lo, hi)

    def per_joint(self, name, count, default=_REQUIRED, broadcast=False):
        """A number (count == 1, or any count when broadcast) or a list of `count` numbers.
        Returns a float, or a tuple when count > 1 and a list was given."""
        present, v = self._get(name, default)
        if not present:
            return v
        if _is_array(v):
            vals = tuple(_number(e, f"{self.k(name)}[{i}]") for i, e in enumerate(v))
            if len(vals) != count:
                raise _Bad(self.k(name), f"must have {count} element(s), one per joint "
                                         f"(got {len(vals)})")
            return vals[0] if count == 1 else vals
        if count == 1 or broadcast:
            return _number(v, self.k(name))
        raise _Bad(self.k(name), f"must be an array of {count} numbers, one per joint, for "
                                 f"{count + 1} segments (got {_describe(v)})")


# ============================================================================ section parsers
_TOP_KEYS = ("name", "description", "athlete", "pole", "takeoff", "torques", "simulation",
             "limits", "optimisation")
_SEGMENT_KEYS = ("name", "mass", "inertia", "length", "com")
_POLE_KEYS = ("length", "stiffness", "axial_stiffness")
_TAKEOFF_KEYS = ("x", "y", "phi", "theta", "vx", "vy", "dphi", "dtheta")


def _section(top: _Table, name: str, required: bool):
    if name not in top:
        if required:
            raise _Bad(name, "required section missing")
        return None
    v = top.data[name]
    if not isinstance(v, Mapping):
        raise _Bad(name, f"must be a table [{name}] (got {_describe(v)})")
    return v


def _parse_athlete(d) -> Athlete:
    t = _Table(d, "athlete", ("segments",))
    segs = t.array("segments")
    if len(segs) < 2:
        raise _Bad("athlete.segments", f"must have at least 2 segments (got {len(segs)})")
    out, seen = [], set()
    for i, sd in enumerate(segs):
        key = f"athlete.segments[{i}]"
        s = _Table(sd, key, _SEGMENT_KEYS)
        name = s.string("name", nonempty=True)
        if name in seen:
            raise _Bad(s.k("name"), f"duplicate segment name {name!r}")
        seen.add(name)
        mass = s.number("mass", gt=0)
        inertia = s.number("inertia", gt=0)
        length = s.number("length", gt=0)
        com = s.number("com", gt=0)
        if not com < length:
            raise _Bad(s.k("com"), f"must be < the segment length {length!r} (got {com!r})")
        out.append(Segment(name, mass, inertia, length, com))
    return Athlete(tuple(out))


def _parse_pole(d) -> PoleProperties:
    t = _Table(d, "pole", _POLE_KEYS)
    length = t.number("length", gt=0)
    stiffness = t.number("stiffness", gt=0)
    axial = t.number("axial_stiffness", None, gt=0)
    return PoleProperties(stiffness=stiffness, length=length, axial_stiffness=axial)


def _parse_takeoff(d, n_segments: int) -> Takeoff:
    t = _Table(d, "takeoff", _TAKEOFF_KEYS)
    x, y, phi = t.number("x"), t.number("y"), t.number("phi")
    theta = t.per_joint("theta", n_segments - 1)
    vx, vy, dphi = t.number("vx"), t.number("vy"), t.number("dphi")
    dtheta = t.per_joint("dtheta", n_segments - 1)
    return Takeoff(x, y, phi, theta, vx, vy, dphi, dtheta)


def _check_times(time, key):
    time = [float(t) for t in time]
    if time[0] < 0:
        raise _Bad(key, f"must start at >= 0 (got {time[0]!r})")
    for i in range(1, len(time)):
        if not time[i] > time[i - 1]:
            raise _Bad(key, f"must be strictly increasing (element {i} = {time[i]!r} follows "
                            f"{time[i - 1]!r})")


def _parse_torques(d, n_joints: int, base_dir: str) -> TorqueProfile:
    mk = [f"M{k}" for k in range(1, n_joints + 1)]
    t = _Table(d, "torques", ["time", *mk, "file"])
    if "file" in t:
        for k in t.data:
            if k != "file":
                raise _Bad(t.k(k), "not allowed together with torques.file")
        fname = t.string("file", nonempty=True)
        path = fname if os.path.isabs(fname) else os.path.join(base_dir, fname)
        try:
            return load_torques_csv(path, n_joints=n_joints)
        except ProblemError as e:
            raise _Bad("torques.file", str(e)) from None
    time = t.numbers("time", min_len=1)
    _check_times(time, t.k("time"))
    cols = []
    for name in mk:
        m = t.numbers(name)
        if len(m) != len(time):
            raise _Bad(t.k(name), f"must have the same length as torques.time ({len(time)}) "
                                  f"(got {len(m)})")
        cols.append(m)
    return TorqueProfile(np.array(time), np.column_stack(cols))


def _parse_simulation(d) -> Simulation:
    D = SIMULATION_DEFAULTS
    t = _Table(d if d is not None else {}, "simulation", D)
    s = Simulation(
        release_chord_ratio=t.number("release_chord_ratio", D["release_chord_ratio"], gt=0, le=1),
        release_time=t.number("release_time", D["release_time"], gt=0),
        t_max=t.number("t_max", D["t_max"], gt=0),
        method=t.choice("method", SIMULATION_METHODS, D["method"]),
        rk4_step=t.number("rk4_step", D["rk4_step"], gt=0),
        rtol=t.number("rtol", D["rtol"], gt=0),
        atol=t.number("atol", D["atol"], gt=0),
        output_rate=t.number("output_rate", D["output_rate"], gt=0),
        compiled=t.boolean("compiled", D["compiled"]),
    )
    if s.release_time is not None and s.release_time > s.t_max:
        raise _Bad("simulation.release_time",
                   f"must be <= simulation.t_max ({s.t_max!r}) (got {s.release_time!r})")
    if s.rk4_step > s.t_max:
        raise _Bad("simulation.rk4_step",
                   f"must be <= simulation.t_max ({s.t_max!r}) (got {s.rk4_step!r})")
    return s


def _limit_keys(n_joints: int) -> list[str]:
    """Allowed [limits] keys: the scalar ones, then the per-joint ones for joints 1..n_joints."""
    per_joint = {p.format(k=j) for p in _PER_JOINT_LIMITS for j in (1, 2)}
    keys = [k for k in LIMITS_DEFAULTS if k not in per_joint]
    for p in _PER_JOINT_LIMITS:
        keys += [p.format(k=j) for j in range(1, n_joints + 1)]
    return keys


def _joint_default(pattern: str, k: int) -> float:
    return LIMITS_DEFAULTS[pattern.format(k=min(k, 2))]


def _parse_limits(d, n_joints: int) -> Limits:
    D = LIMITS_DEFAULTS
    t = _Table(d if d is not None else {}, "limits", _limit_keys(n_joints))

    def joint(pattern, **rng):
        return tuple(t.number(pattern.format(k=k), _joint_default(pattern, k), **rng)
                     for k in range(1, n_joints + 1))

    M_max = joint("M{k}_max", gt=0)
    dM_max = joint("dM{k}_max", gt=0)
    num = lambda name, **rng: t.number(name, D[name], **rng)  # noqa: E731
    omega_max = num("omega_max", gt=0)
    M_omega0 = joint("M{k}_omega0", gt=0)
    lim = Limits(
        M_max=M_max, dM_max=dM_max, M_omega0=M_omega0, omega_max=omega_max,
        theta_min=t.per_joint("theta_min", n_joints - 1, D["theta_min"], broadcast=True),
        theta_max=t.per_joint("theta_max", n_joints - 1, D["theta_max"], broadcast=True),
        beta_min=num("beta_min"), beta_max=num("beta_max"),
        pole_moment_max=num("pole_moment_max", gt=0),
        pole_force_max=num("pole_force_max", gt=0),
        Rn_min=num("Rn_min", ge=0),
        chord_margin=num("chord_margin", ge=0, lt=1),
        ground_clearance=num("ground_clearance", ge=0),
        release_chord_min=num("release_chord_min", gt=0, le=1),
        release_pole_angle_max=num("release_pole_angle_max", gt=0),
        release_phi_max=num("release_phi_max", gt=0),
        release_body_min=num("release_body_min"),
        bar_x_min=num("bar_x_min"), bar_x_max=num("bar_x_max"),
        work_fraction_max=num("work_fraction_max", gt=0),
    )
    for j in range(n_joints - 1):
        lo, hi = lim.theta_range(j)
        if lo > hi:
            sfx = f"[{j}]" if isinstance(lim.theta_min, tuple) or isinstance(lim.theta_max,
                                                                             tuple) else ""
            raise _Bad(f"limits.theta_min{sfx}",
                       f"must be <= limits.theta_max{sfx} (got {lo!r} > {hi!r})")
    for a, b in (("beta_min", "beta_max"), ("bar_x_min", "bar_x_max")):
        lo, hi = getattr(lim, a), getattr(lim, b)
        if lo > hi:
            raise _Bad(f"limits.{a}", f"must be <= limits.{b} (got {lo!r} > {hi!r})")
    return lim


def _parse_optimisation(d, limits: Limits, chord: float) -> Optimisation:
    D = OPTIMISATION_DEFAULTS
    t = _Table(d if d is not None else {}, "optimisation", D)
    free_raw = t.array("free", list(D["free"]))
    free = []
    for i, f in enumerate(free_raw):
        key = f"optimisation.free[{i}]"
        if not isinstance(f, str):
            raise _Bad(key, f"must be a string (got {_describe(f)})")
        if f not in FREE_PARAMETERS:
            opts = ", ".join(f"'{o}'" for o in FREE_PARAMETERS)
            raise _Bad(key, f"must be one of {opts} (got {f!r})")
        if f in free:
            raise _Bad(key, f"duplicate entry {f!r}")
        free.append(f)
    o = Optimisation(
        mesh_intervals=t.integer("mesh_intervals", D["mesh_intervals"], ge=1),
        degree=t.integer("degree", D["degree"], ge=1, le=9),
        scheme=t.choice("scheme", COLLOCATION_SCHEMES, D["scheme"]),
        objective=t.choice("objective", OBJECTIVES, D["objective"]),
        bar_x=t.number("bar_x", D["bar_x"]),
        target_height=t.number("target_height", D["target_height"], gt=0),
        free=tuple(free),
        stiffness_bounds=t.bounds("stiffness_bounds", D["stiffness_bounds"], gt=0),
        length_bounds=t.bounds("length_bounds", D["length_bounds"], gt=0),
        speed_bounds=t.bounds("speed_bounds", D["speed_bounds"], gt=0),
        angle_bounds=t.bounds("angle_bounds", D["angle_bounds"], gt=-math.pi / 2,
                              lt=math.pi / 2),
        T_min=t.number("T_min", D["T_min"], gt=0),
        T_max=t.number("T_max", D["T_max"], gt=0),
        max_iter=t.integer("max_iter", D["max_iter"], ge=1),
        tol=t.number("tol", D["tol"], gt=0),
        verify_tolerance=t.number("verify_tolerance", D["verify_tolerance"], gt=0),
        max_refinements=t.integer("max_refinements", D["max_refinements"], ge=0),
    )
    if o.T_min > o.T_max:
        raise _Bad("optimisation.T_min",
                   f"must be <= optimisation.T_max (got {o.T_min!r} > {o.T_max!r})")
    if o.objective == "height_at_bar":
        if o.bar_x is None:
            raise _Bad("optimisation.bar_x", "required when optimisation.objective is "
                                             "'height_at_bar'")
    if o.bar_x is not None and not limits.bar_x_min <= o.bar_x <= limits.bar_x_max:
        raise _Bad("optimisation.bar_x", f"must lie in [limits.bar_x_min, limits.bar_x_max] = "
                                         f"[{limits.bar_x_min!r}, {limits.bar_x_max!r}] "
                                         f"(got {o.bar_x!r})")
    if o.objective == "min_work" and o.target_height is None:
        raise _Bad("optimisation.target_height",
                   "required when optimisation.objective is 'min_work'")
    for f in o.free:
        if getattr(o, f"{f}_bounds") is None:
            raise _Bad(f"optimisation.{f}_bounds", f"required when '{f}' is in optimisation.free")
    if o.length_bounds is not None and o.length_bounds[0] < chord:
        raise _Bad("optimisation.length_bounds",
                   f"lower bound {o.length_bounds[0]!r} m is shorter than the take-off chord "
                   f"{chord:.4f} m")
    return o


def _build(d, file: str, source_text: str | None) -> Problem:
    top = _Table(d, "", _TOP_KEYS, what="table (the whole file)")
    name = top.string("name", nonempty=True)
    description = top.string("description", "")
    athlete = _parse_athlete(_section(top, "athlete", True))
    pole = _parse_pole(_section(top, "pole", True))
    takeoff = _parse_takeoff(_section(top, "takeoff", True), athlete.n_segments)
    hx, hy = hand_position(athlete, takeoff)
    chord = math.hypot(hx, hy)
    if pole.length < chord:
        raise _Bad("pole.length", f"{pole.length!r} m is shorter than the take-off chord "
                                  f"{chord:.4f} m (hands at ({hx:.4f}, {hy:.4f}) from "
                                  f"takeoff.x, takeoff.y, takeoff.phi, athlete.segments[0].com)")
    td = _section(top, "torques", False)
    base_dir = os.path.dirname(file) if not file.startswith("<") else ""
    torques = None if td is None else _parse_torques(td, athlete.n_joints, base_dir)
    simulation = _parse_simulation(_section(top, "simulation", False))
    limits = _parse_limits(_section(top, "limits", False), athlete.n_joints)
    optimisation = _parse_optimisation(_section(top, "optimisation", False), limits, chord)
    return Problem(name=name, description=description, athlete=athlete, pole=pole,
                   takeoff=takeoff, torques=torques, simulation=simulation, limits=limits,
                   optimisation=optimisation, path=file, source_text=source_text)


# ============================================================================ public loaders
def problem_from_dict(d: Mapping, path: str | os.PathLike = "<dict>", *,
                      source_text: str | None = None) -> Problem:
    """Validate a TOML-shaped dict (as from ``tomllib``) into a Problem.

    ``path`` names the source in error messages (and is the base directory of a relative
    ``torques.file``). Raises ProblemError on the first problem found. Arrays may be lists,
    tuples or numpy arrays; numbers may be Python or numpy scalars (never bool).
    """
    file = os.fspath(path)
    try:
        return _build(d, file, source_text)
    except _Bad as e:
        raise ProblemError(file, e.key, e.reason) from None


def load_problem(path: str | os.PathLike) -> Problem:
    """Read and validate a problem TOML file. Raises ProblemError (one-line message)."""
    file = os.fspath(path)
    try:
        with open(file, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ProblemError(file, None, "file not found") from None
    except OSError as e:
        raise ProblemError(file, None, f"cannot read file ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProblemError(file, None, f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProblemError(file, None, f"TOML syntax error: {e}") from None
    return problem_from_dict(d, file, source_text=text)


def _csv_header(n_joints: int) -> list[str]:
    return ["time_s"] + [f"M{k}_Nm" for k in range(1, n_joints + 1)]


def load_torques_csv(path: str | os.PathLike, n_joints: int | None = None) -> TorqueProfile:
    """Read a torque profile CSV with header ``time_s,M1_Nm,M2_Nm`` (``...,M<n>_Nm`` for n
    joints; exactly n_joints torque columns when n_joints is given). Blank lines and lines
    starting with '#' are ignored. Same validation as [torques]; errors name the file, the
    column (and line) and the problem."""
    file = os.fspath(path)
    try:
        with open(file, encoding="utf-8-sig", newline="") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise ProblemError(file, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ProblemError(file, None, f"cannot read file ({e})") from None
    rows = [(i, next(csv.reader([ln]))) for i, ln in enumerate(lines, 1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    expected = _csv_header(n_joints if n_joints is not None else 2)
    if not rows:
        raise ProblemError(file, "header", f"missing (expected {','.join(expected)!r})")
    _, header = rows[0]
    header = [h.strip() for h in header]
    nj = len(header) - 1
    ok = header == expected if n_joints is not None else nj >= 1 and header == _csv_header(nj)
    if not ok:
        raise ProblemError(file, "header", f"expected {','.join(expected)!r} "
                                           f"(got {_short(','.join(header))!r})")
    if len(rows) < 2:
        raise ProblemError(file, None, "no data rows")
    data = []
    try:
        for lineno, row in rows[1:]:
            if len(row) != len(header):
                raise _Bad(f"line {lineno}", f"expected {len(header)} values (got {len(row)})")
            vals = []
            for col, cell in zip(header, row):
                try:
                    x = float(cell)
                except ValueError:
                    raise _Bad(f"{col} (line {lineno})",
                               f"must be a number (got {_short(cell.strip())!r})") from None
                if not math.isfinite(x):
                    raise _Bad(f"{col} (line {lineno})", f"must be finite (got {x})")
                vals.append(x)
            data.append(vals)
        arr = np.array(data, dtype=float)
        _check_times(arr[:, 0], "time_s")
    except _Bad as e:
        raise ProblemError(file, e.key, e.reason) from None
    return TorqueProfile(arr[:, 0], arr[:, 1:])


def save_torques_csv(profile: TorqueProfile, path: str | os.PathLike) -> None:
    """Write a profile in the format of ``load_torques_csv`` (floats written exactly)."""
    with open(os.fspath(path), "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(_csv_header(profile.n_joints)) + "\n")
        for t, row in zip(profile.time, profile.M):
            fh.write(",".join(repr(float(v)) for v in (t, *row)) + "\n")


# ============================================================================ writing
def _to_dict(p: Problem) -> dict:
    def opt(d):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}

    out: dict[str, Any] = {"name": p.name}
    if p.description:
        out["description"] = p.description
    out["athlete"] = {"segments": [dict(name=s.name, mass=s.mass, inertia=s.inertia,
                                        length=s.length, com=s.com)
                                   for s in p.athlete.segments]}
    out["pole"] = opt({"length": p.pole.length, "stiffness": p.pole.stiffness,
                       "axial_stiffness": p.pole.axial_stiffness})
    tk = p.takeoff
    out["takeoff"] = opt({k: getattr(tk, k) for k in _TAKEOFF_KEYS})
    if p.torques is not None:
        tq = {"time": p.torques.time.tolist()}
        for k in range(p.torques.n_joints):
            tq[f"M{k + 1}"] = p.torques.M[:, k].tolist()
        out["torques"] = tq
    s = p.simulation
    out["simulation"] = opt({k: getattr(s, k) for k in SIMULATION_DEFAULTS})
    lim = p.limits
    ld: dict[str, Any] = {}
    for pat, attr in zip(_PER_JOINT_LIMITS, ("M_max", "dM_max", "M_omega0")):
        for j, v in enumerate(getattr(lim, attr)):
            ld[pat.format(k=j + 1)] = v
    for k in _limit_keys(p.n_joints):
        ld.setdefault(k, getattr(lim, k, None))
    out["limits"] = opt(ld)
    o = p.optimisation
    out["optimisation"] = opt({k: getattr(o, k) for k in OPTIMISATION_DEFAULTS})
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(e) for e in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _dumps_toml(d: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for sec, body in d.items():
        if not isinstance(body, dict):
            continue
        scalars = {k: v for k, v in body.items()
                   if not (isinstance(v, list) and v and isinstance(v[0], dict))}
        lines += ["", f"[{sec}]"] + [f"{k} = {_toml_value(v)}" for k, v in scalars.items()]
        for k, v in body.items():
            if k in scalars:
                continue
            for item in v:
                lines += ["", f"[[{sec}.{k}]]"]
                lines += [f"{ik} = {_toml_value(iv)}" for ik, iv in item.items()]
    return "\n".join(lines) + "\n"
