"""Independent SciPy implementation of the vault model (baseline + cross-check).

Shares no code with the ``vaultopt`` package: numpy + scipy only.  Method, kept deliberately
plain: ``scipy.integrate.solve_ivp`` (DOP853) on the 8 athlete states, and at every call of the
right-hand side the elastica pole is solved in closed form (``scipy.special`` incomplete elliptic
integrals) with ``scipy.optimize.root`` warm-started from the previous call.

Model (thesis Reijne 2016 with the deviations from the printed thesis of docs/model.md):

* Origin at the pole tip in the box (0.20 m below ground), X along the runway, Y up.
* q = (x1, y1, phi, theta): arms CoM, arms angle from vertical (clockwise), body angle relative
  to the arms. hands = cm1 + l1 (sin phi, cos phi), shoulder = cm1 - l2 (sin phi, cos phi),
  cm2 = shoulder - l3 (sin(phi+theta), cos(phi+theta)).
* Equations of motion (Lagrange, written in TMT form): M(q) qdd = J_hand^T F + (0, 0, -M1, M2)
  - dV/dq - m2 J2^T (dJ2/dt qd), with M = m1 J1^T J1 + m2 J2^T J2 + I1 e3 e3^T + I2 (e3+e4)(e3+e4)^T.
* Pole force on the hands F = Rn u + Rt n, u = hands/|hands|, n = (-u_y, u_x), Rt = -M1/l.

The torques are piecewise linear in time, so the right-hand side has kinks at the knots:
the integration is restarted at every knot (each piece is smooth).

Joint work for the energy balance: W2 = int M2 dtheta (extra ODE state), and
W1 = int M1 dbeta by parts, W1 = M1 beta |_0^t - int beta dM1/dt dt (extra ODE state
S = int beta dM1/dt dt; dM1/dt is constant on each piece), with
beta = pi/2 - (lambda + psi_top) - phi the angle between the arms and the pole-top tangent.

Run ``python bench/scipy_vault.py`` for the reference vault and the baseline wall time.
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, root
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

G = 9.81
GROUND_Y = 0.20
# athlete (thesis table 6.1)
M1_MASS, I1, L1, L2 = 20.0, 2.96, 0.40, 0.35
M2_MASS, I2, L3 = 50.0, 5.67, 0.40
MTOT = M1_MASS + M2_MASS
# take-off (thesis table 6.2): x1, y1, phi, theta, vx1, vy1, dphi, dtheta
X0_TABLE62 = (3.57, 1.72, 0.4, 0.0, -8.7, 1.2, 0.2, 0.0)
RELEASE_RATIO = 0.99


# ------------------------------------------------------------------------------------------
# pole
# ------------------------------------------------------------------------------------------
def _elliptic(phit, k):
    m = k * k
    return ellipkinc(phit, m), ellipeinc(phit, m), ellipk(m), ellipe(m)


def _zero_moment_guess(ratio):
    """(p, k, phit) of the symmetric elastica with chord ratio l/L (2E(k)/K(k) - 1 = ratio)."""
    f = lambda k: 2.0 * ellipe(k * k) / ellipk(k * k) - 1.0 - ratio
    k = brentq(f, 1e-12, 1.0 - 1e-15, xtol=1e-15, rtol=1e-15)
    return np.array([2.0 * ellipk(k * k), k, 0.5 * math.pi])


def _pole_residual(z, ratio, mom):
    """Residuals and Jacobian of the pole equations; mom = M1 L / B, ratio = l / L."""
    p, k, phit = z
    Fi, Ei, K, E = _elliptic(phit, k)
    s, c = math.sin(phit), math.cos(phit)
    xh = 2.0 * (Ei + E) - (Fi + K)
    yh = 2.0 * k * c
    r = np.array([Fi + K - p,
                  (xh * xh + yh * yh) / (p * p) - ratio * ratio,
                  2.0 * k * p * c - mom])
    # derivatives of the elliptic integrals (argument k, parameter m = k^2)
    k2 = k * k
    d = math.sqrt(1.0 - k2 * s * s)
    dFi_dphi, dEi_dphi = 1.0 / d, d
    dEi_dk = (Ei - Fi) / k
    dFi_dk = Ei / (k * (1.0 - k2)) - Fi / k - k * s * c / ((1.0 - k2) * d)
    dK_dk = E / (k * (1.0 - k2)) - K / k
    dE_dk = (E - K) / k
    dxh_dk = 2.0 * (dEi_dk + dE_dk) - (dFi_dk + dK_dk)
    dxh_dphi = 2.0 * dEi_dphi - dFi_dphi
    dyh_dk, dyh_dphi = 2.0 * c, -2.0 * k * s
    q2 = xh * xh + yh * yh
    J = np.array([
        [-1.0, dFi_dk + dK_dk, dFi_dphi],
        [-2.0 * q2 / p ** 3, 2.0 * (xh * dxh_dk + yh * dyh_dk) / (p * p),
         2.0 * (xh * dxh_dphi + yh * dyh_dphi) / (p * p)],
        [2.0 * k * c, 2.0 * p * c, -2.0 * k * p * s],
    ])
    return r, J


def pole_state(z, l, B=2522.0, L=4.57):
    """Derived pole quantities from z = (p, k, phit) at chord l: dict(Rn, U, xh, yh, psi_top)."""
    p, k, phit = z
    Fi, Ei, K, E = _elliptic(phit, k)
    xh = 2.0 * (Ei + E) - (Fi + K)
    yh = 2.0 * k * math.cos(phit)
    Rn = (p / L) * B * xh / l
    U = 2.0 * (p / L) * B * (Ei + E - (1.0 - k * k) * p)
    psi_top = -2.0 * math.asin(k * math.sin(phit)) + math.atan2(-yh, xh)
    return {"Rn": Rn, "U": U, "xh": xh, "yh": yh, "psi_top": psi_top}


def solve_pole(l, M1, B=2522.0, L=4.57, guess=None):
    """Closed-form elastica: chord l, end moment M1 -> (Rn, U, z = (p, k, phit))."""
    ratio, mom = l / L, M1 * L / B
    z0 = _zero_moment_guess(ratio) if guess is None else np.asarray(guess, float)
    sol = root(_pole_residual, z0, args=(ratio, mom), jac=True, method="hybr",
               options={"xtol": 1e-13})
    z = sol.x
    # judged on the residual: hybr may report "xtol too small" once at machine precision
    if not np.all(np.isfinite(sol.fun)) or np.max(np.abs(sol.fun)) > 1e-11:
        raise RuntimeError(f"pole solve failed at l/L={ratio:.6f}, M1={M1:.3f}: {sol.message}")
    ps = pole_state(z, l, B, L)
    if not (z[1] > 0.0 and ps["xh"] > 0.0):
        raise RuntimeError(f"non-physical pole solution at l/L={ratio:.6f}, M1={M1:.3f}: z={z}")
    return ps["Rn"], ps["U"], z


# ------------------------------------------------------------------------------------------
# athlete
# ------------------------------------------------------------------------------------------
def points(q):
    """hands, shoulder, cm1, cm2, whole-body CoM for q = (x1, y1, phi, theta)."""
    x1, y1, phi, th = q[:4]
    sp, cp = math.sin(phi), math.cos(phi)
    s2, c2 = math.sin(phi + th), math.cos(phi + th)
    hands = np.array([x1 + L1 * sp, y1 + L1 * cp])
    shoulder = np.array([x1 - L2 * sp, y1 - L2 * cp])
    cm1 = np.array([x1, y1])
    cm2 = shoulder - L3 * np.array([s2, c2])
    com = (M1_MASS * cm1 + M2_MASS * cm2) / MTOT
    return hands, shoulder, cm1, cm2, com


def _jac_cm2(phi, th):
    s1, c1 = math.sin(phi), math.cos(phi)
    s2, c2 = math.sin(phi + th), math.cos(phi + th)
    return np.array([[1.0, 0.0, -L2 * c1 - L3 * c2, -L3 * c2],
                     [0.0, 1.0, L2 * s1 + L3 * s2, L3 * s2]])


def velocities(y):
    """Velocities of cm1, cm2 and of the whole-body CoM."""
    qd = y[4:8]
    v1 = qd[:2]
    v2 = _jac_cm2(y[2], y[3]) @ qd
    return v1, v2, (M1_MASS * v1 + M2_MASS * v2) / MTOT


def mechanical_energy(y, U):
    """Kinetic + potential (m g y from the origin) + pole strain energy U."""
    v1, v2, _ = velocities(y)
    _, _, cm1, cm2, _ = points(y)
    dphi, dth = y[6], y[7]
    T = (0.5 * M1_MASS * v1 @ v1 + 0.5 * I1 * dphi ** 2 + 0.5 * M2_MASS * v2 @ v2
         + 0.5 * I2 * (dphi + dth) ** 2)
    V = G * (M1_MASS * cm1[1] + M2_MASS * cm2[1])
    return T + V + U


def accelerations(y, Fpole, M1, M2):
    """qdd from M(q) qdd = J_hand^T F + (0,0,-M1,M2) - dV/dq - m2 J2^T (dJ2/dt qd)."""
    x1, y1, phi, th, vx, vy, dphi, dth = y
    J2 = _jac_cm2(phi, th)
    w2 = dphi + dth
    # convective acceleration of cm2 (dJ2/dt qd)
    a2c = np.array([L2 * math.sin(phi) * dphi ** 2 + L3 * math.sin(phi + th) * w2 ** 2,
                    L2 * math.cos(phi) * dphi ** 2 + L3 * math.cos(phi + th) * w2 ** 2])
    Mm = M2_MASS * J2.T @ J2
    Mm[0, 0] += M1_MASS
    Mm[1, 1] += M1_MASS
    Mm[2, 2] += I1 + I2
    Mm[2, 3] += I2
    Mm[3, 2] += I2
    Mm[3, 3] += I2
    Jh = np.array([[1.0, 0.0, L1 * math.cos(phi), 0.0],
                   [0.0, 1.0, -L1 * math.sin(phi), 0.0]])
    Q = Jh.T @ Fpole + np.array([0.0, 0.0, -M1, M2])
    Q -= G * (M1_MASS * np.array([0.0, 1.0, 0.0, 0.0]) + M2_MASS * J2[1])
    Q -= M2_MASS * J2.T @ a2c
    return np.linalg.solve(Mm, Q)


def pole_force(hands, Rn, M1):
    l = math.hypot(hands[0], hands[1])
    u = hands / l
    n = np.array([-u[1], u[0]])
    return Rn * u + (-M1 / l) * n


# ------------------------------------------------------------------------------------------
# simulation
# ------------------------------------------------------------------------------------------
class _Torques:
    """Piecewise linear through the knots, constant before the first and after the last."""

    def __init__(self, t, M1, M2):
        self.t = np.asarray(t, float)
        self.M1 = np.asarray(M1, float)
        self.M2 = np.asarray(M2, float)

    def __call__(self, t):
        return float(np.interp(t, self.t, self.M1)), float(np.interp(t, self.t, self.M2))

    def slope1(self, ta, tb):
        """dM1/dt on the piece [ta, tb] (no knot inside)."""
        tm = 0.5 * (ta + tb)
        i = np.searchsorted(self.t, tm)
        if i == 0 or i >= self.t.size:
            return 0.0
        return (self.M1[i] - self.M1[i - 1]) / (self.t[i] - self.t[i - 1])


def simulate(t_knots, M1_knots, M2_knots, rtol=1e-10, atol=1e-10, B=2522.0, L=4.57,
             x0=X0_TABLE62, t_max=2.5, method="DOP853", output_rate=500.0):
    """Vault from take-off to release (chord = 0.99 L) and ballistic flight of the CoM.

    Output on a uniform grid of at least ``output_rate`` Hz (vaultopt's default, 500 Hz) plus the
    knots and the release; each output point costs one more pole solve (for Rn, U, beta).
    Returns dict(t, y (8 x n), release_time, peak_height_m, peak_x_m, energy (n,),
    W1, W2 (n,), balance = energy - W1 - W2, Rn, U, com (2 x n), vcom (2 x n), sol(t) -> y,
    nfev, n_pole_solves).
    """
    tq = _Torques(t_knots, M1_knots, M2_knots)
    y0 = np.asarray(x0, float)
    hands0 = points(y0)[0]
    _, _, zs = solve_pole(math.hypot(*hands0), tq(0.0)[0], B, L)
    cache = {"z": zs, "n": 0}
    target = RELEASE_RATIO * L

    def pole_at(y, M1):
        hands = points(y)[0]
        l = math.hypot(hands[0], hands[1])
        Rn, U, z = solve_pole(l, M1, B, L, guess=cache["z"])
        cache["z"] = z
        cache["n"] += 1
        return hands, l, Rn, U, z

    def beta_of(y, hands, l, z):
        ps = pole_state(z, l, B, L)
        lam = math.atan2(hands[1], hands[0])
        return 0.5 * math.pi - (lam + ps["psi_top"]) - y[2]

    def make_rhs(dM1):
        def rhs(t, Y):
            y = Y[:8]
            M1, M2 = tq(t)
            try:
                hands, l, Rn, U, z = pole_at(y, M1)
            except RuntimeError:
                # trial stage outside the pole's compressive range (e.g. chord > L on a long
                # step near release): NaN makes the RK error estimate fail -> step rejected
                return np.full(10, np.nan)
            qdd = accelerations(y, pole_force(hands, Rn, M1), M1, M2)
            beta = beta_of(y, hands, l, z)
            return np.concatenate([y[4:8], qdd, [M2 * y[7], beta * dM1]])
        return rhs

    def release(t, Y):
        return math.hypot(*points(Y[:8])[0]) - target
    release.terminal, release.direction = True, 1.0

    edges = [0.0] + [float(t) for t in tq.t if 0.0 < t < t_max] + [t_max]
    Y = np.concatenate([y0, [0.0, 0.0]])
    pieces, nfev, t_rel = [], 0, None
    for ta, tb in zip(edges[:-1], edges[1:]):
        sol = solve_ivp(make_rhs(tq.slope1(ta, tb)), (ta, tb), Y, method=method, rtol=rtol,
                        atol=atol, dense_output=True, events=release)
        nfev += sol.nfev
        if sol.status < 0:
            raise RuntimeError(f"integration failed at t={sol.t[-1]:.6f}: {sol.message}")
        if sol.status == 1:
            t_rel = float(sol.t_events[0][0])
            pieces.append((ta, t_rel, sol.sol))
            break
        pieces.append((ta, tb, sol.sol))
        Y = sol.y[:, -1]
    if t_rel is None:
        raise RuntimeError("no release before t_max")

    def dense(t):
        """Dense output (7th order for DOP853) on [0, release]; t outside is clamped."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, t_rel)
        out = np.empty((10, t.size))
        ends = np.array([tb for _, tb, _ in pieces])
        for i, ti in enumerate(t):
            ta, tb, s = pieces[min(int(np.searchsorted(ends, ti)), len(pieces) - 1)]
            out[:, i] = s(min(max(ti, ta), tb))
        return out

    # output grid: uniform at >= output_rate, piece edges, release
    tg = [np.linspace(ta, tb, max(2, int(math.ceil((tb - ta) * output_rate)) + 1))
          for ta, tb, _ in pieces]
    t_out = np.unique(np.concatenate(tg))
    Yout = dense(t_out)
    n = t_out.size
    energy, W1, Rn_o, U_o = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    com, vcom = np.empty((2, n)), np.empty((2, n))
    cache["z"] = zs
    beta0 = None
    for i in range(n):
        y = Yout[:8, i]
        M1, _ = tq(t_out[i])
        hands, l, Rn, U, z = pole_at(y, M1)
        beta = beta_of(y, hands, l, z)
        if beta0 is None:
            beta0 = beta
        energy[i] = mechanical_energy(y, U)
        W1[i] = M1 * beta - tq(0.0)[0] * beta0 - Yout[9, i]
        Rn_o[i], U_o[i] = Rn, U
        com[:, i] = points(y)[4]
        vcom[:, i] = velocities(y)[2]
    W2 = Yout[8]
    vy = max(vcom[1, -1], 0.0)
    peak_h = com[1, -1] + vy ** 2 / (2.0 * G) - GROUND_Y
    peak_x = com[0, -1] + vcom[0, -1] * vy / G
    return {"t": t_out, "y": Yout[:8], "release_time": t_rel, "peak_height_m": peak_h,
            "peak_x_m": peak_x, "energy": energy, "W1": W1, "W2": W2,
            "balance": energy - W1 - W2, "Rn": Rn_o, "U": U_o, "com": com, "vcom": vcom,
            "sol": lambda t: dense(t)[:8], "nfev": nfev, "n_pole_solves": cache["n"]}


PROFILE = ([0.0, 0.3, 0.6, 1.0], [0.0, 100.0, 100.0, 0.0], [0.0, 200.0, 300.0, 100.0])


def _median_ms(f, n=5):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e3 * np.median(times), 1e3 * min(times), 1e3 * max(times)


def main():
    res = simulate(*PROFILE)
    full = _median_ms(lambda: simulate(*PROFILE))
    bare = _median_ms(lambda: simulate(*PROFILE, output_rate=1.0))
    bal = res["balance"]
    print("scipy baseline: solve_ivp(DOP853, rtol=atol=1e-10) + scipy.optimize.root on the "
          "scipy.special closed-form pole at every RHS call")
    print(f"torques           t={PROFILE[0]}, M1={PROFILE[1]}, M2={PROFILE[2]}")
    print(f"release time      {res['release_time']:.9f} s")
    print(f"peak height       {res['peak_height_m']:.9f} m (whole-body CoM, above ground)")
    print(f"peak x            {res['peak_x_m']:.9f} m")
    print(f"energy at t=0     {res['energy'][0]:.4f} J, at release {res['energy'][-1]:.4f} J")
    print(f"W1, W2 at release {res['W1'][-1]:.4f} J, {res['W2'][-1]:.4f} J")
    print(f"E - W1 - W2       max |drift| = {np.ptp(bal):.3e} J over {res['t'].size} "
          f"output points")
    print(f"RHS evaluations   {res['nfev']}, pole solves {res['n_pole_solves']} "
          f"(incl. {res['t'].size} at output points)")
    print(f"wall time         {full[0]:.1f} ms median of 5 (min {full[1]:.1f}, max {full[2]:.1f})"
          f", 500 Hz output")
    print(f"  integration only {bare[0]:.1f} ms median of 5 (min {bare[1]:.1f}, "
          f"max {bare[2]:.1f}), output at knots/release only")


if __name__ == "__main__":
    main()
