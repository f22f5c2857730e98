"""Independent verification of vaultopt.pole (pinned elastica with an end moment).

Three independent sources are used: the reference numbers of docs/model.md (Reference numbers), the
shooting solution of the elastica ODE in tests/reference_elastica.py (numpy/scipy only, no code
shared with vaultopt), and classical closed forms / series of the Euler elastica evaluated here
with scipy.special.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
import scipy.special as sps
from scipy.optimize import brentq

from vaultopt.model.pole import RESIDUAL_F, PoleProperties, PoleSolver

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference_elastica as ref  # noqa: E402

B, L = 2522.0, 4.57
P_E = math.pi ** 2 * B / L ** 2
CHORDS = [0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99]
MOMENTS = [-400.0, -200.0, -50.0, 0.0, 50.0, 200.0, 400.0]
#: states beyond the compressive limit (the reference finds only Rn < 0 there) and two just inside
EXTRA = [(0.99, 500.0), (0.99, 600.0), (0.99, 800.0), (0.999, 100.0), (0.999, 200.0)]
TOL = 1e-8  # relative tolerance against the reference (brief: <= 1e-8)


def new_pole(EA=None) -> PoleSolver:
    return PoleSolver(PoleProperties(B, L, EA))


@pytest.fixture(scope="module")
def ref_grid():
    """Reference solutions on the grid, continued in M from 0 at each chord (about 5 s)."""
    out = {}
    for c in CHORDS:
        for M, s in ref.solve_path(c * L, MOMENTS, B, L).items():
            out[c, M] = s
    for c, M in EXTRA:
        out[c, M] = ref.solve(c * L, M, B, L)
    return out


@pytest.fixture(scope="module")
def pole_grid(ref_grid):
    """vaultopt solutions, each from a cold start (new Pole, no warm start)."""
    return {key: new_pole().solve(key[0] * L, key[1]) for key in ref_grid}


def _rel(a, b):
    return abs(a / b - 1.0)


# ----------------------------------------------------------------------------- (a) README numbers
def test_readme_reference_numbers():
    """Numbers of docs/model.md (Reference numbers) and the brief (B = 2522 N m^2, L = 4.57 m), to the
    printed precision."""
    pole = new_pole()
    assert pole.props.euler_load == pytest.approx(1191.8, abs=0.05)
    s = pole.solve(0.90 * L, 0.0)
    assert s.ok and s.normal_force == pytest.approx(1255.0, abs=0.05)
    assert s.strain_energy == pytest.approx(558.8, abs=0.05)
    s = new_pole().solve(0.52 * L, 0.0)
    assert s.ok and s.max_bending_moment == pytest.approx(2670.0, abs=5.0)  # "about 2.67 kN m"
    assert new_pole().solve(0.90 * L, 200.0).normal_force == pytest.approx(1111.4, abs=0.05)
    assert new_pole().solve(0.90 * L, -200.0).normal_force == pytest.approx(1397.5, abs=0.05)
    # take-off state: 362.18 J at exactly 0.9346 L; the quoted 362.1 J is within the rounding of
    # the chord ratio (dU/dl = -Rn: +-0.00005 L changes U by +-0.28 J)
    s = new_pole().solve(0.9346 * L, 0.0)
    assert s.ok and s.strain_energy == pytest.approx(362.1, abs=0.3)
    assert s.strain_energy == pytest.approx(362.1813, abs=1e-3)


def test_reference_self_consistency(ref_grid):
    """The reference itself: converged, B kappa(L) = -M (implied, not imposed), Rt = -M/l, and at
    M = 0 the symmetric solution (psi(L) = -psi0)."""
    for (c, M), s in ref_grid.items():
        assert s.success, (c, M, s.message)
        assert s.top_moment == pytest.approx(-M, abs=1e-8 * B / L)
        assert s.tangential_force == pytest.approx(-M / (c * L), rel=1e-14, abs=1e-14)
        if M == 0.0:
            assert s.top_tangent == pytest.approx(-s.psi0, abs=1e-10)


# ----------------------------------------------------------------------------- (b) vs reference
def test_grid_against_reference(ref_grid, pole_grid):
    """Rn, U, top tangent angle and max bending moment agree with the shooting reference to
    <= 1e-8 relative on chords 0.5-0.99 L x M in [-400, 400] N m; where the reference has no
    compressive solution on the pole's side, vaultopt must report not ok."""
    worst = dict(Rn=0.0, U=0.0, psi=0.0, mmax=0.0)
    n_cmp = n_skip = 0
    for key, r in ref_grid.items():
        v = pole_grid[key]
        if not r.compressive:
            n_skip += 1
            assert not v.ok, (key, v.normal_force, r.normal_force)
            continue
        n_cmp += 1
        assert v.ok, (key, v.message)
        assert v.compressive and v.converged and v.residual < 1e-9
        worst["Rn"] = max(worst["Rn"], _rel(v.normal_force, r.normal_force))
        worst["U"] = max(worst["U"], _rel(v.strain_energy, r.strain_energy))
        worst["psi"] = max(worst["psi"], abs(v.top_tangent - r.top_tangent))
        worst["mmax"] = max(worst["mmax"], _rel(v.max_bending_moment, r.max_bending_moment))
        assert v.tangential_force == pytest.approx(-key[1] / (key[0] * L), rel=1e-14, abs=1e-14)
    print(f"\ncompared {n_cmp}, beyond compressive limit {n_skip}; worst deviations {worst}")
    assert n_cmp == len(CHORDS) * len(MOMENTS) + 2 and n_skip == 3
    assert worst["Rn"] < TOL and worst["U"] < TOL
    assert worst["psi"] < 1e-8 and worst["mmax"] < TOL


def test_sweep_with_warm_starts(ref_grid):
    """One Pole solved along a physical sweep (chord by chord, M up and down) - i.e. with its
    warm starts - gives the same solutions as the reference."""
    pole = new_pole()
    for c in CHORDS:
        for M in MOMENTS + MOMENTS[::-1]:
            v, r = pole.solve(c * L, M), ref_grid[c, M]
            assert v.ok and _rel(v.normal_force, r.normal_force) < TOL, (c, M, v.normal_force)


def test_tension_branch_matches_reference():
    """M = +3B/L = 1656 N m at chord 0.95 L: the only solution pulls on the box. vaultopt says
    compressive False (not ok), and its Rn equals the reference's tension solution."""
    M = 1656.0
    assert M == pytest.approx(3 * B / L, abs=0.5)
    v = new_pole().solve(0.95 * L, M)
    r = ref.solve(0.95 * L, M, B, L, max_step=150.0)
    assert r.success and not r.compressive and r.normal_force < -500.0
    assert not v.ok and not v.compressive
    assert v.message
    if v.converged:  # the tension solution itself is reported: it must be the right one
        assert v.normal_force == pytest.approx(r.normal_force, rel=1e-8)


# ----------------------------------------------------------------------------- (c) profile
PROFILE_CASES = [(0.9, 0.0), (0.9, 200.0), (0.5, -400.0), (0.95, -400.0), (0.99, 400.0),
                 (0.99, -400.0)]


@pytest.mark.parametrize("c,M", PROFILE_CASES)
def test_profile(ref_grid, c, M):
    """Pole.profile: ends at (l, 0); m = 0 at the pin and -M at the top (m = B psi'); V = dm/ds;
    |(N, V)| = |(Rn, Rt)|; max |m| = max_bending_moment; shape, psi and m equal the reference's
    at the same arc lengths (cases include S-shapes, phi_t > pi/2, and phi_t < 0)."""
    pole, r = new_pole(), ref_grid[c, M]
    sol = pole.solve(c * L, M)
    pr = pole.profile(sol, n=1001)
    s = pr["s"]
    assert s[0] == 0.0 and s[-1] == pytest.approx(L, abs=1e-15)
    assert pr["xi"][0] == pytest.approx(0.0, abs=1e-12) and pr["eta"][0] == pytest.approx(0.0, abs=1e-12)
    assert pr["xi"][-1] == pytest.approx(c * L, abs=1e-10)
    assert pr["eta"][-1] == pytest.approx(0.0, abs=1e-10)
    assert pr["m"][0] == pytest.approx(0.0, abs=1e-9)
    assert pr["m"][-1] == pytest.approx(-M, abs=1e-8)
    assert np.max(np.abs(pr["m"])) <= sol.max_bending_moment * (1 + 1e-12)
    assert np.max(np.abs(pr["m"])) == pytest.approx(sol.max_bending_moment, rel=2e-5)
    # internal forces
    np.testing.assert_allclose(np.hypot(pr["N"], pr["V"]), math.hypot(sol.normal_force,
                               sol.tangential_force), rtol=1e-12)
    dm = np.gradient(pr["m"], s, edge_order=2)
    np.testing.assert_allclose(dm[2:-2], pr["V"][2:-2], rtol=0, atol=1e-4 * sol.max_bending_moment)
    # bows to +eta at the pin, tangent psi consistent with the shape
    assert pr["psi"][0] > 0 and pr["eta"][1] > 0
    np.testing.assert_allclose(np.gradient(pr["eta"], s, edge_order=2), np.sin(pr["psi"]), atol=1e-5)
    # against the reference
    rs = r.shape(s)
    assert np.max(np.abs(pr["xi"] - rs["xi"])) < 1e-9 * L
    assert np.max(np.abs(pr["eta"] - rs["eta"])) < 1e-9 * L
    assert np.max(np.abs(pr["psi"] - rs["psi"])) < 1e-9
    assert np.max(np.abs(pr["m"] - rs["m"])) < 1e-8 * B / L
    assert pr["psi"][-1] == pytest.approx(sol.top_tangent, abs=1e-10)


# ----------------------------------------------------------------------------- (d) limits
def _euler_closed_form(c):
    """Zero-moment pinned elastica from scipy.special: chord/L = 2E/K - 1, P = B (2K/L)^2."""
    m = brentq(lambda m: 2 * sps.ellipe(m) / sps.ellipk(m) - 1 - c, 0.0, 1 - 1e-15,
               xtol=1e-16, rtol=1e-15)
    K, E, k = sps.ellipk(m), sps.ellipe(m), math.sqrt(m)
    lam = 2 * K / L
    return dict(Rn=B * lam ** 2, U=4 * lam * B * (E - (1 - m) * K), mmax=2 * k * lam * B,
                psi_top=-2 * math.asin(k))


@pytest.mark.parametrize("c", [0.3, 0.5, 0.52, 0.7, 0.9, 0.9346, 0.99, 0.9999])
def test_zero_moment_closed_form(c):
    """At M = 0 vaultopt equals the closed-form Euler elastica (scipy.special) in Rn, U, max
    bending moment and top tangent."""
    v, cf = new_pole().solve(c * L, 0.0), _euler_closed_form(c)
    assert v.ok
    assert v.normal_force == pytest.approx(cf["Rn"], rel=1e-11)
    assert v.strain_energy == pytest.approx(cf["U"], rel=1e-9)
    assert v.max_bending_moment == pytest.approx(cf["mmax"], rel=1e-9)
    assert v.top_tangent == pytest.approx(cf["psi_top"], rel=1e-9)


@pytest.mark.parametrize("d", [1e-1, 3e-2, 1e-2, 1e-3, 1e-4, 1e-6])
def test_postbuckling_series(d):
    """Small deflection at M = 0: Rn/P_E = 1 + d/2 + 9 d^2/32 + 21 d^3/128 + 795 d^4/8192 + ...
    with d = 1 - l/L (series of (2K/pi)^2 with 2E/K - 1 = l/L, derived by series reversion)."""
    v = new_pole().solve((1 - d) * L, 0.0)
    series = 1 + d / 2 + 9 * d ** 2 / 32 + 21 * d ** 3 / 128 + 795 * d ** 4 / 8192
    assert v.ok
    assert abs(v.normal_force / P_E - series) < 0.1 * d ** 5 + 1e-13
    assert v.normal_force > P_E  # postbuckling load above the Euler load


def test_small_deflection_limit_to_euler_load():
    """As chord -> L at M = 0 (d = 1 - l/L -> 0), Rn -> Euler load pi^2 B / L^2 and U -> P_E d L."""
    for d in (1e-4, 1e-6, 1e-8):
        v = new_pole().solve((1 - d) * L, 0.0)
        assert v.ok and _rel(v.normal_force, P_E) < d
        # U = int_l^L Rn dl  ->  P_E d L (1 + d/4 + ...)
        assert v.strain_energy == pytest.approx(P_E * d * L, rel=2 * d + 1e-7)


@pytest.mark.parametrize("c,M", [(0.9, 0.0), (0.9, 200.0), (0.7, -400.0), (0.95, -552.0),
                                 (0.99, 450.0)])
@pytest.mark.parametrize("EA", [None, 1e6])
def test_virtual_work(c, M, EA):
    """Energy consistency, independent of any reference: at fixed M the hands do the work
    dU = -Rn dl - M dpsi_top (chord frame), checked by central differences in the chord."""
    pole, l, h = new_pole(EA), c * L, 1e-5
    a, b, s = pole.solve(l + h, M), pole.solve(l - h, M), pole.solve(l, M)
    assert a.ok and b.ok and s.ok
    dU = (a.strain_energy - b.strain_energy) / (2 * h)
    dpsi = (a.top_tangent - b.top_tangent) / (2 * h)
    assert dU == pytest.approx(-s.normal_force - M * dpsi, rel=1e-7)


# ----------------------------------------------------------------------------- (e) traps
def test_no_spurious_p0_root():
    """Starts near the degenerate p -> 0 point (where Newton does drift) never yield an accepted
    solution with p ~ 0: the result is the physical one."""
    r = _euler_closed_form(0.9)
    for z0 in ([0.6, 0.05, -1.4], [1e-3, 1e-3, -math.pi / 2 + 1e-3], [0.55, 0.0, 1.57],
               [0.6, 0.3, -1.5]):
        v = new_pole().solve(0.9 * L, 0.0, z0=z0)
        assert v.ok and v.z[0] > 3.0
        assert v.normal_force == pytest.approx(r["Rn"], rel=1e-11)


def test_mirrored_solution_rejected():
    """k -> -k with M -> -M is an exact root of the residuals (the mirror image, bowing to -eta).
    Solving M = -552 right after M = +552 (warm start from it) or from the mirror itself must give
    the reference's M = -552 solution, not the mirror's Rn."""
    c = 0.95
    pole = new_pole()
    plus = pole.solve(c * L, 552.0)
    mirror = plus.z * np.array([1.0, -1.0, 1.0])
    assert np.max(np.abs(np.asarray(RESIDUAL_F(mirror, pole.par(c * L, -552.0))))) < 1e-12
    minus = pole.solve(c * L, -552.0)
    minus2 = new_pole().solve(c * L, -552.0, z0=mirror)
    rp = ref.solve(c * L, 552.0, B, L)
    rm = ref.solve(c * L, -552.0, B, L)
    assert plus.ok and minus.ok and minus2.ok
    assert _rel(plus.normal_force, rp.normal_force) < TOL
    assert _rel(minus.normal_force, rm.normal_force) < TOL
    assert _rel(minus2.normal_force, rm.normal_force) < TOL
    assert minus.normal_force > plus.normal_force + 1000.0  # 1778 N vs 664 N
    assert minus.z[1] > 0 and minus2.z[1] > 0


@pytest.mark.parametrize("ratio", [1.0, 1.0 + 1e-12, 1.05, 0.0, -0.3])
@pytest.mark.parametrize("M", [0.0, 200.0])
def test_impossible_chord(ratio, M):
    """chord >= L (or <= 0) returns ok False with a message and NaN outputs, not numbers."""
    v = new_pole().solve(ratio * L, M)
    assert not v.ok and not v.converged and not v.compressive
    assert "outside" in v.message
    assert math.isnan(v.normal_force) and math.isnan(v.strain_energy)
    assert v.as_dict()["converged"] is False


@pytest.mark.parametrize("prev,cur", [((0.99, 200.0), (0.5, -200.0)),
                                      ((0.99, 200.0), (0.6, -400.0)),
                                      ((0.99, 200.0), (0.95, -400.0)),
                                      ((0.99, 400.0), (0.5, -400.0))])
def test_warm_start_stays_on_fundamental_branch(prev, cur):
    """A warm start from a distant state must not land on a higher-mode (S-shaped, ~4x energy)
    elastica: the result equals the cold-start one (these pairs did, before p < 2 pi)."""
    pole = new_pole()
    assert pole.solve(prev[0] * L, prev[1]).ok
    v = pole.solve(cur[0] * L, cur[1])
    cold = new_pole().solve(cur[0] * L, cur[1])
    assert v.ok and cold.ok
    assert v.normal_force == pytest.approx(cold.normal_force, rel=1e-9)
    assert v.strain_energy == pytest.approx(cold.strain_energy, rel=1e-9)


# ----------------------------------------------------------------------------- (f) axial spring
@pytest.mark.parametrize("c,M", [(0.9, 0.0), (0.8, 200.0), (0.95, -400.0)])
def test_axial_stiffness(c, M):
    """EA -> inf recovers the inextensible pole; finite EA: elastica chord = l + Rn L / EA, the
    elastica is the reference one at that chord, and U adds the spring energy Rn^2 L / (2 EA)."""
    l = c * L
    stiff = new_pole().solve(l, M)
    big = new_pole(1e13).solve(l, M)
    assert big.ok and _rel(big.normal_force, stiff.normal_force) < 1e-8
    assert _rel(big.strain_energy, stiff.strain_energy) < 1e-8
    EA = 1e6
    v = new_pole(EA).solve(l, M)
    assert v.ok
    assert v.chord_elastica == pytest.approx(l + v.normal_force * L / EA, rel=1e-13)
    assert v.chord_elastica - l > 1e-3  # the spring is really compressed (~ 5-7 mm)
    r = ref.solve(v.chord_elastica, M, B, L)
    assert _rel(v.normal_force, r.normal_force) < TOL
    assert _rel(v.strain_energy, r.strain_energy + v.normal_force ** 2 * L / (2 * EA)) < TOL
    pr = new_pole(EA).profile(v)
    assert pr["xi"][-1] == pytest.approx(v.chord_elastica, abs=1e-10)


def test_loads_are_the_profiles_internal_forces():
    """PoleSolver.loads (AGM amplitude, Carlson integrals, numpy; the pole envelope) gives the
    internal forces of PoleSolver.profile (scipy.special's ellipj/ellipkinc) to 1e-13, with and
    without a spring; jacobi_amplitude is scipy's am and K up to k = K_MAX."""
    from vaultopt.model.pole import K_MAX, Spring, jacobi_amplitude
    u = np.linspace(-7.0, 7.0, 41)
    for k in (0.0, 0.2, 0.7, 0.95, K_MAX):
        am, K = jacobi_amplitude(u, k)
        np.testing.assert_allclose(am, sps.ellipj(u, k * k)[3], rtol=0, atol=1e-14)
        assert abs(K - sps.ellipk(k * k)) < 1e-13 * K
    for props in (PoleProperties(2522.0, 4.57),
                  PoleProperties(2522.0, 4.57, spring=Spring(stiffness=40e3, length=0.3))):
        ps = PoleSolver(props)
        sols = [ps.solve(c, M) for c in np.linspace(2.6, 4.4, 12) for M in (-150.0, 0.0, 300.0)]
        sols = [x for x in sols if x.ok]
        assert len(sols) >= 20
        got = ps.loads(sols, 101)
        for i, x in enumerate(sols):
            ref = ps.profile(x, 101)
            for n in ("N", "V", "m"):
                np.testing.assert_allclose(got[n][i], ref[n], rtol=0,
                                           atol=1e-13 * np.max(np.abs(ref[n])) + 1e-12)
