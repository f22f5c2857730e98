"""Every limit of a problem, checked on a simulated vault at every output sample.

The optimiser (``solve/collocation.py``) imposes its limits at the collocation points of its
mesh; a limit is a statement about the vault at every instant. :func:`check_limits` evaluates
each limit of ``problem.limits`` (``problem/tables.py`` ``LIMITS``) on a (re-)simulated
trajectory (``SimResult.columns``, the outputs of ``model.vault.VaultModel``), in the form the
NLP imposes it:

* ``M{k}_max``: abs(M_k) <= M_max, at the samples and at the knots (a linear profile's
  extremes);
* ``dM{k}_max``: abs(dM_k/dt) <= dM_max, the slope of every knot interval of the torque
  profile that starts before the release (exact);
* ``M{k}_omega0``: Hill torque-velocity, abs(M_k) <= M_max (1 - abs(w)/w0) while the joint
  shortens (M_k w > 0); lengthening, the torque bound ``M{k}_max`` applies. The NLP's pair of
  linear constraints is the same where abs(w) <= w0, which omega_max keeps;
* ``omega_max``: abs(dphi), abs(dtheta_j) and abs(dbeta);
* ``theta_min``, ``theta_max``: each inter-segment joint angle theta_j;
* ``beta_min``, ``beta_max``: the wrist angle's change from take-off, beta - beta(0);
* ``pole_moment_max``: the pole's largest internal bending moment; ``pole_force_max`` and
  ``Rn_min``: its normal force Rn;
* ``ground_clearance``: the lowest body point's height above ground;
* with a spring (``[pole.spring]``): its length against ``min_length``, where it bottoms out;
* ``takeoff_pole_energy_max``: the pole's (and spring's) strain energy at take-off (row 0);
* for a released vault, at the last row: ``release_pole_angle_max`` (abs(pole angle - pi/2)),
  ``release_phi_max`` (abs(phi)), ``release_body_min`` (the body angle, also at most pi + 0.6
  as in the NLP); ``bar_x_min``, ``bar_x_max``: x of the flight's peak (``model.flight.peak``);
  ``work_fraction_max``: the joints' positive work over the take-off energy above ground.

Joint speeds w: the wrist's dbeta/dt (``dbeta_radps``), joint k >= 2 its relative rate
(``dtheta_radps``, ``dtheta3_radps``, ...). Not limits of ``[limits]`` and so not checked here:
the release chord (``[simulation] release_chord_ratio``, the simulator's release event) and the
direction of the CoM at release (the outcomes ``thrown_back`` and ``peak_outside_bar_zone``).

Tolerance: a value beyond its bound by at most ``rel * |bound| + ABS_TOL[unit]`` is not a
violation (``rel`` = ``REL_TOL`` = 1e-6 by default), with ABS_TOL 1e-6 in N m, N m/s, N, m, rad
and rad/s and 1e-5 for the work fraction (no unit; 0.04 J of the reference take-off energy).
That is far below anything physical and above the re-simulation's own accuracy: IDAS at
rtol = atol = 1e-10 gives the states to ~1e-9 and the positive work, a quadrature of the kinked
max(-P, 0), to ~3e-6 relative (measured 2e-3 J of 671 J); torques and their rates come from the
piecewise-linear profile and are exact. One violation per limit and quantity is reported, at its
worst instant.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from vaultopt.model.athlete import joint_names
from vaultopt.model.constants import G, GROUND_Y
from vaultopt.model.flight import peak
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import state_names
from vaultopt.problem.tables import limit_words
from vaultopt.problem.types import Problem

#: relative tolerance of every check
REL_TOL = 1e-6
#: the stated tolerance of a verified optimum: a limit exceeded between the collocation points by
#: at most this fraction of its bound (plus ABS_TOL) is held (solve/optimise.py verification, the
#: report's robustness table; docs/optimisation.md). The NLP imposes its limits at its points;
#: measured excursions of the re-simulated optima between them: up to 1.2e-3 of the bound once
#: the torque-velocity limit has its margin (collocation.LIMIT_MARGINS).
VERIFY_REL = 1e-2
#: absolute tolerance per unit (see the module docstring)
ABS_TOL = {"N m": 1e-6, "N m/s": 1e-6, "rad/s": 1e-6, "rad": 1e-6, "N": 1e-6, "m": 1e-6,
           "J": 1e-6, "": 1e-5}
#: rad, the upper end of the body angle at release (as the NLP's release_body block)
RELEASE_BODY_MAX = math.pi + 0.6


@dataclass(frozen=True)
class Violation:
    """One limit broken: its worst instant.

    Parameters
    ----------
    key : str
        The ``[limits]`` key (``"M1_omega0"``, ``"omega_max"``, ``"bar_x_min"``, ...).
    quantity : str
        What is limited, in the words of ``problem/tables.py`` with the joint's name
        (``"wrist torque"``, ``"shoulder angular velocity"``).
    value : float
        Its value at the worst instant (``unit``).
    bound : float
        The limit there (``unit``; for the Hill limit it depends on the joint speed).
    time : float
        The worst instant (s); for a torque rate the start of its knot interval.
    unit : str
        SI unit of value and bound ("" for a fraction).
    limit : str
        How the bound is named in the sentence (``"the limit"``,
        ``"its torque-velocity limit"``).
    """

    key: str
    quantity: str
    value: float
    bound: float
    time: float
    unit: str
    limit: str = "the limit"

    @property
    def excess(self) -> float:
        """How far the value lies beyond the bound (``unit``, > 0)."""
        return abs(self.value - self.bound)

    @property
    def words(self) -> str:
        """The violation as a sentence in SI units, for files and logs: "wrist torque 493 N m
        above its torque-velocity limit 408 N m at t = 0.000 s"."""
        return self.sentence(readable=False)

    @property
    def readable_words(self) -> str:
        """The sentence in the units people read in reports: angles in degrees, angular speeds
        in degrees per second, the instant in ms after take-off ("wrist angular velocity
        -854°/s below the limit -573°/s at 871 ms")."""
        return self.sentence(readable=True)

    def sentence(self, readable: bool = False) -> str:
        """The violation as a sentence: SI (``readable`` False) or degrees and ms (True)."""
        side = "above" if self.value > self.bound else "below"
        when = f"at {1e3 * self.time:.0f} ms" if readable else f"at t = {self.time:.3f} s"
        if self.key == "work_fraction_max":   # a share of the take-off energy: in percent
            v, b = pair(100.0 * self.value, 100.0 * self.bound)
            return (f"positive joint work {v} % of the take-off energy, {side} the limit {b} % "
                    f"{when}")
        if self.key in ("bar_x_min", "bar_x_max"):   # checked at release, of the flight's peak
            v, b = pair(self.value, self.bound)
            where = ("short of the zone (on the box's side)" if self.value > self.bound
                     else "beyond the zone (towards the mat)")
            return (f"{self.quantity}: the flight's peak at x = {v} m, {where}, whose edge is "
                    f"at x = {b} m (the flight from the release {when})")
        if re.fullmatch(r"M\d+_omega0", self.key) and self.bound == 0.0:
            v, _ = pair(self.value, self.bound)   # "above its limit 0 N m" said nothing
            return (f"{self.quantity} {v} {self.unit} {when}, the joint turning faster than the "
                    f"speed at which the torque-velocity limit leaves it no torque")
        value, bound, unit = self.value, self.bound, self.unit
        if readable and unit in READABLE_UNITS:
            unit = READABLE_UNITS[unit]
            value, bound = math.degrees(value), math.degrees(bound)
        v, b = pair(value, bound)
        u = "" if not unit else unit if unit.startswith("°") else f" {unit}"
        return f"{self.quantity} {v}{u} {side} {self.limit} {b}{u} {when}"

    def to_dict(self) -> dict:
        """The violation as stored in a result's summary (``limit_violations``; time in s)."""
        return dict(key=self.key, quantity=self.quantity, value=self.value, bound=self.bound,
                    unit=self.unit, time_s=self.time, limit=self.limit)

    @classmethod
    def from_dict(cls, d: dict) -> "Violation":
        """The inverse of :meth:`to_dict`; null (a lost value, NaN in the file's JSON) is NaN."""
        def f(x):
            return float("nan") if x is None else float(x)
        return cls(key=d["key"], quantity=d["quantity"], value=f(d["value"]),
                   bound=f(d["bound"]), time=f(d["time_s"]), unit=d["unit"],
                   limit=d.get("limit", "the limit"))

    def __str__(self):
        return self.words


#: SI unit -> the unit of a readable sentence (values converted from radians to degrees)
READABLE_UNITS = {"rad": "°", "rad/s": "°/s"}


def _pattern(key: str) -> str:
    """The row of a per-joint key in ``LIMITS``: "M2_omega0" -> "M{k}_omega0"."""
    return re.sub(r"^(d?M)\d+_", r"\1{k}_", key)


def pair(a: float, b: float) -> tuple[str, str]:
    """a and b with enough significant digits (3 to 12) to show their difference to about two
    digits, and every digit before the decimal point: (10.06, 10) -> ("10.06", "10"),
    (493.07, 408.5) -> ("493", "408"), (-1604.2, -573) -> ("-1604", "-573")."""
    scale, diff = max(abs(a), abs(b)), abs(a - b)
    if not (math.isfinite(scale) and math.isfinite(diff)):   # a lost value (nan) or inf
        return f"{a:.3g}", f"{b:.3g}"
    d = 3 if diff == 0 or scale == 0 else int(math.ceil(math.log10(scale / diff))) + 2
    if scale >= 1.0:   # every digit before the point: "-1604", never "-1.6e+03"
        d = max(d, int(math.floor(math.log10(scale))) + 1)
    d = min(max(d, 3), 12)
    return f"{a:.{d}g}", f"{b:.{d}g}"


def check_limits(problem: Problem, sim, torques: TorqueProfile | None = None,
                 rel: float = REL_TOL) -> list[Violation]:
    """The limits of ``problem.limits`` that the simulated vault breaks, at any output sample.

    Parameters
    ----------
    problem : Problem
        Its ``limits`` and athlete (joint names, mass).
    sim : SimResult
        The simulated vault (``columns`` as ``Simulator.run`` returns them, ``released``); the
        release conditions, the bar zone and the work are checked only for a released vault.
    torques : TorqueProfile, optional
        The profile that was simulated, for the torque rates (default ``problem.torques``;
        without either, the rates are not checked).
    rel : float
        Relative tolerance (the absolute ones: ``ABS_TOL``).

    Returns
    -------
    list of Violation
        One per broken limit and quantity (its worst instant), in the order of ``LIMITS``.
    """
    lim = problem.limits
    c = sim.columns
    t = np.asarray(c["time_s"], float)
    nu = problem.n_joints
    names = joint_names(problem.athlete.segments)
    speeds = ["dbeta_radps"] + state_names(nu)[nu + 2 + 3:]   # wrist, then d theta_j
    out: list[Violation] = []

    def check(key, quantity, value, lo, hi, times, limit="the limit", unit=None):
        """Worst excess of ``value`` (array) over [lo, hi] (arrays or scalars, None: open;
        an infinite entry: no bound there)."""
        unit = limit_words(_pattern(key))[1] if unit is None else unit
        value = np.atleast_1d(np.asarray(value, float))
        if value.size == 0:   # nothing to check (a vault that stopped at take-off)
            return
        times = np.broadcast_to(np.asarray(times, float), value.shape)
        worst, where = 0.0, None
        for bound, sign in ((hi, 1.0), (lo, -1.0)):
            if bound is None:
                continue
            bnd = np.broadcast_to(np.asarray(bound, float), value.shape)
            with np.errstate(invalid="ignore"):
                ex = sign * (value - bnd) - (rel * np.abs(np.where(np.isfinite(bnd), bnd, 0.0))
                                             + ABS_TOL[unit])
            ex = np.where(np.isfinite(value), ex, np.inf)   # a lost value breaks the limit
            k = int(np.argmax(ex))
            if ex[k] > 0.0 and (where is None or ex[k] > worst):
                worst, where = ex[k], (k, bnd[k])
        if where is not None:
            k, b = where
            out.append(Violation(key, quantity, float(value[k]), float(b), float(times[k]),
                                 unit, limit))

    prof = torques if torques is not None else problem.torques
    knots = (np.zeros(0) if prof is None
             else prof.time[(prof.time <= t[-1])])
    # torque bounds, at the samples and at the knots (the extremes of a linear profile)
    for j in range(nu):
        words = limit_words("M{k}_max")[0]
        M = np.concatenate([c[f"M{j + 1}_Nm"], prof.value(knots)[..., j] if knots.size else []])
        tt = np.concatenate([t, knots])
        check(f"M{j + 1}_max", f"{names[j]} {words}", M, -lim.M_max[j], lim.M_max[j], tt)
    # torque rates: the slope of each knot interval that starts before the release
    if prof is not None and prof.n_knots >= 2:
        for j in range(nu):
            first = prof.time[:-1] < t[-1]
            dM = np.diff(prof.M[:, j]) / np.diff(prof.time)
            check(f"dM{j + 1}_max", f"{names[j]} {limit_words('dM{k}_max')[0]}", dM[first],
                  -lim.dM_max[j], lim.dM_max[j], prof.time[:-1][first])
    # Hill torque-velocity while the joint shortens (M w > 0)
    hill = limit_words("M{k}_omega0")[0]
    what, _, phrase = hill.partition(" above ")
    for j in range(nu):
        M, w = np.asarray(c[f"M{j + 1}_Nm"]), np.asarray(c[speeds[j]])
        M0, w0 = lim.M_max[j], lim.M_omega0[j]
        short = M * w > 0.0
        bound = M0 * np.maximum(1.0 - np.abs(w) / w0, 0.0)
        check(f"M{j + 1}_omega0", f"{names[j]} {what}", np.where(short, np.abs(M), 0.0),
              None, np.where(short, bound, np.inf), t, phrase or "the limit",
              limit_words("M{k}_max")[1])
    # angular velocities: the arms, the joints, the wrist
    om = lim.omega_max
    check("omega_max", "arm rotation rate", c["dphi_radps"], -om, om, t)
    for j in range(1, nu):
        check("omega_max", f"{names[j]} angular velocity", c[speeds[j]], -om, om, t)
    check("omega_max", "wrist angular velocity", c["dbeta_radps"], -om, om, t)
    # joint angles
    for j in range(1, nu):
        lo, hi = lim.theta_range(j - 1)
        q = np.asarray(c[state_names(nu)[2 + j]])
        quantity = limit_words("theta_min")[0].replace("joint", names[j])
        check("theta_min", quantity, q, lo, None, t)
        check("theta_max", quantity, q, None, hi, t)
    dbeta = np.asarray(c["beta_rad"]) - c["beta_rad"][0]
    check("beta_min", limit_words("beta_min")[0], dbeta, lim.beta_min, None, t)
    check("beta_max", limit_words("beta_max")[0], dbeta, None, lim.beta_max, t)
    # the pole and the ground
    check("pole_moment_max", limit_words("pole_moment_max")[0], c["max_bending_Nm"], None,
          lim.pole_moment_max, t)
    check("pole_force_max", limit_words("pole_force_max")[0], c["Rn_N"], None,
          lim.pole_force_max, t)
    check("Rn_min", limit_words("Rn_min")[0], c["Rn_N"], lim.Rn_min, None, t)
    if lim.takeoff_pole_energy_max is not None:
        check("takeoff_pole_energy_max", limit_words("takeoff_pole_energy_max")[0],
              np.asarray(c["E_pole_J"])[:1], None, lim.takeoff_pole_energy_max, t[:1])
    sp = problem.pole.spring
    if sp is not None and sp.min_length is not None and "spring_length_m" in c:
        check("spring.min_length", "spring length", c["spring_length_m"], sp.min_length, None,
              t, "its bottoming-out length", unit="m")
    check("ground_clearance", limit_words("ground_clearance")[0],
          np.asarray(c["lowest_y_m"]) - GROUND_Y, lim.ground_clearance, None, t)
    if not sim.released:
        return out
    # release conditions at the last row, the bar zone of the peak, the work
    last = {k: float(np.asarray(v)[-1]) for k, v in c.items()}
    tr = last["time_s"]
    check("release_pole_angle_max", limit_words("release_pole_angle_max")[0],
          abs(last["pole_angle_rad"] - math.pi / 2), None, lim.release_pole_angle_max, tr)
    check("release_phi_max", limit_words("release_phi_max")[0], abs(last["phi_rad"]), None,
          lim.release_phi_max, tr)
    check("release_body_min", limit_words("release_body_min")[0], last["body_angle_rad"],
          lim.release_body_min, RELEASE_BODY_MAX, tr)
    _, px, _ = peak(last["com_x_m"], last["com_y_m"], last["com_vx_mps"],
                    max(last["com_vy_mps"], 0.0))
    check("bar_x_min", limit_words("bar_x_min")[0], px, lim.bar_x_min, None, tr)
    check("bar_x_max", limit_words("bar_x_max")[0], px, None, lim.bar_x_max, tr)
    E0 = float(c["E_total_J"][0]) - problem.athlete.mass * G * GROUND_Y
    W = sum(last[f"W{j + 1}_pos_J"] for j in range(nu))
    check("work_fraction_max", limit_words("work_fraction_max")[0], W / E0, None,
          lim.work_fraction_max, tr)
    return out
