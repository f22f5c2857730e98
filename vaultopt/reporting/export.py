"""Coach export (``vaultopt export RESULTS [--out DIR] [--rate HZ]``).

For each solution: a technique CSV sampled at a fixed rate (default 100 Hz) with time in ms from
take-off, the joint torques (N m), joint angles (deg) and angular velocities (deg/s), chord ratio
and the phase of the vault on every row, and the phase events (take-off, maximum pole bend, pole
vertical, release, peak) with their times. For the first solution: a one-page HTML report with
the figures embedded (:mod:`vaultopt.report`), the figures as PNG + SVG/PDF and an animated GIF.
Everything is written atomically into one directory (:func:`vaultopt.results.write_result_dir`).

Phases (a row at an event's exact time belongs to the phase that starts there):

* ``bend``: take-off to maximum pole bend (shortest chord);
* ``recoil``: maximum bend until the pole chord is vertical (or release, if it never is);
* ``past_vertical``: pole chord past vertical until release.
"""
from __future__ import annotations

import csv
import io
import math
import re
import sys
from pathlib import Path

import numpy as np

from vaultopt.results import store as res_io
from vaultopt.model.constants import GROUND_Y
from vaultopt.reporting import figures as fg
from vaultopt.reporting import pole_figures as pf
from vaultopt.reporting import report as rp
from vaultopt.reporting.phases import (phase_events, phase_of, technique_intervals,
                                        technique_of)
from vaultopt.reporting.runs import Run
from vaultopt.reporting.text import num

DEFAULT_RATE = 100.0  #: Hz

def safe_name(label: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("._")
    return s or "run"


# ============================================================================ technique CSV
def _deg(x):
    return np.degrees(x)


def coach_columns(run: Run, rate: float = DEFAULT_RATE, events=None) -> dict:
    """The coach's table: columns (name -> array) sampled every 1/rate s from take-off to
    release. Names carry units: time_ms, M<k>_Nm, *_deg, *_degps, chord_ratio (-), com_*_m."""
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"rate must be > 0 Hz (got {rate})")
    events = events or phase_events(run)
    T = run.release_time_s
    n = int(math.floor(T * rate + 1e-9))
    ts = np.arange(n + 1) / rate
    t = run.t

    def at(name, scale=1.0, offset=0.0):
        return np.interp(ts, t, run.col(name)) * scale + offset

    cols = {"time_ms": ts * 1000.0, "phase": phase_of(ts, events),
            "technique": technique_of(ts, technique_intervals(run))}
    for j in range(1, run.n_joints + 1):
        cols[f"M{j}_Nm"] = at(f"M{j}_Nm")
    # angles: phi, theta (shoulder), then the further joints by name with the anatomical sense
    # (hip_flexion_deg = theta3, knee_flexion_deg = -theta4; docs/model.md), beta
    names = run.joint_names
    ang = [("phi", "phi_rad", "dphi_radps", 1.0), ("theta", "theta_rad", "dtheta_radps", 1.0)]
    j = 3
    while run.has(f"theta{j}_rad"):
        nm = names[j - 1] if j - 1 < len(names) else f"theta{j}"
        short, sign = {"hip": ("hip_flexion", 1.0), "knee": ("knee_flexion", -1.0)}.get(
            nm, (nm, 1.0))
        ang.append((short, f"theta{j}_rad", f"dtheta{j}_radps", sign))
        j += 1
    ang.append(("beta", "beta_rad", "dbeta_radps", 1.0))
    for short, a, da, sign in ang:
        if run.has(a):
            cols[f"{short}_deg"] = sign * _deg(at(a))
    for short, a, da, sign in ang:
        if run.has(da):
            cols[f"d{short}_degps"] = sign * _deg(at(da))
    if run.has("chord_ratio"):
        cols["chord_ratio"] = at("chord_ratio")
    if run.has("pole_angle_rad"):
        cols["pole_from_vertical_deg"] = 90.0 - _deg(at("pole_angle_rad"))
    cols["com_x_m"] = at("com_x_m")
    cols["com_height_m"] = at("com_y_m", offset=-GROUND_Y)
    if run.has("com_vx_mps") and run.has("com_vy_mps"):
        cols["com_speed_mps"] = np.hypot(at("com_vx_mps"), at("com_vy_mps"))
    for j in range(1, run.n_joints + 1):
        if run.has(f"P{j}_W"):
            cols[f"P{j}_W"] = at(f"P{j}_W")
    return cols


#: decimals per column (by name pattern) in the coach CSV
_DECIMALS = [(r"^time_ms$", 1), (r"_Nm$", 1), (r"_degps$", 1), (r"_deg$", 2),
             (r"^chord_ratio$", 4), (r"_m$", 3), (r"_mps$", 3), (r"_W$", 0)]


def _decimals(name):
    for pat, d in _DECIMALS:
        if re.search(pat, name):
            return d
    return 4


def columns_csv(cols: dict, comments=()) -> str:
    buf = io.StringIO()
    for c in comments:
        buf.write(f"# {c}\n")
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    fmts = {n: _decimals(n) for n in names}
    for i in range(len(cols[names[0]])):
        row = []
        for n in names:
            v = cols[n][i]
            if isinstance(v, str) or v is None:
                row.append("" if v is None else v)
            else:
                row.append(num(v, f".{fmts[n]}f", dash=""))
        w.writerow(row)
    return buf.getvalue()


def coach_csv(run: Run, rate: float = DEFAULT_RATE, events=None) -> str:
    """The technique CSV (plain CSV: a header row, then one row per sample)."""
    return columns_csv(coach_columns(run, rate, events))


def events_csv(run: Run, events=None) -> str:
    events = events or phase_events(run)
    cols = {"event": [], "time_ms": [], "com_height_m": [], "com_x_m": [], "chord_ratio": [],
            "description": []}
    for e in events:
        cols["event"].append(e["event"])
        ts = e["time_s"]
        cols["time_ms"].append(None if ts is None else ts * 1000.0)
        for k in ("com_height_m", "com_x_m", "chord_ratio"):
            cols[k].append(e.get(k))
        cols["description"].append(e["description"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    for i in range(len(events)):
        row = []
        for n in cols:
            v = cols[n][i]
            if v is None:
                row.append("")
            elif isinstance(v, str):
                row.append(v)
            else:
                row.append(num(v, f".{_decimals(n)}f", dash=""))
        w.writerow(row)
    return buf.getvalue()


# ============================================================================ the export
def export_files(runs: list[Run], rate: float = DEFAULT_RATE, robustness: bool = True,
                 animation: bool = True, vector: str | None = "svg", baseline: bool = True,
                 progress=None) -> dict:
    """All files of ``vaultopt export`` (name -> str or bytes). ``runs[0]`` is the solution the
    report describes; the other runs, and the hand-tuned profile of its problem (simulated on
    the fly, when it differs from the solution), are what it is compared against."""
    say = progress or (lambda msg: None)
    main = runs[0]
    files, per_run = {}, {}
    names = {}
    for r in runs:
        nm = safe_name(r.label)
        while nm in names.values():
            nm += "_"
        names[r.label] = nm
        ev = phase_events(r)
        per_run[r.label] = ev
        files[f"{nm}_technique.csv"] = coach_csv(r, rate, ev)
        files[f"{nm}_events.csv"] = events_csv(r, ev)
    others = list(runs[1:])
    notes = []
    if baseline:
        ht, why = rp.hand_tuned_baseline(main)
        # not when it is among the runs given (under its label or another: the -handtuned
        # result of the same problem), which drew it twice
        if ht is not None and not any(o.label == ht.label or rp.is_hand_tuned_of(o, main.problem)
                                      for o in others):
            say("simulating the hand-tuned baseline")
            others.insert(0, ht)
        elif why:
            notes.append(why)
    rob = None
    if robustness:
        say("robustness: re-simulating with scaled and shifted torques")
        rob = rp.robustness(main)
        files["robustness.csv"] = rp.robustness_csv(rob)
    say("figures")
    all_runs = [main] + others
    figs = {"vault": fg.vault_diagram(main), "torques": fg.torques_figure(all_runs),
            "angles": fg.angles_figure(all_runs), "energies": fg.energies_figure([main]),
            "forces": fg.forces_figure(all_runs), "work": fg.work_figure(all_runs),
            "powers": fg.powers_figure(all_runs),
            "com_path": fg.com_path_figure(all_runs)}
    if others:
        figs["vault_comparison"] = fg.vault_diagrams(all_runs)
    if fg.has_spring(all_runs):   # the spring at the bottom of the pole (thesis ch. 7)
        figs["spring"] = fg.spring_figure(all_runs)
    env_fig = pf.run_envelope_figure(main)           # the pole's load envelope (docs/pole.md)
    if env_fig is not None:
        figs["pole_envelope"] = env_fig
    files.update(fg.figure_files(figs, "figures", vector=vector))
    if animation:
        say("animation")
        files["animation.gif"] = fg.animation_gif(main)
    html = rp.report_html(main, others, rob, per_run[main.label], figs,
                          technique_file=f"{names[main.label]}_technique.csv", rate=rate,
                          notes=notes + list(main.notes))
    files["report.html"] = html
    files["export.json"] = res_io.dumps_json({
        "rate_Hz": rate, "report_for": main.label,
        "inputs": [{"label": r.label, "kind": r.kind, "source": r.source,
                    "technique_csv": f"{names[r.label]}_technique.csv",
                    "events_csv": f"{names[r.label]}_events.csv",
                    "peak_height_m": r.peak_height_m, "outcome": r.outcome,
                    "not_verified": r.not_verified, "limits_broken": r.limits_broken,
                    "decathlon_points": r.decathlon_points,
                    "decathlon_points_reason": r.decathlon_points_reason,
                    "events": per_run[r.label]} for r in runs],
        "compared_against": [{"label": o.label, "kind": o.kind, "source": o.source,
                              "peak_height_m": o.peak_height_m, "outcome": o.outcome,
                              "decathlon_points": o.decathlon_points,
                              "decathlon_points_reason": o.decathlon_points_reason}
                             for o in others],
        "robustness": rob, "notes": notes})
    return files


def default_out(run: Run) -> Path:
    src = Path(run.source)
    if run.kind == "problem":
        return Path("results") / f"{safe_name(run.label)}-export"
    return src.parent / f"{src.name}-export"


def write_export(runs: list[Run], out_dir, force=False, argv=None, **kw) -> Path:
    files = export_files(runs, **kw)
    return res_io.write_result_dir(out_dir, files, force=force, kind="export",
                                   argv=sys.argv if argv is None else argv,
                                   extra_meta={"inputs": [r.source for r in runs],
                                               "rate_Hz": kw.get("rate", DEFAULT_RATE)})
