"""The take-off state in run-up terms: speed and angle of the arms' CoM, and a moved grip.

One copy of each conversion, used by the problem files, the collocation (free speed, angle or
length; CasADi expressions accepted) and the sweeps.
"""
from __future__ import annotations

import casadi as ca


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
