"""After release: the ballistic flight of the whole-body CoM and the score of a height.

The only copy of the peak formulas; the collocation builds the same expressions symbolically
from ``peak`` (it accepts CasADi expressions as well as floats).
"""
from __future__ import annotations

from vaultopt.model.constants import BAR_ZONE, G, GROUND_Y


def peak(com_x, com_y, com_vx, com_vy):
    """Peak of the ballistic CoM flight from a release state with ``com_vy >= 0``.

    Parameters
    ----------
    com_x, com_y : float or casadi expression
        CoM position at release (m, origin at the pole tip in the box).
    com_vx, com_vy : float or casadi expression
        CoM velocity at release (m/s); ``com_vy`` must not be negative.

    Returns
    -------
    height, x, rise_time
        Peak height above ground (m), its x (m) and the time from release to it (s)
        (thesis 4.7 with deviations D6 and D9).
    """
    return (com_y + com_vy * com_vy / (2 * G) - GROUND_Y, com_x + com_vx * com_vy / G,
            com_vy / G)


def flight(com_x, com_y, com_vx, com_vy, y_arms=None, vy_arms=None, bar_x=BAR_ZONE):
    """Ballistic flight of the whole-body CoM after release (thesis 4.7, deviations D6, D9).

    Parameters
    ----------
    com_x, com_y, com_vx, com_vy : float
        CoM position (m) and velocity (m/s) at release.
    y_arms, vy_arms : float, optional
        The arms' CoM height (m) and vertical velocity (m/s), for the thesis variant
        (eq. 4.73-4.74).
    bar_x : (float, float)
        The bar zone (m).

    Returns
    -------
    dict
        ``peak_height_m`` (above ground), ``peak_x_m``, ``time_to_peak_s``, ``in_bar_zone`` and,
        with the arms' state, ``peak_height_arms_m``.
    """
    h, x, rise = peak(com_x, com_y, com_vx, max(com_vy, 0.0))
    out = dict(peak_height_m=h, peak_x_m=x, time_to_peak_s=rise,
               in_bar_zone=bool(bar_x[0] <= x <= bar_x[1]))
    if y_arms is not None:
        out["peak_height_arms_m"] = y_arms + max(vy_arms, 0.0) ** 2 / (2 * G) - GROUND_Y
    return out


def decathlon_points(height_m: float) -> int:
    """IAAF decathlon points for a pole-vault height.

    Parameters
    ----------
    height_m : float
        Height (m).

    Returns
    -------
    int
        floor(0.2797 (h_cm - 100)^1.35), 0 at or below 1 m (deviation D7).
    """
    h = height_m * 100.0
    return int(0.2797 * (h - 100.0) ** 1.35) if h > 100.0 else 0
