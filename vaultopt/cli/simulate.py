"""`vaultopt simulate` and `vaultopt pole`: parsing and printing; the work is in
vaultopt.solve (simulation, pole calculator) and vaultopt.results (the result directory)."""
from __future__ import annotations

import sys
from pathlib import Path

from vaultopt.cli.errors import UserError
from vaultopt.problem.parse import load_problem
from vaultopt.problem.torques_csv import load_torques_csv
from vaultopt.reporting.text import plant_words
from vaultopt.results.store import check_out_dir, dumps_json
from vaultopt.results.writing import (check_torques_origin, replay, simulation_summary,
                                      write_simulation)
from vaultopt.solve.workflows import pole_calculator, simulate_problem


def _fmt_summary(s: dict) -> str:
    lines = [f"outcome: {s['outcome']} — {s.get('outcome_reason', '')}"]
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
    lines.append(f"work: wrist {s['W1_net_J']:.0f} J net / {s['W1_pos_J']:.0f} J positive, "
                 f"shoulder {s['W2_net_J']:.0f} J net / {s['W2_pos_J']:.0f} J positive; "
                 f"energy balance error {s['energy_balance_max_abs_J']:.2e} J")
    if plant_words(s.get("plant")):
        lines.append(plant_words(s.get("plant")))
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
    r = pole_calculator(a.stiffness, a.length, a.chord, a.moment, a.axial_stiffness)
    if a.json:
        print(dumps_json(r), end="")
    else:
        print(f"pole B = {a.stiffness:g} N m^2, L = {a.length:g} m, chord {a.chord:g} m "
              f"({r['chord_ratio']:.4f} L), end moment {a.moment:g} N m")
        if r["ok"]:
            print(f"  normal force     {r['normal_force_N']:10.2f} N")
            print(f"  tangential force {r['tangential_force_N']:10.2f} N")
            print(f"  total force      {r['total_force_N']:10.2f} N")
            print(f"  strain energy    {r['strain_energy_J']:10.2f} J")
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
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_pole)

