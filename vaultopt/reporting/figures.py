"""Figures of vaults (matplotlib, Agg backend): the vault diagram of thesis fig. 6.4, torques
(fig. 6.3), joint angles, CoM path, pole forces (fig. 6.5), energies (fig. 6.7), joint work
(fig. 8.1), and an animated GIF of the vault.

Every function takes *runs* (objects with ``label``, ``trajectory``, ``summary`` and the helpers
of :class:`vaultopt.compare.Run`) and returns a ``matplotlib.figure.Figure`` (no pyplot state);
:func:`figure_bytes` / :func:`figure_files` render them (PNG plus SVG or PDF) for the atomic
result writer. No physics here: the drawing uses trajectory columns, and the pole shape comes from
the model's own pole solver (:class:`vaultopt.model.pole.PoleSolver`).

Coordinates: the model's (deviation D9: origin at the pole tip in the box, ground at y = 0.20 m),
but every vertical position axis shows the **height above the ground**, y − 0.20 m (ground at 0,
the box's floor at −0.20 m), so that a peak labelled 6.63 m sits at 6.63 on the axis. The athlete
moves towards −x, the bar zone is x in [−0.80, 0] m. Titles name the pole (B, L) of each vault.
"""
from __future__ import annotations

import io
import math
import os
import tempfile

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from vaultopt.model.athlete import REIJNE2016_SEGMENTS, Chain  # noqa: E402
from vaultopt.model.constants import BAR_ZONE, G, GROUND_Y  # noqa: E402
from vaultopt.model.pole import PoleSolver  # noqa: E402
from vaultopt.reporting.text import num, torque_sense  # noqa: E402

RC = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
      "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.grid": True, "grid.alpha": 0.3,
      "lines.linewidth": 1.6, "svg.hashsalt": "vaultopt", "savefig.dpi": 150}


def styled(func):
    """Run a figure function under the style RC (no change to the global rcParams)."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(RC):
            return func(*args, **kwargs)
    return wrapper


STYLES = ["-", "--", "-.", ":"]
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def _color(i):
    return COLORS[i % len(COLORS)]


def _style(i):
    return STYLES[i % len(STYLES)]


def new_figure(w=6.5, h=4.0) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# ============================================================================ rendering
@styled
def figure_bytes(fig: Figure, fmt: str = "png", dpi: int | None = None) -> bytes:
    """The figure as PNG, SVG or PDF bytes (metadata stripped: identical inputs, identical
    files)."""
    buf = io.BytesIO()
    meta = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None},
            "pdf": {"CreationDate": None, "Creator": None, "Producer": None}}.get(fmt)
    with matplotlib.rc_context({"svg.hashsalt": "vaultopt"}):   # stable SVG element ids
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=meta)
    return buf.getvalue()


def figure_files(figs: dict, folder: str = "figures", vector: str | None = "svg") -> dict:
    """{folder/name.png: bytes, folder/name.svg|pdf: bytes} for a dict of figures."""
    out = {}
    for name, fig in figs.items():
        out[f"{folder}/{name}.png"] = figure_bytes(fig, "png")
        if vector:
            out[f"{folder}/{name}.{vector}"] = figure_bytes(fig, vector)
    return out


# ============================================================================ geometry helpers
def _label(run):
    return getattr(run, "label", None) or getattr(run, "name", "run")


def _col(run, name):
    return np.asarray(run.trajectory[name], dtype=float)


def _has(run, name):
    return name in run.trajectory


def _segments(run):
    seg = getattr(run, "segments", None)
    if seg:
        return seg
    return REIJNE2016_SEGMENTS


def _bar_zone(run):
    bz = getattr(run, "bar_zone", None)
    return tuple(bz) if bz else BAR_ZONE


def body_points(run, i: int) -> list[tuple[float, float]]:
    """Stick-figure points at row i: hands, shoulder, then the distal end of each further
    segment (segment j: distal = proximal - length (sin a_j, cos a_j), a_j absolute angle)."""
    tr = run.trajectory
    pts = [(float(tr["hand_x_m"][i]), float(tr["hand_y_m"][i])),
           (float(tr["shoulder_x_m"][i]), float(tr["shoulder_y_m"][i]))]
    a = float(tr["phi_rad"][i])
    segs = _segments(run)
    for j, seg in enumerate(segs[1:], start=2):
        name = "theta_rad" if j == 2 else f"theta{j}_rad"
        if name not in tr:
            break
        a += float(tr[name][i])
        x, y = pts[-1]
        pts.append((x - seg.length * math.sin(a), y - seg.length * math.cos(a)))
    return pts


class PoleShapes:
    """Pole shape at trajectory rows, from the model's pole solver (cached per row)."""

    def __init__(self, run):
        self.run = run
        self.props = getattr(run, "pole_properties", None)
        self._pole = None
        if self.props is not None:
            self._pole = PoleSolver(self.props)
        self._cache = {}

    def __call__(self, i: int):
        """Global (x, y) arrays of the pole centre line at row i (straight line if unsolved)."""
        if i in self._cache:
            return self._cache[i]
        run = self.run
        hx, hy = float(_col(run, "hand_x_m")[i]), float(_col(run, "hand_y_m")[i])
        shape = None
        if self._pole is not None:
            chord = math.hypot(hx, hy)
            M1 = float(_col(run, "M1_Nm")[i]) if _has(run, "M1_Nm") else 0.0
            try:
                sol = self._pole.solve(chord, M1)
                if sol.ok:
                    prof = self._pole.profile(sol, n=61)
                    lam = math.atan2(hy, hx)
                    c, s = math.cos(lam), math.sin(lam)
                    xi, eta = prof["xi"], prof["eta"]
                    # an axially compliant pole: the elastica's chord differs from the real one
                    # by the spring's shortening; draw the rod ending at the hands
                    k = chord / max(math.hypot(xi[-1], eta[-1]), 1e-12)
                    if self.props.spring is not None:   # the spring: box to the bending part
                        xi, eta = np.append(0.0, xi), np.append(0.0, eta)
                    shape = (k * (c * xi - s * eta), k * (s * xi + c * eta))
            except Exception:  # pragma: no cover - drawing falls back to the chord
                shape = None
        if shape is None:
            shape = (np.array([0.0, hx]), np.array([0.0, hy]))
        self._cache[i] = shape
        return shape


def frame_rows(run, every: float = 0.1) -> list[int]:
    """Row indices nearest to t = 0, every, 2 every, ... plus the last row (release)."""
    t = _col(run, "time_s")
    rows = []
    for tk in np.arange(0.0, t[-1] + 1e-9, every):
        i = int(np.argmin(np.abs(t - tk)))
        if not rows or i != rows[-1]:
            rows.append(i)
    if rows[-1] != t.size - 1:
        if t[-1] - t[rows[-1]] < 0.3 * every:
            rows[-1] = t.size - 1
        else:
            rows.append(t.size - 1)
    return rows


def flight_path(run, n: int = 40):
    """CoM path from release to the peak (ballistic, as the model's flight phase)."""
    x0, y0 = float(_col(run, "com_x_m")[-1]), float(_col(run, "com_y_m")[-1])
    vx, vy = float(_col(run, "com_vx_mps")[-1]), float(_col(run, "com_vy_mps")[-1])
    T = max(vy, 0.0) / G
    s = np.linspace(0.0, T, n)
    return x0 + vx * s, y0 + vy * s - 0.5 * G * s * s


def _released(run):
    r = getattr(run, "released", None)
    if r is None:
        r = run.summary.get("released", True)
    return bool(r)


def _h(y):
    """Height above the ground (m) of a model y (m from the origin, 0.20 m below ground)."""
    return np.asarray(y, dtype=float) - GROUND_Y


def pole_text(run) -> str | None:
    """The pole of a run for titles: "pole B = 2522 N m², L = 4.57 m" (None if unknown)."""
    pp = getattr(run, "pole_properties", None)
    if pp is None:
        return None
    sp = pp.spring
    return f"pole B = {pp.stiffness:.0f} N m², L = {pp.length:.2f} m" + (
        "" if sp is None else f", spring {sp.stiffness:.0f} N/m, {sp.length:.2f} m {sp.placement}")


def poles_title(runs) -> str | None:
    """The poles of the runs for titles: the pole, when all use the same one, else each
    run's ("optimal: pole B = ..., L = ...; hand-tuned: ..."), one line per run when long)."""
    texts = [pole_text(r) for r in runs]
    if all(t is None for t in texts):
        return None
    if len(set(texts)) == 1:
        return texts[0]
    parts = [f"{_label(r)}: {t or 'pole unknown'}" for r, t in zip(runs, texts)]
    return ("; " if sum(len(p) for p in parts) <= 90 else "\n").join(parts)


def _peak(run):
    """(x, y) of the peak CoM position (y from the origin), or None."""
    if not _released(run):
        return None
    fx, fy = flight_path(run, 2)
    return float(fx[-1]), float(fy[-1])


def _scene(ax, runs, xlim=None, ylim=None):
    """Ground, box and bar zone, equal axes."""
    bz = _bar_zone(runs[0])
    ax.axvspan(bz[0], bz[1], color="0.85", zorder=0, lw=0)
    ax.axhline(0.0, color="0.3", lw=1.0, zorder=1)
    # planting box: back wall at x = 0 (pole tip 0.20 m below ground), floor rising towards the
    # runway
    ax.fill([0.0, 0.0, 1.0], [0.0, -GROUND_Y, 0.0], color="0.45", zorder=1, lw=0)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)  ← mat · runway →")
    ax.set_ylabel("height above ground (m)")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)


def _extent(runs, margin=0.3, shapes=None, every=0.1):
    """Axis limits holding the athletes, the poles (at the drawn frames), peaks and bar zone."""
    xs, ys = [0.0, 1.0], [0.0]
    for k, r in enumerate(runs):
        for c in ("com_x_m", "hand_x_m", "shoulder_x_m"):
            xs += [float(np.min(_col(r, c))), float(np.max(_col(r, c)))]
        for c in ("com_y_m", "hand_y_m", "shoulder_y_m"):
            ys += [float(np.min(_col(r, c))), float(np.max(_col(r, c)))]
        for i in frame_rows(r, every):
            pts = np.array(body_points(r, i))
            xs += [float(pts[:, 0].min()), float(pts[:, 0].max())]
            ys.append(float(pts[:, 1].max()))
            if shapes is not None:
                px, py = shapes[k](i)
                xs += [float(np.min(px)), float(np.max(px))]
                ys.append(float(np.max(py)))
        pk = _peak(r)
        if pk:
            xs.append(pk[0])
            ys.append(pk[1])
    xs += list(_bar_zone(runs[0]))
    return (min(xs) - margin, max(xs) + margin), (-0.1 - GROUND_Y,
                                                  max(ys) - GROUND_Y + margin + 0.4)


# ============================================================================ vault diagram
VEL_COLOR = "#d62728"


#: ms per s: figures show times as people read them (the columns stay in s)
MS = 1e3
#: s between the dots on the CoM path of the vault figure
COM_DOTS_S = 0.02


def draw_vault(ax, run, every: float = 0.1, title: str | None = None, vel_scale: float = 0.08,
               shapes: PoleShapes | None = None, norm=None, colorbar: bool = True):
    """Thesis fig. 6.4 on ``ax``: pole shape, stick figure and CoM velocity every ``every`` s
    (and at release), coloured by time; the CoM path (dots every COM_DOTS_S) and the flight to the
    peak. Velocity arrows: ``vel_scale`` m per m/s."""
    from matplotlib import cm, colors as mcolors
    shapes = shapes or PoleShapes(run)
    t = _col(run, "time_s")
    rows = frame_rows(run, every)
    norm = norm or mcolors.Normalize(0.0, max(float(t[-1]), 1e-6))
    cmap = matplotlib.colormaps["viridis"]
    for i in rows:
        c = cmap(norm(t[i]))
        px, py = shapes(i)
        ax.plot(px, _h(py), color=c, lw=1.3, zorder=3)
        pts = np.array(body_points(run, i))
        ax.plot(pts[:, 0], _h(pts[:, 1]), color=c, lw=2.6, solid_capstyle="round", zorder=4)
        ax.plot(pts[0, 0], _h(pts[0, 1]), "o", color=c, ms=2.5, zorder=4)   # hands on the pole
        cx, cy = float(_col(run, "com_x_m")[i]), float(_col(run, "com_y_m")[i]) - GROUND_Y
        vx, vy = float(_col(run, "com_vx_mps")[i]), float(_col(run, "com_vy_mps")[i])
        ax.annotate("", xy=(cx + vel_scale * vx, cy + vel_scale * vy), xytext=(cx, cy),
                    arrowprops=dict(arrowstyle="-|>", color=VEL_COLOR, lw=1.1, shrinkA=0,
                                    shrinkB=0, mutation_scale=8), zorder=6)
    # CoM path: line, dots every COM_DOTS_S
    ax.plot(_col(run, "com_x_m"), _h(_col(run, "com_y_m")), color="k", lw=0.8, zorder=5)
    tt = np.arange(0.0, t[-1] + 1e-9, COM_DOTS_S)
    ax.plot(np.interp(tt, t, _col(run, "com_x_m")), _h(np.interp(tt, t, _col(run, "com_y_m"))),
            ".", color="k", ms=2.5, zorder=5)
    if _released(run):
        fx, fy = flight_path(run)
        fy = _h(fy)
        ax.plot(fx, fy, color="k", lw=0.8, ls="--", zorder=5)
        ax.plot(fx[-1], fy[-1], "*", color=VEL_COLOR, ms=10, zorder=7)
        ax.annotate(f"peak {num(fy[-1], '.2f')} m\nat x = {num(fx[-1], '+.2f')} m",
                    (fx[-1], fy[-1]),
                    xytext=(8, -2), textcoords="offset points", ha="left", va="top",
                    fontsize=8, zorder=8)
    if colorbar:
        sm = cm.ScalarMappable(norm=norm, cmap=cmap)
        _time_colorbar(ax.figure.colorbar(sm, ax=ax, shrink=0.6, pad=0.01))
    ax.set_title(title if title is not None else _label(run))


#: the time axis of every figure against time
TIME_LABEL = "time from take-off (ms)"


def _time_colorbar(cb):
    """A colour bar of times (its norm in s) labelled in ms."""
    cb.formatter = FuncFormatter(lambda v, _pos: f"{v * MS:.0f}")
    cb.update_ticks()
    cb.set_label(TIME_LABEL)


def _legend_note(ax, every, vel_scale=0.08):
    ax.text(0.99, 0.99, f"every {every * MS:.0f} ms and at release: pole, athlete (every "
                        f"segment),\nCoM velocity (red, {vel_scale * 10:.1f} m per 10 m/s); CoM "
                        f"dots every {COM_DOTS_S * MS:.0f} ms;\ndashed: flight to the peak; "
                        "grey band: bar zone",
            transform=ax.transAxes, va="top", ha="right", fontsize=6.5, color="0.25")


def _size_for(xl, yl, w, extra_w=0.0, extra_h=0.7, h_max=7.5):
    """(width, height) in inches so that equal-aspect axes of width ``w`` fill the figure."""
    aspect = (yl[1] - yl[0]) / (xl[1] - xl[0])
    return w + extra_w, min(w * aspect + extra_h, h_max)


def _verdict_note(run) -> str:
    """", closest found, not valid" (an optimiser that found no valid vault), ", not verified"
    or ", breaks limits" after a valid outcome, as the report's verdict says (docs/reports.md);
    "" otherwise."""
    if getattr(run, "closest_only", False):
        return ", closest found, not valid"
    if getattr(run, "not_verified", None):
        return ", not verified"
    if getattr(run, "breaks_limits", None):
        return ", breaks limits"
    return ""


@styled
def vault_diagram(run, every: float = 0.1, w=5.0) -> Figure:
    """The vault diagram of thesis fig. 6.4 for one run."""
    shapes = PoleShapes(run)
    xl, yl = _extent([run], shapes=[shapes], every=every)
    fig = new_figure(*_size_for(xl, yl, w, extra_w=1.3))
    ax = fig.add_subplot()
    _scene(ax, [run], xl, yl)
    out = str(getattr(run, "outcome", run.summary.get("outcome", ""))).replace("_", " ")
    # the closest vault of an optimiser that found none: its outcome word "valid" would read
    # "valid, closest found, not valid"
    out = "not a valid vault (closest found)" if getattr(run, "closest_only", False) else (
        out + _verdict_note(run))
    pole = pole_text(run)
    draw_vault(ax, run, every, shapes=shapes,
               title=f"{_label(run)} — {out}"
                     + (f"\n{pole}" if pole else ""))
    _legend_note(ax, every)
    return fig


@styled
def vault_diagrams(runs, every: float = 0.1) -> Figure:
    """One vault diagram per run, side by side (same scale, same time colours)."""
    from matplotlib import cm, colors as mcolors
    n = len(runs)
    shapes = [PoleShapes(r) for r in runs]
    xl, yl = _extent(runs, shapes=shapes, every=every)
    aspect = (yl[1] - yl[0]) / (xl[1] - xl[0])
    wpanel = min(4.2, 12.5 / n)
    fig = new_figure(wpanel * n + 0.8, min(wpanel * aspect + 0.9, 7.5))
    axes = fig.subplots(1, n, sharey=True, squeeze=False)[0]
    t_end = max(float(_col(r, "time_s")[-1]) for r in runs)
    norm = mcolors.Normalize(0.0, t_end)
    for k, (ax, r) in enumerate(zip(axes, runs)):
        _scene(ax, runs, xl, yl)
        pk = r.peak_height_m if hasattr(r, "peak_height_m") else float("nan")
        ttl = f"{_label(r)}: {pk:.2f} m" if math.isfinite(pk) else _label(r)
        out = getattr(r, "outcome", "")
        if out and out != "valid":
            ttl += f" ({str(out).replace('_', ' ')})"
        elif _verdict_note(r):     # a valid vault beside the other must say what it is not
            ttl += f" ({_verdict_note(r)[2:]})"
        pole = pole_text(r)
        if pole:   # a pole with a spring: the spring on a line of its own (panel width)
            ttl += "\n" + pole.replace(", spring", ",\nspring")
        draw_vault(ax, r, every, title=ttl, shapes=shapes[k], norm=norm, colorbar=False)
        if k:
            ax.set_ylabel("")
    _legend_note(axes[-1], every)
    _time_colorbar(fig.colorbar(cm.ScalarMappable(norm=norm,
                                                  cmap=matplotlib.colormaps["viridis"]),
                                ax=list(axes), shrink=0.6, pad=0.01))
    return fig


# ============================================================================ time plots
def _timeplot(runs, panels, title=None, w=6.5, h=None, ncols=1, legend_loc="best"):
    """Panels: list of (ylabel, [(column, scale, line label or None)]); runs overlaid."""
    nrow = math.ceil(len(panels) / ncols)
    fig = new_figure(w, h or (1.9 * nrow + 0.6))
    axes = np.atleast_1d(fig.subplots(nrow, ncols, sharex=True, squeeze=False)).ravel()
    for ax, (ylabel, series) in zip(axes, panels):
        for i, r in enumerate(runs):
            t = _col(r, "time_s") * MS
            for k, (cname, scale, lab) in enumerate(series):
                if not _has(r, cname):
                    continue
                y = _col(r, cname) * scale
                if len(series) > 1:
                    color, ls = _color(k), _style(i)
                    name = f"{lab} — {_label(r)}" if len(runs) > 1 else lab
                else:
                    color, ls = _color(i), _style(i)
                    name = _label(r)
                ax.plot(t, y, color=color, ls=ls, label=name)
            if len(runs) > 1 or len(series) == 1:
                ax.axvline(t[-1], color=_color(i) if len(series) == 1 else "0.5", lw=0.7,
                           ls=":", zorder=0)
        ax.set_ylabel(ylabel)
        if ax.lines:
            ax.legend(loc=legend_loc, frameon=False)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    # the lowest visible panel of each column carries the time axis
    for c in range(ncols):
        col = [a for k, a in enumerate(axes[:len(panels)]) if k % ncols == c]
        if col:
            col[-1].tick_params(labelbottom=True)
            col[-1].set_xlabel(TIME_LABEL + "; dotted: release")
    if title:
        poles = poles_title(runs)
        fig.suptitle(title + (f"\n{poles}" if poles else ""),
                     fontsize=RC["axes.titlesize"] if not poles or len(poles) < 90 else 8)
    return fig


def _joint_names(runs) -> list[str]:
    """Joint names (wrist, shoulder, hip, knee, ...) of the run with the most joints, from its
    segments (``model.athlete.Chain.joint_names``)."""
    run = max(runs, key=lambda r: getattr(r, "n_joints", 2))
    return list(Chain(_segments(run)).joint_names)


@styled
def torques_figure(runs) -> Figure:
    """Every joint's torque against time, one panel per joint named by the joint (thesis
    fig. 6.3 for the wrist and the shoulder)."""
    names = _joint_names(runs)
    panels = [(f"M{j} {nm} (N m)\n+ {torque_sense(j, 1, nm)}", [(f"M{j}_Nm", 1.0, None)])
              for j, nm in enumerate(names, 1)]
    return _timeplot(runs, panels, title="Joint torques", ncols=2 if len(names) > 2 else 1)


@styled
def powers_figure(runs) -> Figure:
    """Every joint's power (torque times joint angular velocity) against time, per joint."""
    names = _joint_names(runs)
    panels = [(f"P{j} {nm} (W)", [(f"P{j}_W", 1.0, None)]) for j, nm in enumerate(names, 1)]
    return _timeplot(runs, panels, title="Joint powers", ncols=2 if len(names) > 2 else 1)


@styled
def angles_figure(runs) -> Figure:
    """phi (arms from vertical), every joint angle (theta: shoulder, theta3: hip, ...) and
    beta (wrist angle), in degrees."""
    d = 180.0 / math.pi
    names = _joint_names(runs)
    panels = [("φ arms from vertical (deg)", [("phi_rad", d, None)])]
    for j, nm in enumerate(names[1:], 2):
        col = "theta_rad" if j == 2 else f"theta{j}_rad"
        panels.append((f"θ{'' if j == 2 else j} {nm} (deg)", [(col, d, None)]))
    panels.append(("β wrist (deg)", [("beta_rad", d, None)]))
    return _timeplot(runs, panels, title="Joint angles", ncols=2 if len(panels) > 3 else 1)


@styled
def forces_figure(runs) -> Figure:
    """Fx and Fy of the box-pole force against time (thesis fig. 6.5)."""
    panels = [("Fx horizontal (N)", [("Fx_N", 1.0, None)]),
              ("Fy vertical (N)", [("Fy_N", 1.0, None)])]
    return _timeplot(runs, panels, title="Pole force at the box (Fx, Fy)")


@styled
def work_figure(runs) -> Figure:
    """Every joint's work against time, one panel per joint named by the joint (thesis fig. 8.1
    for the wrist and the shoulder)."""
    names = _joint_names(runs)
    panels = [(f"W{j} {nm} (J)", [(f"W{j}_J", 1.0, None)]) for j, nm in enumerate(names, 1)]
    return _timeplot(runs, panels, title="Joint work", ncols=2 if len(names) > 2 else 1)


ENERGY_SERIES = [("E_kin_J", 1.0, "kinetic"), ("E_rot_J", 1.0, "rotational (part of kinetic)"),
                 ("E_pot_J", 1.0, "potential (from the box)"), ("E_pole_J", 1.0, "pole strain"),
                 ("spring_energy_J", 1.0, "spring (part of pole strain)"),
                 ("E_total_J", 1.0, "total")]


@styled
def energies_figure(runs) -> Figure:
    """Energies against time (thesis fig. 6.7): one panel with every energy for one run; a
    panel per energy, runs overlaid, for several."""
    if len(runs) == 1:
        r = runs[0]
        fig = new_figure(6.5, 3.8)
        ax = fig.add_subplot()
        t = _col(r, "time_s") * MS
        for k, (c, s, lab) in enumerate(ENERGY_SERIES):
            if _has(r, c):
                ax.plot(t, _col(r, c) * s, color=_color(k), label=lab)
        W = sum(_col(r, f"W{j}_J") for j in range(1, 10) if _has(r, f"W{j}_J"))
        if not np.isscalar(W):
            ax.plot(t, W, color="k", ls="--", label="work of the athlete W1 + W2")
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel("energy (J)")
        ax.legend(frameon=False, ncols=2)
        pole = pole_text(r)
        ax.set_title(f"Energies — {_label(r)}" + (f"\n{pole}" if pole else ""))
        return fig
    names = {"E_pot_J": "potential, from the box", "E_total_J": "total, from the box"}
    panels = [(f"{names.get(c, lab.split(' (')[0])} (J)", [(c, s, None)])
              for c, s, lab in ENERGY_SERIES
              if c != "E_rot_J" and any(_has(r, c) for r in runs)]
    return _timeplot(runs, panels, title="Energies", ncols=2, w=8.0)


def has_spring(runs) -> bool:
    """Any of the runs has a pole with a spring (its trajectory has ``spring_length_m``)."""
    return any(_has(r, "spring_length_m") for r in runs)


@styled
def spring_figure(runs) -> Figure:
    """The spring at the bottom of the pole (thesis ch. 7): its length, compression and energy
    against time; the compressive force it carries is the pole's normal force Rn."""
    panels = [("spring length (m)", [("spring_length_m", 1.0, None)]),
              ("compression (m)", [("spring_compression_m", 1.0, None)]),
              ("spring energy (J)", [("spring_energy_J", 1.0, None)]),
              ("Rn, force on the spring (N)", [("Rn_N", 1.0, None)])]
    return _timeplot(runs, panels, title="The spring at the bottom of the pole")


def separate_labels(fig, texts, pad_pt: float = 2.0, avoid=()) -> None:
    """Move annotation labels (offsets in points) until no two of their boxes overlap, nor any
    of ``avoid`` (artists such as a legend): each label in turn, in the order given, is moved
    down below the boxes it would overlap. The figure is laid out once and the layout frozen,
    so that the labels stay apart when saved (any dpi: offsets and text sizes are in points)."""
    fig.canvas.draw()
    fig.set_layout_engine("none")
    r = fig.canvas.get_renderer()
    px_per_pt = fig.dpi / 72.0
    placed = [a.get_window_extent(r) for a in avoid]
    for t in texts:
        for _ in range(len(texts) + len(placed) + 5):
            bb = t.get_window_extent(r)
            hit = [p for p in placed if bb.overlaps(p)]
            if not hit:
                break
            dy_px = min(p.y0 for p in hit) - bb.y1 - pad_pt * px_per_pt
            x, y = t.xyann
            t.xyann = (x, y + dy_px / px_per_pt)
        placed.append(t.get_window_extent(r))


@styled
def com_path_figure(runs) -> Figure:
    """CoM paths overlaid, with the flight to the peak, ground, box and bar zone; heights above
    the ground. Peak labels are kept apart (peaks a centimetre apart get stacked labels)."""
    xl, yl = _extent(runs)
    fig = new_figure(*_size_for(xl, yl, 4.2, extra_w=0.4, extra_h=1.0))
    ax = fig.add_subplot()
    _scene(ax, runs, xl, yl)
    labels, stars = [], []
    for i, r in enumerate(runs):
        ax.plot(_col(r, "com_x_m"), _h(_col(r, "com_y_m")), color=_color(i), ls=_style(i),
                label=_label(r))
        ax.plot(_col(r, "com_x_m")[-1], _h(_col(r, "com_y_m")[-1]), "o", color=_color(i), ms=4)
        if _released(r):
            fx, fy = flight_path(r)
            fy = _h(fy)
            ax.plot(fx, fy, color=_color(i), ls=":", lw=1.2)
            stars += ax.plot(fx[-1], fy[-1], "*", color=_color(i), ms=10)
            text = f"{num(fy[-1], '.2f')} m" + (f" {_label(r)}" if len(runs) > 1 else "")
            labels.append((float(fy[-1]), ax.annotate(
                text, (fx[-1], fy[-1]), xytext=(8, 4), textcoords="offset points",
                color=_color(i), fontsize=8, va="bottom", zorder=8,
                bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.8))))
    poles = poles_title(runs)
    ax.set_title("Centre-of-mass path\n(dot: release, dotted: flight, star: peak)"
                 + (f"\n{poles}" if poles else ""),
                 fontsize=RC["axes.titlesize"] if not poles or len(poles) < 60 else 7.5)
    leg = ax.legend(frameon=False, loc="upper right")
    # the highest peak keeps its label where it is; lower ones move down out of its way
    labels.sort(key=lambda p: -p[0])
    separate_labels(fig, [t for _, t in labels], avoid=[leg] + stars)
    return fig


# ============================================================================ animation
@styled
def animation_gif(run, fps: int = 20, step: float = 0.025, dpi: int = 80,
                  w: float = 5.0, h: float = 5.0, hold_frames: int = 8) -> bytes:
    """Animated GIF of the vault (matplotlib's PillowWriter): the pole support phase every
    ``step`` s, then the CoM flight to the peak; returns the GIF bytes."""
    from matplotlib.animation import PillowWriter
    fig = new_figure(w, h)
    ax = fig.add_subplot()
    shapes = PoleShapes(run)
    xl, yl = _extent([run], shapes=[shapes], every=step)
    _scene(ax, [run], xl, yl)
    t = _col(run, "time_s")
    cxs, cys = _col(run, "com_x_m"), _h(_col(run, "com_y_m"))
    times = list(np.arange(0.0, t[-1], step)) + [float(t[-1])]
    rows = [int(np.argmin(np.abs(t - tk))) for tk in times]
    flight = []
    if _released(run):
        fx, fy = flight_path(run, 12)
        flight = list(zip(fx[1:], _h(fy[1:])))
    pole_ln, = ax.plot([], [], color="#1f77b4", lw=2.0, zorder=3)
    body_ln, = ax.plot([], [], color="k", lw=3.0, solid_capstyle="round", zorder=4)
    trail, = ax.plot([], [], color="#d62728", lw=1.0, zorder=5)
    com_pt, = ax.plot([], [], "o", color="#d62728", ms=5, zorder=6)
    txt = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9)
    pole = pole_text(run)
    ax.set_title(_label(run) + (f" — {pole}" if pole else ""))
    fig.canvas.draw()                 # lay out once; the frames keep that layout (fast)
    fig.set_layout_engine("none")
    with tempfile.TemporaryDirectory() as td:
        path = os.path.join(td, "vault.gif")
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, path, dpi):
            for k, i in enumerate(rows):
                px, py = shapes(i)
                pole_ln.set_data(px, _h(py))
                pts = np.array(body_points(run, i))
                body_ln.set_data(pts[:, 0], _h(pts[:, 1]))
                trail.set_data(cxs[:i + 1], cys[:i + 1])
                com_pt.set_data([cxs[i]], [cys[i]])
                txt.set_text(f"t = {t[i] * MS:.0f} ms  (pole support)")
                writer.grab_frame()
            if flight:
                pole_ln.set_data([], [])
                body_ln.set_data([], [])
                fxs, fys = list(cxs), list(cys)
                T = float(t[-1])
                tp = getattr(run, "time_to_peak_s", None) or 0.0
                for k, (x, y) in enumerate(flight):
                    fxs.append(x)
                    fys.append(y)
                    trail.set_data(fxs, fys)
                    com_pt.set_data([x], [y])
                    txt.set_text(f"t = {(T + tp * (k + 1) / len(flight)) * MS:.0f} ms  (flight)")
                    writer.grab_frame()
                txt.set_text(f"peak {num(fys[-1], '.2f')} m at x = {num(fxs[-1], '+.2f')} m")
            for _ in range(hold_frames):
                writer.grab_frame()
        with open(path, "rb") as fh:
            return fh.read()
