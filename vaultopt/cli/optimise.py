"""`vaultopt optimise`: parsing and printing; the work is in optimise.py / workflows.py."""
from __future__ import annotations

import logging
import sys
from pathlib import Path

from vaultopt.problem.parse import load_problem
from vaultopt.results.store import check_out_dir
from vaultopt.results.writing import init_from_result, write_optimisation
from vaultopt.solve.optimise import optimise


def register(add):
    s = add("optimise", "optimal torques (and pole / take-off if free) by direct collocation")
    s.add_argument("problem", help="problem file (TOML)")
    s.add_argument("--out", metavar="DIR", help="output directory (default results/<name>/)")
    s.add_argument("--init", metavar="DIR", help="warm start from an earlier result directory")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=cmd_optimise)


def cmd_optimise(a) -> int:
    prob = load_problem(a.problem)
    out = Path(a.out) if a.out else Path("results") / prob.name
    check_out_dir(out, a.force, inputs=[*prob.input_files, a.init])
    init = init_from_result(a.init, prob) if a.init else None
    if not a.quiet:   # the optimiser's progress lines (logging, vaultopt.solve.optimise)
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    progress = None if a.quiet else (
        lambda it, h, inf: print(f"  iteration {it:4d}  height {h:7.3f} m  "
                                 f"infeasibility {inf:.1e}", flush=True))
    res = optimise(prob, init=init, progress=progress)
    write_optimisation(prob, res, out, force=a.force, argv=sys.argv)
    s = res.sim.summary
    if res.converged:
        state, what = "converged", "optimal peak CoM height"
    elif res.stats.get("solved") == "infeasible":
        state, what = "NO VAULT MEETS EVERY LIMIT", "closest vault: peak CoM height"
    else:
        state, what = "NOT CONVERGED", "last iterate: peak CoM height"
    print(f"{state} ({res.status}); {what} {res.peak_height_m:.3f} m "
          f"(re-simulated {s['peak_height_m']:.3f} m) at x = {res.peak_x_m:+.3f} m, "
          f"release {res.T:.3f} s, "
          f"{'no' if s.get('decathlon_points') is None else s['decathlon_points']} decathlon points")
    print(f"work: wrist {s['W1_pos_J']:.0f} J, shoulder {s['W2_pos_J']:.0f} J positive; "
          f"peak power {s['P1_peak_W']:.0f} W / {s['P2_peak_W']:.0f} W; min chord "
          f"{s['min_chord_ratio']:.3f} L; peak Rn {s['max_Rn_N']:.0f} N")
    print(f"solver: {res.stats['iterations']} iterations, {res.stats['wall_time_s']:.1f} s, "
          f"mesh {res.stats['mesh_intervals']} x {res.stats['degree']}")
    if res.message:
        print(f"note: {res.message}")
    print(f"wrote {out}/ (solution.json, trajectory.csv, torques.csv)")
    return 0 if res.converged else 1
