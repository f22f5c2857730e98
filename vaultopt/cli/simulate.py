"""`vaultopt simulate` and `vaultopt pole`: parsing and printing; the work is in
vaultopt.solve (simulation, pole calculator) and vaultopt.results (the result directory)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from vaultopt.cli.errors import UserError
from vaultopt.model.pole import SPRING_PLACEMENTS, Spring
from vaultopt.problem.parse import load_problem
from vaultopt.problem.torques_csv import load_torques_csv
from vaultopt.reporting.text import clearance_words, counted, plant_words
from vaultopt.results.store import check_out_dir, dumps_json
from vaultopt.results.writing import (check_torques_origin, replay, simulation_summary,
                                      write_simulation)
from vaultopt.solve.workflows import pole_calculator, simulate_problem


def _fmt_summary(s: dict) -> str:
    lines = [f"outcome: {s['outcome']} — {s.get('outcome_reason', '')}"]
    broken = s.get("limits_broken") or []
    if broken:   # a "valid" vault beyond the athlete's limits must not read as one within them
        lines.append(f"{'but it' if s['outcome'] == 'valid' else 'it also'} breaks "
                     f"{counted(len(broken), 'limit')} of the problem: " + "; ".join(broken))
    if s.get("released"):
        lines.append(f"release at t = {s['release_time_s']:.3f} s; peak CoM height "
                     f"{s['peak_height_m']:.3f} m above ground at x = {s['peak_x_m']:+.3f} m "
                     f"({'in' if s['in_bar_zone'] else 'outside'} the bar zone); "
                     + (f"decathlon points {s['decathlon_points']}"
                        if s.get("decathlon_points") is not None else "no decathlon points"))
        lines.append(f"thesis arms-CoM height {s['peak_height_arms_m']:.3f} m; energy efficiency "
                     f"{s['efficiency_ratio']:.3f}")
    else:
        lines.append(f"stopped at t = {s['release_time_s']:.3f} s")
    lines.append(f"min chord {s['min_chord_ratio']:.3f} L; peak Rn {s['max_Rn_N']:.0f} N; "
                 f"largest bending moment {s['max_bending_moment_Nm']:.0f} N m")
    names = s.get("joint_names") or ["wrist", "shoulder"]
    work = ", ".join(f"{n} {s[f'W{k}_net_J']:.0f} J net / {s[f'W{k}_pos_J']:.0f} J positive"
                     for k, n in enumerate(names, 1))
    lines.append(f"work: {work}; energy balance error {s['energy_balance_max_abs_J']:.2e} J")
    if s.get("bar_clearance"):
        lines.append(clearance_words(s["bar_clearance"]))
    if plant_words(s.get("plant")):
        lines.append(plant_words(s.get("plant")))
    if "min_spring_length_m" in s:   # the spring at the bottom of the pole
        lmin = (s.get("pole") or {}).get("spring_min_length_m")
        lines.append(f"spring: shortest {s['min_spring_length_m']:.3f} m (compressed "
                     f"{s['max_spring_compression_m']:.3f} m at t = "
                     f"{s['max_spring_compression_time_s']:.3f} s), energy up to "
                     f"{s['max_spring_energy_J']:.0f} J"
                     + (f"; BELOW its bottoming-out length {lmin:g} m: a real spring would have "
                        "closed (the model's spring is linear; docs/pole.md)"
                        if lmin is not None and s["min_spring_length_m"] < lmin else ""))
    if "compiled unavailable" in s.get("integrator", ""):
        lines.append(f"note: {s['integrator']}")
    return "\n".join(lines)


def cmd_simulate(a) -> int:
    src = Path(a.problem)
    inputs = []
    if src.is_dir():   # a result directory: its own problem (and release time) replayed
        prob, torques = replay(src)
        inputs.append(src)
    else:
        prob, torques = load_problem(src), None
    if a.torques:
        torques = load_torques_csv(a.torques, prob.n_joints)
        check_torques_origin(prob, a.torques)
        inputs.append(a.torques)
    out = Path(a.out) if a.out else Path("results") / f"{prob.name}-simulation"
    check_out_dir(out, a.force, inputs=[*prob.input_files, *inputs])
    if torques is None and prob.torques is None:
        print("vaultopt simulate: warning: no [torques] in the problem and no --torques: "
              "simulating zero joint torques", file=sys.stderr)
    if src.is_dir():
        how = (f"released at t = {prob.simulation.release_time:.3f} s as optimised"
               if prob.simulation.release_time is not None else "with its torques.csv")
        print(f"replaying {src}/ ({Path(prob.path).name}, {how})")
    sim = simulate_problem(prob, torques)
    write_simulation(prob, sim, out, force=a.force, argv=sys.argv, torques=torques,
                     inputs=inputs)
    if prob.pole_catalogue is not None:     # the pole as bought, converted (docs/pole.md)
        print(f"pole as bought: {prob.pole_catalogue.words()}")
    print(_fmt_summary(simulation_summary(prob, sim)))
    print(f"wrote {out}/ (trajectory.csv, summary.json)")
    return 0


def cmd_pole(a) -> int:
    for name in ("stiffness", "length", "chord"):
        if getattr(a, name) <= 0:
            raise UserError(f"--{name}: must be > 0 (got {getattr(a, name)})")
    if a.axial_stiffness is not None and a.axial_stiffness <= 0:
        raise UserError(f"--axial-stiffness: must be > 0 (got {a.axial_stiffness})")
    spring, placement = None, a.spring_placement or "inserted"
    if a.spring_stiffness is not None or a.spring_length is not None:
        if a.spring_stiffness is None or a.spring_length is None:
            raise UserError("--spring-stiffness and --spring-length: give both (a spring needs "
                            "its stiffness K in N/m and its uncompressed length l0 in m)")
        for name in ("spring_stiffness", "spring_length"):
            v = getattr(a, name)
            if not (v > 0 and math.isfinite(v)):
                raise UserError(f"--{name.replace('_', '-')}: must be > 0 (got {v})")
        if placement == "inserted" and not a.spring_length < a.length:
            raise UserError(f"--spring-length: an inserted spring must be shorter than the pole "
                            f"(--length {a.length:g} m, got {a.spring_length:g} m); use "
                            "--spring-placement added to put it below the pole")
        spring = Spring(a.spring_stiffness, a.spring_length, placement)
    elif a.spring_placement is not None:
        raise UserError("--spring-placement: needs --spring-stiffness and --spring-length")
    r = pole_calculator(a.stiffness, a.length, a.chord, a.moment, a.axial_stiffness, spring)
    if a.json:
        print(dumps_json(r), end="")
    else:
        print(f"pole B = {a.stiffness:g} N m^2, L = {a.length:g} m, chord {a.chord:g} m "
              f"({r['chord_ratio']:.4f} L), end moment {a.moment:g} N m")
        if spring is not None:
            print(f"  spring K = {spring.stiffness:g} N/m, l0 = {spring.length:g} m, "
                  f"{spring.placement} (bending part {r['bending_length_m']:g} m; chord ratio of "
                  "the total length)")
        if r["ok"] and spring is not None:
            print(f"  spring length    {r['spring_length_m']:10.3f} m (compressed "
                  f"{r['spring_compression_m']:.3f} m, energy {r['spring_energy_J']:.2f} J"
                  + ("; below zero: it would have bottomed out" if r["spring_length_m"] < 0
                     else "") + ")")
        if r["ok"]:
            print(f"  normal force     {r['normal_force_N']:10.2f} N")
            print(f"  tangential force {r['tangential_force_N']:10.2f} N")
            print(f"  total force      {r['total_force_N']:10.2f} N")
            print(f"  strain energy    {r['strain_energy_J']:10.2f} J"
                  + (" (pole + spring)" if spring is not None else ""))
            print(f"  largest bending  {r['max_bending_moment_Nm']:10.2f} N m at s = "
                  f"{r['max_bending_at_s_m']:.2f} m")
            print(f"  max deflection   {r['max_deflection_m']:10.3f} m at s = "
                  f"{r['max_deflection_at_s_m']:.2f} m")
            print(f"  (Euler load {r['euler_load_N']:.1f} N)")
        else:
            print(f"  no compressive solution: {r['message']}")
    return 0 if r["ok"] else 1


def register(add):
    s = add("simulate", "forward-simulate a problem's torque profile (or a torques CSV), or "
                        "replay a result directory")
    s.add_argument("problem", metavar="PROBLEM", help="problem file (TOML), or a result "
                   "directory of optimise / simulate to replay with its own pole, take-off, "
                   "torques and release time")
    s.add_argument("--torques", metavar="CSV", help="torque profile, columns time_s,M1_Nm,M2_Nm")
    s.add_argument("--out", metavar="DIR", help="output directory "
                   "(default results/<name>-simulation)")
    s.add_argument("--force", action="store_true", help="replace an existing result directory "
                   "that vaultopt wrote (never an input, a file or the current directory)")
    s.set_defaults(func=cmd_simulate)

    s = add("pole", "pole calculator: forces and energy of the elastica at a chord and moment")
    s.add_argument("--stiffness", type=float, required=True, help="bending stiffness B (N m^2)")
    s.add_argument("--length", type=float, required=True, help="pole length L (m)")
    s.add_argument("--chord", type=float, required=True, help="chord l, box to hands (m)")
    s.add_argument("--moment", type=float, default=0.0,
                   help="end moment M1 at the hands (N m, positive clockwise: bends further)")
    s.add_argument("--axial-stiffness", type=float, default=None, help="EA in series (N)")
    s.add_argument("--spring-stiffness", type=float, default=None, metavar="K",
                   help="spring at the bottom of the pole, along the chord (thesis ch. 7): "
                        "stiffness K (N/m)")
    s.add_argument("--spring-length", type=float, default=None, metavar="L0",
                   help="uncompressed spring length l0 (m)")
    s.add_argument("--spring-placement", choices=SPRING_PLACEMENTS, default=None,
                   help="inserted: part of --length (only L - l0 bends; the default); "
                        "added: below the pole (L + l0 in all)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_pole)

