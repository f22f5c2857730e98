"""Figures and files of the pole on its own (thesis ch. 5): the chord-stiffness curves
(fig. 5.1), the bending-stiffness curves (fig. 5.2), the result directory of
``vaultopt pole-curves``, and a vault's load envelope (figs. 5.3, 5.4) for the export and its
report. Drawn with the helpers of :mod:`vaultopt.reporting.figures` (Agg, no pyplot state,
byte-reproducible PNG). The numbers come from :mod:`vaultopt.solve.pole_curves`.
"""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from vaultopt.reporting.figures import (COLORS, STYLES, figure_bytes, figure_files, new_figure,
                                        styled)
from vaultopt.results.store import csv_text, dumps_json, read_csv, write_result_dir
from vaultopt.solve.pole_curves import (BENDING_COLUMNS, CHORD_COLUMNS, ENVELOPE_COLUMNS,
                                        ENVELOPE_FILE, Curves, Envelope,
                                        bending_stiffness_curves, chord_stiffness_curves,
                                        load_envelope, small_angle_stiffness)


def _c(i):
    return COLORS[i % len(COLORS)]


def _ramp(values, cmap="viridis"):
    """A colour per curve from a colormap, by the curve's place in the sorted values (a
    diverging map puts zero in its middle)."""
    v = np.asarray(values, float)
    cm = matplotlib.colormaps[cmap]
    if cmap == "coolwarm":
        m = max(np.max(np.abs(v)), 1e-300) if v.size else 1.0
        return [cm(0.5 + 0.45 * x / m) if x != 0 else "0.15" for x in v]
    order = np.argsort(np.argsort(v))
    n = max(v.size - 1, 1)
    return [cm(0.9 * k / n) for k in order]


def _pole_title(props) -> str:
    s = f"B = {props.stiffness:g} N m², L = {props.length:g} m"
    if props.axial_stiffness:
        s += f", EA = {props.axial_stiffness:.3g} N"
    return s


# ============================================================================ chord stiffness
@styled
def chord_stiffness_figure(curves: Curves) -> Figure:
    """Thesis fig. 5.1: Rn / P_E against delta / L for each end moment M (top), and the chord
    stiffness dRn/d(delta), in units of P_E / L (bottom)."""
    props = curves.props
    fig = new_figure(6.5, 6.2)
    ax, bx = fig.subplots(2, 1, sharex=True)
    colors = _ramp([info["moment_Nm"] for info in curves.curves], "coolwarm")
    for i, info in enumerate(curves.curves):
        c = curves.curve(i)
        if not c["curve"].size:
            continue
        lab = ("M = 0" if info["moment_Nm"] == 0 else
               f"M = {info['moment_Nm']:+.0f} N m ({info['moment_ratio']:+.2g} B/L)")
        d = c["chord_shortening_ratio"]
        ls = STYLES[i % len(STYLES)]
        ax.plot(d, c["normal_force_ratio"], color=colors[i], ls=ls, label=lab)
        bx.plot(d, c["chord_stiffness_ratio"], color=colors[i], ls=ls)
        if info.get("largest_compressive_chord_m") is not None:
            ax.plot(d[0], c["normal_force_ratio"][0], "o", ms=3, color=colors[i])
    ax.axhline(1.0, color="0.4", lw=0.7, ls=":")
    ax.set_ylabel("normal force Rn / Euler load P_E (–)")
    ax.set_title(f"Along-the-chord stiffness at fixed end moment M\n{_pole_title(props)}, "
                 f"Euler load P_E = {props.euler_load:.0f} N")
    ax.legend(frameon=False, loc="lower right")
    ax.set_ylim(bottom=0.0)
    bx.axhline(0.0, color="0.4", lw=0.7)
    bx.set_ylabel("chord stiffness dRn/dδ · L / P_E (–)")
    bx.set_xlabel("chord shortening δ/L = (L − l)/L (–); dots: end of the compressive range")
    bx.set_xlim(left=0.0)
    lim = np.nanpercentile(np.abs(curves.columns["chord_stiffness_ratio"]), 90)
    bx.set_ylim(-1.5 * lim, 1.5 * lim)
    return fig


# ============================================================================ bending stiffness
@styled
def bending_stiffness_figure(curves: Curves) -> Figure:
    """Thesis fig. 5.2: M L / B against the top rotation theta for each normal force, with the
    linear beam-column solution (dashed) near theta = 0."""
    props = curves.props
    fig = new_figure(7.2, 4.4)
    ax = fig.add_subplot()
    colors = _ramp([info["normal_force_N"] for info in curves.curves])
    for i, info in enumerate(curves.curves):
        c = curves.curve(i)
        if not c["curve"].size:
            continue
        th = c["top_rotation_rad"]
        lab = f"Rn = {info['normal_force_ratio']:.2f} P_E ({info['normal_force_N']:.0f} N)"
        ax.plot(th, c["moment_ratio"], color=colors[i], label=lab)
        k = info["linear_stiffness_Nmprad"] * props.length / props.stiffness
        tl = np.array([0.0, 0.6 if abs(k) < 3.0 else 0.6 * 3.0 / abs(k)])
        ax.plot(tl, k * tl, color="k", ls="--", lw=0.8,
                label="linear beam-column solution" if i == 0 else None)
    ax.axhline(0.0, color="0.4", lw=0.7)
    ax.set_xlabel("top rotation θ = −ψ_top, tangent from the chord (rad)")
    ax.set_ylabel("end moment M L / B (–)")
    ax.set_title(f"Bending stiffness at fixed normal force Rn\n{_pole_title(props)}, "
                 f"Euler load P_E = {props.euler_load:.0f} N")
    h, lab = ax.get_legend_handles_labels()
    order = [j for j, t in enumerate(lab) if not t.startswith("linear")] + \
        [j for j, t in enumerate(lab) if t.startswith("linear")]
    ax.legend([h[j] for j in order], [lab[j] for j in order], frameon=False,
              loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_xlim(left=0.0)
    # the thesis's axis is in rad; degrees on top for the reader
    top = ax.secondary_xaxis("top", functions=(np.degrees, np.radians))
    top.set_xlabel("top rotation θ (°)")
    return fig


# ============================================================================ load envelope
def run_envelope(run) -> Envelope | None:
    """The load envelope of a run: its result directory's pole_envelope.csv when there is one,
    else computed from the trajectory (every row); None without the pole's properties."""
    res = getattr(run, "result", None)
    path = Path(res.path) / ENVELOPE_FILE if res is not None else None
    if path is not None and path.is_file():
        cols = read_csv(path)
        if all(n in cols for n in ENVELOPE_COLUMNS):
            return Envelope(columns={n: cols[n] for n in ENVELOPE_COLUMNS}, rows=-1, failed=0,
                            step=1)
    props = run.pole_properties
    if props is None:
        return None
    return load_envelope(run.trajectory, props)


@styled
def envelope_figure(env: Envelope, label: str = "", props=None) -> Figure:
    """Thesis figs. 5.3 and 5.4: the largest normal and shear force (top) and bending moment
    (bottom) along the pole over the vault, box at s = 0, hands at s = L."""
    c = env.columns
    s = c["s_m"]
    fig = new_figure(6.5, 4.8)
    ax, bx = fig.subplots(2, 1, sharex=True)
    ax.plot(s, c["max_normal_force_N"], color=_c(0), label="normal (axial) force, compression")
    ax.plot(s, c["max_shear_force_N"], color=_c(1), ls="--", label="shear force |V|")
    ax.set_ylabel("largest force (N)")
    ax.legend(frameon=False, loc="lower left")
    ax.set_ylim(bottom=0.0)
    bx.plot(s, c["max_bending_moment_Nm"], color=_c(2), label="bending moment |m|")
    pk = env.peak("max_bending_moment_Nm")
    if pk["value"] is not None:
        bx.plot(pk["s_m"], pk["value"], "o", ms=4, color=_c(2))
        bx.annotate(f"{pk['value']:.0f} N m at s = {pk['s_m']:.2f} m, "
                    f"{pk['time_s'] * 1e3:.0f} ms after take-off",
                    (pk["s_m"], pk["value"]), xytext=(10, 5), textcoords="offset points",
                    fontsize=8)
    bx.set_ylabel("largest bending moment (N m)")
    bx.set_ylim(0.0, 1.15 * np.nanmax(c["max_bending_moment_Nm"]) if pk["value"] else 1.0)
    bx.set_xlabel("arc length s from the box (m); hands at s = "
                  f"{s[-1]:.2f} m")
    bx.set_xlim(0.0, s[-1])
    title = "Load envelope of the pole over the vault"
    if label:
        title += f" — {label}"
    if props is not None:
        title += f"\n{_pole_title(props)}"
    ax.set_title(title)
    return fig


def envelope_sentence(env: Envelope) -> str:
    """The envelope's three maxima in one sentence (plain text)."""
    parts = []
    for name, words, unit in (("max_bending_moment_Nm", "bending moment", "N m"),
                              ("max_normal_force_N", "compression", "N"),
                              ("max_shear_force_N", "shear force", "N")):
        pk = env.peak(name)
        if pk["value"] is not None:
            parts.append(f"{words} {pk['value']:.0f} {unit} at {pk['s_m']:.2f} m from the box "
                         f"({pk['time_s'] * 1e3:.0f} ms after take-off)")
    if not parts:
        return "No pole state of the vault could be solved: no load envelope."
    return "Largest loads on the pole: " + "; ".join(parts) + "."


def envelope_section_html(run, fig: Figure, dpi: int = 110) -> str:
    """The report's section on the pole loads: the envelope figure and its maxima."""
    env = run_envelope(run)
    uri = "data:image/png;base64," + base64.b64encode(figure_bytes(fig, "png", dpi=dpi)).decode()
    text = envelope_sentence(env) if env is not None else "No pole data: no load envelope."
    where = (f"; the result's <code>{ENVELOPE_FILE}</code> has the numbers"
             if getattr(run, "result", None) is not None else "")
    return ("<h2>Loads on the pole (what the pole must be designed for)</h2>"
            "<div class='row'><div><img alt='pole load envelope' style='max-height:60mm' "
            f"src='{uri}'></div><div><p class='small'>{html.escape(text)} Each point along the "
            "pole shows the largest load it carries at any moment of the vault (thesis "
            f"figs. 5.3, 5.4){where}.</p></div></div>")


def run_envelope_figure(run) -> Figure | None:
    """The envelope figure of a run (None without pole data)."""
    env = run_envelope(run)
    if env is None:
        return None
    return envelope_figure(env, getattr(run, "label", ""), run.pole_properties)


def curves_summary(curves: Curves) -> list[dict]:
    """Per-curve information, JSON-ready (floats, None for missing)."""
    out = []
    for c in curves.curves:
        out.append({k: (None if isinstance(v, float) and not math.isfinite(v) else
                        (float(v) if isinstance(v, (np.floating, float)) else v))
                    for k, v in c.items()})
    return out


# ============================================================================ vaultopt pole-curves
def small_angle_check(curves: Curves, rotation: float = 1e-4) -> list[dict]:
    """Per bending curve: the elastica's stiffness dM/dtheta at a small rotation (rad) against
    the linear beam-column stiffness (N m/rad), and their ratio (None at the Euler load, where
    the linear stiffness is zero)."""
    out = []
    for info in curves.curves:
        lin = info["linear_stiffness_Nmprad"]
        k = small_angle_stiffness(curves.props, info["normal_force_N"], rotation)
        out.append(dict(normal_force_N=info["normal_force_N"],
                        normal_force_ratio=info["normal_force_ratio"], rotation_rad=rotation,
                        elastica_stiffness_Nmprad=k, linear_stiffness_Nmprad=lin,
                        ratio=(k / lin) if abs(lin) > 1e-9 * curves.props.stiffness else None))
    return out


def pole_curves_files(props, moments=None, forces=None, vector: str | None = "svg") -> dict:
    """(files, summary) of ``vaultopt pole-curves``: files (name -> str or bytes)
    chord_stiffness.csv, bending_stiffness.csv, pole_curves.json and the two figures (PNG plus
    ``vector``), and the content of pole_curves.json (a dict)."""
    chord = chord_stiffness_curves(props, moments)
    bend = bending_stiffness_curves(props, forces)
    meta = dict(pole=dict(stiffness_Nm2=props.stiffness, length_m=props.length,
                          axial_stiffness_N=props.axial_stiffness),
                euler_load_N=props.euler_load, moment_unit_B_over_L_Nm=props.stiffness
                / props.length,
                chord_stiffness=curves_summary(chord), bending_stiffness=curves_summary(bend),
                small_angle_check=small_angle_check(bend),
                spring_pole="not implemented (thesis ch. 7 spring of rest length l0 > 0)")
    files = {"chord_stiffness.csv": csv_text(chord.columns, CHORD_COLUMNS),
             "bending_stiffness.csv": csv_text(bend.columns, BENDING_COLUMNS),
             "pole_curves.json": dumps_json(meta)}
    files.update(figure_files({"chord_stiffness": chord_stiffness_figure(chord),
                               "bending_stiffness": bending_stiffness_figure(bend)},
                              "figures", vector=vector))
    return files, meta


def write_pole_curves(props, out_dir, moments=None, forces=None, force: bool = False,
                      argv=None, vector: str | None = "svg"):
    """Write the result directory of ``vaultopt pole-curves`` atomically (kind "pole-curves");
    returns (path, the pole_curves.json content)."""
    files, meta = pole_curves_files(props, moments, forces, vector=vector)
    path = write_result_dir(out_dir, files, force=force, kind="pole-curves", argv=argv)
    return path, meta
