"""What a sweep says: figures (height against the parameter; a height map), sweep.json and
summary.md in words; and :func:`sweep_to_dir`, the sweep written into its directory.

Figures (matplotlib Agg, the project's style of ``figures.py``; byte-reproducible: the same rows
give the same PNG/SVG bytes):

* one varied key: the peak CoM height against it, re-optimised (solid) and kept (dashed), each
  infeasible point marked by its reason, the best point starred (``figures/height.png``);
* two: the re-optimised (and kept) height as a map with contours, the infeasible cells shaded
  and hatched by their reason, the best point starred (``figures/height_map.png``);
* more: no figure (the table and summary.md say it).

Keys with a single value do not count as varied for the figures.
"""
from __future__ import annotations

import math
import re
import time

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from vaultopt.problem.keys import key_label
from vaultopt.problem.parse import load_problem
from vaultopt.problem.types import Problem
from vaultopt.reporting.figures import COLORS, figure_files, new_figure, styled
from vaultopt.reporting.text import counted, ms, readable_units
from vaultopt.results.store import dumps_json
from vaultopt.results.sweep_store import SweepStore
from vaultopt.solve import sweep as sw
from vaultopt.solve.collocation import BAR_MARGIN
from vaultopt.solve.optimise import PROVEN_WORDS, SHRINK

#: within this of the best height (m), a point is "within 5 cm of the best"
NEAR_BEST_M = 0.05
#: the height map's colours span at least this (m) below the best height (a grid whose
#: heights differ by 2 cm showed them as the whole colour range, dark against bright)
MAP_MIN_SPAN_M = 0.10
#: markers and hatches of the reasons of infeasible points, in order of first appearance
MARKERS = ["X", "v", "^", "D", "P", "s", "<", ">"]
HATCHES = ["///", "\\\\\\", "xxx", "...", "---", "|||", "+++", "ooo"]
TECH_STYLE = {"reoptimised": dict(color=COLORS[0], ls="-", marker="o", label="re-optimised"),
              "kept": dict(color=COLORS[1], ls="--", marker="s",
                           label="kept (the problem's own torques)")}


_TECH_WORD = {"reoptimised": "re-optimised", "kept": "kept"}
#: the mark of a re-optimised point's reason without a conclusive verdict (``reason_of``)
NOT_PROVEN = "not proven"


def reason_of(row) -> str:
    """The reason of an infeasible point in a few words ('' for a feasible one): the leading
    words of its ``missed`` ("throws the athlete back", "peak beyond the bar zone",
    "no valid vault found, not proven infeasible", ...); for a conclusive verdict whose closest
    vault re-simulates as valid, the first limit that vault misses ("the closest vault misses:
    body angle at release (inverted)")."""
    if sw.feasible(row):
        return ""
    if row["outcome"] == "error":
        return "the computation failed"
    missed = row.get("missed") or ""
    words = missed.split(";")[0].split(":")[0].strip()
    if row["converged"] and row.get("verified") is False and row["outcome"] == "valid":
        return "not verified by the re-simulation"
    if missed.startswith(PROVEN_WORDS) and _MISSES in missed:
        # the verdict's own words say only that there is none (the closest vault re-simulates
        # as a valid vault, so there are no outcome words): the limit it misses first
        # ("... misses; body angle at release (inverted) 2.29 rad < 2.4 rad at t = 0.849 s")
        first = missed.split(_MISSES, 1)[1].split(";")[0]
        limit = re.split(r" [-+]?\d", first, maxsplit=1)[0].strip()
        if limit:
            return f"the closest vault misses: {limit}"
    words = words or row["outcome"]
    if (row.get("technique") == "reoptimised" and PROVEN_WORDS not in missed
            and NOT_PROVEN not in words):
        # no conclusive verdict (still shrinking at the finest mesh, stopped by a limit): the
        # reason of the closest vault found, not a settled one
        words += f" ({NOT_PROVEN})"
    return words


#: where the closest vault's missed limits start in a re-optimised row's ``missed``
#: (``optimise``'s message)
_MISSES = "misses; "


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _labelled(key, base):
    sym, unit, _ = key_label(key, base)
    return sym, unit


def _axis_title(key, base) -> str:
    sym, unit = _labelled(key, base)
    name = key if sym == key else f"{sym} = {key}"
    return f"{name} ({unit})" if unit else name


def _value_text(key, v, base) -> str:
    sym, unit = _labelled(key, base)
    return f"{sym} = {_fmt(v)}" + (f" {unit}" if unit else "")


def varied_axes(table) -> list:
    """The axes with more than one value (the dimensions of the figures)."""
    return [i for i, a in enumerate(table.axes) if len(a.values) > 1]


def _reasons(table) -> list:
    out = []
    for r in table.rows:
        why = reason_of(r)
        if why and why not in out:
            out.append(why)
    return out


# ============================================================================ figures
@styled
def height_figure(table, base: Problem | None = None):
    """Peak CoM height against the one varied key: re-optimised and kept, infeasible points
    marked by their reason, the best point starred.

    A kept point that is not a valid vault is still the vault those torques give: it is joined
    to its neighbours by a faint line (thesis figs 6.8, 6.9). A re-optimised point without a
    valid vault has no optimum: it is marked at the height of the closest vault found (least
    violation of the limits) and not joined, so that no line suggests a height the athlete
    could reach there."""
    (ax_i,) = varied_axes(table)
    key = table.axes[ax_i].key
    fig = new_figure(6.5, 5.4)
    ax = fig.subplots()
    reasons = _reasons(table)
    handles = []
    closest = False      # a re-optimised point without a valid vault is drawn
    beyond = False       # a valid kept vault whose torques break limits of the problem
    for tech in table.techniques:
        rows = table.of(tech)
        if not rows:
            continue
        st = TECH_STYLE[tech]
        x = np.array([r[key] for r in rows])
        h_all = np.array([r["peak_height_m"] for r in rows])
        ok = np.array([sw.feasible(r) for r in rows])
        # kept: a faint line through every simulated vault (valid or not); markers on the
        # valid ones, joined where neighbours are both valid
        if tech == "kept":
            ax.plot(x, h_all, color=st["color"], ls=st["ls"], alpha=0.35, lw=1.0)
        elif not ok.all():
            closest = True
        ax.plot(x, np.where(ok, h_all, np.nan), color=st["color"], ls=st["ls"],
                marker=st["marker"], ms=4)
        handles.append(Line2D([], [], color=st["color"], ls=st["ls"], marker=st["marker"],
                              ms=4, label=st["label"]))
        for r in rows:
            why = reason_of(r)
            if not why:
                if n_limits_broken(r):     # valid, but beyond the athlete's limits: ringed
                    beyond = True
                    ax.plot([r[key]], [r["peak_height_m"]], ls="none", marker="o", ms=11,
                            mfc="none", mec=st["color"], mew=1.3)
                continue
            y = r["peak_height_m"]
            m = MARKERS[reasons.index(why) % len(MARKERS)]
            if math.isfinite(y):
                ax.plot([r[key]], [y], ls="none", marker=m, ms=7, mfc="none",
                        mec=st["color"], mew=1.3)
            else:   # no height at all: at the bottom edge
                ax.plot([r[key]], [0.0], ls="none", marker=m, ms=7, mfc="none",
                        mec=st["color"], mew=1.3, transform=ax.get_xaxis_transform(),
                        clip_on=False)
    for why in reasons:
        handles.append(Line2D([], [], ls="none", marker=MARKERS[reasons.index(why) % len(MARKERS)],
                              mfc="none", mec="0.3", ms=7,
                              label=f"not a valid vault: {why}"))
    if beyond:
        handles.append(Line2D([], [], ls="none", marker="o", ms=9, mfc="none", mec="0.3",
                              label="valid vault, breaks limits of the problem (summary.md)"))
    if closest:
        handles.append(Line2D([], [], ls="none", marker="o", ms=7, mfc="none",
                              mec=TECH_STYLE["reoptimised"]["color"],
                              label="open markers: the height of the failed vault (kept) or "
                                    "of the closest vault found (re-optimised)"))
    best = table.best()
    if best is not None:
        ax.plot([best[key]], [best["peak_height_m"]], ls="none", marker="*", ms=15,
                color="#ffbf00", mec="k", mew=0.6, zorder=5)
        handles.append(Line2D([], [], ls="none", marker="*", ms=12, color="#ffbf00", mec="k",
                              mew=0.6, label=f"best: {best['peak_height_m']:.3f} m at "
                                             f"{_value_text(key, best[key], base)}"))
    ax.set_xlabel(_axis_title(key, base))
    ax.set_ylabel("peak CoM height above ground (m)")
    ax.set_title(f"Peak height against {_labelled(key, base)[0]}: technique "
                 + " or ".join(TECH_STYLE[t]["label"].split(" (")[0] for t in table.techniques
                               if table.of(t)))
    # below the axes: inside, it covered points near the grid's ends
    fig.legend(handles=handles, loc="outside lower center", frameon=False, ncols=1,
               fontsize=8)
    return fig


def _shade(why: str) -> str:
    """The grey of a map cell without a valid vault: lighter where the verdict is not
    conclusive ("(not proven)"), so that it differs from a proven one by more than its
    hatch's direction."""
    return "0.97" if why.endswith(f"({NOT_PROVEN})") else "0.80"


def _cells(vals):
    """Cell edges around grid values (half-way to the neighbours)."""
    v = np.asarray(vals, float)
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


@styled
def height_map_figure(table, base: Problem | None = None):
    """Peak CoM height over the two varied keys (one panel per technique): a map with
    contours, the infeasible cells shaded and hatched by reason, the best point starred."""
    ia, ib = varied_axes(table)
    ka, kb = table.axes[ia].key, table.axes[ib].key
    va, vb = table.axes[ia].values, table.axes[ib].values
    techs = [t for t in table.techniques if table.of(t)]
    fig = new_figure(5.2 * len(techs) + 1.3, 5.0)
    axes = np.atleast_1d(fig.subplots(1, len(techs), squeeze=False)).ravel()
    reasons = _reasons(table)
    H = {}
    for t in techs:
        grid = np.full((len(vb), len(va)), np.nan)
        for r in table.of(t):
            if sw.feasible(r):
                grid[vb.index(r[kb]), va.index(r[ka])] = r["peak_height_m"]
        H[t] = grid
    allh = np.concatenate([g[np.isfinite(g)] for g in H.values()] + [np.array([])])
    vmax = float(allh.max()) if allh.size else 1.0
    # the colours span at least MAP_MIN_SPAN_M below the best: heights a few cm apart do not
    # look like the whole range of the map
    vmin = min(float(allh.min()), vmax - MAP_MIN_SPAN_M) if allh.size else 0.0
    ea, eb = _cells(va), _cells(vb)
    mesh = None
    contours = False
    beyond = False       # a valid kept vault whose torques break limits of the problem
    best = table.best()
    for ax, t in zip(axes, techs):
        g = np.ma.masked_invalid(H[t])
        mesh = ax.pcolormesh(ea, eb, g, cmap="viridis", vmin=vmin, vmax=vmax, shading="flat",
                             edgecolors="w", linewidth=0.4)
        if np.isfinite(H[t]).sum() >= 4 and min(len(va), len(vb)) >= 2:
            fin = H[t][np.isfinite(H[t])]
            levels = np.arange(math.ceil(fin.min() * 20) / 20, fin.max() + 1e-9, 0.05)
            if len(levels):
                cs = ax.contour(va, vb, g, levels=levels, colors="w", linewidths=0.8)
                ax.clabel(cs, fmt="%.2f", fontsize=7)
                contours = True
        for r in table.of(t):
            why = reason_of(r)
            if not why:
                if n_limits_broken(r):     # valid, but beyond the athlete's limits: ringed
                    beyond = True
                    ax.plot([r[ka]], [r[kb]], ls="none", marker="o", ms=11, mfc="none",
                            mec="w", mew=1.6, zorder=4)
                continue
            i, j = va.index(r[ka]), vb.index(r[kb])
            k = reasons.index(why)
            cell = ((ea[i], eb[j]), ea[i + 1] - ea[i], eb[j + 1] - eb[j])
            ax.add_patch(Rectangle(*cell, facecolor=_shade(why), edgecolor="0.35",
                                   hatch=HATCHES[k % len(HATCHES)], lw=0.0))
            ax.add_patch(Rectangle(*cell, fill=False, edgecolor="w", lw=0.8))   # its border
        gx, gy = np.meshgrid(va, vb)
        ax.plot(gx.ravel(), gy.ravel(), ls="none", marker=".", ms=2.5, color="k", alpha=0.6)
        if best is not None and t == best["technique"]:
            ax.plot([best[ka]], [best[kb]], ls="none", marker="*", ms=15, color="#ffbf00",
                    mec="k", mew=0.6, zorder=5)
        ax.set_xlim(ea[0], ea[-1])
        ax.set_ylim(eb[0], eb[-1])
        ax.set_xlabel(_axis_title(ka, base))
        ax.set_ylabel(_axis_title(kb, base))
        ax.set_title(TECH_STYLE[t]["label"])
        ax.grid(False)
    fig.colorbar(mesh, ax=list(axes), label="peak CoM height above ground (m)", format="%.2f")
    handles = [Patch(facecolor=_shade(why), edgecolor="0.35", hatch=HATCHES[k % len(HATCHES)],
                     label=why) for k, why in enumerate(reasons)]
    if beyond:
        handles.append(Line2D([], [], ls="none", marker="o", ms=9, mfc="none", mec="0.3",
                              mew=1.3, label="ringed: valid vault, breaks limits of the problem "
                                    "(summary.md)"))
    if best is not None:
        handles.append(Line2D([], [], ls="none", marker="*", ms=12, color="#ffbf00", mec="k",
                              mew=0.6, label=f"best: {best['peak_height_m']:.3f} m"))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", frameon=False,
                   ncols=min(2 if len(techs) == 1 else 3, len(handles)),
                   title="shaded: not a valid vault, because" if reasons else None,
                   title_fontsize=8)
    fig.suptitle("Peak CoM height over the grid"
                 + (" (white contours every 5 cm)" if contours else ""))
    return fig


def sweep_figures(table, base: Problem | None = None) -> dict:
    """{name: Figure} of a sweep: ``height`` for one varied key, ``height_map`` for two."""
    n = len(varied_axes(table))
    if n == 1:
        return {"height": height_figure(table, base)}
    if n == 2:
        return {"height_map": height_map_figure(table, base)}
    return {}


# ============================================================================ words
def near_best(table) -> tuple:
    """(rows within NEAR_BEST_M of the best, {key: (min, max)} over them)."""
    best = table.best()
    if best is None:
        return [], {}
    rows = [r for r in table.of(best["technique"])
            if sw.feasible(r) and r["peak_height_m"] >= best["peak_height_m"] - NEAR_BEST_M]
    return rows, {k: (min(r[k] for r in rows), max(r[k] for r in rows)) for k in table.keys}


def _next_to_best(table, best, base) -> list:
    """summary.md's lines on the best point's surroundings: the next best feasible point of
    its technique and how much lower (a difference of millimetres is not a reason to prefer
    a pole), and its grid neighbours (one step along an axis) that give no valid vault (the
    best point then sits next to what does not work)."""
    keys = [a.key for a in table.axes]
    rows = table.of(best["technique"])
    good = sorted((r for r in rows if sw.feasible(r)
                   and any(r[k] != best[k] for k in keys)), key=lambda r: -r["peak_height_m"])
    out = []
    if good:
        nb = good[0]
        out += ["", "Next best: " + ", ".join(_value_text(k, nb[k], base) for k in keys)
                + f", {100 * (best['peak_height_m'] - nb['peak_height_m']):.1f} cm lower."]
    near = []
    for a in table.axes:
        j = a.values.index(best[a.key])
        for jj in (j - 1, j + 1):
            if 0 <= jj < len(a.values):
                r = next((r for r in rows if all(
                    r[k] == (a.values[jj] if k == a.key else best[k]) for k in keys)), None)
                if r is not None and not sw.feasible(r):
                    near.append(f"{_value_text(a.key, r[a.key], base)} ({reason_of(r)})")
    if near:
        out += ["", "One grid step from the best there is no valid vault: " + "; ".join(near)
                + ". The best point is next to a value that gives none (a finer grid there "
                "shows where valid vaults stop)."]
    return out


def range_edges(table, ranges) -> list:
    """[(key, value)] of the near-best ranges (``near_best``) that end on an edge of the grid
    (an axis of more than one value): the range may go on beyond it."""
    out = []
    for a in table.axes:
        if a.key in ranges and len(a.values) > 1:
            lo, hi = ranges[a.key]
            out += [(a.key, v) for v in dict.fromkeys((lo, hi))
                    if v in (a.values[0], a.values[-1])]      # the values are in order
    return out


def _thing(table) -> str:
    whats = {key_label(k)[2] for k in table.keys}
    return whats.pop() if len(whats) == 1 else "choice"


def summary_md(table, base: Problem, files=()) -> str:
    """summary.md: the best point, what is within 5 cm of it, kept against re-optimised, the
    points without a valid vault and their reasons, in words."""
    keys = table.keys
    L = [f"# Sweep of {base.name}: {' × '.join(keys)}", ""]
    for a in table.axes:
        L.append(f"* {_axis_title(a.key, base)}: {len(a.values)} value"
                 f"{'s' if len(a.values) > 1 else ''}, {_fmt(a.values[0])}"
                 + (f" … {_fmt(a.values[-1])}" if len(a.values) > 1 else ""))
    techs = {"reoptimised": "re-optimised (every point its own optimal torques)",
             "kept": "kept (the problem's own torques re-simulated)"}
    L.append(f"* technique: {'; '.join(techs[t] for t in table.techniques)}")
    n_pts = int(np.prod([len(a.values) for a in table.axes]))
    L.append(f"* {n_pts} point{'s' if n_pts > 1 else ''}"
             + ("" if table.complete else " — **stopped before every point was done**"))
    L.append("")
    best = table.best()
    n_err = sum(r["outcome"] == "error" for r in table.rows)
    if best is None and n_err == len(table.rows):
        L.append("**No point was computed**: the computation failed at every point (below).")
    elif best is None:
        L.append(f"**No feasible point**: no {'computed ' if n_err else ''}point gives a valid "
                 f"vault ({', '.join(techs[t].split(' (')[0] for t in table.techniques)})"
                 + (f"; {n_err} not computed (below)" if n_err else "") + ".")
    else:
        vals = ", ".join(_value_text(k, best[k], base) for k in keys)
        L.append(f"**Best {_thing(table)} for this athlete: {vals} -> {best['peak_height_m']:.3f} m** "
                 f"(peak CoM height above ground, {_TECH_WORD[best['technique']]}, "
                 f"re-simulated; peak at x = {best['peak_x_m']:+.3f} m{_at_margin(best, base)}, "
                 f"release at {ms(best['release_time_s'])} after take-off, work {best['work_fraction']:.1%} of the "
                 f"take-off energy; `{best['result_dir']}`)"
                 + (f": a valid vault that breaks {counted(n_limits_broken(best), 'limit')} of "
                    "the problem (below)." if n_limits_broken(best) else "."))
        L += _next_to_best(table, best, base)
        edge = [key_label(a.key, base)[0] for a in table.axes
                if len(a.values) > 1 and best[a.key] in (a.values[0], a.values[-1])]
        if edge:
            L.append("")
            L.append(f"The best point lies on the edge of the grid in {', '.join(edge)}: the "
                     "optimum may lie beyond it.")
        rows, ranges = near_best(table)
        rng = ", ".join(f"{key_label(k, base)[0]} = {_fmt(lo)} only" if lo == hi else
                        f"{key_label(k, base)[0]} in [{_fmt(lo)}, {_fmt(hi)}]"
                        for k, (lo, hi) in ranges.items())
        L.append("")
        L.append(f"Within 5 cm of the best ({best['peak_height_m'] - NEAR_BEST_M:.3f} m or "
                 f"more): {rng} ({len(rows)} of {len(table.of(best['technique']))} points).")
        at = range_edges(table, ranges)
        if at:
            by = {}
            for k, v in at:
                by.setdefault(k, []).append(_fmt(v))
            L.append("The range reaches the edge of the grid in "
                     + ", ".join(f"{key_label(k, base)[0]} (at {' and '.join(v)})"
                                 for k, v in by.items())
                     + ": points beyond it may be within 5 cm too.")
        if best["technique"] == "reoptimised" and table.of("kept"):
            kb = table.best("kept")
            L.append("")
            if kb is None:
                L.append("With the technique kept, no point gives a valid vault.")
            else:
                at = ", ".join(_value_text(k, kb[k], base) for k in keys)
                same = next((r for r in table.of("reoptimised")
                             if all(r[k] == kb[k] for k in keys) and sw.feasible(r)), None)
                nb = n_limits_broken(kb)
                L.append(f"With the technique kept (the problem's own torques) the best is "
                         f"{kb['peak_height_m']:.3f} m, at {at}"
                         + (f", a valid vault that breaks {counted(nb, 'limit')} of the "
                            "problem (below)" if nb else "")
                         + (f"; re-optimised there: {same['peak_height_m']:.3f} m "
                            f"({same['peak_height_m'] - kb['peak_height_m']:+.3f} m)"
                            if same is not None else "") + ".")
    L.append("")
    L.append("| technique | points | valid vault | no valid vault | reasons |"
             + (" not computed |" if n_err else ""))
    L.append("|---|---:|---:|---:|---|" + ("---:|" if n_err else ""))
    for t in table.techniques:
        rows = table.of(t)
        if not rows:
            continue
        why = {}
        err = sum(r["outcome"] == "error" for r in rows)
        for r in rows:
            w = reason_of(r) if r["outcome"] != "error" else ""
            if w:
                why[w] = why.get(w, 0) + 1
        L.append(f"| {_TECH_WORD[t]} | {len(rows)} | {sum(sw.feasible(r) for r in rows)} | "
                 f"{sum(not sw.feasible(r) for r in rows) - err} | "
                 + ("; ".join(f"{n} {w}" for w, n in why.items()) or "–") + " |"
                 + (f" {err} |" if n_err else ""))
    vi = varied_axes(table)
    if len(vi) == 1:
        key = table.axes[vi[0]].key
        sym, unit = _labelled(key, base)
        L += ["", f"## Peak height against {sym}", "",
              f"| {sym}{f' ({unit})' if unit else ''} | "
              + " | ".join(f"{_TECH_WORD[t]} (m)" for t in table.techniques) + " | note |",
              "|---:|" + "---:|" * len(table.techniques) + "---|"]
        for v in table.axes[vi[0]].values:
            cells, notes = [], []
            for t in table.techniques:
                r = next((r for r in table.of(t) if r[key] == v), None)
                if r is None:
                    cells.append("–")
                    continue
                h = r["peak_height_m"]
                ok = sw.feasible(r)
                cells.append((f"{h:.3f}" if math.isfinite(h) else "–") + ("" if ok else " ✗"))
                if not ok:
                    notes.append(f"{_TECH_WORD[t]}: {reason_of(r)}")
                elif n_limits_broken(r):
                    notes.append(f"{_TECH_WORD[t]}: valid, breaks limits (below)")
            L.append(f"| {_fmt(v)} | " + " | ".join(cells) + f" | {'; '.join(notes)} |")
        steps = _steps(table, key)
        if steps:
            L += ["", steps]
        L += ["", "✗: not a valid vault (kept: the height of that failed vault; re-optimised: "
                  "of the closest vault found)."]
    beyond = [r for r in table.rows if sw.feasible(r) and n_limits_broken(r)]
    if beyond:
        L += _point_list(
            "Valid vaults that break limits of the problem",
            "They release towards the mat and peak over the bar zone, but the torques break a "
            "strength or range limit of the problem at some instant (the problem's own, "
            "hand-tuned torques were not tuned to these limits):",
            beyond, lambda r: r["missed"][len(sw.BREAKS_LIMITS):], keys, base)
    failed = [r for r in table.rows if r["outcome"] == "error"]
    bad = [r for r in table.rows if not sw.feasible(r) and r["outcome"] != "error"]
    if failed:   # not computed: nothing is known of these points' vaults
        L += _point_list(
            "Points not computed",
            "The computation of these points failed, so nothing is known of their vaults; "
            "running the same sweep into the same directory again computes them (the "
            "finished points are kept):", failed, lambda r: r["missed"] or r["status"], keys,
            base)
    if bad:
        L += _point_list(
            "Points without a valid vault",
            "Kept: the problem's own torques, re-simulated, give no valid vault. Re-optimised: "
            "the reason says whether the verdict is conclusive (\"no vault meets every limit\": "
            f"the least violation shrank by less than {(1 - SHRINK) * 100:.0f} % with a finer "
            "mesh, the verdict's rule, not a proof) or no valid vault was only not found (\"not "
            "proven infeasible\", \"stopped by the time limit\"). In full, as in sweep.csv's "
            "`missed` (there in SI units: rad, rad/s, s):",
            bad, lambda r: r["missed"] or r["status"], keys, base)
    if files:
        L += ["", "Files: " + ", ".join(f"`{f}`" for f in files) + "."]
    return "\n".join(L) + "\n"


def _point_list(title, intro, rows, words, keys, base) -> list:
    """summary.md's section ``title``: ``intro``, then one item per row: its values, its
    technique and ``words(row)`` in the units people read (``readable_units``)."""
    out = ["", f"## {title}", "", intro, ""]
    for r in rows:
        out.append(f"* {', '.join(_value_text(k, r[k], base) for k in keys)} "
                   f"({_TECH_WORD[r['technique']]}): {readable_units(words(r))}")
    return out


def n_limits_broken(row) -> int:
    """How many limits a valid kept vault breaks (its ``missed`` words; 0 otherwise)."""
    m = row.get("missed") or ""
    pre = sw.BREAKS_LIMITS
    return len(m[len(pre):].split("; ")) if sw.feasible(row) and m.startswith(pre) else 0


def _at_margin(row, base: Problem) -> str:
    """Words for a peak where the optimiser holds it, 1 cm inside an end of the bar zone
    (``BAR_MARGIN``): the bar zone's limit is binding there, it is not a chosen position."""
    lim = base.limits
    for end, words in ((lim.bar_x_max - BAR_MARGIN, "towards the box"),
                       (lim.bar_x_min + BAR_MARGIN, "towards the mat")):
        if abs(row["peak_x_m"] - end) < 5e-4:
            return (f" (held there by the bar-zone limit, {BAR_MARGIN * 100:.0f} cm inside "
                    f"its end {words})")
    return ""


def _steps(table, key) -> str:
    """What each step of the varied key is worth, re-optimised, from one grid value to the next
    (no fitted line: a line through a peaked curve reads as "flat", and one through the points
    before an infeasible one as "more is better")."""
    vals = list(table.axes[varied_axes(table)[0]].values)
    by = {r[key]: r for r in table.of("reoptimised")}
    if sum(1 for v in vals if v in by and sw.feasible(by[v])) < 2:
        return ""
    sym, unit, _ = key_label(key)
    u = f" ({unit}{'; more negative is faster' if key == 'takeoff.vx' else ''})" if unit else ""
    steps = []
    for a, b in zip(vals, vals[1:]):
        ra, rb = by.get(a), by.get(b)
        if ra is None or rb is None:
            continue
        if sw.feasible(ra) and sw.feasible(rb):
            steps.append(f"{_fmt(a)} → {_fmt(b)}: {rb['peak_height_m'] - ra['peak_height_m']:+.3f} m")
        elif sw.feasible(ra) or sw.feasible(rb):
            steps.append(f"{_fmt(a)} → {_fmt(b)}: no valid vault at "
                         f"{_fmt(b if sw.feasible(ra) else a)}")
    return (f"Re-optimised, step by step in {sym}{u}: " + "; ".join(steps)
            + ". Heights between grid values were not computed.")


def sweep_json(table, base: Problem, extra=None) -> dict:
    """sweep.json: the definition, counts, the best point(s) and the near-best ranges."""
    rows, ranges = near_best(table)
    out = dict(kind="sweep", problem=base.name,
               vary={a.key: list(a.values) for a in table.axes},
               techniques=list(table.techniques), complete=table.complete,
               counts=table.counts(), best=table.best(),
               best_kept=table.best("kept") if table.of("kept") else None,
               near_best_m=NEAR_BEST_M, near_best_ranges={k: list(v) for k, v in ranges.items()},
               near_best_points=len(rows))
    out.update(extra or {})
    return out


# ============================================================================ the sweep directory
def sweep_to_dir(base: Problem, vary, out, technique="both", workers=None, scheduler=None,
                 force=False, argv=None, progress=None, vector="svg",
                 diagnose=sw.SWEEP_DIAGNOSE, second_pass=True):
    """Run a sweep into the directory ``out`` (resumed if it holds the same sweep) and write
    sweep.csv, one result directory per point, sweep.json, summary.md and figures/.

    Returns
    -------
    (SweepTable, SweepStore)
        The table of the techniques run, and the store (``store.resumed``).
    """
    t0 = time.perf_counter()
    grid = sw.check_vary(base, vary)
    techs = sw.techniques_of(technique)
    engine = sw.open_engine(workers, scheduler)     # a wrong address fails before writing
    try:
        store = SweepStore(out, base, grid, force=force, argv=argv)
    except BaseException:
        engine.close()
        raise
    table = None
    try:
        table = sw.run(base, grid, technique=technique, done=store.done(),
                       on_result=store.on_result, progress=progress, engine=engine,
                       diagnose=diagnose, second_pass=second_pass)
        figs = sweep_figures(table, base)
        files = figure_files(figs, vector=vector)
        names = ["sweep.csv", "sweep.json", "summary.md"] + sorted(files) + ["points/"]
        files["sweep.json"] = dumps_json(sweep_json(table, base, dict(
            wall_s=time.perf_counter() - t0, resumed=store.resumed)))
        files["summary.md"] = summary_md(table, base, names)
        store.write_files(files)
    except BaseException:
        # interrupted (or failed) during the points, or after them while drawing: sweep.json
        # still says what is there ("complete" as the points are; a rerun draws the rest)
        part = table if table is not None else sw.SweepTable(
            axes=grid.axes, rows=store.all_rows(techs), techniques=techs, complete=False)
        store.write_files({"sweep.json": dumps_json(sweep_json(part, base))})
        raise
    return table, store


def sweep(problem, vary, technique: str = "both", workers: int | None = None, scheduler=None,
          out=None, force: bool = False, progress=None,
          diagnose: bool = sw.SWEEP_DIAGNOSE, second_pass: bool = True) -> sw.SweepTable:
    """Vary problem keys over a grid; the technique re-optimised at every point and/or kept.

    Parameters
    ----------
    problem : Problem or path
        The problem (or its TOML file).
    vary : mapping
        ``{key: values}``: a dotted numeric key of the problem (``pole.stiffness``,
        ``takeoff.vx``, ``athlete.segments[1].mass``) and a sequence of values or a
        ``"START:STOP:N"`` string; several keys make a grid.
    technique : {"both", "reoptimise", "kept"}
    workers : int, optional
        Local worker processes (default: the cores; 0: in this process). A script that uses
        worker processes must guard its entry point with ``if __name__ == "__main__":``.
    scheduler : str or dask.distributed.Client, optional
        A Dask distributed scheduler address: the points run on its cluster.
    out : path, optional
        A sweep directory to write (and resume from): sweep.csv, sweep.json, summary.md,
        figures/, one result directory per point. None: nothing written.
    force : bool
        Start the sweep in ``out`` over.
    progress : callable, optional
        ``progress(row, n_done, n_total)`` after every point.
    diagnose : bool
        The least-work diagnosis of ``optimise`` for the points without a valid vault (off by
        default: it explains a verdict and doubles its time; ``solve.sweep.SWEEP_DIAGNOSE``).
    second_pass : bool
        Solve again, from their higher neighbours, the points more than 1 cm below their
        neighbours (``solve.sweep``, "The second pass").

    Returns
    -------
    SweepTable
        ``.rows``: one dict per point and technique (the columns of sweep.csv); ``.best()``.
    """
    if not isinstance(problem, Problem):
        problem = load_problem(problem)
    if out is None:
        return sw.run(problem, vary, technique=technique, workers=workers, scheduler=scheduler,
                      progress=progress, diagnose=diagnose, second_pass=second_pass)
    return sweep_to_dir(problem, vary, out, technique=technique, workers=workers,
                        scheduler=scheduler, force=force, progress=progress,
                        diagnose=diagnose, second_pass=second_pass)[0]
