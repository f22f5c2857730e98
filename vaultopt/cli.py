"""Command line: ``vaultopt simulate | pole | optimise | compare | export``.

Parsing and printing only; the work is in workflows.py. Errors in the user's input end with one
line on stderr naming the file, the key and the problem, exit status 2, and nothing written.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__

EXAMPLES = {
    "simulate": "example:\n  vaultopt simulate problems/reijne2016.toml --out results/reijne2016-handtuned",
    "pole": "example:\n  vaultopt pole --stiffness 2522 --length 4.57 --chord 4.113 --moment 200 --json",
    "optimise": "example:\n  vaultopt optimise problems/reijne2016.toml --out results/reijne2016",
    "compare": "example:\n  vaultopt compare results/reijne2016 results/reijne2016-handtuned --out results/compare",
    "export": "example:\n  vaultopt export results/reijne2016 --rate 100",
}


class UserError(Exception):
    """Bad input: reported as one line, exit 2."""


def _fmt_summary(s: dict) -> str:
    lines = [f"outcome: {s['outcome']} — {s.get('outcome_reason', '')}"]
    if s.get("released"):
        lines.append(f"release at t = {s['release_time_s']:.3f} s; peak CoM height "
                     f"{s['peak_height_m']:.3f} m above ground at x = {s['peak_x_m']:+.3f} m "
                     f"({'in' if s['in_bar_zone'] else 'outside'} the bar zone); "
                     f"decathlon points {s['decathlon_points']}")
        lines.append(f"thesis arms-CoM height {s['peak_height_arms_m']:.3f} m; energy efficiency "
                     f"{s['efficiency_ratio']:.3f}")
    else:
        lines.append(f"stopped at t = {s['release_time_s']:.3f} s")
    lines.append(f"min chord {s['min_chord_ratio']:.3f} L; peak Rn {s['max_Rn_N']:.0f} N; "
                 f"largest bending moment {s['max_bending_moment_Nm']:.0f} N m")
    lines.append(f"work: wrist {s['W1_net_J']:.0f} J net / {s['W1_pos_J']:.0f} J positive, "
                 f"shoulder {s['W2_net_J']:.0f} J net / {s['W2_pos_J']:.0f} J positive; "
                 f"energy balance error {s['energy_balance_max_abs_J']:.2e} J")
    if "compiled unavailable" in s.get("integrator", ""):
        lines.append(f"note: {s['integrator']}")
    return "\n".join(lines)


def cmd_simulate(a) -> int:
    from . import workflows as wf
    from .problem import load_problem, load_torques_csv
    prob = load_problem(a.problem)
    torques = load_torques_csv(a.torques, prob.n_joints) if a.torques else None
    out = Path(a.out) if a.out else Path("results") / f"{prob.name}-simulation"
    if out.exists() and not a.force:
        raise UserError(f"{out}: already exists; not overwritten (use --force to replace it)")
    sim = wf.simulate_problem(prob, torques)
    wf.write_simulation(prob, sim, out, force=a.force, argv=sys.argv, torques=torques)
    print(_fmt_summary(wf.simulation_summary(prob, sim)))
    print(f"wrote {out}/ (trajectory.csv, summary.json)")
    return 0


def cmd_pole(a) -> int:
    from .workflows import pole_calculator
    for name in ("stiffness", "length", "chord"):
        if getattr(a, name) <= 0:
            raise UserError(f"--{name}: must be > 0 (got {getattr(a, name)})")
    if a.axial_stiffness is not None and a.axial_stiffness <= 0:
        raise UserError(f"--axial-stiffness: must be > 0 (got {a.axial_stiffness})")
    r = pole_calculator(a.stiffness, a.length, a.chord, a.moment, a.axial_stiffness)
    if a.json:
        from .results import dumps_json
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vaultopt", description="Pole-vault technique optimisation: elastica pole, "
        "two-segment athlete, direct collocation (CasADi/Ipopt).",
        epilog="example:\n  vaultopt optimise problems/reijne2016.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"vaultopt {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def add(name, help_):
        return sub.add_parser(name, help=help_, description=help_, epilog=EXAMPLES[name],
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    s = add("simulate", "forward-simulate a problem's torque profile (or a torques CSV)")
    s.add_argument("problem", help="problem file (TOML)")
    s.add_argument("--torques", metavar="CSV", help="torque profile, columns time_s,M1_Nm,M2_Nm")
    s.add_argument("--out", metavar="DIR", help="output directory "
                   "(default results/<name>-simulation)")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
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

    import importlib
    for mod in ("cli_optimise", "cli_report"):  # further commands, each in its own module
        try:
            m = importlib.import_module(f"vaultopt.{mod}")
        except ModuleNotFoundError as exc:  # pragma: no cover - module not written yet
            if exc.name != f"vaultopt.{mod}":
                raise
            continue
        m.register(add)
    return p


def main(argv=None) -> int:
    from .problem import ProblemError
    from .results import ResultError
    parser = build_parser()
    a = parser.parse_args(argv)
    if not getattr(a, "command", None):
        parser.print_help()
        return 2
    try:
        return a.func(a)
    except (UserError, ProblemError, ResultError) as exc:
        print(f"vaultopt {a.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("vaultopt: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
