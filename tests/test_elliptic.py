"""Independent checks of vaultopt.elliptic (Carlson-form F, E, K, E as CasADi expressions).

Reference values come from scipy.special (parameter m = k^2: ellipkinc, ellipeinc, ellipk, ellipe),
derivatives from the textbook formulas (DLMF 19.4) and from central finite differences of scipy.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.special as sps

from vaultopt.model.elliptic import (ELLIP_FE, ELLIP_KE, carlson_legendre, ellip_fd, ellip_fe, ellip_KD,
                               ellip_KE, fd_partials)

PI = math.pi
KS = [0.0, 0.05, -0.1, 0.3, 0.5, -0.5, 0.7, 0.9, 0.95, 0.99, -0.99]
# dense grid over |phi| < 3 pi / 2 plus the points where the formulation switches branch
_SPECIAL = [0.0, PI / 2, PI, 0.75 * PI, 1.25 * PI, 1.5 * PI - 1e-9]
PHIS = np.unique(np.concatenate([
    np.linspace(-1.5 * PI + 1e-9, 1.5 * PI - 1e-9, 1201),
    [sgn * (v + d) for v in _SPECIAL for d in (-1e-12, 0.0, 1e-12) for sgn in (1, -1)],
]))
PHIS = PHIS[np.abs(PHIS) < 1.5 * PI]


def _fe(phi, k):
    """ELLIP_FE evaluated element-wise on numpy arrays."""
    phi = np.atleast_1d(np.asarray(phi, float))
    k = np.broadcast_to(np.asarray(k, float), phi.shape)
    F, E = ELLIP_FE.map(phi.size)(phi[None, :], k[None, :])
    return np.asarray(F).ravel(), np.asarray(E).ravel()


def _jac_function():
    phi, k = ca.SX.sym("phi"), ca.SX.sym("k")
    F, E = ellip_fe(phi, k)
    J = ca.jacobian(ca.vertcat(F, E), ca.vertcat(phi, k))
    H = ca.hessian(F + E, ca.vertcat(phi, k))[0]
    return ca.Function("fe_jac", [phi, k], [J, H])


JAC = _jac_function()


def _jac(phi, k):
    J, H = JAC(phi, k)
    return np.asarray(J), np.asarray(H)


def _dF_dk(phi, k):
    """d F / d k (modulus), DLMF 19.4.2 rewritten for the modulus."""
    m, kp2 = k * k, 1.0 - k * k
    s, c = math.sin(phi), math.cos(phi)
    D = math.sqrt(1.0 - m * s * s)
    F, E = sps.ellipkinc(phi, m), sps.ellipeinc(phi, m)
    return E / (k * kp2) - F / k - k * s * c / (kp2 * D)


def _dE_dk(phi, k):
    m = k * k
    return (sps.ellipeinc(phi, m) - sps.ellipkinc(phi, m)) / k


# ----------------------------------------------------------------------------- values
@pytest.mark.parametrize("k", KS)
def test_incomplete_values_match_scipy(k):
    """F(phi,k), E(phi,k) equal scipy's ellipkinc/ellipeinc(phi, k^2) to 1e-13 on |phi| < 3pi/2,
    including negative phi, |phi| > pi/2 (quasi-periodic continuation) and the switch points."""
    F, E = _fe(PHIS, k)
    Fs, Es = sps.ellipkinc(PHIS, k * k), sps.ellipeinc(PHIS, k * k)
    scale = np.maximum(1.0, np.abs(Fs))
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(E))
    assert np.max(np.abs(F - Fs) / scale) < 1e-13
    assert np.max(np.abs(E - Es) / np.maximum(1.0, np.abs(Es))) < 1e-13


@pytest.mark.parametrize("k", KS)
def test_symmetry_and_quasi_periodicity(k):
    """F, E are odd in phi, even in k, and F(phi + pi) = F(phi) + 2K (same for E)."""
    phi = np.linspace(-PI / 2 + 1e-3, PI / 2 - 1e-3, 101)
    F, E = _fe(phi, k)
    Fm, Em = _fe(-phi, k)
    Fk, Ek_ = _fe(phi, -k)
    Fp, Ep = _fe(phi + PI, k)
    K, Ek = (float(v) for v in ELLIP_KE(k))
    np.testing.assert_allclose(Fm, -F, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Em, -E, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Fk, F, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Ek_, E, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Fp, F + 2 * K, rtol=0, atol=2e-14)
    np.testing.assert_allclose(Ep, E + 2 * Ek, rtol=0, atol=2e-14)


@pytest.mark.parametrize("k", KS + [0.999])
def test_complete_values_match_scipy(k):
    """K(k), E(k) (Function and symbolic ellip_KE) equal scipy ellipk/ellipe(k^2) to 1e-13."""
    K, Ek = (float(v) for v in ELLIP_KE(k))
    ks = ca.SX.sym("k")
    Ksym, Esym = ellip_KE(ks)
    K2, E2 = (float(v) for v in ca.Function("ke", [ks], [Ksym, Esym])(k))
    for a, b in ((K, sps.ellipk(k * k)), (Ek, sps.ellipe(k * k)), (K2, K), (E2, Ek)):
        assert abs(a - b) < 1e-13 * max(1.0, abs(b))
    Fh, Eh = _fe(PI / 2, k)
    assert abs(Fh[0] - K) < 1e-13 * K and abs(Eh[0] - Ek) < 1e-13


def test_known_values():
    """Textbook values: K(0) = E(0) = pi/2, F(phi, 0) = E(phi, 0) = phi, E(pi/2, 1-) -> 1."""
    K, Ek = (float(v) for v in ELLIP_KE(0.0))
    assert K == pytest.approx(PI / 2, abs=1e-15) and Ek == pytest.approx(PI / 2, abs=1e-15)
    phi = np.array([-4.0, -2.0, -0.3, 0.7, 2.5, 4.2])
    F, E = _fe(phi, 0.0)
    np.testing.assert_allclose(F, phi, rtol=0, atol=1e-14)
    np.testing.assert_allclose(E, phi, rtol=0, atol=1e-14)
    # E(1-) = 1, K(k) ~ ln(4/k') for k -> 1
    k = 1.0 - 1e-10
    K, Ek = (float(v) for v in ELLIP_KE(k))
    assert abs(Ek - 1.0) < 1e-8
    kp = math.sqrt(1 - k * k)
    assert abs(K - math.log(4 / kp)) < 1e-8


# ----------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("k", [0.0, 0.3, -0.5, 0.8, 0.99])
def test_phi_derivatives_analytic(k):
    """CasADi dF/dphi = 1/sqrt(1 - k^2 sin^2 phi), dE/dphi = sqrt(1 - k^2 sin^2 phi) on the grid."""
    worst = 0.0
    for phi in PHIS[::7]:
        J, _ = _jac(phi, k)
        D = math.sqrt(1.0 - k * k * math.sin(phi) ** 2)
        worst = max(worst, abs(J[0, 0] * D - 1.0), abs(J[1, 0] / D - 1.0))
    assert worst < 1e-12


@pytest.mark.parametrize("k", [0.1, 0.3, -0.5, 0.8, 0.95, 0.99])
def test_k_derivatives_analytic_and_fd(k):
    """CasADi dF/dk, dE/dk against the closed forms (DLMF 19.4.2-3) and against central finite
    differences of scipy in k; also dK/dk, dE/dk of the complete integrals."""
    h = 1e-5
    for phi in np.concatenate([PHIS[::23], [-PI / 2, PI / 2, -PI, PI]]):
        J, _ = _jac(phi, k)
        aF, aE = _dF_dk(phi, k), _dE_dk(phi, k)
        fdF = (sps.ellipkinc(phi, (k + h) ** 2) - sps.ellipkinc(phi, (k - h) ** 2)) / (2 * h)
        fdE = (sps.ellipeinc(phi, (k + h) ** 2) - sps.ellipeinc(phi, (k - h) ** 2)) / (2 * h)
        sF = max(1.0, abs(aF))
        assert abs(J[0, 1] - aF) < 1e-10 * sF, (phi, J[0, 1], aF)
        assert abs(J[1, 1] - aE) < 1e-10 * max(1.0, abs(aE)), (phi, J[1, 1], aE)
        # finite-difference truncation ~ h^2 * d3F/dk3, large only as k -> 1
        tol_fd = 1e-7 if abs(k) < 0.9 else 2e-5
        assert abs(J[0, 1] - fdF) < tol_fd * sF
        assert abs(J[1, 1] - fdE) < tol_fd * max(1.0, abs(aE))
    kk = ca.SX.sym("k")
    K, Ek = ellip_KE(kk)
    dK, dE = (float(v) for v in ca.Function("d", [kk], [ca.gradient(K, kk), ca.gradient(Ek, kk)])(k))
    Ks, Es = sps.ellipk(k * k), sps.ellipe(k * k)
    assert dK == pytest.approx(Es / (k * (1 - k * k)) - Ks / k, rel=1e-11)
    assert dE == pytest.approx((Es - Ks) / k, rel=1e-11)


def test_k_derivative_zero_at_k0():
    """At k = 0 the integrals are even in k, so every k-derivative vanishes (and is finite)."""
    for phi in (-4.0, -PI / 2, -1.0, 0.5, PI / 2, 2.0, 4.5):
        J, H = _jac(phi, 0.0)
        assert np.all(np.isfinite(J)) and np.all(np.isfinite(H))
        assert abs(J[0, 1]) < 1e-15 and abs(J[1, 1]) < 1e-15


@pytest.mark.parametrize("k", [0.0, 0.2, 0.5, 0.9, 0.99])
def test_finite_jacobian_at_minus_half_pi(k):
    """The reason for the signed-root formulation: at phi = -pi/2 (bottom of the elastica,
    cos phi = 0) the Jacobian and Hessian are finite and equal the analytic values
    dF/dphi = 1/k', dE/dphi = k', dF/dk = -dK/dk, dE/dk = -dE(k)/dk; likewise at +pi/2."""
    kp = math.sqrt(1 - k * k)
    Ks, Es = sps.ellipk(k * k), sps.ellipe(k * k)
    dK = Es / (k * kp * kp) - Ks / k if k else 0.0
    dE = (Es - Ks) / k if k else 0.0
    for sgn in (-1.0, 1.0):
        J, H = _jac(sgn * PI / 2, k)
        assert np.all(np.isfinite(J)) and np.all(np.isfinite(H))
        assert J[0, 0] == pytest.approx(1 / kp, rel=1e-13)
        assert J[1, 0] == pytest.approx(kp, rel=1e-13)
        assert J[0, 1] == pytest.approx(sgn * dK, rel=1e-10, abs=1e-14)
        assert J[1, 1] == pytest.approx(sgn * dE, rel=1e-10, abs=1e-14)
    # exactly cos = 0 (not the rounded cos(-pi/2) = 6e-17): Carlson core with c = 0 literally
    s, c, kk = ca.SX.sym("s"), ca.SX.sym("c"), ca.SX.sym("k")
    rf, rd = carlson_legendre(s, c, kk)
    x = ca.vertcat(s, c, kk)
    f = ca.Function("f", [x], [rf, rd, ca.jacobian(ca.vertcat(rf, rd), x)])
    rf0, rd0, J0 = f([-1.0, 0.0, k])
    assert np.all(np.isfinite(np.asarray(J0)))
    # R_F(0, k'^2, 1) = K(k), R_D(0, k'^2, 1) = 3 (K - E) / k^2
    assert float(rf0) == pytest.approx(Ks, rel=1e-13)
    if k:
        assert float(rd0) == pytest.approx(3 * (Ks - Es) / k ** 2, rel=1e-12)


@pytest.mark.parametrize("phi0", [0.75 * PI, -0.75 * PI, PI / 2, -PI / 2, PI, -PI])
def test_derivatives_continuous_across_branch_switches(phi0):
    """Value, gradient and Hessian are continuous where the formulation switches expression
    (|phi| = pi/2: signed root, |phi| = 3pi/4: reflection)."""
    k = 0.8
    Ja, Ha = _jac(phi0 - 1e-9, k)
    Jb, Hb = _jac(phi0 + 1e-9, k)
    np.testing.assert_allclose(Ja, Jb, rtol=0, atol=1e-8)
    np.testing.assert_allclose(Ha, Hb, rtol=0, atol=1e-7)
    Fa, _ = _fe(phi0 - 1e-9, k)
    Fb, _ = _fe(phi0 + 1e-9, k)
    assert abs(Fb[0] - Fa[0] - 2e-9 / math.sqrt(1 - k * k * math.sin(phi0) ** 2)) < 1e-14


# ----------------------------------------------------------------------------- (F, D) and partials
def _fd_numeric(phi, k):
    ph, kk = ca.SX.sym("phi"), ca.SX.sym("k")
    K, Dc = ellip_KD(kk)
    F, D = ellip_fd(ph, kk, (K, Dc))
    P = fd_partials(ph, kk, F, D, K, Dc)
    f = ca.Function("fd", [ph, kk], [ca.vertcat(F, D, K, Dc), P])
    w, P = f(phi, k)
    return np.asarray(w).ravel(), np.asarray(P)


def _scipy_w(phi, k):
    m = k * k
    F, E = sps.ellipkinc(phi, m), sps.ellipeinc(phi, m)
    K, Ek = sps.ellipk(m), sps.ellipe(m)
    return np.array([F, (F - E) / m, K, (K - Ek) / m])


@pytest.mark.parametrize("k", [0.05, 0.1, 0.3, 0.6, 0.9, 0.99])
def test_D_and_closed_form_partials_match_scipy(k):
    """D = (F - E)/k^2 and its complete form equal scipy's (F - E)/k^2 (to 1e-12 relative, the
    cancellation in scipy's difference included); the closed-form partials of fd_partials equal
    central finite differences of scipy in phi and k (to 1e-6 relative: FD truncation)."""
    h = 1e-5
    for phi in np.concatenate([PHIS[::37], [-PI / 2, PI / 2, PI, 3.3]]):
        w, P = _fd_numeric(phi, k)
        ws = _scipy_w(phi, k)
        assert np.all(np.abs(w - ws) < 1e-12 * np.maximum(1.0, np.abs(ws)) / (k * k)), (phi, w, ws)
        dphi = (_scipy_w(phi + h, k) - _scipy_w(phi - h, k)) / (2 * h)
        dk = (_scipy_w(phi, k + h) - _scipy_w(phi, k - h)) / (2 * h)
        tol = (1e-6 if k < 0.9 else 1e-4) * np.maximum(1.0, np.abs(dk))
        assert np.all(np.abs(P[:, 0] - dphi) < 1e-6 * np.maximum(1.0, np.abs(dphi))), phi
        assert np.all(np.abs(P[:, 1] - dk) < tol), (phi, P[:, 1], dk)


def test_closed_form_partials_equal_algorithmic_derivatives():
    """The closed forms equal CasADi's derivatives through the Carlson duplication steps (the
    collocation uses the first, the simulator's Newton the second) to 1e-10."""
    ph, kk = ca.SX.sym("phi"), ca.SX.sym("k")
    K, Dc = ellip_KD(kk)
    F, D = ellip_fd(ph, kk, (K, Dc))
    w = ca.vertcat(F, D, K, Dc)
    f = ca.Function("ad", [ph, kk], [fd_partials(ph, kk, F, D, K, Dc),
                                     ca.jacobian(w, ca.vertcat(ph, kk))])
    for k in (0.03, 0.2, 0.5, 0.8, 0.95):
        for phi in (-PI / 2, -1.0, 0.3, PI / 2, 2.0, 0.75 * PI + 1e-3, 3.4):
            P, J = (np.asarray(v) for v in f(phi, k))
            assert np.max(np.abs(P - J) / np.maximum(1.0, np.abs(J))) < 1e-10, (k, phi)
