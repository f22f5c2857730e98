"""Figures (vaultopt/figures.py): every figure renders to PNG/SVG/PDF with non-trivial content;
the vault diagram's geometry (pole from the box to the hands, segment lengths); the GIF."""
from __future__ import annotations

import io
import re
import math
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from vaultopt.reporting import runs as rn
from vaultopt.reporting import figures as fg
from vaultopt.problem import TorqueProfile, load_problem

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "reijne2016.toml"
ALT = TorqueProfile([0.0, 0.3, 0.6, 1.0], [[0, 0], [100, 200], [100, 300], [0, 100]])


@pytest.fixture(scope="module")
def runs():
    prob = load_problem(SHIPPED)
    return [rn.run_from_problem(prob, label="alt", torques=ALT),
            rn.run_from_problem(prob, label="hand")]


def _pixels(png: bytes) -> np.ndarray:
    return mpimg.imread(io.BytesIO(png), format="png")[..., :3]


def _assert_nontrivial_png(png: bytes, min_bytes=15_000):
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(png) > min_bytes
    px = _pixels(png)
    assert px.shape[0] > 400 and px.shape[1] > 600         # legible at report size (150 dpi)
    assert px.std() > 0.05                                   # not blank
    ink = np.mean(np.any(px < 0.9, axis=-1))
    assert 0.02 < ink < 0.9                                  # lines drawn, not a filled block
    assert len(np.unique((px * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50  # colours


@pytest.mark.parametrize("name", ["torques_figure", "angles_figure", "forces_figure",
                                  "energies_figure", "work_figure", "com_path_figure",
                                  "vault_diagrams"])
def test_overlay_figures_render(runs, name):
    fig = getattr(fg, name)(runs)
    _assert_nontrivial_png(fg.figure_bytes(fig, "png"))
    axes = [a for a in fig.axes if a.get_visible() and a.get_label() != "<colorbar>"]
    ax = axes[0]
    # times in ms where people read them (the columns stay in s)
    assert any("(ms)" in a.get_xlabel() or "(m)" in a.get_xlabel() for a in axes)
    assert not any("(s)" in a.get_xlabel() for a in axes)
    for a in axes:                                            # units on every axis
        assert "(" in a.get_ylabel() or a is not ax and a.get_ylabel() == ""
    if name not in ("vault_diagrams", "com_path_figure"):
        labels = [ln.get_label() for ln in ax.lines]
        assert "alt" in labels and "hand" in labels


def test_vector_formats(runs):
    fig = fg.torques_figure(runs)
    svg = fg.figure_bytes(fig, "svg")
    assert b"<svg" in svg[:2000] and svg.count(b"<path") > 20
    # reproducible files, up to matplotlib's clip-path ids (hashes of object ids)
    norm = lambda b: re.sub(rb"p[0-9a-f]{10}", b"pID", b)  # noqa: E731
    assert norm(fg.figure_bytes(fig, "svg")) == norm(svg)
    pdf = fg.figure_bytes(fig, "pdf")
    assert pdf.startswith(b"%PDF") and len(pdf) > 5000
    files = fg.figure_files({"torques": fig}, "figs", vector="pdf")
    assert sorted(files) == ["figs/torques.pdf", "figs/torques.png"]


def test_single_energies_figure_is_fig_6_7(runs):
    fig = fg.energies_figure(runs[:1])
    labels = [ln.get_label() for ln in fig.axes[0].lines]
    for lab in ("kinetic", "potential (from the box)", "pole strain", "total"):
        assert lab in labels
    assert any(lab.startswith("work of the athlete") for lab in labels)
    _assert_nontrivial_png(fg.figure_bytes(fig))


def test_vault_diagram_geometry(runs):
    run = runs[0]
    shapes = fg.PoleShapes(run)
    L = run.pole_properties.length
    rows = fg.frame_rows(run, 0.1)
    t = run.t
    assert rows[0] == 0 and rows[-1] == len(t) - 1
    assert len(rows) == math.floor(t[-1] / 0.1 + 1e-9) + 1 + (t[-1] % 0.1 > 0.03)
    for i in rows:
        x, y = shapes(i)
        # the pole runs from the tip in the box (origin) to the hands, with its own length
        assert (x[0], y[0]) == pytest.approx((0.0, 0.0), abs=1e-9)
        hx, hy = run.col("hand_x_m")[i], run.col("hand_y_m")[i]
        assert (x[-1], y[-1]) == pytest.approx((hx, hy), abs=1e-6)
        arc = np.sum(np.hypot(np.diff(x), np.diff(y)))
        assert arc == pytest.approx(L, rel=2e-3)
        # it bows to one side of the chord only (a single arc), above the ground
        side = (x * hy - y * hx) / math.hypot(hx, hy)
        assert np.all(side >= -1e-9) or np.all(side <= 1e-9)
        pts = fg.body_points(run, i)
        seg = run.segments
        assert math.dist(pts[0], pts[1]) == pytest.approx(seg[0].length, abs=1e-9)
        assert math.dist(pts[1], pts[2]) == pytest.approx(seg[1].length, abs=1e-9)
    fig = fg.vault_diagram(run)
    ax = fig.axes[0]
    # per frame: pole, stick figure, hands marker; plus CoM path, dots, flight, peak
    assert len(ax.lines) >= 3 * len(rows) + 4
    assert any("peak" in tx.get_text() for tx in ax.texts)
    _assert_nontrivial_png(fg.figure_bytes(fig))


def test_animation_gif(runs):
    from PIL import Image
    gif = fg.animation_gif(runs[0], step=0.1, hold_frames=2)
    assert gif[:6] in (b"GIF87a", b"GIF89a") and len(gif) > 20_000
    im = Image.open(io.BytesIO(gif))
    n = im.n_frames
    assert n >= 15
    frames = []
    for k in (0, n // 3, n - 1):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB"), dtype=float))
    assert frames[0].std() > 10
    assert np.abs(frames[0] - frames[1]).mean() > 0.5        # the picture moves
    assert np.abs(frames[1] - frames[2]).mean() > 0.5


# ============================================================================ heights and labels
def _texts_apart(fig, texts):
    """Pairwise: the window extents of ``texts`` (Agg renderer) do not intersect."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [t.get_window_extent(r) for t in texts]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (texts[i].get_text(), texts[j].get_text())


def test_com_path_labels_of_close_peaks_do_not_overlap(runs):
    from dataclasses import replace
    a = runs[0]
    b = replace(a, label="alt + 1 cm", trajectory=dict(
        a.trajectory, com_y_m=np.asarray(a.trajectory["com_y_m"]) + 0.01))
    fig = fg.com_path_figure([a, b])
    ax = fig.axes[0]
    labels = [t for t in ax.texts if " m " in t.get_text() or t.get_text().endswith(" m")]
    assert len(labels) == 2
    h = a.peak_height_m
    assert {t.get_text() for t in labels} == {f"{h:.2f} m alt", f"{h + 0.01:.2f} m alt + 1 cm"}
    stars = [ln for ln in ax.lines if ln.get_marker() == "*"]
    _texts_apart(fig, labels + [ax.get_legend()])
    fig.canvas.draw()
    rend = fig.canvas.get_renderer()
    for t in labels:       # no label over the other run's star either
        for st in stars:
            if st.get_color() != t.get_color():
                assert not t.get_window_extent(rend).overlaps(st.get_window_extent(rend))
    # still apart in the saved file's resolution, and reproducible
    png = fg.figure_bytes(fig, "png")
    assert fg.figure_bytes(fig, "png") == png
    fig.set_dpi(150)
    _texts_apart(fig, labels + [ax.get_legend()])


def test_positions_are_heights_above_ground(runs):
    """Every position figure plots y - 0.20 (ground at 0): the peak star sits at the height its
    label states; titles name the pole."""
    run = runs[0]
    h = run.peak_height_m
    for fig in (fg.vault_diagram(run), fg.vault_diagrams(runs), fg.com_path_figure(runs)):
        ax = fig.axes[0]
        assert ax.get_ylabel() == "height above ground (m)"
        stars = [ln for ln in ax.lines if ln.get_marker() == "*"]
        assert stars
        assert float(stars[0].get_ydata()[-1]) == pytest.approx(h, abs=1e-9)
        title = ax.get_title()
        assert "pole B = 2522 N m², L = 4.57 m" in title, title
    ax = fg.vault_diagram(run).axes[0]
    assert any(t.get_text().startswith(f"peak {h:.2f} m") for t in ax.texts)
    # the ground line at 0, the box below it
    assert any(list(ln.get_ydata()) == [0.0, 0.0] for ln in ax.lines)
    for f in (fg.torques_figure(runs), fg.angles_figure(runs), fg.work_figure(runs)):
        assert "pole B = 2522 N m², L = 4.57 m" in f.get_suptitle()
