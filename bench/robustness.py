"""Robustness suite of the optimiser: variants of the reference problem, each from its default guess.

    python bench/robustness.py [--quick] [--csv bench/robustness_results.csv] [--only NAME ...]
                               [--free-pole] [--check-finer N] [--time-limit S]

Every problem is problems/reijne2016.toml with one or a few changes (fixed list below, in this
order; ``--quick`` runs the 5 marked Q). Each is optimised by ``vaultopt.optimise`` from its default
initial guess: the problem's hand-tuned torque profile simulated, whatever its outcome.

Changes:
  mass:      segment masses times a factor, the inertias scaled with the mass (same shape);
  speed:     take-off speed of the arms' CoM set to a value, the direction kept;
  angle:     take-off velocity direction (atan2(vy, -vx)) shifted, the speed kept;
  stiffness: pole bending stiffness times a factor;
  athlete:   perturbed athletes given absolutely (arms_kg, body_kg, body_inertia, vx): the light,
             slow athlete of issue 10 (arms 19 kg, body 46 kg with 5.2 kg m^2, vx = -8.6 m/s)
             and its two halves (light only, slow only).
The take-off position and angles are unchanged (the take-off chord is the reference's).

Reported per problem: converged (Ipopt success), verified (re-simulated peak height within
optimisation.verify_tolerance of the collocation's), heights, outcome of the re-simulation,
Ipopt status and iterations, wall time, the hand-tuned vault's outcome, plausibility flags and the
message (violated limits in words) of failures; for a problem not solved, the verdict: the meshes
tried, the least violation on each and on the finest, why the search stopped (no longer
shrinking: "infeasible"; mesh cap or time limit while still shrinking: "undecided"), the largest
misses and the least-work threshold; the totals "N of M converge and verify".
``--check-finer N``: every problem not solved is solved once more on N uniform intervals
(from its default guess, no time limit, no mesh escalation): the check that no problem is
declared infeasible that a finer mesh solves.
``--free-pole``: the same problems with the pole chosen by the optimiser as a coach would
(free = stiffness, length; stiffness 1800-3600 N m^2, length 4.3-5.2 m), written to
bench/robustness_results_free_pole.csv.
Written to a CSV (one row per problem) as well: bench/robustness_results.csv for the full suite,
bench/robustness_results_quick.csv for --quick / --only (so a quick run keeps the full results).
"""
from __future__ import annotations

import argparse
import csv
import math
import time

import _common as C
from bench_optimise import plausibility

from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import conclusive, optimise
from vaultopt.problem import load_problem, problem_from_dict

#: (name, quick?, changes): changes = dict(mass_arms=f, mass_body=f, speed=m/s, angle=rad shift,
#: stiffness=f)
SUITE = [
    ("reference", True, {}),
    ("mass_arms+15", False, dict(mass_arms=1.15)),
    ("mass_arms-15", False, dict(mass_arms=0.85)),
    ("mass_body+15", False, dict(mass_body=1.15)),
    ("mass_body-15", False, dict(mass_body=0.85)),
    ("mass_all+15", True, dict(mass_arms=1.15, mass_body=1.15)),
    ("mass_all-15", False, dict(mass_arms=0.85, mass_body=0.85)),
    ("speed_8.0", True, dict(speed=8.0)),
    ("speed_8.5", False, dict(speed=8.5)),
    ("speed_9.5", False, dict(speed=9.5)),
    ("speed_10.0", False, dict(speed=10.0)),
    ("angle+0.05", True, dict(angle=0.05)),
    ("angle+0.025", False, dict(angle=0.025)),
    ("angle-0.025", False, dict(angle=-0.025)),
    ("angle-0.05", False, dict(angle=-0.05)),
    ("stiffness+20", False, dict(stiffness=1.20)),
    ("stiffness+10", False, dict(stiffness=1.10)),
    ("stiffness-10", False, dict(stiffness=0.90)),
    ("stiffness-20", True, dict(stiffness=0.80)),
    ("heavy_fast_stiff", False, dict(mass_arms=1.15, mass_body=1.15, speed=10.0, stiffness=1.20)),
    ("light_slow_soft", False, dict(mass_arms=0.85, mass_body=0.85, speed=8.0, stiffness=0.80)),
    ("heavy_slow_flat", False, dict(mass_arms=1.10, mass_body=1.10, speed=8.5, angle=-0.05)),
    ("light_slow", False, dict(arms_kg=19.0, body_kg=46.0, body_inertia=5.2, vx=-8.6)),
    ("light", False, dict(arms_kg=19.0, body_kg=46.0, body_inertia=5.2)),
    ("slow", False, dict(vx=-8.6)),
]

CSV_FIELDS = ["name", "changes", "converged", "verified", "height_m", "resim_height_m",
              "difference_cm", "outcome", "status", "iterations", "meshes", "wall_s", "build_s",
              "solve_s", "solved", "hand_outcome", "hand_height_m", "release_time_s",
              "stiffness_Nm2", "length_m",
              "speed_mps", "angle_rad", "mass_kg", "P1_peak_W", "P2_peak_W", "work_fraction",
              "max_abs_dbeta_radps", "verdict", "verdict_meshes", "least_violation",
              "least_violation_finest", "verdict_stopped", "misses", "least_work_fraction",
              "cap", "finer_mesh", "finer_converged", "finer_height_m", "finer_wall_s",
              "finer_least_violation", "flags", "message"]


def variant(base: dict, changes: dict):
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    d["athlete"] = {"segments": [dict(s) for s in base["athlete"]["segments"]]}
    d["takeoff"] = dict(base["takeoff"])
    d["pole"] = dict(base["pole"])
    for key, idx in (("mass_arms", 0), ("mass_body", 1)):
        if key in changes:
            s = d["athlete"]["segments"][idx]
            s["mass"] = s["mass"] * changes[key]
            s["inertia"] = s["inertia"] * changes[key]
    t = d["takeoff"]
    speed, angle = math.hypot(t["vx"], t["vy"]), math.atan2(t["vy"], -t["vx"])
    speed = changes.get("speed", speed)
    angle = angle + changes.get("angle", 0.0)
    t["vx"], t["vy"] = -speed * math.cos(angle), speed * math.sin(angle)
    if "stiffness" in changes:
        d["pole"]["stiffness"] = d["pole"]["stiffness"] * changes["stiffness"]
    segs = d["athlete"]["segments"]
    if "arms_kg" in changes:
        segs[0]["mass"] = changes["arms_kg"]
    if "body_kg" in changes:
        segs[1]["mass"] = changes["body_kg"]
    if "body_inertia" in changes:
        segs[1]["inertia"] = changes["body_inertia"]
    if "vx" in changes:
        t["vx"] = changes["vx"]
    return d


FREE_POLE = dict(free=["stiffness", "length"], stiffness_bounds=[1800.0, 3600.0],
                 length_bounds=[4.3, 5.2])


def describe(changes):
    return "; ".join(f"{k}={v}" for k, v in changes.items()) or "none"


def verdict_fields(res) -> dict:
    """The verdict of a problem not solved: meshes, least violations, why it stopped."""
    st = res.stats
    v = st.get("verdict") or {}
    solved = st.get("solved")
    if res.converged:
        kind = "solved"
    elif solved == "infeasible":
        kind = "infeasible" if conclusive(v) else "undecided"
    else:
        kind = f"failed ({st.get('cap') or st['status']})"
    lv = v.get("least_violation", [])
    lw = v.get("least_work") or {}
    return dict(verdict=kind, verdict_meshes=" ".join(str(n) for n in v.get("meshes", [])),
                least_violation=" ".join(f"{x:.3g}" for x in lv),
                least_violation_finest=lv[-1] if lv else "", verdict_stopped=v.get("stopped", ""),
                misses="; ".join(v.get("misses", [])),
                least_work_fraction=lw.get("fraction", ""), cap=st.get("cap") or "")


def check_finer(problem, n, log):
    """The problem once more on n uniform intervals, no time limit, no escalation."""
    d = problem.to_dict()
    d["optimisation"].update(mesh_intervals=n, verdict_max_mesh=n, time_limit=3600.0,
                             max_iter=3000)
    p = problem_from_dict(d, path=str(C.REF))
    t0 = time.perf_counter()
    r = optimise(p, diagnose=False)
    lv = (r.stats.get("verdict") or {}).get("least_violation", [])
    out = dict(finer_mesh=n, finer_converged=bool(r.valid), finer_height_m=r.peak_height_m,
               finer_wall_s=time.perf_counter() - t0, finer_least_violation=lv[-1] if lv else "")
    log(f"       on {n} intervals: valid {out['finer_converged']}, height "
        f"{r.peak_height_m:.4f} m, {out['finer_wall_s']:.0f} s"
        + (f", least violation {lv[-1]:.3g}" if lv else ""))
    return out


def run_one(name, changes, base, log, init=None, free_pole=False, time_limit=None):
    d = variant(base, changes)
    d["name"] = f"reijne2016_{name}"
    if free_pole:
        d["optimisation"] = dict(d.get("optimisation", {}), **FREE_POLE)
    problem = problem_from_dict(d, path=str(C.REF))
    hand = wf.simulate_problem(problem)
    t0 = time.perf_counter()
    try:
        res = optimise(problem, init=init, time_limit=time_limit)
    except Exception as e:  # report, do not stop the suite
        return dict(name=name, changes=describe(changes), converged=False, verified=False,
                    outcome="exception", status=type(e).__name__, message=str(e),
                    wall_s=time.perf_counter() - t0, hand_outcome=hand.outcome,
                    hand_height_m=hand.summary["peak_height_m"], flags="")
    wall = time.perf_counter() - t0
    st = res.stats
    h = st["history"]
    p = plausibility(res, problem)
    rh = res.resimulated_peak_height_m
    return dict(verdict_fields(res), problem=problem, name=name, changes=describe(changes),
                converged=bool(res.converged),
                verified=bool(st["verified"]), height_m=res.peak_height_m, resim_height_m=rh,
                difference_cm=100 * abs(res.peak_height_m - rh) if math.isfinite(rh) else float("nan"),
                outcome=res.sim.outcome, status=st["status"], iterations=st["iterations"],
                meshes=" ".join(str(x["mesh_intervals"]) for x in h), wall_s=wall,
                build_s=sum(x["build_time_s"] for x in h), solve_s=sum(x["solve_time_s"] for x in h),
                hand_outcome=hand.outcome, hand_height_m=hand.summary["peak_height_m"],
                release_time_s=res.T, stiffness_Nm2=res.pole.stiffness,
                length_m=res.pole.length, solved=st.get("solved", ""),
                speed_mps=problem.takeoff.speed, angle_rad=problem.takeoff.angle,
                mass_kg=problem.athlete.mass, P1_peak_W=p["P1_peak_W"], P2_peak_W=p["P2_peak_W"],
                work_fraction=p["work_fraction"], max_abs_dbeta_radps=p["max_abs_dbeta"],
                flags="; ".join(p["flags"]),
                message=res.message + ("" if not res.violations else
                                       " | violations: " + "; ".join(res.violations)))


def fmt(v, spec):
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 5 problems marked quick")
    ap.add_argument("--only", nargs="*", help="run only these names")
    ap.add_argument("--init-reference", action="store_true",
                    help="diagnostic: start every problem from the reference problem's optimum "
                    "(optimise(init=...)) instead of its default guess")
    ap.add_argument("--csv", default=None, help="default bench/robustness_results.csv "
                    "(bench/robustness_results_quick.csv with --quick or --only)")
    ap.add_argument("--free-pole", action="store_true",
                    help="let the optimiser choose the pole (stiffness 1800-3600 N m^2, length "
                    "4.3-5.2 m) in every problem")
    ap.add_argument("--check-finer", type=int, metavar="N", default=None,
                    help="solve every problem not solved once more on N intervals")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="instead of optimisation.time_limit (60 s)")
    a = ap.parse_args(argv)
    if a.csv is None:
        a.csv = str(C.BENCH / ("robustness_results_free_pole.csv" if a.free_pole
                               else "robustness_results_init_reference.csv" if a.init_reference
                               else "robustness_results_quick.csv" if (a.quick or a.only)
                               else "robustness_results.csv"))
    log = lambda *x: print(*x, flush=True)
    base = load_problem(C.REF).to_dict()
    suite = [(n, ch) for n, q, ch in SUITE if (q or not a.quick) and (not a.only or n in a.only)]
    log(C.machine_line())
    log(C.versions_line())
    log(f"robustness suite: {len(suite)} problems derived from {C.REF.name}")
    init = None
    if a.init_reference:
        ref = optimise(load_problem(C.REF))
        init = (ref.sim.columns, ref.profile, ref.T)
        log(f"initial guess of every problem: the reference optimum ({ref.peak_height_m:.4f} m, "
            f"release {ref.T:.3f} s)")
    rows = []
    t_all = time.perf_counter()
    for k, (name, ch) in enumerate(suite):
        r = run_one(name, ch, base, log, init=init, free_pole=a.free_pole,
                    time_limit=a.time_limit)
        rows.append(r)
        log(f"[{k + 1:2d}/{len(suite)}] {name:<17} conv {str(r['converged']):<5} ver "
            f"{str(r['verified']):<5} h {fmt(r.get('height_m'), '.4f')} resim "
            f"{fmt(r.get('resim_height_m'), '.4f')} {r['outcome']:<22} {r['status']:<26} "
            f"it {fmt(r.get('iterations'), 'd'):>4} {fmt(r['wall_s'], '.1f'):>5} s "
            f"(hand: {r['hand_outcome']})"
            + (f"\n       verdict: {r['verdict']}, meshes {r['verdict_meshes']}, least "
               f"violation {r['least_violation']} ({r['verdict_stopped']}); {r['misses']}; "
               f"least work {fmt(r['least_work_fraction'], '.4f')}"
               if r.get("verdict") not in (None, "solved") else "")
            + (f"\n       message: {r['message']}" if r.get("message") else "")
            + (f"\n       flags: {r['flags']}" if r.get("flags") else ""))
        if a.check_finer and r.get("verdict") not in (None, "solved") and "problem" in r:
            r.update(check_finer(r["problem"], a.check_finer, log))
    ok = [r for r in rows if r["converged"] and r["verified"]]
    valid = [r for r in ok if r["outcome"] == "valid"]
    log("")
    infeasible = [r for r in rows if r.get("verdict") == "infeasible"]
    undecided = [r for r in rows if r.get("verdict") == "undecided"]
    log(f"{len(ok)} of {len(rows)} converge and verify ({len(valid)} of them re-simulate as a "
        f"valid vault); {len(infeasible)} infeasible (least violation no longer shrinking with "
        f"the mesh), {len(undecided)} undecided (still shrinking at the mesh cap or time "
        f"limit); the closest vault reported; total {time.perf_counter() - t_all:.0f} s")
    if a.check_finer:
        wrong = [r for r in rows if r.get("finer_converged")]
        log(f"check on {a.check_finer} intervals: {len(wrong)} of the problems not solved "
            "are solved there" + (": " + ", ".join(r["name"] for r in wrong) if wrong else ""))
    bad = [r for r in rows if not (r["converged"] and r["verified"])]
    for r in bad:
        log(f"  FAILED {r['name']}: {r['status']}, {r['outcome']}: {r.get('message', '')}")
    flagged = [r for r in rows if r.get("flags")]
    for r in flagged:
        log(f"  flagged {r['name']}: {r['flags']}")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: r.get(k, "") for k in CSV_FIELDS})
        log(f"written {a.csv}")
    return rows


if __name__ == "__main__":
    main()
