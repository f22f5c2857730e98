"""The pole sub-model on its own (thesis ch. 5): what a pole maker or a coach looks at.

* :func:`chord_stiffness_curves` — along-the-chord stiffness (thesis 5.1, fig. 5.1): the normal
  force Rn against the chord shortening delta / L = (L - l) / L (deviation D8) at fixed end
  moments M, and its slope dRn/d(delta), the chord stiffness, from the implicit-function theorem
  on the pole's residuals (exact, no finite differences).
* :func:`bending_stiffness_curves` — bending stiffness (thesis 5.2, fig. 5.2, appendix F, the
  inputs reversed): at a fixed normal force Rn, the end moment M against the rotation of the top
  tangent from the chord, theta = -psi_top (positive as the pole bows to its own side, so that a
  positive M gives a positive theta). Solved with the pole's residuals by continuation in theta:
  Newton on w = (p, k, phi_t, l, M) with the three residuals of ``model.pole.residuals`` and the
  two conditions Rn = Rn*, psi_top = -theta. The slope dM/dtheta is again exact (implicit
  function theorem).
* :func:`beam_column_stiffness` — the linear (small-angle) solution the thesis compares with
  (its footnote to 5.2: theta = -ML/(3EI) without axial load): the end rotation of a pinned
  beam-column with an axial compression P and a moment M at one end,

      theta = M L / (EI) * (1 - u cot u) / u^2,     u = L sqrt(P / EI) = pi sqrt(P / P_E),

  i.e. M = (B / L) g(u) theta with g(u) = u^2 / (1 - u cot u), g(0) = 3, g(pi) = 0 (the Euler
  load: no bending stiffness), g < 0 beyond it (docs/pole.md derives it).
* :func:`load_envelope` — for a simulated or optimised vault, the largest internal normal
  (axial) force, shear force and bending moment at each point along the pole over the whole
  vault, with the time of each (thesis 5.3, figs. 5.3, 5.4): every trajectory row's pole state
  solved again (warm-started from the row's pole unknowns) and ``PoleSolver.profile`` along s.

The axial compliance EA (``PoleProperties.axial_stiffness``, deviation D17) is taken into account
throughout through the model's own residuals; :func:`series_shortening` is the one place that
knows how a series element shortens the chord. The spring pole of thesis ch. 7 (a spring of rest
length l0 > 0 in series) is *not* implemented in the model; when it is, it enters the model's
residuals and :func:`series_shortening`, and the curves follow (see docs/pole.md).

Names: the thesis calls the internal force *normal to the centre line* N and the one along it T
(eq. 4.26); here, as in ``PoleSolver.profile``, the normal force is the axial force along the
centre line (compression positive) and the shear force the one across it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from vaultopt.model.elliptic import ELLIP_FE, ELLIP_KE
from vaultopt.model.pole import (K_MAX, P_MAX, PHI_MAX, PHI_MIN, PoleProperties, PoleSolver,
                                 pole_outputs, residuals)

#: default end moments of the chord-stiffness curves, in units of B / L
DEFAULT_MOMENT_RATIOS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: default normal forces of the bending-stiffness curves, in units of the Euler load
DEFAULT_FORCE_RATIOS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
#: default chord shortenings delta / L: dense near the straight pole, where Rn changes fastest
#: (sorted(set()) rather than np.unique, which imports numpy.ma: 10 ms of every CLI run)
DEFAULT_SHORTENING = np.array(sorted(set(np.round(np.concatenate(
    [np.geomspace(1e-4, 0.02, 24), np.linspace(0.02, 0.5, 49)]), 12).tolist())))
#: default top rotations theta (rad) of the bending-stiffness curves
DEFAULT_ROTATIONS = np.linspace(0.0, 3.0, 151)
#: shortest chord (in L) followed by a bending-stiffness curve
CHORD_MIN_RATIO = 0.02


# ----------------------------------------------------------------------------- symbolic core
def _build():
    z = ca.SX.sym("z", 3)
    l, M, B, L, iEA = (ca.SX.sym(n) for n in ("l", "M", "B", "L", "inv_EA"))
    r = residuals(z, l, M, B, L, iEA)
    out = pole_outputs(z, l, M, B, L, iEA)
    par = ca.vertcat(l, M, B, L, iEA)
    # chord slope: Jacobians of r and Rn in (z, l) at fixed M (the solve is done in numpy)
    chord = ca.Function("pole_chord_jacobians", [z, par],
                        [ca.jacobian(r, z), ca.jacobian(r, l), ca.jacobian(out["Rn"], z),
                         ca.jacobian(out["Rn"], l)])
    # fixed normal force: w = (p, k, phi_t, l, M), q = (Rn*, theta*, B, L, 1/EA)
    w = ca.vertcat(z, l, M)
    Rn_t, th = ca.SX.sym("Rn_target"), ca.SX.sym("theta")
    q = ca.vertcat(Rn_t, th, B, L, iEA)
    G = ca.vertcat(r, (out["Rn"] - Rn_t) * L * L / B, out["psi_top"] + th)
    g_f = ca.Function("pole_fixed_force", [w, q], [G], ["w", "q"], ["G"])
    g_jac = ca.Function("pole_fixed_force_jac", [w, q], [ca.jacobian(G, w), ca.jacobian(G, th)])
    newton = ca.rootfinder("pole_fixed_force_newton", "newton", g_f,
                           {"abstol": 1e-12, "max_iter": 40, "error_on_fail": False})
    w0, qm = ca.MX.sym("w0", 5), ca.MX.sym("q", 5)
    ws = newton(w0, qm)
    solve = ca.Function("pole_fixed_force_solve", [w0, qm], [ws, ca.norm_inf(g_f(ws, qm))])
    return chord, g_jac, solve


@lru_cache(maxsize=1)
def functions():
    """(chord Jacobians, fixed-force Jacobians, fixed-force Newton solve): the CasADi functions
    of the curves, built on first use (~50 ms that writing a result's pole envelope, which
    imports this module, does not need)."""
    return _build()


def _par(props: PoleProperties, chord: float, moment: float) -> np.ndarray:
    return np.array([chord, moment, props.stiffness, props.length, props.inv_axial])


# ----------------------------------------------------------------------------- linear solution
def beam_column_factor(u: float) -> float:
    """g(u) = u^2 / (1 - u cot u): end moment over end rotation of a pinned beam-column, in units
    of B / L, at u = L sqrt(P / B) (P compression); 3 at u = 0, 0 at u = pi, negative beyond.
    Below u = 0.1 from the series 1 - u cot u = u^2/3 + u^4/45 + 2 u^6/945 + u^8/4725 + ...
    (the closed form cancels there; both are good to ~1e-13 at the switch)."""
    u = float(u)
    if abs(u) < 0.1:
        v = u * u
        return 1.0 / (1.0 / 3.0 + v / 45.0 + 2.0 * v * v / 945.0 + v ** 3 / 4725.0)
    if abs(u - math.pi) < 1e-12:
        return 0.0
    return u * u / (1.0 - u / math.tan(u))


def beam_column_stiffness(props: PoleProperties, normal_force: float) -> float:
    """Linear (small-angle) bending stiffness dM/dtheta (N m/rad) of the straight pole under the
    axial compression ``normal_force`` (N): (B / L) g(u), u = pi sqrt(Rn / P_E); 3 B / L without
    axial load (thesis 5.2, footnote: theta = -ML/(3EI)); zero at the Euler load."""
    nu = normal_force / props.euler_load
    if nu < 0:
        raise ValueError(f"normal force {normal_force} N: the linear solution here is for "
                         "compression (>= 0)")
    return props.stiffness / props.length * beam_column_factor(math.pi * math.sqrt(nu))


def beam_column_rotation(props: PoleProperties, moment: float, normal_force: float) -> float:
    """Linear end rotation theta (rad) at the loaded end of the pinned pole under an end moment
    ``moment`` (N m) and the axial compression ``normal_force`` (N):
    theta = M L / B * (1 - u cot u) / u^2 (= M L / (3 B) without axial load; infinite at the Euler
    load)."""
    k = beam_column_stiffness(props, normal_force)
    return math.copysign(math.inf, moment) if k == 0.0 else moment / k


def series_shortening(props: PoleProperties, normal_force):
    """Shortening of the chord (m) by the pole's series element at the normal force Rn (N):
    Rn L / EA for the axial compliance (deviation D17), 0 for an inextensible pole.

    The seam of the spring pole (thesis ch. 7, a spring of rest length l0 > 0 and stiffness K in
    series): not implemented in the model; when ``PoleProperties`` gets its spring, its
    shortening enters here and in ``model.pole.residuals`` (the curves then follow)."""
    return np.asarray(normal_force, float) * props.length * props.inv_axial


# ----------------------------------------------------------------------------- curve records
@dataclass
class Curves:
    """Curves of one kind: ``columns`` (name -> array, every point of every curve, SI units in
    the names) and ``curves`` (one dict per curve: its fixed value, the number of points, where
    and why it ends)."""

    kind: str
    props: PoleProperties
    columns: dict
    curves: list = field(default_factory=list)

    def curve(self, i: int) -> dict:
        """The columns of curve i only."""
        sel = np.asarray(self.columns["curve"]) == i
        return {n: np.asarray(v)[sel] for n, v in self.columns.items()}


def _stack(rows: list[dict], names) -> dict:
    return {n: np.array([r[n] for r in rows]) if rows and not isinstance(rows[0][n], str)
            else np.array([r[n] for r in rows], dtype=object) for n in names}


# ----------------------------------------------------------------------------- chord stiffness
CHORD_COLUMNS = ("curve", "moment_Nm", "moment_ratio", "chord_m", "chord_shortening_ratio",
                 "normal_force_N", "normal_force_ratio", "chord_stiffness_Npm",
                 "chord_stiffness_ratio", "tangential_force_N", "top_tangent_rad",
                 "strain_energy_J", "state")


def chord_slope(props: PoleProperties, sol) -> float:
    """dRn/dl (N/m) at a solved pole state at fixed end moment (implicit-function theorem on the
    residuals: dRn/dl = Rn_l - Rn_z r_z^-1 r_l). The chord stiffness is -dRn/dl = dRn/d(delta)."""
    rz, rl, nz, nl = (np.array(a) for a in functions()[0](sol.z, _par(props, sol.chord,
                                                                    sol.moment)))
    return float(nl[0, 0] - (nz @ np.linalg.solve(rz, rl))[0, 0])


def _chord_row(props, i, sol, state="bent"):
    P_E, B, L = props.euler_load, props.stiffness, props.length
    k = -chord_slope(props, sol)
    return dict(curve=i, moment_Nm=sol.moment, moment_ratio=sol.moment * L / B,
                chord_m=sol.chord, chord_shortening_ratio=1.0 - sol.chord / L,
                normal_force_N=sol.normal_force, normal_force_ratio=sol.normal_force / P_E,
                chord_stiffness_Npm=k, chord_stiffness_ratio=k * L / P_E,
                tangential_force_N=sol.tangential_force, top_tangent_rad=sol.top_tangent,
                strain_energy_J=sol.strain_energy, state=state)


def _straight_rows(props, i):
    """M = 0 with an axial compliance: the straight pole is compressed axially up to the Euler
    load (Rn = EA delta / L), then buckles; the elastica's residuals hold there too (k = 0), but
    the solver's Euler start is for a bent pole, so the segment is written in closed form."""
    EA, L, P_E = props.axial_stiffness, props.length, props.euler_load
    rows = []
    for nu in (0.0, 1.0):
        Rn = nu * P_E
        d = Rn / EA
        rows.append(dict(curve=i, moment_Nm=0.0, moment_ratio=0.0, chord_m=L * (1.0 - d),
                         chord_shortening_ratio=d, normal_force_N=Rn, normal_force_ratio=nu,
                         chord_stiffness_Npm=EA / L, chord_stiffness_ratio=EA / P_E,
                         tangential_force_N=0.0, top_tangent_rad=0.0,
                         strain_energy_J=Rn * Rn * L / (2.0 * EA), state="straight"))
    return rows


def chord_stiffness_curves(props: PoleProperties, moments=None, shortening=None,
                           edge_tol: float = 1e-7) -> Curves:
    """Normal force against chord shortening at fixed end moments (thesis 5.1, fig. 5.1).

    Parameters
    ----------
    props : PoleProperties
        B (N m^2), L (m), optional EA (N).
    moments : sequence of float, optional
        End moments M (N m); default ``DEFAULT_MOMENT_RATIOS`` times B / L.
    shortening : sequence of float, optional
        Chord shortenings delta / L = 1 - l / L in (0, 1); default ``DEFAULT_SHORTENING``
        (1e-4 to 0.5).
    edge_tol : float
        Where a curve leaves the compressive range (deviation D10) inside the requested range,
        its end is located by bisection in the chord to ``edge_tol`` L and added as the last
        point.

    Returns
    -------
    Curves
        kind "chord"; per point: the solved state, Rn / P_E, the chord stiffness
        dRn/d(delta) (N/m) and in units of P_E / L. Each curve is followed from the most bent
        state (largest delta) towards the straight pole, warm-started.
    """
    L, B = props.length, props.stiffness
    moments = [r * B / L for r in DEFAULT_MOMENT_RATIOS] if moments is None else list(moments)
    d = np.sort(np.asarray(DEFAULT_SHORTENING if shortening is None else shortening, float))
    if d.size == 0 or d[0] <= 0.0 or d[-1] >= 1.0:
        raise ValueError("chord shortenings must lie in (0, 1)")
    rows, info = [], []
    for i, M in enumerate(moments):
        M = float(M)
        solver = PoleSolver(props)
        curve, end, edge = [], "requested range covered", None
        last, z_last, d_fail = None, None, None
        for dj in d[::-1]:
            sol = solver.solve(L * (1.0 - dj), M, z0=z_last)
            if not sol.ok:
                d_fail, end = dj, sol.message
                break
            curve.append(_chord_row(props, i, sol))
            last, z_last = sol, sol.z
        if d_fail is not None and last is not None:
            lo, hi = last.chord, L * (1.0 - d_fail)       # ok at lo, not at hi
            while hi - lo > edge_tol * L:
                mid = 0.5 * (lo + hi)
                sol = solver.solve(mid, M, z0=last.z)
                if sol.ok:
                    lo, last = mid, sol
                else:
                    hi = mid
            if last.chord > curve[-1]["chord_m"]:
                curve.append(_chord_row(props, i, last))
            edge = last.chord
        d_buckle = props.euler_load * props.inv_axial
        if M == 0.0 and d_buckle > 0.0 and d[0] <= d_buckle:
            curve = [r for r in curve if r["chord_shortening_ratio"] > d_buckle]
            curve += _straight_rows(props, i)[::-1]
            edge, end = None, (f"straight below delta/L = P_E / EA = {d_buckle:.3g}: axial "
                               "compression only, Rn = EA delta / L")
        curve.reverse()                                   # increasing shortening
        rows += curve
        info.append(dict(curve=i, moment_Nm=M, moment_ratio=M * L / B, points=len(curve),
                         largest_compressive_chord_m=edge,
                         largest_compressive_chord_ratio=None if edge is None else edge / L,
                         end=end))
    return Curves("chord", props, _stack(rows, CHORD_COLUMNS), info)


# ----------------------------------------------------------------------------- bending stiffness
BENDING_COLUMNS = ("curve", "normal_force_N", "normal_force_ratio", "top_rotation_rad",
                   "moment_Nm", "moment_ratio", "bending_stiffness_Nmprad",
                   "bending_stiffness_ratio", "linear_moment_Nm", "chord_m",
                   "chord_shortening_ratio", "load_parameter_p", "modulus_k",
                   "amplitude_top_rad")


def _fixed_force_q(props, Rn, theta):
    return np.array([Rn, theta, props.stiffness, props.length, props.inv_axial])


def _small_angle_start(props: PoleProperties, Rn: float, theta: float) -> np.ndarray:
    """w = (p, k, phi_t, l, M) of the nearly straight pole from the linear beam-column solution
    at a small top rotation theta: the force direction, the tangent angles at both ends measured
    from it, hence k and phi_t; p from the exact arc length. A start for Newton, for any Rn >= 0
    (with Rn = 0 the force is across the chord and k stays near sin(pi/4))."""
    B, L = props.stiffness, props.length
    u = math.pi * math.sqrt(max(Rn, 0.0) / props.euler_load)
    M = theta * B / L * beam_column_factor(u)
    alpha = math.atan2(-M / L, Rn)                          # force direction from the chord
    # pin tangent / top tangent of the beam-column: (1 - u / sin u) / (1 - u cot u)
    if u < 1e-3:
        rho = -0.5
    else:
        rho = (1.0 - u / math.sin(u)) / (1.0 - u / math.tan(u))
    th0, thL = -rho * theta - alpha, -theta - alpha         # tangent from the force direction
    k = min(abs(math.sin(th0 / 2.0)), 0.99)
    s = max(-1.0, min(1.0, -math.sin(thL / 2.0) / k))
    best = None
    for ph in (math.asin(s), math.pi - math.asin(s)):
        p = float(ELLIP_FE(ph, k)[0] + ELLIP_KE(k)[0])     # F(ph, k) + K(k)
        R = (p / L) ** 2 * B
        err = abs(R - math.hypot(Rn, M / L)) / max(R, 1e-300)
        if best is None or err < best[0]:
            best = (err, p, ph)
    _, p, ph = best
    return np.array([p, k, ph, L * (1.0 - 1e-6), M])


def _fixed_force_newton(props, Rn, theta, w0):
    w, res = functions()[2](w0, _fixed_force_q(props, Rn, theta))
    w, res = np.array(w).ravel(), float(res)
    return w, res if math.isfinite(res) else math.inf


def _fixed_force_ok(props, w, res):
    p, k, ph, l = w[0], w[1], w[2], w[3]
    return (res < 1e-9 and 0.0 < p < P_MAX and 0.0 <= k < K_MAX and PHI_MIN - 1e-9 <= ph < PHI_MAX
            and l > CHORD_MIN_RATIO * props.length)


def _fixed_force_why(props, w, res):
    p, k, ph, l = w[0], w[1], w[2], w[3]
    if not res < 1e-9:
        return f"no converged solution (residual {res:.1e})"
    if not p < P_MAX:
        return "load parameter p reached 2 pi (second Euler mode): end of the stable family"
    if not ph < PHI_MAX:
        return "top amplitude reached the family's turning point (phi_t = 3.5)"
    if not k < K_MAX:
        return f"modulus k reached {K_MAX}"
    if not l > CHORD_MIN_RATIO * props.length:
        return f"chord below {CHORD_MIN_RATIO} L"
    return "left the pole's side (k < 0)"


def bending_slope(props: PoleProperties, Rn: float, theta: float, w) -> float:
    """dM/dtheta (N m/rad) at fixed normal force along the solution w (implicit-function
    theorem: dw/dtheta = -G_w^-1 G_theta)."""
    Gw, Gt = (np.array(a) for a in functions()[1](w, _fixed_force_q(props, Rn, theta)))
    return float(-np.linalg.solve(Gw, Gt)[4, 0])


def _bending_row(props, i, Rn, theta, w, slope):
    B, L = props.stiffness, props.length
    lin = beam_column_stiffness(props, Rn) * theta
    return dict(curve=i, normal_force_N=Rn, normal_force_ratio=Rn / props.euler_load,
                top_rotation_rad=theta, moment_Nm=w[4], moment_ratio=w[4] * L / B,
                bending_stiffness_Nmprad=slope, bending_stiffness_ratio=slope * L / B,
                linear_moment_Nm=lin, chord_m=w[3], chord_shortening_ratio=1.0 - w[3] / L,
                load_parameter_p=w[0], modulus_k=w[1], amplitude_top_rad=w[2])


def fixed_force_state(props: PoleProperties, normal_force: float, rotation: float, w0=None):
    """One pole state at a given normal force Rn (N) and top rotation theta (rad, > 0):
    (w, residual) with w = (p, k, phi_t, chord l (m), end moment M (N m)); Newton from ``w0``
    or from the small-angle start (good for small theta only)."""
    w0 = _small_angle_start(props, normal_force, rotation) if w0 is None else np.asarray(w0)
    return _fixed_force_newton(props, float(normal_force), float(rotation), w0)


def small_angle_stiffness(props: PoleProperties, normal_force: float,
                          rotation: float = 1e-4) -> float:
    """The elastica's bending stiffness dM/dtheta (N m/rad) at a small top rotation (rad) and
    the normal force Rn (N): to compare with :func:`beam_column_stiffness` (the difference is
    of order rotation^2)."""
    w, res = fixed_force_state(props, normal_force, rotation)
    if not _fixed_force_ok(props, w, res):
        return float("nan")
    return bending_slope(props, float(normal_force), rotation, w)


def bending_stiffness_curves(props: PoleProperties, forces=None, rotations=None,
                             start_rotation: float = 1e-4) -> Curves:
    """End moment against top rotation at fixed normal forces (thesis 5.2, fig. 5.2, appendix F).

    Parameters
    ----------
    props : PoleProperties
    forces : sequence of float, optional
        Normal forces Rn >= 0 (N); default ``DEFAULT_FORCE_RATIOS`` times the Euler load.
    rotations : sequence of float, optional
        Top rotations theta (rad, increasing from 0); default ``DEFAULT_ROTATIONS`` (0 to 3 rad).
    start_rotation : float
        The first Newton solve, from the linear solution, is at this rotation (rad); the
        curve is then continued in theta with a secant predictor, halving the step where Newton
        fails.

    Returns
    -------
    Curves
        kind "bending"; per point: M, dM/dtheta (exact), the linear solution's moment
        ``linear_moment_Nm`` = (B / L) g(u) theta, the chord and the pole unknowns. theta = 0 is
        the straight pole (M = 0, chord L - Rn L / EA). A curve ends where the stable family
        ends (p = 2 pi, phi_t = 3.5), where the chord falls below ``CHORD_MIN_RATIO`` L, or
        where Newton fails; ``curves[i]["end"]`` says which.
    """
    L, P_E = props.length, props.euler_load
    forces = [r * P_E for r in DEFAULT_FORCE_RATIOS] if forces is None else list(forces)
    th = np.asarray(DEFAULT_ROTATIONS if rotations is None else rotations, float)
    if th.size == 0 or th[0] < 0.0 or np.any(np.diff(th) <= 0):
        raise ValueError("rotations must be >= 0 and increasing")
    rows, info = [], []
    for i, Rn in enumerate(forces):
        Rn = float(Rn)
        if Rn < 0:
            raise ValueError(f"normal force {Rn} N: must be >= 0 (compression)")
        curve, end = [], "requested range covered"
        if th[0] == 0.0:
            w_straight = np.array([math.pi * math.sqrt(Rn / P_E), 0.0, 0.0,
                                   L - float(series_shortening(props, Rn)), 0.0])
            curve.append(_bending_row(props, i, Rn, 0.0, w_straight,
                                      beam_column_stiffness(props, Rn)))
        targets = th[th > 0.0]
        t0 = min(start_rotation, targets[0]) if targets.size else None
        w, res = (fixed_force_state(props, Rn, t0) if t0 is not None else (None, math.inf))
        if t0 is not None and not _fixed_force_ok(props, w, res):
            end = "no start from the small-angle solution: " + _fixed_force_why(props, w, res)
            targets = targets[:0]
        hist = [(t0, w)]
        for tj in targets:
            t_prev, w_prev = hist[-1]
            step, t_now, ok = tj - t_prev, t_prev, True
            while t_now < tj - 1e-15:
                t_try = min(t_now + step, tj)
                if len(hist) >= 2:                                    # secant predictor
                    (ta, wa), (tb, wb) = hist[-2], hist[-1]
                    guess = wb + (wb - wa) * (t_try - tb) / (tb - ta)
                else:
                    guess = hist[-1][1]
                w, res = _fixed_force_newton(props, Rn, t_try, guess)
                if _fixed_force_ok(props, w, res):
                    hist.append((t_try, w))
                    t_now = t_try
                    hist = hist[-2:]
                else:
                    step /= 2.0
                    if step < (tj - t_prev) / 64.0:
                        ok = False
                        end = f"at theta = {t_try:.3f} rad: " + _fixed_force_why(props, w, res)
                        break
            if not ok:
                break
            curve.append(_bending_row(props, i, Rn, tj, hist[-1][1],
                                      bending_slope(props, Rn, tj, hist[-1][1])))
        rows += curve
        info.append(dict(curve=i, normal_force_N=Rn, normal_force_ratio=Rn / P_E,
                         points=len(curve), linear_stiffness_Nmprad=
                         beam_column_stiffness(props, Rn),
                         largest_rotation_rad=curve[-1]["top_rotation_rad"] if curve else None,
                         end=end))
    return Curves("bending", props, _stack(rows, BENDING_COLUMNS), info)


# ----------------------------------------------------------------------------- load envelope
#: the envelope's file in a result directory of ``simulate`` and ``optimise``
ENVELOPE_FILE = "pole_envelope.csv"
ENVELOPE_COLUMNS = ("s_m", "max_normal_force_N", "time_max_normal_force_s", "max_shear_force_N",
                    "time_max_shear_force_s", "max_bending_moment_Nm",
                    "time_max_bending_moment_s")
#: the time column of each maximum
ENVELOPE_TIMES = {"max_normal_force_N": "time_max_normal_force_s",
                  "max_shear_force_N": "time_max_shear_force_s",
                  "max_bending_moment_Nm": "time_max_bending_moment_s"}
#: samples along the pole: the sampled maximum of the bending moment is within 1.3e-4
#: (relative) of the exact one (half a sample spacing in the amplitude, at most pi / (n - 1))
ENVELOPE_SAMPLES = 201


@dataclass
class Envelope:
    """The load envelope of one vault along the arc length s from the box (0) to the hands (L).

    ``columns``: s_m, and for each of the normal (axial, compression positive) force, the shear
    force (absolute) and the bending moment (absolute) its largest value over the vault at that
    s and the time of it. ``rows`` trajectory rows used, ``failed`` rows whose pole state could
    not be solved (left out), ``step`` the row step (1: every row).
    """

    columns: dict
    rows: int
    failed: int
    step: int

    def peak(self, name: str) -> dict:
        """The largest value of an envelope column over s: dict(value, s_m, time_s)."""
        v = np.asarray(self.columns[name], float)
        if not np.any(np.isfinite(v)):
            return dict(value=None, s_m=None, time_s=None)
        i = int(np.nanargmax(v))
        return dict(value=float(v[i]), s_m=float(self.columns["s_m"][i]),
                    time_s=float(self.columns[ENVELOPE_TIMES[name]][i]))


def load_envelope(trajectory: dict, props: PoleProperties, n_s: int = ENVELOPE_SAMPLES,
                  step: int = 1) -> Envelope:
    """The largest internal loads along the pole over a vault (thesis 5.3, figs. 5.3, 5.4).

    Parameters
    ----------
    trajectory : dict
        Trajectory columns (trajectory.csv of ``vaultopt simulate`` or ``optimise``): time_s,
        chord_m, M1_Nm, and the pole unknowns pole_p_nondim, pole_k_nondim, pole_phi_top_rad
        when present (then each row's Newton solve starts at the row's own solution).
    props : PoleProperties
        The vault's pole (an optimiser may have changed it).
    n_s : int
        Samples along the arc length (``ENVELOPE_SAMPLES``).
    step : int
        Use every ``step``-th row (and always the last); 1 (every row) by default: the maximum
        over time is then that of the trajectory's own ``max_bending_Nm`` column.

    Returns
    -------
    Envelope
        At each s the largest compression N, the largest |V| and the largest |m| over the vault
        and their times. The largest bending moment over s is the summary's
        ``max_bending_moment_Nm`` (the exact 2 k lambda B or |M1| of each row) to within the
        sampling along s (1.3e-4 relative with the default n_s).
    """
    t = np.asarray(trajectory["time_s"], float)
    chord = np.asarray(trajectory["chord_m"], float)
    M = np.asarray(trajectory["M1_Nm"], float) if "M1_Nm" in trajectory else np.zeros_like(t)
    znames = ("pole_p_nondim", "pole_k_nondim", "pole_phi_top_rad")
    Z = (np.column_stack([np.asarray(trajectory[n], float) for n in znames])
         if all(n in trajectory for n in znames) else None)
    rows = list(range(0, t.size, max(int(step), 1)))
    if t.size and rows[-1] != t.size - 1:
        rows.append(t.size - 1)
    solver = PoleSolver(props)
    s = np.linspace(0.0, props.length, n_s)
    best = {n: np.full(n_s, -np.inf) for n in ("N", "V", "m")}
    when = {n: np.full(n_s, np.nan) for n in ("N", "V", "m")}
    sols, times = [], []
    for i in rows:
        z0 = Z[i] if Z is not None and np.all(np.isfinite(Z[i])) else None
        sol = solver.solve(float(chord[i]), float(M[i]), z0=z0)
        if sol.ok:
            sols.append(sol)
            times.append(t[i])
    failed = len(rows) - len(sols)
    if sols:
        # the loads of every row at once (PoleSolver.loads), the largest over the rows at each
        # s and the first row where it occurs
        prof = solver.loads(sols, n=n_s)
        for n, v in (("N", prof["N"]), ("V", np.abs(prof["V"])), ("m", np.abs(prof["m"]))):
            v = np.where(np.isfinite(v), v, -np.inf)
            i = np.argmax(v, axis=0)
            best[n] = v[i, np.arange(n_s)]
            when[n] = np.where(np.isfinite(best[n]), np.asarray(times)[i], np.nan)
    for n in best:
        best[n][~np.isfinite(best[n])] = np.nan
        # where the load is zero throughout (the moment at the pin) there is no time of it
        top = np.nanmax(best[n]) if np.any(np.isfinite(best[n])) else 0.0
        when[n][~(best[n] > 1e-12 * top)] = np.nan
    cols = dict(s_m=s, max_normal_force_N=best["N"], time_max_normal_force_s=when["N"],
                max_shear_force_N=best["V"], time_max_shear_force_s=when["V"],
                max_bending_moment_Nm=best["m"], time_max_bending_moment_s=when["m"])
    return Envelope(columns=cols, rows=len(rows), failed=failed, step=max(int(step), 1))


def envelope_columns(trajectory: dict, props: PoleProperties) -> dict:
    """The columns of pole_envelope.csv (``ENVELOPE_COLUMNS``) of a vault's trajectory, every
    row, ``ENVELOPE_SAMPLES`` points along the pole."""
    return load_envelope(trajectory, props).columns
