"""The pole on its own (vaultopt/solve/pole_curves.py, reporting/pole_figures.py,
`vaultopt pole-curves`; docs/pole.md): chord-stiffness and bending-stiffness curves against the
Euler load, the independent shooting solution of tests/reference_elastica.py and the linear
beam-column solution; the load envelope of the reference vault against its reported largest
bending moment."""
from __future__ import annotations

import io
import json
import math
import os
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import scipy.special as sps
from scipy.optimize import root

from vaultopt.cli import main
from vaultopt.model.pole import PoleProperties, PoleSolver
from vaultopt.reporting import export as ex
from vaultopt.reporting import pole_figures as pf
from vaultopt.reporting.figures import figure_bytes
from vaultopt.reporting.runs import load_run
from vaultopt.results.store import read_csv
from vaultopt.solve import pole_curves as pc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference_elastica as ref  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
B, L = 2522.0, 4.57
POLE = PoleProperties(B, L)
OTHER = PoleProperties(1800.0, 4.0)          # "any pole": a softer, shorter one
STIFF = PoleProperties(B, L, 2.0e5)          # with an axial compliance (deviation D17)
P_E = POLE.euler_load


@pytest.fixture(scope="module")
def chord_curves():
    return pc.chord_stiffness_curves(POLE)


@pytest.fixture(scope="module")
def bending_curves():
    return pc.bending_stiffness_curves(POLE, rotations=np.linspace(0.0, 3.0, 76))


# ============================================================================ chord stiffness
@pytest.mark.parametrize("props", [POLE, OTHER], ids=["reference pole", "other pole"])
def test_zero_moment_curve_starts_at_the_euler_load(props):
    """M = 0: Rn / P_E -> 1 as delta / L -> 0, along the postbuckling series
    1 + d/2 + 9 d^2/32, and the chord stiffness -> P_E / (2 L)."""
    c = pc.chord_stiffness_curves(props, [0.0]).curve(0)
    d, nu = c["chord_shortening_ratio"], c["normal_force_ratio"]
    assert d[0] == pytest.approx(1e-4) and nu[0] == pytest.approx(1.0, abs=6e-5)
    small = d < 0.01
    assert np.max(np.abs(nu[small] - (1 + d[small] / 2 + 9 * d[small] ** 2 / 32))) < 1e-6
    assert c["chord_stiffness_ratio"][0] == pytest.approx(0.5, abs=1e-3)
    assert np.all(np.diff(nu) > 0)                                  # stiffening with bend


def test_chord_curves_against_the_reference_elastica(chord_curves):
    """Sampled points of every curve against the independent shooting solution."""
    n = 0
    for i, info in enumerate(chord_curves.curves):
        c = chord_curves.curve(i)
        for j in np.unique(np.linspace(1, c["chord_m"].size - 1, 3).astype(int)):
            l, M = float(c["chord_m"][j]), float(c["moment_Nm"][j])
            r = ref.solve(l, M, B, L, max_step=0.5 * B / L)
            assert r.success
            assert c["normal_force_N"][j] == pytest.approx(r.normal_force, rel=1e-8)
            assert c["top_tangent_rad"][j] == pytest.approx(r.top_tangent, abs=1e-8)
            n += 1
    assert n >= 12


def test_chord_stiffness_is_the_slope_of_the_curve():
    """dRn/d(delta) of the implicit-function theorem against central differences of Rn."""
    for props in (POLE, STIFF):
        for M in (-300.0, 0.0, 250.0):
            solver = PoleSolver(props)
            for d in (0.05, 0.2, 0.45):
                c = pc.chord_stiffness_curves(props, [M], [d]).curve(0)
                h = 1e-6 * L
                up = solver.solve(L * (1 - d) - h, M).normal_force
                dn = solver.solve(L * (1 - d) + h, M).normal_force
                assert c["chord_stiffness_Npm"][0] == pytest.approx((up - dn) / (2 * h),
                                                                    rel=2e-6)


def test_compressive_range_ends_as_documented(chord_curves):
    """Deviation D10: about 0.99 L at |M| = B/L; a positive moment ends where Rn reaches zero,
    a reverse moment where the family turns (Rn steep there)."""
    by_ratio = {info["moment_ratio"]: info for info in chord_curves.curves}
    for mu in (-1.0, 1.0):
        assert 0.985 < by_ratio[mu]["largest_compressive_chord_ratio"] < 0.995
    assert by_ratio[0.0]["largest_compressive_chord_m"] is None      # the whole range
    pos = chord_curves.curve(4)
    assert pos["normal_force_ratio"][0] < 1e-4                       # Rn -> 0 at the edge
    neg = chord_curves.curve(0)
    assert neg["chord_stiffness_ratio"][0] < -100                     # the turning point
    # thesis 5.1: B = 2022 N m^2, L = 4.57 m, M = 200 N m, delta / L = 0.05 "gives a twenty
    # percent difference either above or below the normal force for zero moment"
    c = pc.chord_stiffness_curves(PoleProperties(2022.0, L), [-200.0, 0.0, 200.0], [0.05])
    lo, mid, hi = (c.curve(i)["normal_force_N"][0] for i in range(3))
    assert 0.19 < lo / mid - 1 < 0.21 and 0.19 < 1 - hi / mid < 0.21


def test_axial_compliance_shifts_the_chord_only():
    """With EA the elastica's chord is l + Rn L / EA (model.pole, deviation D17): each point of
    an EA curve is the inextensible pole at that longer chord; at M = 0 the straight pole is
    compressed up to the Euler load first (Rn = EA delta / L)."""
    cs = pc.chord_stiffness_curves(STIFF, [0.0, 300.0])
    rigid = PoleSolver(POLE)
    for i in range(2):
        c = cs.curve(i)
        bent = (c["state"] == "bent") & (c["normal_force_ratio"] > 1e-3)   # not the edge
        for j in np.nonzero(bent)[0][::7]:
            le = c["chord_m"][j] + float(pc.series_shortening(STIFF, c["normal_force_N"][j]))
            assert rigid.solve(le, c["moment_Nm"][j]).normal_force == pytest.approx(
                c["normal_force_N"][j], rel=1e-9)
    c = cs.curve(0)
    straight = c["state"] == "straight"
    assert list(c["normal_force_ratio"][straight]) == [0.0, 1.0]
    assert c["chord_shortening_ratio"][straight][1] == pytest.approx(P_E / STIFF.axial_stiffness)
    first_bent = np.nonzero(~straight)[0][0]
    assert 1.0 < c["normal_force_ratio"][first_bent] < 1.01


# ============================================================================ bending stiffness
def test_beam_column_solution():
    """g(u) = u^2 / (1 - u cot u): 3 without axial load (theta = ML/(3EI)), 0 at the Euler load,
    negative beyond; the series below u = 0.1 joins the closed form."""
    assert pc.beam_column_factor(0.0) == 3.0
    assert pc.beam_column_factor(math.pi) == 0.0
    assert pc.beam_column_factor(0.1 * (1 - 1e-12)) == pytest.approx(
        pc.beam_column_factor(0.1 * (1 + 1e-12)), rel=1e-12)
    u = 0.5                                                  # the series' first terms
    assert pc.beam_column_factor(u) == pytest.approx(3 - u * u / 5, rel=1e-3)
    assert pc.beam_column_factor(3.5) < 0
    assert pc.beam_column_rotation(POLE, 300.0, 0.0) == pytest.approx(300.0 * L / (3 * B))
    assert pc.beam_column_rotation(POLE, 300.0, P_E) == math.inf


@pytest.mark.parametrize("nu", [0.0, 0.1, 0.5, 0.9, 1.25, 1.5])
def test_small_angle_limit_is_the_beam_column_solution(nu):
    """At small rotations the elastica's M(theta) is the linear solution: the stiffness to
    1e-6 at theta = 1e-4 rad (the difference is of order theta^2), M itself to 1e-5 at
    theta = 2e-3 rad."""
    k_lin = pc.beam_column_stiffness(POLE, nu * P_E)
    assert pc.small_angle_stiffness(POLE, nu * P_E) == pytest.approx(k_lin, rel=1e-6)
    c = pc.bending_stiffness_curves(POLE, [nu * P_E], [0.0, 1e-3, 2e-3]).curve(0)
    assert c["moment_Nm"][0] == 0.0
    assert c["moment_Nm"][2] == pytest.approx(c["linear_moment_Nm"][2], rel=1e-5)


def test_at_the_euler_load_there_is_no_bending_stiffness():
    """Rn = P_E: the small-angle stiffness vanishes and M grows like theta^3."""
    assert abs(pc.small_angle_stiffness(POLE, P_E)) < 1e-6 * B / L
    c = pc.bending_stiffness_curves(POLE, [P_E], [0.0, 0.01, 0.02]).curve(0)
    assert c["moment_Nm"][2] / c["moment_Nm"][1] == pytest.approx(8.0, rel=1e-3)


def test_bending_curves_against_the_reference_elastica(bending_curves):
    """Points of the fixed-force curves solved forward by the shooting solution at their chord
    and moment: the same normal force and top tangent."""
    n = 0
    for i, info in enumerate(bending_curves.curves):
        if info["normal_force_ratio"] not in (0.0, 0.5, 1.25):
            continue
        c = bending_curves.curve(i)
        for th in (0.4, 1.0, 1.6):
            j = int(np.argmin(np.abs(c["top_rotation_rad"] - th)))
            r = ref.solve(float(c["chord_m"][j]), float(c["moment_Nm"][j]), B, L,
                          max_step=0.5 * B / L)
            assert r.success
            assert r.normal_force == pytest.approx(info["normal_force_N"], abs=1e-8 * P_E)
            assert -r.top_tangent == pytest.approx(c["top_rotation_rad"][j], abs=1e-8)
            n += 1
    assert n == 9


def test_bending_curves_have_the_thesis_features(bending_curves):
    """Thesis 5.2: negative bending stiffness above the Euler load, a minimum of M near
    theta = 0.8 and a maximum near 2.6 rad (we find 0.64-0.70 and 2.52-2.56); the slope is
    dM/dtheta (central differences)."""
    for i, info in enumerate(bending_curves.curves):
        c = bending_curves.curve(i)
        th, m = c["top_rotation_rad"], c["moment_Nm"]
        assert th[-1] == 3.0, info["end"]
        imax = int(np.argmax(m))
        assert 2.4 < th[imax] < 2.7
        if info["normal_force_ratio"] > 1.0:
            imin = int(np.argmin(m))
            assert m[imin] < 0 and 0.55 < th[imin] < 0.9
        fd = np.gradient(m, th)
        inner = slice(5, -5)
        scale = np.max(np.abs(c["bending_stiffness_Nmprad"]))
        assert np.max(np.abs(fd[inner] - c["bending_stiffness_Nmprad"][inner])) < 5e-3 * scale


# ---------------------------------------------------------------------------- the thesis's
# unexplained difference (5.2): its eq. 4.64 / F.4 amplitude phi_t = pi L / L' - pi / 2
def _small_angle_geometry(theta):
    """(k, phi_t) of the elastica with Rn = 0 (force across the chord, x_hat = 0) and top
    rotation theta: geometry only, the same whichever arc-length relation is used."""
    def res(q):
        k, ph = q
        m = k * k
        xh = 2 * (sps.ellipeinc(ph, m) + sps.ellipe(m)) - (sps.ellipkinc(ph, m) + sps.ellipk(m))
        yh = 2 * k * math.cos(ph)
        return [xh, -2 * math.asin(k * math.sin(ph)) + math.atan2(-yh, xh) + theta]
    s = root(res, [math.sin(math.pi / 4 + theta / 4), -math.pi / 2 + 0.5 * math.sqrt(theta)],
             tol=1e-15)
    assert max(abs(np.array(res(s.x)))) < 1e-12
    return s.x


def test_thesis_difference_at_zero_normal_force_is_its_arc_length_approximation():
    """With Rn = 0 the exact elastica (eq. r1, deviation D3) has the linear stiffness 3 B / L;
    the printed amplitude relation phi_t = pi p / (2 K) - pi / 2 gives 2.50 B / L, 16.5 % less:
    the factor 2 sqrt(1 - k^2) K(k) / pi at k = sin(pi/4), where the modulus stays however
    small the bend (tangents near 90 deg from the force). For Rn > 0, k -> 0 and the printed
    relation becomes exact: no difference there."""
    theta = 1e-5
    k, ph = _small_angle_geometry(theta)
    m = k * k
    p_exact = sps.ellipkinc(ph, m) + sps.ellipk(m)
    p_printed = 2 * sps.ellipk(m) / math.pi * (ph + math.pi / 2)
    stiff = {name: 2 * k * p * math.cos(ph) / theta for name, p in
             (("exact", p_exact), ("printed", p_printed))}                # in units of B / L
    assert stiff["exact"] == pytest.approx(3.0, rel=1e-4)
    factor = 2 * math.sqrt(0.5) * sps.ellipk(0.5) / math.pi
    assert factor == pytest.approx(0.83463, abs=1e-5)
    assert stiff["printed"] / stiff["exact"] == pytest.approx(factor, rel=1e-4)
    # vaultopt's curve is the exact one
    assert pc.small_angle_stiffness(POLE, 0.0, theta) * L / B == pytest.approx(3.0, rel=1e-6)


# ============================================================================ load envelope
@pytest.fixture(scope="module")
def reference_vault():
    return load_run(ROOT / "results" / "reijne2016")


def test_envelope_maximum_is_the_reported_bending_moment(reference_vault):
    """Every row, 201 points along s: the largest moment of the envelope is the summary's
    max_bending_moment_Nm (exact 2 k lambda B or |M1| per row) to the stated 1.3e-4 (sampling
    along s), at the row of the trajectory's own maximum; the moment is zero at the pin and
    the largest |M1| at the hands; the largest compression lies between max Rn and max R."""
    run = reference_vault
    env = pc.load_envelope(run.trajectory, run.pole_properties)
    assert env.rows == len(run.t) and env.failed == 0
    pk = env.peak("max_bending_moment_Nm")
    exact = run.summary["max_bending_moment_Nm"]
    assert 0 <= 1 - pk["value"] / exact < 1.3e-4
    assert pk["time_s"] == run.t[int(np.argmax(run.col("max_bending_Nm")))]
    c = env.columns
    assert c["max_bending_moment_Nm"][0] == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(c["time_max_bending_moment_s"][0])           # never loaded there
    assert c["max_bending_moment_Nm"][-1] == pytest.approx(np.max(np.abs(run.col("M1_Nm"))),
                                                           rel=1e-9)
    Nmax = env.peak("max_normal_force_N")["value"]
    assert run.summary["max_Rn_N"] * (1 - 1e-4) <= Nmax <= run.summary["max_pole_force_N"]
    assert list(c) == list(pc.ENVELOPE_COLUMNS)
    # every second row (the cheap variant) still finds the same maximum here
    half = pc.load_envelope(run.trajectory, run.pole_properties, step=2)
    assert half.rows == (len(run.t) + 1) // 2 + (len(run.t) % 2 == 0)
    assert half.peak("max_bending_moment_Nm")["value"] == pytest.approx(pk["value"], rel=1e-4)


def test_envelope_of_a_trajectory_without_pole_unknowns(reference_vault):
    """Without the pole_* columns each row is solved from the previous solution: the same."""
    run = reference_vault
    rows = slice(0, None, 20)
    tr = {n: run.trajectory[n][rows] for n in ("time_s", "chord_m", "M1_Nm")}
    full = {n: v[rows] for n, v in run.trajectory.items()}
    a = pc.load_envelope(tr, run.pole_properties, n_s=51).columns
    b = pc.load_envelope(full, run.pole_properties, n_s=51).columns
    for n in pc.ENVELOPE_COLUMNS:
        np.testing.assert_allclose(a[n], b[n], rtol=1e-9, atol=1e-9)


# ============================================================================ figures and CLI
def _png_ok(png: bytes):
    px = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    assert px.shape[0] > 400 and px.shape[1] > 600 and px.std() > 0.05


def test_figures_render_and_are_reproducible(chord_curves, bending_curves, reference_vault):
    figs = [pf.chord_stiffness_figure(chord_curves), pf.bending_stiffness_figure(bending_curves),
            pf.run_envelope_figure(reference_vault)]
    again = [pf.chord_stiffness_figure(chord_curves)]         # same input, same bytes
    assert figure_bytes(again[0], "png") == figure_bytes(figs[0], "png")
    for fig in figs:
        _png_ok(figure_bytes(fig, "png"))
        for ax in fig.axes:
            assert "(" in ax.get_ylabel()
    assert "δ/L" in figs[0].axes[1].get_xlabel() and "(rad)" in figs[1].axes[0].get_xlabel()
    # degrees for the reader on the top axis, the same rotation
    top = figs[1].axes[0].child_axes[0]
    assert "(°)" in top.get_xlabel()
    figure_bytes(figs[1], "png")                                # drawn: the limits set
    assert top.get_xlim() == pytest.approx(np.degrees(figs[1].axes[0].get_xlim()))
    assert "(m)" in figs[2].axes[1].get_xlabel()
    text = pf.envelope_section_html(reference_vault, figs[2])
    largest = reference_vault.summary["max_bending_moment_Nm"]    # the vault's own number
    assert "data:image/png;base64," in text and f"{largest:.0f} N m" in text


def test_cli_pole_curves(tmp_path, capsys):
    out = tmp_path / "curves"
    argv = ["pole-curves", "--stiffness", "2000", "--length", "4.2", "--moments", "-200", "0",
            "300", "--forces", "0", "500", "1500", "--axial-stiffness", "3e5", "--out", str(out),
            "--vector", "none"]
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert "Euler load 1119.0 N" in said and "ratio 1.0000000" in said
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == ["bending_stiffness.csv", "chord_stiffness.csv",
                     "figures/bending_stiffness.png", "figures/chord_stiffness.png",
                     "pole_curves.json", "result.json"]
    meta = json.loads((out / "result.json").read_text())
    assert meta["kind"] == "pole-curves"
    s = json.loads((out / "pole_curves.json").read_text())
    assert s["pole"]["axial_stiffness_N"] == 3e5 and len(s["chord_stiffness"]) == 3
    ch = read_csv(out / "chord_stiffness.csv")
    assert set(ch["moment_Nm"]) == {-200.0, 0.0, 300.0}
    bd = read_csv(out / "bending_stiffness.csv")
    assert set(bd["normal_force_N"]) == {0.0, 500.0, 1500.0}
    # nothing overwritten without --force; bad input is one line, exit 2
    assert main(argv) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["pole-curves", "--stiffness", "2000", "--length", "4.2", "--forces", "-5",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--forces" in capsys.readouterr().err and not (tmp_path / "x").exists()


# ============================================================================ in results and export
def test_simulate_writes_the_envelope_and_export_shows_it(tmp_path):
    """`vaultopt simulate` writes pole_envelope.csv (its maximum: the summary's largest bending
    moment); `vaultopt export` draws it and quotes it in the report; an older result without
    the file gets it computed from its trajectory."""
    out = tmp_path / "sim"
    assert main(["simulate", str(ROOT / "problems" / "reijne2016.toml"), "--out", str(out)]) == 0
    env = read_csv(out / pc.ENVELOPE_FILE)
    assert list(env) == list(pc.ENVELOPE_COLUMNS) and env["s_m"].size == pc.ENVELOPE_SAMPLES
    summary = json.loads((out / "summary.json").read_text())
    assert pc.ENVELOPE_FILE in json.loads((out / "result.json").read_text())["files"]
    exact = summary["max_bending_moment_Nm"]
    assert 0 <= 1 - np.max(env["max_bending_moment_Nm"]) / exact < 1.3e-4
    run = load_run(out)
    files = ex.export_files([run], robustness=False, animation=False, vector=None,
                            baseline=False)
    _png_ok(files["figures/pole_envelope.png"])
    assert "Loads on the pole" in files["report.html"]
    assert f"bending moment {np.max(env['max_bending_moment_Nm']):.0f} N m" in files["report.html"]
    (out / pc.ENVELOPE_FILE).unlink()                           # a result from before the file
    again = pf.run_envelope(load_run(out))
    np.testing.assert_allclose(again.columns["max_bending_moment_Nm"],
                               env["max_bending_moment_Nm"], rtol=1e-12, atol=1e-9)
