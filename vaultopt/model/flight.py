"""After release: the ballistic flight of the whole-body CoM, the frozen-posture flight of every
body point over the bar, and the score of a height.

The only copy of the peak formulas; the collocation builds the same expressions symbolically
from ``peak`` (it accepts CasADi expressions as well as floats).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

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


# -- the whole body after release, with the posture frozen ------------------------------------

def release_function(chain):
    """(q, qd) -> (P, c, v, omega): the body points at release, the whole-body CoM and its velocity,
    and the angular velocity of the body with its posture frozen.

    ``P`` (2 x n_points): the hands, each joint (``chain.joint_names[1:]``) and the distal end of
    the last segment (the feet), in the order of :func:`body_point_names`. ``omega`` (rad/s,
    clockwise positive like the chain's angles) = H / I_c: the whole-body angular momentum about
    the CoM over the frozen body's inertia about it (sum of I_j + m_j |r_j - c|^2); with the
    posture frozen, the angular momentum about the CoM is conserved and the body turns at this
    constant rate while its CoM flies ballistically (thesis 4.7 for the CoM; deviation D19).
    A casadi.Function: call it with numbers (DM) or symbols.
    """
    q, qd = ca.SX.sym("q", chain.nq), ca.SX.sym("qd", chain.nq)
    pts = chain.points(q)
    P = ca.horzcat(pts["hands"], *pts["proximal"][1:], pts["distal"][-1])
    c = chain.com(q)
    v = ca.jtimes(c, q, qd)
    H, I = 0, 0
    for s, r, a in zip(chain.segments, pts["cm"], pts["angles"]):
        rv = ca.jtimes(r, q, qd)
        d, dv = r - c, rv - v
        # counter-clockwise angular momentum about the CoM: own spin (-da/dt, the angles being
        # clockwise) plus the moment of the segment's CoM momentum
        H += -s.inertia * ca.jtimes(a, q, qd) + s.mass * (d[0] * dv[1] - d[1] * dv[0])
        I += s.inertia + s.mass * ca.sumsqr(d)
    return ca.Function("release_body", [q, qd], [P, c, v, -H / I], ["q", "qd"],
                       ["P", "c", "v", "omega"])


def body_point_names(chain) -> list[str]:
    """Names of the body points of :func:`release_function`: "hands", the joints by name, "feet"."""
    return ["hands"] + list(chain.joint_names[1:]) + ["feet"]


def frozen_point(p, c, v, omega, t, cos=math.cos, sin=math.sin):
    """Where a body point is a time t (s) after release with the posture frozen: the CoM c + v t
    - (0, g t^2 / 2) plus the point's offset from the CoM at release, p - c, turned clockwise by
    omega t. Floats, or CasADi expressions with ``cos=ca.cos, sin=ca.sin``."""
    a = omega * t
    dx, dy = p[0] - c[0], p[1] - c[1]
    return (c[0] + v[0] * t + cos(a) * dx + sin(a) * dy,
            c[1] + v[1] * t - G * t * t / 2 - sin(a) * dx + cos(a) * dy)


def bar_clearance(P, c, v, omega, names, bar_x=None, bar_zone=BAR_ZONE, samples=4001):
    """The highest bar every body point passes above after release, with the posture frozen.

    Each point's path (``frozen_point``) is followed from release until the CoM falls back to its
    release height (2 v_y / g); where it crosses the bar's vertical plane x = bar_x its height is
    read (the lowest of its crossings, by sampling and bisection). The bar that the whole body
    clears is the lowest of these heights. Without ``bar_x`` the bar is placed where that is
    highest in the bar zone (a grid of 81 positions).

    Parameters
    ----------
    P : array (2, n)
        Body points at release (m), named by ``names``; c, v: CoM (m) and its velocity (m/s);
        omega: the frozen body's angular velocity (rad/s, clockwise), as ``release_function``.
    bar_x : float, optional
        The bar's x (m); None: anywhere in ``bar_zone``.

    Returns
    -------
    dict
        ``bar_x_m``, ``bar_height_m`` (above ground; NaN if a point never reaches the bar),
        ``limiting_point`` and ``points``: per point its height above ground over the bar
        (``None`` when it does not reach the bar's x in that time) and its clearance above the
        cleared bar (m).
    """
    P = np.asarray(P, float).reshape(2, -1)
    c, v, omega = np.asarray(c, float).ravel(), np.asarray(v, float).ravel(), float(omega)
    t_end = max(2.0 * v[1] / G, 0.0)
    t = np.linspace(0.0, t_end, samples)
    paths = [frozen_point(P[:, i], c, v, omega, t, np.cos, np.sin) for i in range(P.shape[1])]

    def over_all(xbs):
        """Per bar position in ``xbs``, per point: its lowest height above ground where it
        crosses x = xb (None: no crossing). The bisection of every crossing of every position
        runs at once (numpy arrays; the same steps as one at a time)."""
        xbs = np.asarray(xbs, float)
        out = [[None] * P.shape[1] for _ in xbs]
        for i, (x, _) in enumerate(paths):
            # the sample steps [k, k+1] whose x range holds xb: x(t) - xb changes sign or is 0
            order = np.argsort(xbs, kind="stable")
            xs_sorted = xbs[order]
            a, b = np.minimum(x[:-1], x[1:]), np.maximum(x[:-1], x[1:])
            j0 = np.searchsorted(xs_sorted, a, "left")
            j1 = np.searchsorted(xs_sorted, b, "right")
            n = j1 - j0
            if not n.sum():
                continue
            k = np.repeat(np.arange(len(a)), n)
            jb = order[np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(j0, n)]
            xb = xbs[jb]
            lo, hi, flo = t[k], t[k + 1], x[k] - xb
            for _ in range(60):   # bisection of x(t) = xb on [lo, hi]
                mid = 0.5 * (lo + hi)
                fm = frozen_point(P[:, i], c, v, omega, mid, np.cos, np.sin)[0] - xb
                same = (fm <= 0) == (flo <= 0)
                lo, flo, hi = np.where(same, mid, lo), np.where(same, fm, flo), np.where(same, hi, mid)
            y = frozen_point(P[:, i], c, v, omega, 0.5 * (lo + hi), np.cos, np.sin)[1]
            best = np.full(len(xbs), np.inf)
            np.minimum.at(best, jb, y)
            for j in sorted(set(jb.tolist())):    # (np.unique imports numpy.ma: 10 ms)
                out[j][i] = float(best[j]) - GROUND_Y
        return out

    xs = [float(bar_x)] if bar_x is not None else list(np.linspace(bar_zone[0], bar_zone[1], 81))
    best = None
    for xb, hs in zip(xs, over_all(xs)):
        h = min((x for x in hs if x is not None), default=np.nan) if None not in hs else np.nan
        if best is None or (np.isfinite(h) and not (h <= best[1])):
            best = (xb, h, hs)
    xb, h, hs = best
    lim = (names[int(np.nanargmin([np.nan if x is None else x for x in hs]))]
           if all(x is not None for x in hs) else None)
    def status(i, x):
        if x is not None:
            return "passes over the bar"
        if (P[0, i] - xb) * v[0] > 0:     # beyond the bar in the direction of travel
            return "on the mat side of the bar already at release (not checked)"
        return "does not reach the bar's plane before the CoM is back at its release height"

    pts = {n: {"height_over_bar_m": x, "clearance_m": (None if x is None or not np.isfinite(h)
                                                        else x - h), "status": status(i, x)}
           for i, (n, x) in enumerate(zip(names, hs))}
    return dict(bar_x_m=xb, bar_height_m=float(h), limiting_point=lim, points=pts,
                omega_radps=omega)
