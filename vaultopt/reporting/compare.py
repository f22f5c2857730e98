"""Compare vaults side by side: a table of the headline numbers, differences stated in words and
overlay figures (``vaultopt compare A B [C ...]``).

Every input is a *run*: a result directory written by ``vaultopt simulate`` or ``vaultopt
optimise`` (read with :func:`vaultopt.results.load_result`), or a problem file, simulated on the
fly with its own torque profile (:func:`vaultopt.workflows.simulate_problem`). No physics here:
the numbers come from the result's summary (``simulate.summarise`` keys) and its trajectory.

The first run is the *subject*: differences are stated for it against each of the others
("optimal releases 40 ms later than hand-tuned").
"""
from __future__ import annotations

import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vaultopt.model.takeoff import plant_summary, speed_angle
from vaultopt.results import store as res_io
from vaultopt.reporting import figures as fg
from vaultopt.reporting.runs import Run, joint_name
from vaultopt.reporting.text import (counted, limits_words, ms, num, senses, torque_sense,
                                     torque_words)

# ============================================================================ the table
@dataclass(frozen=True)
class Metric:
    key: str
    name: str
    unit: str
    fmt: str  # format spec of the value, or "bool" / "str" / "int"


def _metrics(n_joints: int = 2, segments=None) -> list[Metric]:
    m = [Metric("outcome", "outcome", "", "str"),
         Metric("peak_height_m", "peak CoM height above ground", "m", ".3f"),
         Metric("decathlon_points", "decathlon points", "", "int"),
         Metric("peak_x_m", "peak x (bar zone -0.80 .. 0)", "m", "+.3f"),
         Metric("in_bar_zone", "peak in the bar zone", "", "bool"),
         Metric("pole_stiffness_Nm2", "pole stiffness", "N m²", ".0f"),
         Metric("pole_length_m", "pole length", "m", ".3f"),
         Metric("pole_axial_stiffness_N", "pole axial stiffness", "N", ".0f"),
         Metric("takeoff_speed_mps", "take-off speed", "m/s", ".2f"),
         Metric("plant_energy_lost_J", "kinetic energy lost at the plant", "J", ".0f"),
         Metric("takeoff_angle_deg", "take-off angle", "deg", ".1f"),
         Metric("takeoff_x_m", "take-off x of the arms' CoM", "m", ".3f"),
         Metric("release_time_s", "release time", "s", ".3f"),
         Metric("min_chord_ratio", "minimum chord / L", "", ".3f"),
         Metric("max_bend_time_s", "time of maximum pole bend", "s", ".3f"),
         Metric("max_Rn_N", "peak pole normal force Rn", "N", ".0f"),
         Metric("max_pole_force_N", "peak pole force", "N", ".0f"),
         Metric("max_bending_moment_Nm", "largest pole bending moment", "N m", ".0f")]
    for j in range(1, n_joints + 1):
        nm = joint_name(j, segments) if segments else joint_name(j)
        m += [Metric(f"W{j}_net_J", f"{nm} net work W{j}", "J", ".0f"),
              Metric(f"W{j}_pos_J", f"{nm} positive work", "J", ".0f"),
              Metric(f"P{j}_peak_W", f"{nm} peak power", "W", ".0f"),
              Metric(f"M{j}_peak_Nm", f"{nm} peak torque M{j}", "N m", "+.0f"),
              Metric(f"M{j}_peak_time_s", f"{nm} peak torque time", "s", ".3f")]
    m += [Metric("E_kin_release_J", "kinetic energy at release", "J", ".0f"),
          Metric("E_pot_release_J", "potential energy at release (from the box)", "J", ".0f"),
          Metric("E_pole_release_J", "pole strain energy at release", "J", ".0f"),
          Metric("com_vx_release_mps", "CoM vx at release", "m/s", "+.2f"),
          Metric("com_vy_release_mps", "CoM vy at release", "m/s", "+.2f"),
          Metric("efficiency_ratio", "energy efficiency (thesis 3.2)", "", ".3f")]
    return m


def metric_value(run: Run, key: str):
    """The value of one table row for a run (None when unknown)."""
    if key == "peak_height_m":
        v = run.peak_height_m
        return v if math.isfinite(v) else None
    if key == "decathlon_points":
        return run.decathlon_points
    if key == "outcome":
        return run.outcome
    if key == "release_time_s":
        return run.release_time_s
    if key == "peak_x_m":
        return run.peak_x_m
    if key.startswith("pole_"):
        pp = run.pole_properties
        if pp is None:
            return None
        return {"pole_stiffness_Nm2": pp.stiffness, "pole_length_m": pp.length,
                "pole_axial_stiffness_N": pp.axial_stiffness}[key]
    if key.startswith("takeoff_"):
        return takeoff(run).get(key)
    if key == "plant_energy_lost_J":
        return plant_lost(run)
    if key == "max_bend_time_s":
        return float(run.t[int(np.argmin(run.col("chord_ratio")))]) if run.has(
            "chord_ratio") else None
    if key == "min_chord_ratio" and run.get(key) is None and run.has("chord_ratio"):
        return float(np.min(run.col("chord_ratio")))
    if key in ("max_Rn_N", "max_pole_force_N", "max_bending_moment_Nm") and run.get(key) is None:
        c = {"max_Rn_N": "Rn_N", "max_pole_force_N": "pole_force_N",
             "max_bending_moment_Nm": "max_bending_Nm"}[key]
        return float(np.max(run.col(c))) if run.has(c) else None
    if key.endswith("_release_J") and run.get(key) is None:
        c = key.replace("_release_J", "_J")
        return float(run.col(c)[-1]) if run.has(c) else None
    return run.get(key)


def takeoff(run: Run) -> dict:
    """Take-off of a run from its first trajectory row (an optimiser may have changed it):
    speed (m/s) and angle above the horizontal (deg) of the arms' CoM velocity
    (``model.takeoff.speed_angle``), and the arms' CoM x (m). Empty if unknown."""
    try:
        x0 = np.asarray(run.initial_state(), float)
    except (AttributeError, TypeError, KeyError):
        return {}
    nq = len(x0) // 2
    speed, angle = speed_angle(float(x0[nq]), float(x0[nq + 1]))
    return {"takeoff_speed_mps": float(speed), "takeoff_angle_deg": math.degrees(float(angle)),
            "takeoff_x_m": float(x0[0])}


def plant_lost(run: Run):
    """Kinetic energy (J) lost at the plant (``[takeoff] energy_loss``) of a run: from its
    problem and first trajectory row (the state after the plant), else its summary's ``plant``;
    None if unknown. The take-off speed of the table is the one after the plant."""
    loss = getattr(getattr(run.problem, "takeoff", None), "energy_loss", None)
    if loss is None:
        return (run.get("plant") or {}).get("energy_lost_J")
    try:
        x0 = np.asarray(run.initial_state(), float)
    except (AttributeError, TypeError, KeyError):
        return None
    return plant_summary(run.segments, x0, loss)["energy_lost_J"]


def format_value(v, fmt: str) -> str:
    if v is None:
        return "—"
    if fmt == "str":
        return str(v)
    if fmt == "bool":
        return "yes" if v else "no"
    if fmt == "int":
        return str(int(v))
    return num(v, fmt)


def _diff_fmt(fmt: str) -> str:
    f = fmt.lstrip("+")
    return "+" + f


def comparison_table(runs: list[Run]) -> dict:
    """The side-by-side table: ``header`` (list) and ``rows`` (lists of strings), plus ``values``
    (raw numbers, metric key -> list per run). With several runs, one difference column per
    other run: subject (first) minus that run."""
    n = max(r.n_joints for r in runs)
    metrics = _metrics(max(n, 1), max(runs, key=lambda r: r.n_joints).segments)
    bz = runs[0].bar_zone
    header = ["quantity", "unit"] + [r.label for r in runs]
    header += [f"{runs[0].label} − {r.label}" for r in runs[1:]]
    rows, values = [], {}
    for m in metrics:
        vals = [metric_value(r, m.key) for r in runs]
        if all(v is None for v in vals):
            continue
        values[m.key] = vals
        name = m.name
        if m.key == "peak_x_m":
            name = f"peak x (bar zone {num(bz[0], '.2f')} .. {num(bz[1], '.2f')})"
        row = [name, m.unit] + [format_value(v, m.fmt) for v in vals]
        for v in vals[1:]:
            if m.fmt in ("str", "bool") or v is None or vals[0] is None:
                row.append("" if m.fmt in ("str", "bool") else "—")
            elif m.fmt == "int":
                row.append(f"{int(vals[0]) - int(v):+d}")
            else:
                row.append(format_value(float(vals[0]) - float(v), _diff_fmt(m.fmt)))
        rows.append(row)
    return {"header": header, "rows": rows, "values": values}


def table_csv(table: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table["header"])
    for r in table["rows"]:
        w.writerow(r)
    return buf.getvalue()


def table_markdown(table: dict) -> str:
    def esc(s):
        return str(s).replace("|", "\\|")
    h = table["header"]
    lines = ["| " + " | ".join(esc(x) for x in h) + " |",
             "|" + "|".join(["---", "---"] + ["---:"] * (len(h) - 2)) + "|"]
    for r in table["rows"]:
        lines.append("| " + " | ".join(esc(x) for x in r) + " |")
    return "\n".join(lines) + "\n"


def table_text(table: dict) -> str:
    h = table["header"]
    rows = [[f"{r[0]} ({r[1]})" if r[1] else r[0]] + r[2:] for r in table["rows"]]
    head = ["quantity"] + h[2:]
    widths = [max(len(str(x[i])) for x in [head] + rows) for i in range(len(head))]
    out = []
    for k, r in enumerate([head] + rows):
        cells = [str(r[0]).ljust(widths[0])] + [str(c).rjust(w) for c, w in
                                                zip(r[1:], widths[1:])]
        out.append("  ".join(cells).rstrip())
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out) + "\n"


# ============================================================================ differences in words
def _common_grid(a: Run, b: Run, n: int = 1001):
    t_end = min(a.release_time_s, b.release_time_s)
    return np.linspace(0.0, t_end, n)


def _interp(run: Run, name: str, t):
    return np.interp(t, run.t, run.col(name))


def _ms(dt: float) -> str:
    return f"{abs(dt) * 1000:.0f} ms"


def _longest_run(mask, key):
    """(start, end) indices of the longest stretch where ``mask`` holds and ``key`` keeps its
    value, or None."""
    best, start = None, None
    for i in range(len(mask) + 1):
        if i < len(mask) and mask[i] and (start is None or key[i] == key[start]):
            start = i if start is None else start
            continue
        if start is not None and (best is None or i - 1 - start > best[1] - best[0]):
            best = (start, i - 1)
        start = i if i < len(mask) and mask[i] else None
    return best


def _torque_sentences(a: Run, b: Run, j: int) -> list[str]:
    """Torque M<j> of ``a`` against ``b``: sizes |M| compared ("larger", "smaller"), directions
    stated separately in words (reporting.text.torque_sense: the sign conventions of
    docs/model.md)."""
    key = f"M{j}_Nm"
    if not (a.has(key) and b.has(key)):
        return []
    nm = joint_name(j, a.segments)
    A, B = a.label, b.label
    out = []
    ta, tb = a.t, b.t
    Ma, Mb = a.col(key), b.col(key)
    ia, ib = int(np.argmax(np.abs(Ma))), int(np.argmax(np.abs(Mb)))
    pa, pb = float(Ma[ia]), float(Mb[ib])
    if abs(pb) < 1.0 and abs(pa) >= 1.0:
        out.append(f"peak {nm} torque {torque_words(j, pa)} at {ms(ta[ia])} ({B}: none)")
    elif abs(pa) < 1.0 and abs(pb) >= 1.0:
        out.append(f"no {nm} torque ({B}: peak {torque_words(j, pb)} at {ms(tb[ib])})")
    elif (abs(abs(pa) - abs(pb)) >= 1.0 or (pa > 0) != (pb > 0)
          or (abs(pa) >= 1.0 and abs(ta[ia] - tb[ib]) >= 0.005)):
        dt = float(ta[ia] - tb[ib])
        when = (f", {_ms(dt)} {'later' if dt > 0 else 'earlier'}" if abs(dt) >= 0.005
                else ", at the same time")
        dsize = abs(pa) - abs(pb)
        size = (f"{abs(dsize):.0f} N m {'larger' if dsize > 0 else 'smaller'}"
                if abs(dsize) >= 0.5 else "as large")
        out.append(f"peak {nm} torque {size} ({torque_words(j, pa)} at {ms(ta[ia])} against "
                   f"{torque_words(j, pb)} at {ms(tb[ib])}{when})")
    t = _common_grid(a, b)
    xa, xb = np.interp(t, ta, Ma), np.interp(t, tb, Mb)
    d = xa - xb
    k = int(np.argmax(np.abs(d)))
    at_peaks = abs(t[k] - ta[ia]) < 0.005 and abs(t[k] - tb[ib]) < 0.005
    if abs(d[k]) >= 1.0 and not at_peaks:
        out.append(f"largest {nm}-torque difference {abs(d[k]):.0f} N m at {ms(t[k])} "
                   f"({torque_words(j, xa[k])} against {torque_words(j, xb[k])})")
    # where the sizes differ most: the longest stretch with ||Ma| - |Mb|| > 25 % of its
    # largest value, one sign
    ds = np.abs(xa) - np.abs(xb)
    kd = int(np.argmax(np.abs(ds)))
    if abs(ds[kd]) >= 10.0:
        r = _longest_run(np.abs(ds) >= 0.25 * abs(ds[kd]), np.sign(ds))
        if r is not None and t[r[1]] - t[r[0]] >= 0.05:
            s0, s1 = r
            sa, sb = xa[s0:s1 + 1], xb[s0:s1 + 1]
            ma, mb = float(np.mean(np.abs(sa))), float(np.mean(np.abs(sb)))
            out.append(f"{nm} torque {'larger' if ma > mb else 'smaller'} from {ms(t[s0])} "
                       f"to {ms(t[s1])}: {ma:.0f} N m against {mb:.0f} N m on average "
                       f"({senses(j, sa, sb, B)})")
    # where they act in opposite senses (both at least 50 N m) for 50 ms or more
    opp = (np.sign(xa) != np.sign(xb)) & (np.abs(xa) >= 50.0) & (np.abs(xb) >= 50.0)
    r = _longest_run(opp, np.sign(xa))
    if r is not None and t[r[1]] - t[r[0]] >= 0.05:
        s0, s1 = r
        out.append(f"{nm} torques in opposite senses from {ms(t[s0])} to {ms(t[s1])} "
                   f"({A}: {torque_sense(j, xa[s0])}, {B}: {torque_sense(j, xb[s0])})")
    return out


def setup_change(a: Run, b: Run) -> dict:
    """How the pole and the take-off of ``a`` differ from ``b`` (an optimiser with a free pole,
    speed or angle changes them): dict with ``pole`` (words such as "11.5 cm shorter",
    "3.7 % stiffer", and both poles), ``speed`` (both take-off speeds and angles) and ``x``
    (the take-off x difference, m) when they differ, and ``pole_energy`` (the strain energy in
    the planted pole at take-off, J, and the wrist torque M1 there, N m, of both) when it differs
    by 1 J or more: the take-off state fixes the chord and the wrist torque at t = 0
    (``Problem.takeoff_wrist_torque``), so the energy differs with the pole (a free or another
    pole, a spring: ``limits.takeoff_pole_energy_max`` bounds it) or another take-off's wrist
    torque. Empty when they are the same."""
    out = {}
    pa, pb = a.pole_properties, b.pole_properties
    if pa is not None and pb is not None:
        dl, dB = pa.length - pb.length, pa.stiffness - pb.stiffness
        words = []
        if abs(dl) >= 0.0005:
            words.append(f"{abs(dl) * 100:.1f} cm {'longer' if dl > 0 else 'shorter'}")
        if abs(dB) >= 0.5:
            words.append(f"{abs(dB) / pb.stiffness * 100:.1f} % "
                         f"{'stiffer' if dB > 0 else 'softer'}")
        if words:
            out["pole"] = dict(words=" and ".join(words), a=pa, b=pb)
    ta, tb = takeoff(a), takeoff(b)
    if ta and tb:
        ds = ta["takeoff_speed_mps"] - tb["takeoff_speed_mps"]
        dg = ta["takeoff_angle_deg"] - tb["takeoff_angle_deg"]
        if abs(ds) >= 0.005 or abs(dg) >= 0.05:
            out["speed"] = dict(a=ta, b=tb)
        dx = ta["takeoff_x_m"] - tb["takeoff_x_m"]
        if abs(dx) >= 0.005:
            out["x"] = dict(dx=dx, a=ta["takeoff_x_m"], b=tb["takeoff_x_m"])
    if all(r.has("E_pole_J") and r.has("M1_Nm") for r in (a, b)):
        (Ea, Ma), (Eb, Mb) = ((float(r.col("E_pole_J")[0]), float(r.col("M1_Nm")[0]))
                              for r in (a, b))
        if math.isfinite(Ea) and math.isfinite(Eb) and abs(Ea - Eb) >= 1.0:
            out["pole_energy"] = dict(a=Ea, b=Eb, M1_a=Ma, M1_b=Mb)
    return out


def _takeoff_words(t) -> str:
    return (f"{t['takeoff_speed_mps']:.2f} m/s, {num(t['takeoff_angle_deg'], '.1f')}° above "
            "the horizontal")


def setup_differences(a: Run, b: Run) -> list[str]:
    """The pole and the take-off of ``a`` against ``b`` in sentences, when they differ."""
    ch, A, B = setup_change(a, b), a.label, b.label
    out = []
    if "pole" in ch:
        p = ch["pole"]
        out.append(f"{A}'s pole is {p['words']}: {p['a'].length:.3f} m long, stiffness "
                   f"{p['a'].stiffness:.0f} N m² ({B}: {p['b'].length:.3f} m, "
                   f"{p['b'].stiffness:.0f} N m²)")
    if "speed" in ch:
        tb = ch["speed"]["b"]
        out.append(f"{A} takes off at {_takeoff_words(ch['speed']['a'])} ({B}: "
                   f"{tb['takeoff_speed_mps']:.2f} m/s, {num(tb['takeoff_angle_deg'], '.1f')}°)")
    if "x" in ch:
        x = ch["x"]
        out.append(f"{A} takes off {abs(x['dx']) * 100:.0f} cm "
                   f"{'closer to' if x['dx'] < 0 else 'further from'} the box (arms' CoM at "
                   f"x = {x['a']:.2f} m against {x['b']:.2f} m)")
    if "pole_energy" in ch:
        amount, detail = pole_energy_words(ch["pole_energy"])
        out.append(f"{A} starts with {amount} strain energy in the planted pole ({detail}), "
                   "energy the run-up did not pay for (limits.takeoff_pole_energy_max bounds it)")
    return out


def pole_energy_words(e: dict) -> tuple[str, str]:
    """A different strain energy at take-off (``setup_change``'s ``pole_energy``) in words:
    ("21 J more", "383 J against 362 J at take-off: the wrists' torque at take-off, 406 against
    -11 N m, bends the planted pole further"), or, at the same wrist torque, "...: the same
    wrist torque at take-off bends another pole"."""
    dE = e["a"] - e["b"]
    why = (f"the wrists' torque at take-off, {e['M1_a']:.0f} against {e['M1_b']:.0f} N m, bends "
           f"the planted pole {'further' if dE > 0 else 'less'}"
           if abs(e["M1_a"] - e["M1_b"]) >= 1.0 else
           "the same wrist torque at take-off bends another pole")
    return (f"{abs(dE):.0f} J {'more' if dE > 0 else 'less'}",
            f"{e['a']:.0f} J against {e['b']:.0f} J at take-off: {why}")


def differences(a: Run, b: Run) -> list[str]:
    """How run ``a`` differs from run ``b``, in sentences with numbers (subject: ``a``)."""
    A, B = a.label, b.label
    out = []
    ha, hb = a.peak_height_m, b.peak_height_m
    if math.isfinite(ha) and math.isfinite(hb):
        dh = ha - hb
        pa, pb = a.decathlon_points, b.decathlon_points
        pts = f", {pa - pb:+d} decathlon points" if pa is not None and pb is not None else ""
        out.append(f"{A} peaks {abs(dh) * 100:.0f} cm {'higher' if dh >= 0 else 'lower'} than "
                   f"{B} ({ha:.2f} m against {hb:.2f} m{pts})")
    elif math.isfinite(ha) != math.isfinite(hb):
        out.append(f"only {A if math.isfinite(ha) else B} releases the pole")
    for r in (a, b):
        if not r.valid:
            out.append(f"{r.label} is not a valid vault: {r.invalid_reason} (no decathlon points)")
        elif r.not_verified:
            out.append(f"{r.label} is not verified: {r.not_verified}")
        elif r.breaks_limits:
            out.append(f"{r.label} is a valid vault but {r.breaks_limits}")
    xa, xb = a.peak_x_m, b.peak_x_m
    if xa is not None and xb is not None and abs(xa - xb) >= 0.01:
        dx = xa - xb
        out.append(f"{A}'s peak lies {abs(dx) * 100:.0f} cm "
                   f"{'further towards the mat' if dx < 0 else 'further back towards the runway'}"
                   f" (x = {num(xa, '+.2f')} m against {num(xb, '+.2f')} m)")
    out += setup_differences(a, b)
    dt = a.release_time_s - b.release_time_s
    if abs(dt) >= 0.0005:
        out.append(f"{A} releases {_ms(dt)} {'later' if dt > 0 else 'earlier'} "
                   f"({ms(a.release_time_s)} against {ms(b.release_time_s)})")
    else:
        out.append(f"{A} and {B} release at the same time ({ms(a.release_time_s)})")
    ca, cb = metric_value(a, "min_chord_ratio"), metric_value(b, "min_chord_ratio")
    if ca is not None and cb is not None and abs(ca - cb) >= 0.001:
        tba, tbb = metric_value(a, "max_bend_time_s"), metric_value(b, "max_bend_time_s")
        out.append(f"{A} bends the pole {'more' if ca < cb else 'less'}: shortest chord "
                   f"{ca:.3f} L at {ms(tba)} against {cb:.3f} L at {ms(tbb)}")
    ma, mb = metric_value(a, "max_bending_moment_Nm"), metric_value(b, "max_bending_moment_Nm")
    if ma is not None and mb is not None and abs(ma - mb) >= 1:
        out.append(f"largest pole bending moment {num(ma - mb, '+.0f')} N m "
                   f"({ma:.0f} against {mb:.0f} N m)")
    for j in range(1, min(a.n_joints, b.n_joints) + 1):
        out += _torque_sentences(a, b, j)
        wa, wb = a.get(f"W{j}_net_J"), b.get(f"W{j}_net_J")
        pa, pb = a.get(f"W{j}_pos_J"), b.get(f"W{j}_pos_J")
        if wa is not None and wb is not None and (abs(wa - wb) >= 1 or
                                                  (pa is not None and pb is not None
                                                   and abs(pa - pb) >= 1)):
            pos = (f", positive work {num(pa - pb, '+.0f')} J"
                   if pa is not None and pb is not None
                   else "")
            out.append(f"{joint_name(j, a.segments)} net work {num(wa - wb, '+.0f')} J "
                       f"({num(wa, '.0f')} J against {num(wb, '.0f')} J){pos}")
    ea, eb = metric_value(a, "E_kin_release_J"), metric_value(b, "E_kin_release_J")
    if ea is not None and eb is not None and abs(ea - eb) >= 1:
        out.append(f"kinetic energy at release {num(ea - eb, '+.0f')} J ({ea:.0f} J against "
                   f"{eb:.0f} J)")
    return out


# ============================================================================ compare command
FIGURES = ("vault", "torques", "angles", "com_path", "forces", "energies", "work", "powers")


def compare_figures(runs: list[Run]) -> dict:
    """The overlay figures (name -> matplotlib Figure)."""
    return {"vault": fg.vault_diagrams(runs), "torques": fg.torques_figure(runs),
            "angles": fg.angles_figure(runs), "com_path": fg.com_path_figure(runs),
            "forces": fg.forces_figure(runs), "energies": fg.energies_figure(runs),
            "work": fg.work_figure(runs), "powers": fg.powers_figure(runs),
            **({"spring": fg.spring_figure(runs)} if fg.has_spring(runs) else {})}


def _h(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def robust_rows(rb: dict) -> list[tuple]:
    """(scenario, robust height m, robust outcome, plain height m, plain outcome) of a robust
    optimum's ``robust`` block (solution.json; solve/robust.py), re-simulated; the outcome is
    "valid" only for a valid vault that keeps every limit."""
    def word(e):
        if e["valid"]:
            return "valid"
        if e["outcome"] != "valid":
            return e["outcome"].replace("_", " ")
        b = limits_words(e)
        return f"breaks {counted(len(b), 'limit')} ({b[0]})"
    return [(r["case"], r["resimulated_peak_height_m"], word(r),
             p["resimulated_peak_height_m"], word(p))
            for r, p in zip(rb["scenarios"], rb["plain"]["scenarios"])]


def robust_lines(run: Run) -> list[str]:
    """The robust optimum beside the plain one (nominal, worst case, every scenario), in
    text lines; [] for a run that is not a robust optimum."""
    rb = run.summary.get("robust")
    if not rb:
        return []
    pl = rb["plain"]
    out = [f"{run.label}: robust optimum ({rb['objective']} over {rb['n_scenarios']} "
           "scenarios) against the plain optimum, every scenario re-simulated:",
           f"  nominal height: robust {_h(rb['nominal_height_m'])} m, plain "
           f"{_h(pl['nominal_height_m'])} m",
           f"  worst-case height: robust {_h(rb['worst_height_m'])} m"
           f" ({rb['worst_case'] or '–'}), plain {_h(pl['worst_height_m'])} m "
           f"({pl['worst_case'] or '–'})",
           f"  valid scenarios: robust {rb['n_scenarios'] - len(rb['invalid'])} of "
           f"{rb['n_scenarios']}, plain {rb['n_scenarios'] - len(pl['invalid'])} of "
           f"{rb['n_scenarios']}"]
    for case, hr, wr, hp, wp in robust_rows(rb):
        out.append(f"  {case:<14} robust {_h(hr):>6} m  {wr}")
        out.append(f"  {'':<14} plain  {_h(hp):>6} m  {wp}")
    return out


def compare_text(runs: list[Run], table: dict | None = None) -> str:
    table = table or comparison_table(runs)
    parts = [table_text(table)]
    for r in runs:
        lines = robust_lines(r)
        if lines:
            parts.append("\n" + "\n".join(lines) + "\n")
    for b in runs[1:]:
        parts.append(f"\n{runs[0].label} against {b.label}:\n")
        parts += [f"  - {s}\n" for s in differences(runs[0], b)]
    notes = [n for r in runs for n in r.notes]
    if notes:
        parts.append("\nnotes:\n" + "".join(f"  - {n}\n" for n in notes))
    return "".join(parts)


def compare_markdown(runs: list[Run], table: dict, figure_names=()) -> str:
    lines = [f"# Comparison: {', '.join(r.label for r in runs)}", ""]
    lines += [f"- **{r.label}**: {r.kind} — `{r.source}`" for r in runs] + [""]
    lines += [table_markdown(table)]
    for r in runs:
        rb = r.summary.get("robust")
        if not rb:
            continue
        pl = rb["plain"]
        lines += [f"## {r.label}: robust against plain optimum", "",
                  f"Nominal height: robust {_h(rb['nominal_height_m'])} m, plain "
                  f"{_h(pl['nominal_height_m'])} m. Worst case: robust "
                  f"{_h(rb['worst_height_m'])} m, plain {_h(pl['worst_height_m'])} m.", "",
                  "| scenario | robust (m) | robust | plain (m) | plain |", "|---|---:|---|---:|---|"]
        lines += [f"| {c} | {_h(hr)} | {wr} | {_h(hp)} | {wp} |"
                  for c, hr, wr, hp, wp in robust_rows(rb)] + [""]
    for b in runs[1:]:
        lines += [f"## {runs[0].label} against {b.label}", ""]
        lines += [f"- {s}" for s in differences(runs[0], b)] + [""]
    if figure_names:
        lines += ["## Figures", ""]
        lines += [f"![{n}](figures/{n}.png)" for n in figure_names] + [""]
    return "\n".join(lines)


def compare_files(runs: list[Run], vector: str | None = "svg") -> dict:
    """All files of ``compare --out``: name -> str/bytes."""
    table = comparison_table(runs)
    figs = compare_figures(runs)
    files = {"comparison.csv": table_csv(table),
             "comparison.md": compare_markdown(runs, table, list(figs)),
             "comparison.txt": compare_text(runs, table),
             "differences.json": res_io.dumps_json(
                 {"subject": runs[0].label,
                  "against": {b.label: differences(runs[0], b) for b in runs[1:]},
                  "inputs": [{"label": r.label, "kind": r.kind, "source": r.source}
                             for r in runs]})}
    files.update(fg.figure_files(figs, "figures", vector=vector))
    return files


def write_compare(runs: list[Run], out_dir, force=False, argv=None, vector="svg") -> Path:
    files = compare_files(runs, vector=vector)
    return res_io.write_result_dir(out_dir, files, force=force, kind="compare",
                                   argv=sys.argv if argv is None else argv,
                                   extra_meta={"inputs": [r.source for r in runs]})
