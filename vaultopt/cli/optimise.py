"""`vaultopt optimise`: parsing and printing; the work is in optimise.py / workflows.py."""
from __future__ import annotations

import logging
import sys
from pathlib import Path

from vaultopt.cli.errors import UserError
from vaultopt.model.takeoff import speed_angle
from vaultopt.problem.parse import load_problem
from vaultopt.reporting.text import clearance_words
from vaultopt.results.store import check_out_dir
from vaultopt.reporting.text import plant_words
from vaultopt.results.writing import init_from_result, plant_dict, write_optimisation
from vaultopt.solve.optimise import conclusive, optimise, stop_words
from vaultopt.solve.robust import optimise_robust, outcome_words
from vaultopt.solve.pole_choice import suggest_pole, wants_pole_choice
from vaultopt.solve.simulate import OUTCOMES


def register(add):
    s = add("optimise", "optimal torques (and pole / take-off if free) by direct collocation")
    s.add_argument("problem", help="problem file (TOML)")
    s.add_argument("--out", metavar="DIR", help="output directory (default results/<name>/)")
    s.add_argument("--init", metavar="DIR", help="warm start from an earlier result directory")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="stop after this wall-clock time and report the closest vault found "
                   "(default: optimisation.time_limit of the problem, 60 s)")
    s.add_argument("--max-iter", type=int, metavar="N",
                   help="Ipopt iterations per solve (default: optimisation.max_iter, 500)")
    s.add_argument("--robust", action="store_true",
                   help="one profile that stays a valid vault when performed a little "
                   "differently: the scenarios of [optimisation.robust] (default: torques "
                   "-/+5 %%, the profile 20 ms earlier and later; docs/optimisation.md)")
    s.set_defaults(func=cmd_optimise)


def cmd_optimise(a) -> int:
    prob = load_problem(a.problem)
    out = Path(a.out) if a.out else Path("results") / prob.name
    check_out_dir(out, a.force, inputs=[*prob.input_files, a.init])
    if a.time_limit is not None and not a.time_limit > 0:
        raise UserError(f"--time-limit: must be > 0 (got {a.time_limit:g})")
    if a.max_iter is not None and a.max_iter < 1:
        raise UserError(f"--max-iter: must be >= 1 (got {a.max_iter})")
    init = init_from_result(a.init, prob) if a.init else None
    if not a.quiet:   # the optimiser's progress lines (logging, vaultopt.solve.optimise)
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    progress = None if a.quiet else (
        lambda it, h, inf: print(f"  iteration {it:4d}  height {h:7.3f} m  "
                                 f"infeasibility {inf:.1e}", flush=True))
    # a signal stops the run at once (Ipopt and IDAS included; cli.main handles it) and
    # nothing is written
    if a.robust or prob.optimisation.robust is not None:
        res = optimise_robust(prob, init=init, progress=progress, time_limit=a.time_limit,
                              max_iter=a.max_iter)
    else:
        res = optimise(prob, init=init, progress=progress, time_limit=a.time_limit,
                       max_iter=a.max_iter)
        if wants_pole_choice(prob, res):   # no valid vault: which pole near this one would work
            res.pole_suggestion = suggest_pole(prob, init=init, progress=progress,
                                               time_limit=a.time_limit, max_iter=a.max_iter)
    write_optimisation(prob, res, out, force=a.force, argv=sys.argv)
    for line in summary_lines(prob, res):
        print(line)
    print(f"wrote {out}/ (solution.json, trajectory.csv, torques.csv)")
    return 0 if res.converged else 1


def infeasible_words(stats: dict, verdict_max_mesh=None) -> str:
    """The headline's words for an infeasible verdict: "no vault meets every limit" only when
    the verdict is conclusive (``optimise.conclusive``); otherwise that none was found and what
    stopped the search before it was proven (``optimise.stop_words``)."""
    v = stats.get("verdict")
    if conclusive(v):
        return "no vault meets every limit"
    stop = (v or {}).get("stopped", "")
    limit = stats.get("time_limit_s", float("nan"))
    why = f"stopped by {stop_words(stop, limit, verdict_max_mesh)}" if stop else ""
    return "none found, NOT PROVEN that none exists" + (f": {why}" if why else "")


def summary_lines(prob, res) -> list:
    """What the terminal says about a result. A height is headlined only for a valid vault
    (every limit met, the re-simulation a valid vault); otherwise "NO VALID VAULT" and the
    closest vault's numbers, labelled as such."""
    s, st = res.sim.summary, res.stats
    rh = s["peak_height_m"]
    resim = f"{rh:.3f} m" if rh == rh else "not available"
    lines = []
    if res.valid:
        state = ("converged" if st.get("verified") else
                 "converged, NOT VERIFIED by the re-simulation")
        lines.append(f"{state} ({res.status}); optimal peak CoM height {res.peak_height_m:.3f} m "
                     f"(re-simulated {resim}) at x = {res.peak_x_m:+.3f} m, release "
                     f"{res.T:.3f} s, {s['decathlon_points']} decathlon points")
        what = ""
    else:
        cap = st.get("cap")
        if st.get("solved") == "infeasible":
            why = infeasible_words(st, prob.optimisation.verdict_max_mesh)
        elif cap == "time":
            why = f"time limit of {st['time_limit_s']:g} s reached before a verdict"
        elif cap == "iterations":
            why = f"iteration limit of {st['max_iter']} per solve reached before a verdict"
        elif res.converged:
            why = f"the re-simulated vault is {res.sim.outcome}"
        else:
            why = f"not converged: {res.status}"
        lines.append(f"NO VALID VAULT ({why})")
        lines.append(f"closest vault found (not valid; re-simulated: {res.sim.outcome}, "
                     f"{OUTCOMES.get(res.sim.outcome, res.sim.reason)}): peak CoM height "
                     f"{res.peak_height_m:.3f} m in the optimiser, re-simulated {resim}, "
                     f"release {res.T:.3f} s")
        what = "closest vault: "
    names = s.get("joint_names") or ["wrist", "shoulder"]
    work = ", ".join(f"{n} {s[f'W{k}_pos_J']:.0f} J" for k, n in enumerate(names, 1))
    power = " / ".join(f"{s[f'P{k}_peak_W']:.0f} W" for k in range(1, len(names) + 1))
    lines.append(f"{what}work: {work} positive; peak power {power}; min "
                 f"chord {s['min_chord_ratio']:.3f} L; peak Rn {s['max_Rn_N']:.0f} N")
    if s.get("bar_clearance"):
        lines.append(clearance_words(s["bar_clearance"]))
    free = prob.optimisation.free
    if "stiffness" in free or "length" in free:
        lines.append(f"{what or 'chosen '}pole: stiffness {res.pole.stiffness:.0f} N m^2, "
                     f"length {res.pole.length:.3f} m")
    sp = res.pole.spring
    if sp is not None:
        chosen = "chosen " if {"spring.stiffness", "spring.length"} & set(free) else ""
        lines.append(f"{what or chosen}spring ({sp.placement}): stiffness {sp.stiffness:.0f} N/m, "
                     f"length {sp.length:.3f} m; shortest "
                     f"{s.get('min_spring_length_m', float('nan')):.3f} m (travel "
                     f"{s.get('max_spring_compression_m', float('nan')):.3f} m), energy up to "
                     f"{s.get('max_spring_energy_J', float('nan')):.0f} J")
    if "speed" in free or "angle" in free:
        nq = len(res.x0) // 2
        sp, an = speed_angle(res.x0[nq], res.x0[nq + 1])
        lines.append(f"{what or 'chosen '}take-off: speed {sp:.2f} m/s, angle {an:.3f} rad")
    if prob.pole_catalogue is not None:     # the pole as bought, converted (docs/pole.md)
        lines.append(f"pole as bought: {prob.pole_catalogue.words()}")
    sug = getattr(res, "pole_suggestion", None)
    if sug is not None:                     # solve/pole_choice.py
        lines.append(f"pole choice (solved again with the pole free, "
                     f"{sug['wall_time_s']:.1f} s): {sug['text']}")
    plant = plant_words(plant_dict(prob, res.x0), prob.athlete.mass)
    if plant:
        lines.append(plant)
    n = len(st.get("solves", []))
    lines.append(f"solver: {st['iterations']} iterations in {n} solve{'' if n == 1 else 's'}, "
                 f"{st['wall_time_s']:.1f} s, mesh {st['mesh_intervals']} x {st['degree']}")
    if getattr(res, "robust", None) is not None:
        lines += robust_lines(res.robust)
    if res.message:
        lines.append(f"note: {res.message}")
    return lines


def _m(v) -> str:
    return "  --  " if v is None else f"{v:.3f}"


def robust_lines(rb: dict) -> list:
    """The robust optimum's scenarios beside the plain optimum's, re-simulated."""
    pl = rb["plain"]
    lines = [f"robust optimum ({rb['objective']} over {rb['n_scenarios']} scenarios): nominal "
             f"{_m(rb['nominal_height_m'])} m, worst case {_m(rb['worst_height_m'])} m"
             + (f" ({rb['worst_case']})" if rb["worst_case"] else "")
             + ("; every scenario a valid vault" if rb["all_valid"] else
                f"; NOT valid: {', '.join(rb['invalid'])}"),
             f"plain optimum: nominal {_m(pl['nominal_height_m'])} m, worst case "
             f"{_m(pl['worst_height_m'])} m"
             + (f" ({pl['worst_case']})" if pl["worst_case"] else "")
             + (f"; NOT valid: {', '.join(pl['invalid'])}" if pl["invalid"] else ""),
             f"  {'scenario':<16}{'robust (m)':>11}  {'plain (m)':>10}  robust / plain"]
    for r, p in zip(rb["scenarios"], pl["scenarios"]):
        lines.append(f"  {r['case']:<16}{_m(r['resimulated_peak_height_m']):>11}  "
                     f"{_m(p['resimulated_peak_height_m']):>10}  {outcome_words(r)} / "
                     f"{outcome_words(p)}")
    return lines
