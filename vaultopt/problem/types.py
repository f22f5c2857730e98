"""The validated problem: athlete, pole, take-off, torques and the settings of each section.

Frozen dataclasses; build them with :func:`vaultopt.problem.load_problem` or
:func:`vaultopt.problem.problem_from_dict`, which validate (direct construction does not).
Units: SI and radians throughout (docs/problem-format.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vaultopt.model.athlete import Segment, hand_position as _hands
from vaultopt.model.pole import PoleProperties
from vaultopt.model.pole_catalogue import PoleCatalogue
from vaultopt.model.takeoff import plant, speed_angle
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.tables import (LIMITS, LIMITS_DEFAULTS, OPTIMISATION_DEFAULTS, ROBUST_DEFAULTS,
                                     SIMULATION_DEFAULTS, TAKEOFF_DEFAULTS)
from vaultopt.problem.toml_writer import dumps_toml, problem_dict


@dataclass(frozen=True)
class Athlete:
    """Chain of segments from the hands outwards: segments[0] = arms (proximal end = hands),
    segments[1] = torso+head+legs (proximal end = shoulder), further segments continue the chain."""

    segments: tuple[Segment, ...]
    #: (mass kg, height m, model) when the segments were built from body mass and height
    #: ([athlete] mass, height, model; model.anthropometry), else None; not part of equality
    anthropometry: tuple | None = field(default=None, compare=False)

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
    vx, vy (m/s), dphi, dtheta (rad/s): their rates (dtheta shaped like theta), before the plant;
    energy_loss (-): the fraction of the kinetic energy lost at the plant
    (:func:`vaultopt.model.takeoff.plant`; 0, the thesis, by default); wrist_torque (N m): the
    wrist torque M1 at take-off, part of the take-off state because with the chord it fixes the
    pole's bend and strain energy (None: :attr:`Problem.takeoff_wrist_torque` decides).
    """

    x: float
    y: float
    phi: float
    theta: float | tuple[float, ...]
    vx: float
    vy: float
    dphi: float
    dtheta: float | tuple[float, ...]
    energy_loss: float = TAKEOFF_DEFAULTS["energy_loss"]
    wrist_torque: float | None = TAKEOFF_DEFAULTS["wrist_torque"]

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
        """Generalised velocities (vx, vy, dphi, dtheta...) as a float array, before the
        plant (as given)."""
        return np.array([self.vx, self.vy, self.dphi, *self.dthetas], dtype=float)

    @property
    def qd_after_plant(self) -> np.ndarray:
        """The generalised velocities after the plant: ``qd`` × sqrt(1 − energy_loss)
        (:func:`vaultopt.model.takeoff.plant`)."""
        return np.asarray(plant(self.qd, self.energy_loss), dtype=float)

    @property
    def speed(self) -> float:
        """|v| (m/s) of the arms' centre of mass."""
        return float(speed_angle(self.vx, self.vy)[0])

    @property
    def angle(self) -> float:
        """Direction (rad) of the arms' CoM velocity above the horizontal, in the direction of
        travel (-X): ``atan2(vy, -vx)``. This is the quantity of ``optimisation.angle_bounds``."""
        return float(speed_angle(self.vx, self.vy)[1])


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
    ground_clearance: float = LIMITS_DEFAULTS["ground_clearance"]
    release_pole_angle_max: float = LIMITS_DEFAULTS["release_pole_angle_max"]
    release_phi_max: float = LIMITS_DEFAULTS["release_phi_max"]
    release_body_min: float = LIMITS_DEFAULTS["release_body_min"]
    bar_x_min: float = LIMITS_DEFAULTS["bar_x_min"]
    bar_x_max: float = LIMITS_DEFAULTS["bar_x_max"]
    work_fraction_max: float = LIMITS_DEFAULTS["work_fraction_max"]
    takeoff_pole_energy_max: float | None = LIMITS_DEFAULTS["takeoff_pole_energy_max"]

    @classmethod
    def default(cls, n_joints: int = 2) -> "Limits":
        """The defaults of LIMITS_DEFAULTS for n_joints joints (joints >= 3 as the shoulder)."""
        return cls(**{s.key.replace("{k}", ""): tuple(s.default[min(k, 2) - 1]
                                                      for k in range(1, n_joints + 1))
                      for s in LIMITS if s.kind == "per_joint"})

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
class Robust:
    """[optimisation.robust]: the perturbations of a robust optimum's scenarios
    (solve/robust.py): torque scale (-), time shift (s), stiffness scale (-), take-off speed
    shift (m/s), and the objective over the scenarios ("worst" or "mean")."""

    torque_scale: float = ROBUST_DEFAULTS["torque_scale"]
    time_shift: float = ROBUST_DEFAULTS["time_shift"]
    stiffness_scale: float = ROBUST_DEFAULTS["stiffness_scale"]
    speed_shift: float = ROBUST_DEFAULTS["speed_shift"]
    objective: str = ROBUST_DEFAULTS["objective"]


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
    spring_stiffness_bounds: tuple[float, float] | None = \
        OPTIMISATION_DEFAULTS["spring_stiffness_bounds"]
    spring_length_bounds: tuple[float, float] | None = OPTIMISATION_DEFAULTS["spring_length_bounds"]
    T_min: float = OPTIMISATION_DEFAULTS["T_min"]
    T_max: float = OPTIMISATION_DEFAULTS["T_max"]
    max_iter: int = OPTIMISATION_DEFAULTS["max_iter"]
    time_limit: float = OPTIMISATION_DEFAULTS["time_limit"]
    verdict_max_mesh: int = OPTIMISATION_DEFAULTS["verdict_max_mesh"]
    tol: float = OPTIMISATION_DEFAULTS["tol"]
    verify_tolerance: float = OPTIMISATION_DEFAULTS["verify_tolerance"]
    max_refinements: int = OPTIMISATION_DEFAULTS["max_refinements"]
    torque_smoothing: float = OPTIMISATION_DEFAULTS["torque_smoothing"]
    mumps_pivtol: float = OPTIMISATION_DEFAULTS["mumps_pivtol"]
    #: [optimisation.robust] (None: the plain optimum, one scenario)
    robust: Robust | None = None


@dataclass(frozen=True)
class Problem:
    """A validated problem. ``path`` (the file, or "<dict>"), ``source_text`` (the TOML text,
    None when built from a dict) and ``torques_file`` are not part of equality.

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
    #: the CSV file of ``[torques] file``, as read (None: torques inline or none)
    torques_file: str | None = field(default=None, compare=False, repr=False)
    #: the pole as bought, when [pole] described it so (flex test, catalogue length): the
    #: conversion to ``pole`` (model/pole_catalogue.py); ``to_dict`` writes the converted pole
    pole_catalogue: PoleCatalogue | None = field(default=None, compare=False, repr=False)

    @property
    def input_files(self) -> tuple[str, ...]:
        """The files this problem was read from: the problem file and its torques file (none
        for a problem built from a dict)."""
        return tuple(f for f in (self.path, self.torques_file)
                     if f is not None and not f.startswith("<"))

    @property
    def n_joints(self) -> int:
        return self.athlete.n_joints

    @property
    def takeoff_state(self) -> np.ndarray:
        """The take-off state x0 = (q, qd) of the simulator and the optimiser: where the pole
        phase starts, after the plant (``[takeoff] energy_loss``; equal to
        :attr:`takeoff_state_before_plant` without a loss)."""
        return np.concatenate([self.takeoff.q, self.takeoff.qd_after_plant])

    @property
    def takeoff_state_before_plant(self) -> np.ndarray:
        """The take-off state (q, qd) as the problem file gives it, before the plant."""
        return np.concatenate([self.takeoff.q, self.takeoff.qd])

    @property
    def takeoff_wrist_torque(self) -> float:
        """The wrist torque M1 (N m) at take-off, which every optimum starts with: ``[takeoff]
        wrist_torque``, else the [torques] profile's M1 at t = 0, else 0. With the take-off
        chord it fixes the pole's bend, so the pole's strain energy at take-off is part of the
        given take-off, not a choice of the optimiser (docs/optimisation.md, "The pole's energy
        at take-off")."""
        return takeoff_wrist_torque(self.takeoff, self.torques)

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
        return problem_dict(self)

    def to_toml(self) -> str:
        """The problem as TOML text; ``load_problem`` of it gives an equal problem."""
        return dumps_toml(self.to_dict())


def takeoff_wrist_torque(takeoff: Takeoff, torques: TorqueProfile | None) -> float:
    """The wrist torque M1 (N m) at take-off: ``[takeoff] wrist_torque``, else the [torques]
    profile's M1 at t = 0, else 0 (:attr:`Problem.takeoff_wrist_torque`)."""
    if takeoff.wrist_torque is not None:
        return float(takeoff.wrist_torque)
    if torques is not None:
        return float(torques.value(0.0)[0])
    return 0.0


def hand_position(athlete: Athlete, takeoff: Takeoff) -> tuple[float, float]:
    """Hands (pole top) at take-off (m): the arms' CoM + com1 (sin phi, cos phi) (deviation D1)."""
    return _hands(athlete.segments[0], takeoff.x, takeoff.y, takeoff.phi)
