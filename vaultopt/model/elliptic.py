"""Incomplete and complete elliptic integrals as differentiable CasADi expressions.

Notation (thesis eq. 4.27-4.28, modulus k, *not* the parameter m = k^2 of scipy.special):

    F(phi, k) = int_0^phi dt / sqrt(1 - k^2 sin^2 t)
    E(phi, k) = int_0^phi sqrt(1 - k^2 sin^2 t) dt
    K(k) = F(pi/2, k),  E(k) = E(pi/2, k)

Method: Carlson's symmetric forms (B. C. Carlson, "Numerical computation of real or complex
elliptic integrals", Numer. Algorithms 10, 1995; DLMF 19.25.5, 19.36.1-19.36.2),

    F(phi, k) = s * R_F(c^2, d^2, 1)
    E(phi, k) = s * R_F(c^2, d^2, 1) - k^2 s^3 / 3 * R_D(c^2, d^2, 1)

with s = sin phi, c = cos phi, d = sqrt(1 - k^2 s^2), evaluated by a fixed number of unrolled
duplication steps followed by Carlson's fifth-order Taylor correction, so that the result is one
smooth expression graph (exact derivatives by algorithmic differentiation, usable inside an NLP).

The first duplication step is given sqrt(x) = c *with its sign* instead of sqrt(c^2). This keeps
the Jacobian finite at phi = -pi/2 (c = 0, the bottom of the elastica) and continues the formula
analytically past |phi| = pi/2, where it equals the quasi-periodic extension
F(phi + pi) = F(phi) + 2 K (checked against scipy.special in tests/test_elliptic.py).
Accurate to about 1e-14 for |phi| < 3 pi / 2 and |k| <= 0.99 (tests/test_elliptic.py).

For the optimiser the pair (F, D) is also given, with D(phi, k) = (F - E) / k^2 = s^3 R_D / 3
(DLMF 19.25.5), free of the cancellation of F - E at small k, and the partial derivatives of
(F, D, K, D(k)) in closed form in terms of the integrals themselves (``fd_partials``, from DLMF
19.4.2 and 19.4.4 rewritten with D). With them the collocation carries the integrals as algebraic
variables, and its derivatives never differentiate through the duplication steps more than
twice (see collocation.py).
"""
from __future__ import annotations

import casadi as ca

#: Unrolled duplication steps. Each step shrinks the spread of the arguments by 4.
N_DUPLICATIONS = 6


def _carlson_tail(x, y, z, rd_sum, fac, n):
    """Remaining duplication steps and Taylor corrections; returns (R_F, R_D)."""
    for _ in range(n):
        sx, sy, sz = ca.sqrt(x), ca.sqrt(y), ca.sqrt(z)
        lam = sx * sy + sx * sz + sy * sz
        rd_sum = rd_sum + fac / (sz * (z + lam))
        fac = fac / 4.0
        x = (x + lam) / 4.0
        y = (y + lam) / 4.0
        z = (z + lam) / 4.0
    # R_F Taylor correction (DLMF 19.36.1)
    a = (x + y + z) / 3.0
    dx, dy = 1.0 - x / a, 1.0 - y / a
    dz = -(dx + dy)
    e2 = dx * dy - dz * dz
    e3 = dx * dy * dz
    rf = (1.0 - e2 / 10.0 + e3 / 14.0 + e2 * e2 / 24.0 - 3.0 * e2 * e3 / 44.0) / ca.sqrt(a)
    # R_D Taylor correction (DLMF 19.36.2)
    ad = (x + y + 3.0 * z) / 5.0
    X, Y = 1.0 - x / ad, 1.0 - y / ad
    Z = -(X + Y) / 3.0
    E2 = X * Y - 6.0 * Z * Z
    E3 = (3.0 * X * Y - 8.0 * Z * Z) * Z
    E4 = 3.0 * (X * Y - Z * Z) * Z * Z
    E5 = X * Y * Z * Z * Z
    series = (1.0 - 3.0 * E2 / 14.0 + E3 / 6.0 + 9.0 * E2 * E2 / 88.0 - 3.0 * E4 / 22.0
              - 9.0 * E2 * E3 / 52.0 + 3.0 * E5 / 26.0)
    rd = 3.0 * rd_sum + fac * series / (ad * ca.sqrt(ad))
    return rf, rd


def carlson_legendre(s, c, k, n=N_DUPLICATIONS):
    """(R_F, R_D) at (c^2, 1 - k^2 s^2, 1) for the Legendre forms, first step done by hand.

    The first duplication step uses x + lam = (c + d)(c + 1) etc. with the signed root c and,
    for c < 0, the cancellation-free forms c + d = s^2 (1 - k^2) / (d - c) and
    c + 1 = s^2 / (1 - c) (both exact identities), so that the continuation past pi/2 keeps
    full precision up to |phi| -> pi.
    """
    d = ca.sqrt(1.0 - k * k * s * s)
    neg = c < 0
    a_xy = ca.if_else(neg, s * s * (1.0 - k * k) / (d - c + (1 - neg)), c + d)
    a_xz = ca.if_else(neg, s * s / (1.0 - c), c + 1.0)
    a_yz = d + 1.0
    x, y, z = a_xy * a_xz / 4.0, a_xy * a_yz / 4.0, a_xz * a_yz / 4.0
    rd_sum = 1.0 / (a_xz * a_yz)
    return _carlson_tail(x, y, z, rd_sum, 0.25, n - 1)


def carlson_rf_rd(x, y, z, n=N_DUPLICATIONS):
    """Symmetric integrals (R_F(x, y, z), R_D(x, y, z)) for x, y >= 0, z > 0."""
    return _carlson_tail(x, y, z, 0.0, 1.0, n)


def _fd_principal(phi, k):
    s, c = ca.sin(phi), ca.cos(phi)
    rf, rd = carlson_legendre(s, c, k)
    return s * rf, s * s * s * rd / 3.0


def ellip_fd(phi, k, KD=None):
    """(F(phi, k), D(phi, k)), D = (F - E) / k^2, without cancellation (DLMF 19.25.5).

    Valid for |phi| < 3 pi / 2: beyond |phi| = 3 pi / 4 the reflection F(phi) = 2 K - F(pi - phi)
    (and its mirror for phi < 0) is used, since the Carlson form s R_F(c^2, ...) is 0 * inf at
    phi = pi. Both branches are the same analytic function, so derivatives are continuous; the
    argument is reflected first so that only one Carlson evaluation is built. ``KD`` may pass
    precomputed complete integrals (K(k), D(k)).
    """
    K, Dc = ellip_KD(k) if KD is None else KD
    hi, lo = phi > 0.75 * ca.pi, phi < -0.75 * ca.pi
    phi_r = ca.if_else(hi, ca.pi - phi, ca.if_else(lo, -ca.pi - phi, phi))
    F0, D0 = _fd_principal(phi_r, k)
    F = ca.if_else(hi, 2 * K - F0, ca.if_else(lo, -2 * K - F0, F0))
    D = ca.if_else(hi, 2 * Dc - D0, ca.if_else(lo, -2 * Dc - D0, D0))
    return F, D


def ellip_KD(k):
    """Complete integrals (K(k), D(k)), D(k) = (K - E(k)) / k^2 = R_D(0, 1 - k^2, 1) / 3."""
    rf, rd = carlson_rf_rd(0.0 * k, 1.0 - k * k, 1.0 + 0.0 * k)
    return rf, rd / 3.0


def ellip_fe(phi, k):
    """Incomplete integrals (F(phi, k), E(phi, k)) of the first and second kind (eq. 4.27-4.28),
    |phi| < 3 pi / 2 (see ``ellip_fd``)."""
    F, D = ellip_fd(phi, k)
    return F, F - k * k * D


def ellip_KE(k):
    """Complete integrals (K(k), E(k))."""
    K, Dc = ellip_KD(k)
    return K, K - k * k * Dc


def fd_partials(phi, k, F, D, K, Dc):
    """Partial derivatives of (F(phi,k), D(phi,k), K(k), D(k)) in closed form, a 4 x 2 matrix
    [d/dphi, d/dk], given the values of the integrals (valid for every real phi, 0 < k < 1).

    With Delta = sqrt(1 - k^2 sin^2 phi), k'^2 = 1 - k^2 (DLMF 19.4.2, 19.4.4, E = F - k^2 D):

        dF/dphi = 1 / Delta                 dF/dk = k (F - D - s c / Delta) / k'^2
        dD/dphi = s^2 / Delta               dD/dk = (F - D - s c / Delta) / (k k'^2) - D / k
        dK/dk = k (K - D(k)) / k'^2         dD(k)/dk = (K - (2 - k^2) D(k)) / (k k'^2)

    dD/dk is O(k), formed from O(1) terms: measured against algorithmic derivatives through the
    duplication steps, its error is 1.3e-12 of its largest value at k = 0.03 (the zero-moment
    pole at chord 0.999 L), 1e-13 at k = 0.1, 1e-14 at k = 0.3.
    """
    s, c = ca.sin(phi), ca.cos(phi)
    dl = ca.sqrt(1.0 - k * k * s * s)
    kp2 = 1.0 - k * k
    a = F - D - s * c / dl
    return ca.vertcat(
        ca.horzcat(1.0 / dl, k * a / kp2),
        ca.horzcat(s * s / dl, a / (k * kp2) - D / k),
        ca.horzcat(0.0, k * (K - Dc) / kp2),
        ca.horzcat(0.0, (K - (2.0 - k * k) * Dc) / (k * kp2)))


def _make_functions():
    phi, k = ca.SX.sym("phi"), ca.SX.sym("k")
    # ellip_fe and ellip_KE with the complete integrals built once (the same expressions)
    K, Dc = ellip_KD(k)
    F, D = ellip_fd(phi, k, (K, Dc))
    E, Ek = F - k * k * D, K - k * k * Dc
    fe = ca.Function("ellip_fe", [phi, k], [F, E], ["phi", "k"], ["F", "E"])
    ke = ca.Function("ellip_KE", [k], [K, Ek], ["k"], ["K", "E"])
    return fe, ke


#: Numerical CasADi Functions (phi, k) -> (F, E) and k -> (K, E); accept scalars or row vectors via .map
ELLIP_FE, ELLIP_KE = _make_functions()
