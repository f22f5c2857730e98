"""Cross-check of vaultopt's CasADi vault model against the independent SciPy implementation.

``bench/scipy_vault.py`` (numpy + scipy only, no code shared with vaultopt) integrates the same
model with solve_ivp (DOP853) and a closed-form elastica solved by scipy.optimize.root at every
right-hand-side call. It is first checked on its own (reference numbers of
docs/model.md (Reference numbers), Lagrange's equations by finite differences, energy balance), then
vaultopt's trajectory is compared with it.

Tolerances (measured; both integrators at rtol = atol = 1e-10, reference torque profile):

=====================  ===========  =========  =====================================
quantity               measured     asserted   note
=====================  ===========  =========  =====================================
x1, y1 [m]             6.0e-9       1e-7
phi, theta [rad]       1.9e-8       1e-7
vx1, vy1 [m/s]         6.7e-8       1e-6
dphi, dtheta [rad/s]   2.2e-7       1e-6       largest just before release
com x, y [m]           5.4e-9       1e-7
Rn [N]                 2.7e-6       3e-5       (Rn up to 1.5 kN)
E_pole, E_total [J]    8.7e-6       1e-4       (energies up to 5.9 kJ)
release time [s]       4.7e-10      3e-9       vaultopt's secant locates it to 1e-9 s
peak height [m]        2.5e-9       3e-8
peak x [m]             1.1e-8       1e-7
=====================  ===========  =========  =====================================

The differences are the global error of IDAS at 1e-10: the SciPy solution at 1e-10 is within
1e-10 (positions) / 4e-9 (rates) of its own 1e-13 solution, and with vaultopt at rtol = atol =
1e-12 the state differences drop to <= 7.5e-10 (release time 1.9e-10 s, peak height 2.2e-9 m).
So the models agree to integration accuracy; the asserted bounds leave a ~5-10x margin.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "bench"))
import scipy_vault as sv  # noqa: E402

B, L = 2522.0, 4.57
X0 = np.array([3.57, 1.72, 0.4, 0.0, -8.7, 1.2, 0.2, 0.0])
PROFILE = ([0.0, 0.3, 0.6, 1.0], [0.0, 100.0, 100.0, 0.0], [0.0, 200.0, 300.0, 100.0])
ZERO = ([0.0], [0.0], [0.0])
STATES = ["x1_m", "y1_m", "phi_rad", "theta_rad", "vx1_mps", "vy1_mps", "dphi_radps",
          "dtheta_radps"]
STATE_TOL = [1e-7, 1e-7, 1e-7, 1e-7, 1e-6, 1e-6, 1e-6, 1e-6]


# ------------------------------------------------------------------------------------------
# the SciPy model on its own
# ------------------------------------------------------------------------------------------
def test_scipy_pole_reference_numbers():
    Rn, U, z = sv.solve_pole(0.9 * L, 0.0)
    assert Rn == pytest.approx(1255.0, abs=0.05)
    assert U == pytest.approx(558.8, abs=0.05)
    assert sv.solve_pole(0.9 * L, 200.0)[0] == pytest.approx(1111.4, abs=0.05)
    assert sv.solve_pole(0.9 * L, -200.0)[0] == pytest.approx(1397.5, abs=0.05)


def test_scipy_takeoff_reference_numbers():
    hands, _, _, _, com = sv.points(X0)
    l = math.hypot(*hands)
    assert l / L == pytest.approx(0.9346, abs=5e-5)
    _, U, _ = sv.solve_pole(l, 0.0)
    assert U == pytest.approx(362.1, abs=0.05)
    np.testing.assert_allclose(com, [3.361, 1.227], atol=5e-4)
    np.testing.assert_allclose(sv.velocities(X0)[2], [-8.799, 1.242], atol=5e-4)
    assert sv.mechanical_energy(X0, U) == pytest.approx(3968.3, abs=0.05)


def _lagrangian(q, qd):
    """T - V written out directly from the segment positions (independent of sv's TMT form)."""
    x1, y1, phi, th = q
    dx, dy, dphi, dth = qd
    w = dphi + dth
    v2x = dx - 0.35 * math.cos(phi) * dphi - 0.40 * math.cos(phi + th) * w
    v2y = dy + 0.35 * math.sin(phi) * dphi + 0.40 * math.sin(phi + th) * w
    y2 = y1 - 0.35 * math.cos(phi) - 0.40 * math.cos(phi + th)
    T = 0.5 * 20 * (dx * dx + dy * dy) + 0.5 * 2.96 * dphi ** 2 \
        + 0.5 * 50 * (v2x ** 2 + v2y ** 2) + 0.5 * 5.67 * w ** 2
    return T - 9.81 * (20 * y1 + 50 * y2)


@pytest.mark.parametrize("y, M1, M2", [(X0, 0.0, 0.0), (X0, 100.0, 250.0),
                                        (np.array([1.2, 3.1, -0.3, 1.1, -2.0, 4.0, -1.5, 3.0]),
                                         -80.0, 150.0)])
def test_scipy_accelerations_satisfy_lagrange(y, M1, M2):
    """d/dt dL/dqd - dL/dq = J_hand^T F + (0,0,-M1,M2), derivatives by finite differences."""
    q, qd = y[:4], y[4:]
    hands = sv.points(y)[0]
    Rn, _, _ = sv.solve_pole(math.hypot(*hands), M1)
    F = sv.pole_force(hands, Rn, M1)
    qdd = sv.accelerations(y, F, M1, M2)
    eye = np.eye(4)

    def mass(qq):  # exact Hessian of the quadratic kinetic energy (central differences, h = 1)
        f = lambda v: _lagrangian(qq, v)
        return np.array([[(f(a + b) - f(a - b) - f(b - a) + f(-a - b)) / 4.0
                          for b in eye] for a in eye])

    p = lambda qq: mass(qq) @ qd                       # generalised momentum
    h = 1e-5
    dpdt = (p(q + h * qd) - p(q - h * qd)) / (2 * h) + mass(q) @ qdd
    dLdq = np.array([(_lagrangian(q + h * e, qd) - _lagrangian(q - h * e, qd)) / (2 * h)
                     for e in eye])
    hand = lambda qq: np.array([qq[0] + 0.40 * math.sin(qq[2]), qq[1] + 0.40 * math.cos(qq[2])])
    Jh = np.column_stack([(hand(q + h * e) - hand(q - h * e)) / (2 * h) for e in eye])
    Q = Jh.T @ F + np.array([0.0, 0.0, -M1, M2])
    # measured residual 5e-8 (forces ~1e3 N): a 1e-6 error in any acceleration would fail
    np.testing.assert_allclose(dpdt - dLdq, Q, rtol=0, atol=1e-6)


@pytest.fixture(scope="module")
def scipy_runs():
    return {"profile": sv.simulate(*PROFILE), "zero": sv.simulate(*ZERO)}


@pytest.mark.parametrize("case", ["profile", "zero"])
def test_scipy_energy_balance(scipy_runs, case):
    r = scipy_runs[case]
    assert r["energy"][0] == pytest.approx(3968.3049, abs=1e-3)
    # measured: 4.8e-7 J (profile; joints do ~1.9 kJ of work), 2.4e-7 J (zero torques)
    assert np.ptp(r["balance"]) < 5e-6
    if case == "zero":
        assert np.ptp(r["energy"]) < 5e-6


# ------------------------------------------------------------------------------------------
# vaultopt (CasADi / IDAS) against the SciPy model
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def vaultopt_runs():
    from vaultopt.model.athlete import REIJNE2016_SEGMENTS
    from vaultopt.model.pole import PoleProperties
    from vaultopt.model.torques import TorqueProfile as PiecewiseLinear
    from vaultopt.problem.types import Simulation as SimOptions
    from vaultopt.solve.simulate import Simulator
    from vaultopt.model.vault import VaultModel

    m = VaultModel(REIJNE2016_SEGMENTS)
    sim = Simulator(m, rtol=1e-10, atol=1e-10)
    out = {}
    for name, (t, M1, M2) in {"profile": PROFILE, "zero": ZERO}.items():
        out[name] = sim.run(PoleProperties(B, L), X0.copy(),
                            PiecewiseLinear(t, np.column_stack([M1, M2])), SimOptions())
    return out


def _mine_at(r, t, knots):
    """SciPy states and derived quantities at the times t (clamped to the SciPy release)."""
    tc = np.minimum(t, r["release_time"])
    Y = r["sol"](tc)
    out = {n: Y[i] for i, n in enumerate(STATES)}
    Rn, U, cx, cy, E = (np.empty(t.size) for _ in range(5))
    z = None
    for i in range(t.size):
        y = Y[:, i]
        M1 = float(np.interp(tc[i], knots[0], knots[1]))
        hands, _, _, _, com = sv.points(y)
        Rn[i], U[i], z = sv.solve_pole(math.hypot(*hands), M1, guess=z)
        cx[i], cy[i] = com
        E[i] = sv.mechanical_energy(y, U[i])
    out.update(Rn_N=Rn, E_pole_J=U, com_x_m=cx, com_y_m=cy, E_total_J=E)
    return out


@pytest.mark.parametrize("case", ["profile", "zero"])
def test_vaultopt_matches_scipy(scipy_runs, vaultopt_runs, case):
    knots = PROFILE if case == "profile" else ZERO
    r, res = scipy_runs[case], vaultopt_runs[case]
    assert res.released
    c = res.columns
    t = np.asarray(c["time_s"], float)
    assert t[0] == 0.0 and t.size > 100
    mine = _mine_at(r, t, knots)
    errs = {}
    for name, tol in zip(STATES, STATE_TOL):
        errs[name] = np.max(np.abs(mine[name] - c[name]))
        assert errs[name] < tol, (name, errs[name])
    for name, tol in [("com_x_m", 1e-7), ("com_y_m", 1e-7), ("Rn_N", 3e-5),
                      ("E_pole_J", 1e-4), ("E_total_J", 1e-4)]:
        errs[name] = np.max(np.abs(mine[name] - c[name]))
        assert errs[name] < tol, (name, errs[name])
    assert abs(res.release_time - r["release_time"]) < 3e-9
    assert abs(res.summary["peak_height_m"] - r["peak_height_m"]) < 3e-8
    assert abs(res.summary["peak_x_m"] - r["peak_x_m"]) < 1e-7
    # joint work at release (the release times differ by < 1e-9 s; joint power < 7 kW)
    assert abs(c["W1_J"][-1] - r["W1"][-1]) < 1e-4
    assert abs(c["W2_J"][-1] - r["W2"][-1]) < 1e-4
