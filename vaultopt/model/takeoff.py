"""The take-off state in run-up terms: speed and angle of the arms' CoM, a moved grip, and the
energy lost at the plant.

One copy of each conversion, used by the problem files, the collocation (free speed, angle or
length; CasADi expressions accepted) and the sweeps.
"""
from __future__ import annotations

import casadi as ca

from vaultopt.model.athlete import Chain


def speed_angle(vx, vy):
    """Speed (m/s) and direction (rad above the horizontal, towards -X) of a velocity.

    Parameters
    ----------
    vx, vy : float or casadi expression
        Velocity (m/s); the athlete runs towards -X.

    Returns
    -------
    speed, angle
        ``hypot(vx, vy)`` and ``atan2(vy, -vx)`` (the quantity of ``optimisation.angle_bounds``).
    """
    return ca.sqrt(vx * vx + vy * vy), ca.atan2(vy, -vx)


def velocity(speed, angle):
    """(vx, vy) (m/s) from a speed (m/s) and an angle above the horizontal (rad), towards -X."""
    return -speed * ca.cos(angle), speed * ca.sin(angle)


def arms_x_for_length(x1, y1, phi, com1, length_old, length_new):
    """The arms' CoM x (m) at take-off for another pole length, the chord ratio kept.

    The hands keep their height and the chord its ratio to the pole length (the take-off of a
    longer grip is further from the box); used for a free ``length`` in the optimiser and for a
    swept ``pole.length``.

    Parameters
    ----------
    x1, y1, phi : float
        Take-off position of the arms' CoM (m) and arm angle (rad).
    com1 : float
        Distance (m) from the hands to the arms' CoM.
    length_old : float
        Pole length (m) of the given take-off.
    length_new : float or casadi expression
        The other pole length (m).
    """
    hx = x1 + com1 * ca.sin(phi)
    hy = y1 + com1 * ca.cos(phi)
    ratio = ca.sqrt(hx * hx + hy * hy) / length_old
    return ca.sqrt((ratio * length_new) ** 2 - hy * hy) - com1 * ca.sin(phi)


def plant_factor(energy_loss):
    """The factor ``sqrt(1 - energy_loss)`` of every generalised velocity at the plant (-)."""
    return (1.0 - energy_loss) ** 0.5


def plant(qd, energy_loss):
    """Generalised velocities just after the plant of the pole in the box.

    The model has no impact phase (thesis 4.1: the pole starts planted); a fraction
    ``energy_loss`` of the athlete's kinetic energy at take-off is taken away instead, in the
    instant before the pole phase starts (thesis 6.3, 9: about 10 % of the energy, after
    Johnson et al. 1975; docs/model.md, "Energy lost at the plant"). The positions do not change
    in an instant and the kinetic energy is the quadratic form ``T = 1/2 qd' M(q) qd`` (eq.
    6.10), so scaling *every* generalised velocity by ``sqrt(1 - energy_loss)`` removes exactly
    that fraction of T, keeps the direction of the take-off velocity (the take-off angle) and
    keeps the ratios of the segment rates.

    Parameters
    ----------
    qd : array or casadi expression
        Generalised velocities (vx, vy, dphi, dtheta...) at take-off, before the plant (m/s,
        rad/s).
    energy_loss : float
        Fraction of the kinetic energy lost, 0 <= energy_loss < 1 (``[takeoff] energy_loss``).

    Returns
    -------
    qd after the plant, of the type of ``qd``.
    """
    return qd * plant_factor(energy_loss)


def unplant(qd, energy_loss):
    """The inverse of :func:`plant`: the velocities before the plant from those after it."""
    return qd / plant_factor(energy_loss)


def kinetic_energy(segments, q, qd) -> float:
    """Kinetic energy (J) of the athlete, translational plus rotational per segment (eq. 6.10,
    deviation D5), at positions q and velocities qd (floats)."""
    qs, qds = ca.SX.sym("q", len(q)), ca.SX.sym("qd", len(qd))
    trans, rot, _ = Chain(segments).energies(qs, qds)
    f = ca.Function("kinetic_energy", [qs, qds], [sum(trans) + sum(rot)])
    return float(f(list(q), list(qd)))


def plant_summary(segments, x0_after, energy_loss) -> dict:
    """The energy bookkeeping of the plant, from the state just after it.

    Parameters
    ----------
    segments : sequence of Segment
    x0_after : array
        The state (q, qd) at the start of the pole phase, after the plant.
    energy_loss : float
        ``[takeoff] energy_loss``.

    Returns
    -------
    dict
        ``energy_loss`` (-), ``speed_before_mps`` and ``speed_after_mps`` (the arms' CoM),
        ``kinetic_energy_before_J``, ``kinetic_energy_after_J`` and ``energy_lost_J``.
    """
    x0_after = [float(v) for v in x0_after]
    nq = len(x0_after) // 2
    q, qd_after = x0_after[:nq], x0_after[nq:]
    qd_before = [float(v) for v in unplant(ca.DM(qd_after), energy_loss).full().ravel()]
    ek_before = kinetic_energy(segments, q, qd_before)
    ek_after = kinetic_energy(segments, q, qd_after)
    return dict(energy_loss=float(energy_loss),
                speed_before_mps=float(speed_angle(qd_before[0], qd_before[1])[0]),
                speed_after_mps=float(speed_angle(qd_after[0], qd_after[1])[0]),
                kinetic_energy_before_J=ek_before, kinetic_energy_after_J=ek_after,
                energy_lost_J=ek_before - ek_after)
