"""The coach report (HTML with the figures embedded, printable on two A4 pages) and the
robustness analysis it quotes.

* :func:`hand_tuned_baseline` — the problem's own ([torques]) profile, simulated on the fly, as
  the "what the athlete does now" reference;
* :func:`robustness` — the height lost when each torque is scaled by ±5 % or all torques are
  shifted by ±20 ms, each case re-simulated (:func:`vaultopt.workflows.simulate_problem`) with the
  solution's own pole and take-off state;
* :func:`coach_changes` — what the solution changes against a baseline, phase by phase, in words;
* :func:`report_html` — the page.
"""
from __future__ import annotations

import base64
import csv
import html
import io
import math
import time

import numpy as np

from vaultopt._version import __version__
from vaultopt.model.athlete import REIJNE2016_SEGMENTS, Chain
from vaultopt.model.constants import G, GROUND_Y
from vaultopt.model.flight import decathlon_points
from vaultopt.model.pole_catalogue import PoleCatalogue
from vaultopt.model.takeoff import plant_summary
from vaultopt.problem.types import Robust
from vaultopt.reporting.compare import pole_energy_words, robust_rows, setup_change
from vaultopt.reporting.figures import figure_bytes
from vaultopt.reporting.phases import phase_intervals
from vaultopt.reporting.pole_figures import envelope_section_html
from vaultopt.reporting.runs import Run, joint_name, run_from_problem
from vaultopt.reporting.text import (counted, dominant_sense, limits_words, ms, num,
                                     plant_words, senses, status_words, torque_words)
from vaultopt.solve.limits_check import RELEASE_BODY_MAX
from vaultopt.solve.robust import perturbed_profile, scenarios
from vaultopt.solve.workflows import simulate_problem

COACH_JOINT = {1: "wrists (turning the pole top)", 2: "shoulders (angle between arms and body)"}
#: the same words by joint name, for athletes of more segments
COACH_JOINT_BY_NAME = {"wrist": COACH_JOINT[1],
                       "shoulder": "shoulders (angle between arms and trunk)",
                       "hip": "hips (bending at the waist)", "knee": "knees"}

PHASE_WORDS = {"bend": "while the pole bends", "recoil": "while it unbends",
               "past_vertical": "after it passes vertical"}

SCALE = 0.05     #: relative torque change of the robustness cases
SHIFT = 0.020    #: s, time shift of the robustness cases


def _coach_joint(j, name=None):
    if name in COACH_JOINT_BY_NAME and name not in ("wrist", "shoulder"):
        return COACH_JOINT_BY_NAME[name]
    if name == "shoulder" and j == 2:
        return COACH_JOINT[2]
    return COACH_JOINT.get(j, name or f"joint {j}")


# ============================================================================ baseline
def _same_profile(a, b, T) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if a.n_joints != b.n_joints:
        return False
    t = np.linspace(0.0, max(T, 1e-3), 501)
    t = np.union1d(t, np.concatenate([a.time, b.time]))
    return bool(np.allclose(a.value(t), b.value(t), rtol=0.0, atol=1e-9))


def hand_tuned_baseline(run: Run):
    """(Run or None, reason): the hand-tuned technique of the run's problem, simulated on the
    fly, unless the run *is* that technique (a simulation of the problem's own torques)."""
    prob = run.problem
    if prob is None:
        return None, "no problem file in the result: no hand-tuned baseline"
    if prob.torques is None:
        return None, "the problem has no [torques] profile: no hand-tuned baseline"
    if is_hand_tuned_of(run, prob):
        return None, "this result is the problem's hand-tuned technique itself"
    return run_from_problem(prob, label="hand-tuned",
                            source=f"{run.source} (problem [torques])"), ""


def is_hand_tuned_of(run: Run, prob) -> bool:
    """Whether ``run`` is a simulation of problem ``prob``'s own [torques] profile with its
    pole and take-off (the hand-tuned technique, whatever its label)."""
    if prob is None or prob.torques is None or run.kind not in ("simulate", "problem"):
        return False
    if not _same_profile(run.torques, prob.torques, run.release_time_s):
        return False
    x0 = run.initial_state()
    pp = run.pole_properties
    same_pole = pp is None or (math.isclose(pp.stiffness, prob.pole.stiffness) and
                               math.isclose(pp.length, prob.pole.length))
    return bool(same_pole and x0 is not None and len(x0) == len(prob.takeoff_state)
                and np.allclose(x0, prob.takeoff_state))


# ============================================================================ robustness
def _profile(run: Run):
    if run.torques is not None:
        return run.torques
    if run.problem is not None and run.problem.torques is not None:
        return run.problem.torques
    return None


def robustness_cases(profile, scale: float = SCALE, shift: float = SHIFT,
                     segments=None) -> list[dict]:
    """The perturbed torque profiles: each joint and all joints scaled by 1 ± scale, all shifted
    by ∓shift (earlier / later). For two joints: 8 cases. The scenarios of the robust optimum
    (``solve.robust.scenarios`` without the nominal one, ``perturbed_profile``)."""
    names = [joint_name(j + 1, segments or REIJNE2016_SEGMENTS) for j in range(profile.n_joints)]
    scs = scenarios(Robust(torque_scale=scale, time_shift=shift), names)[1:]
    return [dict(case=sc.case, description=sc.description,
                 profile=perturbed_profile(profile, sc)) for sc in scs]


#: a bound counts as broken when exceeded by more than this fraction of its size (angles: by
#: more than ANGLE_TOLERANCE): the re-simulation differs slightly from the optimiser's
#: discretisation, and a plan that sits on a bound must not be flagged for rounding
LIMIT_TOLERANCE = 0.01
ANGLE_TOLERANCE = 0.01   #: rad


def robustness(run: Run, scale: float = SCALE, shift: float = SHIFT) -> dict | None:
    """Re-simulate the solution with perturbed torques: dict(nominal=..., cases=[...]) with
    heights (m), losses (m, positive = lower) and outcomes; None if it cannot be re-simulated."""
    prof = _profile(run)
    if run.problem is None or prof is None:
        return None
    pole, x0 = run.pole_properties, run.initial_state()
    # as the optimiser's verification: room for a release later than the nominal one
    t_max = max(run.problem.simulation.t_max, 1.5 * run.release_time_s)
    t0 = time.perf_counter()

    def sim(p, release_time=None):
        kw = {} if release_time is None else dict(release_time=release_time)
        s = simulate_problem(run.problem, torques=p, pole=pole, x0=x0, t_max=t_max, **kw)
        h = s.summary.get("peak_height_m", float("nan"))
        px = s.summary.get("peak_x_m") if s.released else None
        return dict(peak_height_m=float(h) if s.released else None, outcome=s.outcome,
                    reason=s.reason, release_time_s=float(s.release_time), peak_x_m=px,
                    limits_broken=list(s.summary["limits_broken"]),
                    limit_violations=list(s.summary["limit_violations"]))

    # the plan as planned: released when the stored vault was (for an optimiser's result its
    # release time T). By the chord criterion the release falls a fraction of a microsecond
    # after T, past the profile's last knot, where the torque rate drops to zero and with it,
    # through the elastica (psi_top depends on M1), the wrist's angular velocity: measured on
    # the four-segment optimum, -10.0 -> -10.4 rad/s in 0.5 us, a limit "broken" by a vault
    # the verification had passed. The cases release by the chord criterion.
    nominal = sim(prof, run.release_time_s if run.released else None)
    nominal["stated_peak_height_m"] = run.peak_height_m
    cases = []
    for c in robustness_cases(prof, scale, shift, run.segments):
        r = sim(c.pop("profile"))
        c.update(r)
        h0, h = nominal["peak_height_m"], r["peak_height_m"]
        c["loss_m"] = (h0 - h) if (h0 is not None and h is not None) else None
        cases.append(c)
    return dict(scale=scale, shift_s=shift, nominal=nominal, cases=cases,
                seconds=time.perf_counter() - t0)


def robustness_csv(rob: dict | None) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["case", "description", "peak_height_m", "height_loss_m", "release_time_s",
                "outcome", "limits_broken"])
    if rob is None:
        return buf.getvalue()
    n = rob["nominal"]

    def f(v, d=3):
        return num(v, f".{d}f", dash="")
    w.writerow(["nominal", "re-simulated as given", f(n["peak_height_m"]), f(0.0),
                f(n["release_time_s"]), n["outcome"], limits_text(n)])
    for c in rob["cases"]:
        w.writerow([c["case"], c["description"], f(c["peak_height_m"]), f(c["loss_m"]),
                    f(c["release_time_s"]), c["outcome"], limits_text(c)])
    return buf.getvalue()


def limits_text(case: dict) -> str:
    """The broken limits of a robustness case in words ("none" when it keeps every limit
    checked; "not checked" for a case computed without the check)."""
    lb = case.get("limits_broken")
    if lb is None:
        return "not checked"
    return "; ".join(lb) if lb else "none"


def _within(c) -> bool:
    return c["outcome"] == "valid" and not c.get("limits_broken")


def robustness_sentence(rob: dict | None) -> str:
    """The robustness table in a few words: what the plan itself breaks, the largest loss among
    the variations that stay valid within the limits, and how many reach the bar zone only by
    breaking a limit, or are not valid at all."""
    if rob is None:
        return "Robustness was not computed (no torque profile or no problem to re-simulate)."
    cases = rob["cases"]
    bad = [c for c in cases if c["outcome"] != "valid"]
    breaking = [c for c in cases if c["outcome"] == "valid" and c.get("limits_broken")]
    within = [c for c in cases if c["loss_m"] is not None and _within(c)]
    parts = []
    nb = limits_words(rob["nominal"])
    if nb:
        parts.append(f"As planned, the re-simulated vault already breaks "
                     f"{counted(len(nb), 'limit')} ({nb[0]}{', ...' if len(nb) > 1 else ''}).")
    if within:
        worst = max(within, key=lambda c: c["loss_m"])
        if worst["loss_m"] > 0:
            parts.append(f"Largest loss among the {len(within)} variations that stay valid "
                         f"within the limits: {num(worst['loss_m'] * 100, '.0f')} cm "
                         f"({worst['description']}).")
        else:
            parts.append(f"None of the {len(within)} variations that stay valid within the "
                         "limits loses height.")
    elif cases:
        parts.append("No variation stays a valid vault within the limits.")
    if breaking:
        higher = [c for c in breaking if c["loss_m"] is not None and c["loss_m"] < -0.005]
        parts.append(f"{counted(len(breaking), 'variation')} of {len(cases)} "
                     f"{'reaches' if len(breaking) == 1 else 'reach'} the bar zone only by "
                     "breaking a limit of the problem ("
                     + "; ".join(c["description"] for c in breaking) + ")"
                     + ("; a height above the plan that way is not a better plan"
                        if higher else "") + ".")
    if bad:
        kinds = {}
        for c in bad:
            kinds.setdefault(c["outcome"].replace("_", " "), []).append(c["description"])
        parts.append(f"{counted(len(bad), 'variation')} of {len(cases)} "
                     f"{'is' if len(bad) == 1 else 'are'} not a valid vault ("
                     + "; ".join(f"{k}: {', '.join(v)}" for k, v in kinds.items()) + ").")
    elif not breaking:
        parts.append(f"All {len(cases)} variations remain valid vaults.")
    return " ".join(parts)


# ============================================================================ words
def _torque_changes(a: Run, b: Run, j: int, intervals, T: float) -> list[str]:
    """Torque M<j> of ``a`` against ``b`` phase by phase, for a coach: the size |M| compared
    ("more torque" / "less torque", mean sizes in N m) and the direction in words
    (reporting.text.torque_sense, from the sign conventions of docs/model.md)."""
    key = f"M{j}_Nm"
    lb = html.escape(b.label)
    nm = a.joint_names[j - 1] if j - 1 < len(a.joint_names) else None
    phases = []
    for ph, t0, t1 in intervals:
        t1c = min(t1, T)
        if t1c - t0 < 0.02:
            continue
        t = np.linspace(t0, t1c, 200)
        xa, xb = np.interp(t, a.t, a.col(key)), np.interp(t, b.t, b.col(key))
        ma, mb = float(np.mean(np.abs(xa))), float(np.mean(np.abs(xb)))
        same_sense = dominant_sense(j, xa, nm) == dominant_sense(j, xb, nm)
        phases.append((ph, t0, t1c, ma, mb, senses(j, xa, xb, lb, nm), same_sense))
    shown = [p for p in phases if abs(p[3] - p[4]) >= 10.0 or not p[6]]

    def size(ma, mb):
        return "more" if ma - mb >= 10.0 else "less" if mb - ma >= 10.0 else "as much"

    kinds = {size(p[3], p[4]) for p in shown}
    if shown and len(shown) == len(phases) and len(kinds) == 1 and kinds != {"as much"}:
        phrases = [f"{kinds.pop()} torque in every phase: "
                   + ", ".join(f"{PHASE_WORDS[ph]} {ma:.0f} against {mb:.0f} N m on average "
                               f"({sn})" for ph, _, _, ma, mb, sn, _ in shown)]
    else:
        phrases = [f"{size(ma, mb)} torque {PHASE_WORDS[ph]} ({num(1e3 * t0, '.0f')}–{ms(t1)}: "
                   f"{ma:.0f} against {mb:.0f} N m on average, {sn})"
                   for ph, t0, t1, ma, mb, sn, _ in shown]
    Ma, Mb = a.col(key), b.col(key)
    ia, ib = int(np.argmax(np.abs(Ma))), int(np.argmax(np.abs(Mb)))
    peak = f"peak {torque_words(j, Ma[ia], nm)} at {ms(a.t[ia])}"
    if abs(Mb[ib]) >= 1.0:
        peak += f" ({lb}: {torque_words(j, Mb[ib], nm)} at {ms(b.t[ib])})"
    else:
        peak += f" ({lb}: none)"
    head = f"<b>{_coach_joint(j, nm).capitalize()}</b>: "
    if phrases:
        return [head + "; ".join(phrases) + f"; {peak}."]
    if abs(abs(Ma[ia]) - abs(Mb[ib])) >= 10 or (Ma[ia] > 0) != (Mb[ib] > 0):
        return [head + f"{peak}."]
    return []


def coach_changes(a: Run, b: Run, intervals) -> list[str]:
    """What ``a`` does differently from ``b``, for a coach: height, effort per joint and phase,
    timing, pole bend. ``intervals``: (phase, start, end) of ``a``."""
    out = []
    ha, hb = a.peak_height_m, b.peak_height_m
    if math.isfinite(ha) and math.isfinite(hb):
        pa, pb = a.decathlon_points, b.decathlon_points
        dh = ha - hb
        pts = (f", {abs(pa - pb)} decathlon points {'more' if pa >= pb else 'fewer'}"
               if pa is not None and pb is not None else "")
        out.append(f"<b>{abs(dh) * 100:.0f} cm {'higher' if dh >= 0 else 'lower'}</b> than "
                   f"{html.escape(b.label)} ({ha:.2f} m against {hb:.2f} m{pts}).")
    for r in (a, b):
        if not r.valid:
            out.append(f"{html.escape(r.label)} is not a valid vault: "
                       f"{html.escape(r.invalid_reason)} (no decathlon points).")
        elif r.not_verified:
            out.append(f"{html.escape(r.label)} is not verified: "
                       f"{html.escape(r.not_verified)}.")
        elif r.breaks_limits:
            out.append(f"{html.escape(r.label)} is a valid vault but "
                       f"{html.escape(r.breaks_limits)}.")
    ch, lb = setup_change(a, b), html.escape(b.label)
    if "pole" in ch:
        p = ch["pole"]
        out.append(f"Uses <b>another pole</b>, {p['words']}: {p['a'].length:.2f} m long, "
                   f"stiffness {p['a'].stiffness:.0f} N m² ({lb}: {p['b'].length:.2f} m, "
                   f"{p['b'].stiffness:.0f} N m²).")
    if "speed" in ch:
        sa, sb = ch["speed"]["a"], ch["speed"]["b"]
        out.append(f"Takes off <b>at {sa['takeoff_speed_mps']:.2f} m/s</b>, "
                   f"{num(sa['takeoff_angle_deg'], '.1f')}° above the horizontal ({lb}: "
                   f"{sb['takeoff_speed_mps']:.2f} m/s, {num(sb['takeoff_angle_deg'], '.1f')}°).")
    if "x" in ch:
        x = ch["x"]
        same = ""
        if a.has("chord_ratio") and b.has("chord_ratio"):
            ra, rb = float(a.col("chord_ratio")[0]), float(b.col("chord_ratio")[0])
            if abs(ra - rb) < 0.0005:
                same = f" (the same chord at take-off, {ra:.3f} of the pole length)"
        out.append(f"Takes off {abs(x['dx']) * 100:.0f} cm "
                   f"{'closer to' if x['dx'] < 0 else 'further from'} the box{same}.")
    if "pole_energy" in ch:
        amount, detail = pole_energy_words(ch["pole_energy"])
        out.append(f"Starts with <b>{amount} energy in the bent pole</b> ({detail}). The model "
                   "gives this energy for free; a real run-up would have to pay for it.")
    T = min(a.release_time_s, b.release_time_s)
    for j in range(1, min(a.n_joints, b.n_joints) + 1):
        out += _torque_changes(a, b, j, intervals, T)
    dt = a.release_time_s - b.release_time_s
    if abs(dt) >= 0.0005:
        out.append(f"Lets go of the pole <b>{abs(dt) * 1000:.0f} ms "
                   f"{'later' if dt > 0 else 'earlier'}</b> ({a.release_time_s * 1000:.0f} ms "
                   f"after take-off against {b.release_time_s * 1000:.0f} ms).")
    ca, cb = a.get("min_chord_ratio"), b.get("min_chord_ratio")
    if ca is not None and cb is not None and abs(ca - cb) >= 0.005:
        out.append(f"Bends the pole <b>{'more' if ca < cb else 'less'}</b>: at the deepest bend "
                   f"the hands come to {ca * 100:.0f} % of the pole length from the box "
                   f"(against {cb * 100:.0f} %).")
    wa = sum(a.get(f"W{j}_pos_J", 0.0) or 0.0 for j in range(1, a.n_joints + 1))
    wb = sum(b.get(f"W{j}_pos_J", 0.0) or 0.0 for j in range(1, b.n_joints + 1))
    if abs(wa - wb) >= 5:
        where = ", ".join(f"{n}s" for n in a.joint_names[:-1]) + f" and {a.joint_names[-1]}s"
        out.append(f"The athlete's muscles put in {wa:.0f} J of work at {where} "
                   f"(against {wb:.0f} J).")
    return out


# ============================================================================ HTML
CSS = """
@page { size: A4 portrait; margin: 9mm; }
* { box-sizing: border-box; }
body { font-family: "Helvetica Neue", Arial, sans-serif; font-size: 8.6pt; line-height: 1.28;
       color: #111; margin: 0 auto; max-width: 192mm; }
h1 { font-size: 14pt; margin: 0 0 1mm 0; }
h2 { font-size: 9.6pt; margin: 2.2mm 0 0.8mm 0; border-bottom: 0.3mm solid #999; }
p, ul { margin: 0.6mm 0; } ul { padding-left: 4.5mm; } li { margin: 0.3mm 0; }
.meta { color: #555; font-size: 7.4pt; }
.headline { display: flex; gap: 3mm; margin: 1.5mm 0; }
.headline div { flex: 1; border: 0.3mm solid #bbb; border-radius: 1.5mm; padding: 1mm 2mm; }
.big { font-size: 15pt; font-weight: bold; }
.row { display: flex; gap: 4mm; }
.row > div { flex: 1; min-width: 0; }
img { max-width: 100%; max-height: 76mm; width: auto; height: auto; display: block;
      margin: 0 auto; }
.figs > div:first-child { flex: 0 0 43%; } .figs > div:last-child { flex: 1; }
table { border-collapse: collapse; width: 100%; font-size: 7.6pt; }
th, td { padding: 0.3mm 1.2mm; border-bottom: 0.2mm solid #ddd; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.bad { color: #b00; } .ok { color: #060; }
table.rob td { white-space: nowrap; }
table.rob td.lim, table.rob th:last-child { text-align: left; font-size: 6.6pt; white-space: normal; }
ul.cols { columns: 2; column-gap: 5mm; } ul.cols li { break-inside: avoid; }
.small { font-size: 7.2pt; color: #333; }
@media print { body { max-width: none; } .noprint { display: none; } }
h2 { break-after: avoid; } tr, img, .row, .headline { break-inside: avoid; }
"""


def _png_data_uri(fig, dpi=110) -> str:
    return "data:image/png;base64," + base64.b64encode(figure_bytes(fig, "png", dpi=dpi)).decode()


def _fmt(v, spec, dash="—"):
    return html.escape(num(v, spec, dash=dash))


def _with_unit(text: str, unit: str) -> str:
    """A formatted number with its unit, or the dash alone."""
    return text if text == "—" else f"{text} {unit}"


def _limits_items(run: Run) -> list[str]:
    p = run.problem
    items = []
    if p is None:
        return ["The problem file was not available: limits unknown."]
    lim = p.limits
    pp = run.pole_properties or p.pole
    x0 = run.initial_state()
    nq = len(x0) // 2
    vx, vy = float(x0[nq]), float(x0[nq + 1])
    free = set(getattr(p.optimisation, "free", ()))
    given = ("chosen by the optimiser" if run.kind == "optimise" and free & {"speed", "angle"}
             else "as given")
    items.append(f"Take-off: centre of mass of the arms moving at {math.hypot(vx, vy):.1f} m/s, "
                 f"{math.degrees(math.atan2(vy, -vx)):.0f}° above horizontal ({given}).")
    loss = getattr(p.takeoff, "energy_loss", 0.0)
    if loss:
        words = plant_words(plant_summary(run.segments, x0, loss), p.athlete.mass)
        items[-1] = (items[-1][:-2] + ", after the plant). " + words[0].upper() + words[1:]
                     + ".")
    items.append(f"Pole: {pp.length:.2f} m long, bending stiffness {pp.stiffness:.0f} N m²"
                 + (f", axial spring {pp.axial_stiffness:.0f} N" if pp.axial_stiffness else "")
                 + (f", with a spring at the bottom ({pp.spring.placement}): stiffness "
                    f"{pp.spring.stiffness:.0f} N/m, {pp.spring.length:.2f} m long uncompressed"
                    if pp.spring is not None else "")
                 + ".")
    pe = pole_energy_at_takeoff(run)
    if pe is not None:
        items.append(f"At take-off the pole is already planted and bent (chord "
                     f"{num(pe['chord_ratio'], '.3f')} of its length): it stores "
                     f"{num(pe['E_pole_J'], '.0f')} J, {num(pe['share'] * 100, '.0f')} % of the "
                     f"take-off energy ({num(pe['E_takeoff_J'], '.0f')} J above the ground). "
                     "A real pole is straight when planted: this energy would first have to "
                     "come out of the run-up."
                     + (f" The wrists' torque at take-off, {num(pe['M1_Nm'], '.0f')} N m, "
                        "is part of the take-off: every optimum starts with it, so on this pole "
                        "it starts with this energy too." if pe.get("M1_Nm") is not None
                        else ""))
    items += _problem_limits(lim, p, optimised=run.kind == "optimise")
    items.append(f"A valid vault releases with the body moving towards the mat and peaks over the "
                 f"bar zone, {abs(lim.bar_x_max):.2f} to {abs(lim.bar_x_min):.2f} m beyond the "
                 "back of the box.")
    return items


def pole_energy_at_takeoff(run: Run) -> dict | None:
    """The pole's strain energy at t = 0 (J), the take-off energy above ground (J: E_total at
    t = 0 minus total mass × g × 0.20 m, the energy the work limit is measured against), its
    share, the chord ratio and the wrist torque (N m) at t = 0; None without those columns. From the trajectory, so
    that a summary's ``energy_takeoff_J`` (from the box in older results, above ground in newer
    ones) does not matter."""
    if not (run.has("E_pole_J") and run.has("E_total_J")):
        return None
    E_pole = float(run.col("E_pole_J")[0])
    E0 = float(run.col("E_total_J")[0]) - Chain(run.segments).total_mass * G * GROUND_Y
    cr = float(run.col("chord_ratio")[0]) if run.has("chord_ratio") else None
    if not (math.isfinite(E_pole) and math.isfinite(E0)):   # no pole solution at take-off
        return None
    M1 = float(run.col("M1_Nm")[0]) if run.has("M1_Nm") else None
    return dict(E_pole_J=E_pole, E_takeoff_J=E0, share=E_pole / E0 if E0 > 0 else None,
                chord_ratio=cr, M1_Nm=M1)


def _problem_limits(lim, p, optimised: bool = True) -> list[str]:
    """Every limit of the problem in words, in degrees, degrees per second and N m: those the
    optimiser keeps and every vault, hand-tuned or optimised, is checked against at every
    instant (``solve.limits_check``), so that a broken limit named in the report can be looked
    up here; the free design choices for an optimised vault. Tolerant of fields that a problem
    version lacks."""
    def g(name):
        v = getattr(lim, name, None)
        return v if isinstance(v, (int, float, tuple)) else None

    out = []
    M, dM, w0 = g("M_max"), g("dM_max"), g("M_omega0")
    names = (list(Chain(p.athlete.segments).joint_names) if getattr(p, "athlete", None)
             else ["wrist", "shoulder"])
    if M and len(M) >= 2:
        s = "Strength limits: " + ", ".join(f"{n} torque ≤ {m:.0f} N m"
                                            for n, m in zip(names, M))
        if dM and len(dM) >= 2:
            s += f", changing by at most {' / '.join(f'{x:.0f}' for x in dM)} N m per second"
        if w0 and len(w0) >= 2:
            s += (f"; torque falls off with joint speed, to zero at "
                  f"{' / '.join(f'{math.degrees(x):.0f}' for x in w0)}°/s")
        if g("omega_max") is not None:
            s += (f"; no joint (nor the arms' rotation) turns faster than "
                  f"{math.degrees(lim.omega_max):.0f}°/s")
        out.append(s + ".")
    clauses = []
    if g("pole_moment_max") is not None:
        clauses.append(f"pole bending moment ≤ {lim.pole_moment_max:.0f} N m")
    if g("pole_force_max") is not None:
        clauses.append(f"pole force ≤ {lim.pole_force_max:.0f} N"
                       + (f", always pushed along with at least {lim.Rn_min:.0f} N (never pulled)"
                          if g("Rn_min") else ""))
    if g("work_fraction_max") is not None:
        clauses.append(f"total positive work ≤ {lim.work_fraction_max * 100:.0f} % of the "
                       "take-off energy")
    if g("takeoff_pole_energy_max") is not None:
        clauses.append(f"energy stored in the pole at take-off ≤ "
                       f"{lim.takeoff_pole_energy_max:.0f} J")
    sp = getattr(p.pole, "spring", None)
    if sp is not None and sp.min_length is not None:
        clauses.append(f"the spring never shorter than {sp.min_length:.2f} m (it bottoms out)")
    for jj, n in enumerate(names[1:]):
        try:
            lo, hi = lim.theta_range(jj)
        except Exception:
            break
        if n == "knee":     # theta4 = -knee flexion
            lo, hi = -hi, -lo
            n = "knee flexion"
        elif n == "hip":
            n = "hip flexion"
        clauses.append(f"{n} angle {num(math.degrees(lo), '.0f')}° to "
                       f"{num(math.degrees(hi), '.0f')}°")
    if g("beta_min") is not None and g("beta_max") is not None:
        clauses.append(f"wrists turning the pole top {num(math.degrees(lim.beta_min), '.0f')}° "
                       f"to {num(math.degrees(lim.beta_max), '+.0f')}° from their take-off "
                       "angle")
    if g("ground_clearance") is not None:
        clauses.append(f"no body point lower than {lim.ground_clearance:.2f} m above the ground")
    if clauses:
        out.append("Safety and range: " + "; ".join(clauses) + ".")
    rel = []
    if g("release_pole_angle_max") is not None:
        rel.append(f"the pole within {math.degrees(lim.release_pole_angle_max):.0f}° of "
                   "vertical")
    if g("release_phi_max") is not None:
        rel.append(f"the arms within {math.degrees(lim.release_phi_max):.0f}° of vertical")
    if g("release_body_min") is not None:
        rel.append(f"the body (feet to shoulder) {math.degrees(lim.release_body_min):.0f}° to "
                   f"{math.degrees(RELEASE_BODY_MAX):.0f}° from upright (180°: upside down)")
    if rel:
        out.append("At release: " + ", ".join(rel) + ".")
    if optimised:
        free = getattr(getattr(p, "optimisation", None), "free", ())
        out.append("Free design choices besides the torques: " + (", ".join(free) or "none")
                   + ".")
    return out


SIMPLIFICATIONS = [
    "No energy is lost when the pole hits the box or in the pole itself: real vaults lose some, "
    "so predicted heights are optimistic; compare techniques, not absolute heights.",
    "The athlete is two rigid parts: the arms, and the rest of the body (trunk, head and legs "
    "as one stiff piece). No hip or knee action, no bar clearance (arching) technique.",
    "The pole has no mass and bends as an ideal elastic rod; the hands hold it at one point.",
    "After release only the centre of mass is followed (free flight); the athlete's shape over "
    "the bar is not modelled.",
    "The athlete's effort is two joint torques. Wrists on the pole top: \"bending the pole "
    "further\" or \"against the bend\". Shoulders: \"swinging the body up\" (the angle θ "
    "between arms and body growing from 0 at take-off towards 180° upside down) or \"holding the "
    "swing back\". \"More torque\" means larger in size, whichever the direction.",
]


def pole_paragraphs_html(summary: dict) -> list[str]:
    """The report's lines on the pole: the conversion of a pole described as bought
    (``pole_catalogue``, docs/pole.md) and the pole that would work when this one gives no
    valid vault (``pole_suggestion``, solve/pole_choice.py)."""
    e = html.escape
    out = []
    cat = summary.get("pole_catalogue")
    if isinstance(cat, dict):
        out.append(f"<p class='small'><b>Pole as bought:</b> "
                   f"{e(PoleCatalogue.from_dict(cat).words())}.</p>")
    sug = summary.get("pole_suggestion")
    if isinstance(sug, dict) and sug.get("text"):
        cls = "ok" if sug.get("found") else "bad"
        out.append(f"<p><b>Which pole would work:</b> <span class='{cls}'>"
                   f"{e(sug['text'])}</span>.</p>")
    return out


def _frozen_bar(run: Run) -> dict | None:
    """The run's ``bar_clearance`` (the bar every body point clears with the posture frozen
    after release; ``model.flight.bar_clearance``), or None."""
    return run.summary.get("bar_clearance") if isinstance(run.summary, dict) else None


def _bar_set(h: float) -> float:
    """The highest bar (m) set in whole centimetres, as a bar is, at or below a clearance
    height ``h`` (m): 5.5443 -> 5.54. Its decathlon points are the IAAF table's for that bar."""
    return math.floor(h * 100.0 + 1e-9) / 100.0


def _bar_words(run: Run) -> str:
    """Under the headline height: the bar the whole body clears with the posture frozen
    (the CoM's peak is metres above it; "Over the bar" has the table), or ""."""
    bc = _frozen_bar(run)
    if not bc or not bc.get("points"):
        return ""
    h = bc.get("bar_height_m")
    if h is not None and math.isfinite(h):
        return (f"; not the bar: with the posture frozen after release the whole body clears "
                f"{_bar_set(h):.2f} m (Over the bar)")
    return ("; not the bar: with the posture frozen after release the whole body clears no "
            "bar in the bar zone (Over the bar)")


def _bar_points(run: Run) -> str:
    """", for the bar every body point clears (4.56 m): 779 points", or "" without that bar."""
    bc = _frozen_bar(run)
    h = (bc or {}).get("bar_height_m")
    if h is None or not math.isfinite(h):
        return ""
    bar = _bar_set(h)
    return f"; for the bar every body point clears ({bar:.2f} m): {decathlon_points(bar)} points"


def clearance_html(run: Run) -> list[str]:
    """The bar every body point clears with the posture frozen after release
    (``model.flight.bar_clearance``, in the run's summary), as a short table."""
    bc = _frozen_bar(run)
    if not bc or not bc.get("points"):
        return []
    e = html.escape
    h = bc.get("bar_height_m")
    ok = h is not None and math.isfinite(h)
    head = (f"With the posture frozen after release, every body point passes above a bar at "
            f"<b>{h:.2f} m</b> (bar {bc['bar_x_m']:+.2f} m from the box; the {e(str(bc['limiting_point']))} "
            f"comes closest)." if ok else
            "With the posture frozen after release, no bar in the bar zone is passed by every "
            "body point (see each point's line): the athlete must still move over the bar.")
    rows = []
    for n, pt in bc["points"].items():
        y, c = pt.get("height_over_bar_m"), pt.get("clearance_m")
        above = "" if y is None or c is None or not ok else f"{c * 100:.0f} cm"
        rows.append(f"<tr><td>{e(n)}</td><td>{'' if y is None else f'{y:.2f} m'}</td>"
                    f"<td>{above}</td><td>{e(pt.get('status', ''))}</td></tr>")
    return ["<h2>Over the bar</h2>", f"<p>{head}</p>",
            "<table class='small'><tr><th>body point</th><th>its height where it crosses the "
            "bar's plane</th><th>above that bar</th><th></th></tr>" + "".join(rows)
            + "</table>"]


def simplifications(run: Run) -> list[str]:
    """The model's simplifications in plain words, for this run's athlete."""
    segs = run.segments
    out = list(SIMPLIFICATIONS)
    loss = getattr(getattr(run.problem, "takeoff", None), "energy_loss", 0.0) or 0.0
    if loss:                                         # [takeoff] energy_loss: the plant loses some
        out[0] = (f"The plant takes {100 * loss:.0f} % of the kinetic energy (as the problem "
                  "file says); no energy is lost in the pole itself or in the athlete's joints, "
                  "so predicted heights are still somewhat optimistic.")
    bc = _frozen_bar(run)
    if bc and bc.get("points"):                      # the report's "Over the bar" section
        out[3] = ("After release the body is followed with its posture frozen (centre of mass in "
                  "free flight, the whole body turning at a constant rate): the bar each body "
                  "point clears is given for that posture; the athlete's own movements over the "
                  "bar are not modelled.")
    if len(segs) <= 2:
        return out
    names = ", ".join(s.name for s in segs)
    out[1] = (f"The athlete is {len(segs)} rigid parts ({names}): both arms straight as one part, "
              "both legs as one; the head rides on the trunk; the feet are pointed in line with "
              "the shanks. No elbow, ankle or spine bending, no turn about the body's long axis.")
    out[4] = ("The athlete's effort is one torque per joint (" + ", ".join(run.joint_names)
              + "). Hip: \"flexing the hip\" (legs towards the chest) or \"extending the hip\"; "
              "knee: \"extending\" or \"flexing the knee\". " + SIMPLIFICATIONS[4].split(". ", 1)[1])
    return out


def report_html(run: Run, baselines: list[Run], rob: dict | None, events: list[dict],
                figs: dict, technique_file: str = "technique.csv", rate: float = 100.0,
                notes=()) -> str:
    """The one-page report of ``run`` (HTML, figures embedded as PNG)."""
    e = html.escape
    h = run.peak_height_m
    pts = run.decathlon_points
    valid = run.valid
    out_txt = ("no valid vault (the closest found)" if run.not_converged
               else run.outcome.replace("_", " "))
    bz = run.bar_zone
    parts = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
             f"<title>Vault report — {e(run.label)}</title>",
             f"<style>{CSS}</style></head><body>"]
    what = {"optimise": "optimised technique", "simulate": "simulated technique",
            "problem": "simulated technique"}.get(run.kind, run.kind)
    parts.append(f"<h1>Pole-vault technique report: {e(run.label)}</h1>")
    created = run.meta.get("created", "")
    parts.append(f"<p class='meta'>{e(what)} · source <code>{e(run.source)}</code>"
                 + (f" · computed {e(created)}" if created else "")
                 + f" · report by vaultopt {e(__version__)} on {time.strftime('%Y-%m-%d')}</p>")
    # headline
    solver = ""
    if run.kind == "optimise":
        conv = run.summary.get("converged")
        st = run.summary.get("status", "")
        solver = (f"<br><span class='small'>optimiser: {'converged' if conv else 'NOT converged'}"
                  f"{' — ' + e(status_words(st)) if st else ''}</span>")
        if run.not_converged:
            solver += f"<br><span class='small bad'>{e(run.not_converged)}</span>"
        rb = run.summary.get("robust")
        if rb:    # the verdict above is the nominal vault's: say whether the profile is robust
            n_ok = rb["n_scenarios"] - len(rb["invalid"])
            cls = "ok" if rb["all_valid"] else "bad"
            solver += (f"<br><span class='small'><span class='{cls}'>"
                       + (f"robust: all {rb['n_scenarios']} scenarios valid" if rb["all_valid"]
                          else f"NOT robust: {n_ok} of {rb['n_scenarios']} scenarios valid "
                               "(the closest profile found)")
                       + "</span> — the verdict above is the vault as planned</span>")
    nv = run.not_verified        # a valid outcome the re-simulation does not confirm
    if nv:
        solver += (f"<br><span class='small bad'>NOT verified: {e(nv)}; the height is the "
                   "re-simulated vault's, not an achieved one</span>")
    bl = run.breaks_limits       # a valid hand-tuned vault beyond the problem's limits
    if bl:
        solver += (f"<br><span class='small bad'>It {e(bl)}: not a vault within the athlete's "
                   "limits</span>")
    verdict = ("valid vault, breaks limits" if bl else "valid vault, not verified" if nv
               else "valid vault") if valid else e(out_txt)
    hv = _fmt(h, ".2f")
    parts.append("<div class='headline'>"
                 f"<div>{'Predicted height' if valid else 'Height reached (not a valid vault)'}"
                 f"<br><span class='big'>{hv} m</span><br>"
                 f"<span class='small'>highest point of the centre of mass above the ground"
                 f"{_bar_words(run)}</span></div>"
                 f"<div>Decathlon points<br><span class='big'>{pts if pts is not None else '—'}"
                 f"</span><br><span class='small'>"
                 + (f"IAAF table for {hv} m, the centre of mass's height (the thesis's "
                    f"measure), not a bar cleared{_bar_points(run)}" if pts is not None
                    else e(f"none: {run.decathlon_points_reason}"))
                 + "</span></div>"
                 f"<div>Verdict<br><span class='big {'ok' if valid and not (nv or bl) else 'bad'}'>"
                 f"{verdict}"
                 "</span><br>"
                 f"<span class='small'>peak at {_fmt(run.peak_x_m, '+.2f')} m (bar zone "
                 f"{num(bz[0], '.2f')} to {num(bz[1], '.2f')} m); release "
                 f"{ms(run.release_time_s)} after "
                 f"take-off</span>{solver}</div></div>")
    # the pole: as bought (its conversion) and, without a valid vault, which pole would work
    parts += pole_paragraphs_html(run.summary)
    # figures
    parts.append("<div class='row figs'>")
    parts.append(f"<div><img alt='vault diagram' src='{_png_data_uri(figs['vault'])}'></div>")
    parts.append(f"<div><img alt='torques' src='{_png_data_uri(figs['torques'])}'></div>")
    parts.append("</div>")
    # changes in words
    intervals = phase_intervals(run, events)
    if baselines:
        b = baselines[0]
        parts.append(f"<h2>What changes against {e(b.label)}</h2><ul>")
        parts += [f"<li>{s}</li>" for s in coach_changes(run, b, intervals)]
        parts.append("</ul>")
        for o in baselines[1:]:
            d = run.peak_height_m - o.peak_height_m
            if math.isfinite(d):
                parts.append(f"<p class='small'>Against {e(o.label)}: "
                             f"{abs(d) * 100:.0f} cm {'higher' if d >= 0 else 'lower'} "
                             f"({o.peak_height_m:.2f} m, {e(o.outcome.replace('_', ' '))}).</p>")
    else:
        why = next((n for n in notes if "hand-tuned" in n), "no baseline to compare with")
        parts.append(f"<h2>Comparison</h2><p>{e(why)}.</p>")
    # events + limits assumed
    parts.append("<div class='row'><div>")
    parts.append("<h2>Phases and events</h2><table><tr><th>event</th><th>time</th>"
                 "<th>CoM height</th><th>chord / L</th></tr>")
    names = {"take-off": "take-off", "max_bend": "maximum pole bend",
             "pole_vertical": "pole vertical", "release": "release", "peak": "peak"}
    for ev in events:
        ts = ev["time_s"]
        parts.append(f"<tr><td>{names.get(ev['event'], ev['event'])}</td>"
                     f"<td>{'not reached' if ts is None else f'{ts * 1000:.0f} ms'}</td>"
                     f"<td>{_with_unit(_fmt(ev.get('com_height_m'), '.2f'), 'm')}</td>"
                     f"<td>{_fmt(ev.get('chord_ratio'), '.3f')}</td></tr>")
    parts.append("</table>")
    pw = {"bend": "pole bends", "recoil": "pole unbends", "past_vertical": "pole past vertical"}
    parts.append("<p class='small'>Phases: " + "; ".join(
        f"{pw[p]} {a * 1000:.0f}–{b_ * 1000:.0f} ms" for p, a, b_ in intervals)
        + f". Torques and angles every {1000 / rate:.0f} ms: <code>{e(technique_file)}</code>."
        "</p>")
    parts.append("</div><div><h2>Limits assumed</h2><ul class='small'>")
    parts += [f"<li>{e(s)}</li>" for s in _limits_items(run)]
    parts.append("</ul></div></div>")
    # robustness, full width: one line per case, the limits it breaks beside it
    parts.append("<h2>How robust is it?</h2>")
    if rob is not None:
        n = rob["nominal"]
        parts.append("<table class='rob'><tr><th>variation (re-simulated)</th><th>height</th>"
                     "<th>change</th><th>result</th><th>limits of the problem (all of them: "
                     "robustness.csv)</th></tr>")
        for k, c in enumerate([dict(n, description="as planned", loss_m=None)] + rob["cases"]):
            ch = ("" if k == 0 else
                  "—" if c["loss_m"] is None else f"{num(-c['loss_m'] * 100, '+.0f')} cm")
            cls = "ok" if _within(c) else "bad"
            broken = limits_words(c) if c.get("limits_broken") is not None else None
            res = c["outcome"].replace("_", " ")
            if broken and c["outcome"] == "valid":
                res = "breaks limits"   # a vault that breaks a limit is not called valid
            if broken:
                more = f"; +{len(broken) - 2} more" if len(broken) > 2 else ""
                lim_txt = f"<span class='bad'>breaks: {e('; '.join(broken[:2]))}{e(more)}</span>"
            else:
                lim_txt = "kept" if broken is not None else "not checked"
            parts.append(f"<tr><td>{e(c['description'])}</td>"
                         f"<td>{_with_unit(_fmt(c['peak_height_m'], '.2f'), 'm')}</td>"
                         f"<td>{ch}</td><td class='{cls}'>{e(res)}</td>"
                         f"<td class='lim'>{lim_txt}</td></tr>")
        parts.append("</table>")
        stated = n.get("stated_peak_height_m")
        extra = ""
        if (stated is not None and n["peak_height_m"] is not None and math.isfinite(stated)
                and abs(stated - n["peak_height_m"]) > 0.005):
            extra = (f" Re-simulated as planned: {n['peak_height_m']:.2f} m (the result states "
                     f"{stated:.2f} m).")
        parts.append(f"<p class='small'>{e(robustness_sentence(rob))}{e(extra)}</p>")
    else:
        parts.append(f"<p>{e(robustness_sentence(rob))}</p>")
    rb = run.summary.get("robust")
    if rb:   # a robust optimum (solve/robust.py): its scenarios beside the plain optimum's
        pl = rb["plain"]
        parts.append("<h2>Robust optimum against the plain optimum</h2>")
        parts.append(f"<p class='small'>One torque profile optimised for the {rb['objective']} "
                     f"height over {rb['n_scenarios']} ways of performing it. Nominal height: "
                     f"robust {_fmt(rb['nominal_height_m'], '.2f')} m, plain "
                     f"{_fmt(pl['nominal_height_m'], '.2f')} m; worst case: robust "
                     f"{_fmt(rb['worst_height_m'], '.2f')} m, plain "
                     f"{_fmt(pl['worst_height_m'], '.2f')} m. Valid vaults within every limit: "
                     f"robust {rb['n_scenarios'] - len(rb['invalid'])}, plain "
                     f"{rb['n_scenarios'] - len(pl['invalid'])} of {rb['n_scenarios']}.</p>")
        parts.append("<table class='rob'><tr><th>scenario (re-simulated)</th><th>robust</th>"
                     "<th>result</th><th>plain</th><th>result</th></tr>")
        for c, hr, wr, hp, wp in robust_rows(rb):
            parts.append(f"<tr><td>{e(c)}</td><td>{_with_unit(_fmt(hr, '.2f'), 'm')}</td>"
                         f"<td class='lim {'ok' if wr == 'valid' else 'bad'}'>{e(wr)}</td>"
                         f"<td>{_with_unit(_fmt(hp, '.2f'), 'm')}</td>"
                         f"<td class='lim {'ok' if wp == 'valid' else 'bad'}'>{e(wp)}</td></tr>")
        parts.append("</table>")
        if rb.get("message"):
            parts.append(f"<p class='small'>{e(rb['message'])}</p>")
    if "pole_envelope" in figs:                      # the pole's load envelope (docs/pole.md)
        parts.append(envelope_section_html(run, figs["pole_envelope"]))
    parts += clearance_html(run)
    if "spring" in figs:                             # the spring at the bottom (thesis ch. 7)
        sm = run.summary
        parts.append("<h2>The spring at the bottom of the pole</h2>")
        keys = ("min_spring_length_m", "max_spring_compression_m",
                "max_spring_compression_time_s", "max_spring_energy_J",
                "spring_energy_share_at_max_E_pole")
        if all(isinstance(sm.get(k), (int, float)) and math.isfinite(sm[k]) for k in keys):
            parts.append(
                f"<p class='small'>Shortest spring {_fmt(sm['min_spring_length_m'], '.2f')} m "
                f"(compressed {_fmt(sm['max_spring_compression_m'], '.2f')} m at "
                f"{sm['max_spring_compression_time_s'] * 1000:.0f} ms); it stores up to "
                f"{_fmt(sm['max_spring_energy_J'], '.0f')} J, "
                f"{_fmt(100 * sm['spring_energy_share_at_max_E_pole'], '.0f')} % of the pole's "
                "strain energy at its peak.</p>")
        parts.append(f"<div><img alt='spring' src='{_png_data_uri(figs['spring'])}'></div>")
    # simplifications, two columns
    parts.append("<h2>What the model leaves out</h2><ul class='small cols'>")
    parts += [f"<li>{e(s)}</li>" for s in simplifications(run)]
    parts.append("</ul>")
    other_notes = [n for n in notes if "hand-tuned" not in n or baselines]
    if other_notes:
        parts.append("<p class='small'>Notes: " + e("; ".join(other_notes)) + "</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
