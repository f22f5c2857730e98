"""Upper bounds on the robust optimum at the default perturbations, from subsets of its scenarios.

A torque profile that keeps every one of the 9 default scenarios a valid vault keeps every
subset of them valid too, and its worst case over the 9 is at most its worst case over the
subset. So the robust optimum of a subset bounds the full problem from above: if a subset has no
valid profile, neither has the full set; if a subset's worst case is below the height target
(the plain optimum's nominal height - 0.25 m), so is the full set's. (Both answers are Ipopt's,
i.e. local; the script also tries a second start and a finer mesh for the decisive subsets.)

Each subset is solved exactly as ``vaultopt optimise --robust`` solves the full set (the
continuation in the perturbation size, the verification of every scenario): the scenario list
of ``solve/robust.py`` is restricted to the subset, by position in the default order
(0 nominal, 1/2 M1 -/+, 3/4 M2 -/+, 5/6 all -/+, 7/8 shift -/+).

    python bench/robust_bound.py [--subsets 0,3 0,3,4 ...] [--out bench/robust_bound_results.json]

Results (the machine, commit and load are printed): docs/optimisation.md "Is the target
reachable? Subsets of the scenarios".
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from _common import REF, machine_line, versions_line

from vaultopt.problem import load_problem
from vaultopt.problem.types import Robust
from vaultopt.solve import robust as rb
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import Run

#: the subsets run by default: each joint alone (both signs), the weaker shoulder alone, all
#: joints, the shift
DEFAULT_SUBSETS = ("0,1,2", "0,3", "0,3,4", "0,5,6", "0,7,8")
#: decisive subsets re-run from a second start (no continuation) and on a finer mesh
CHECKS = ("0,3,4", "0,5,6")


def run_subset(problem, keep, continuation=True, time_limit=600.0) -> dict:
    orig, cont = rb.scenarios, rb.CONTINUATION
    rb.scenarios = lambda robust, names: [s for i, s in enumerate(orig(robust, names))
                                          if i in keep]
    if not continuation:
        rb.CONTINUATION = ()
    try:
        t = time.perf_counter()
        res = rb.optimise_robust(problem, robust=Robust(), time_limit=time_limit)
        wall = time.perf_counter() - t
    finally:
        rb.scenarios, rb.CONTINUATION = orig, cont
    r = res.robust
    return dict(subset=[int(i) for i in keep], continuation=continuation, wall_s=round(wall, 1),
                mesh_intervals=problem.optimisation.mesh_intervals,
                all_valid=r["all_valid"], verified=r["verified"],
                worst_height_m=r["worst_height_m"], worst_case=r["worst_case"],
                nominal_height_m=r["nominal_height_m"],
                scenarios=[dict(case=e["case"], height_m=e["resimulated_peak_height_m"],
                                valid=e["valid"], broken=e["limits_broken"])
                           for e in r["scenarios"]],
                steps=[dict(fraction=c["fraction"], worst_m=c.get("worst_resimulated_m"),
                            case=c.get("worst_case"), valid=c.get("all_valid"))
                       for c in r["continuation"]],
                plain_height_m=r["plain"]["resimulated_peak_height_m"])


def near_limits(problem, keep, fraction, margin=0.03, angle=0.05) -> list[str]:
    """The subset's robust optimum at the perturbations x ``fraction``, each scenario
    re-simulated (release as the pole straightens) and checked against the problem's limits
    tightened by ``margin`` (relative) and ``angle`` (rad): the limits each scenario is at."""
    orig = rb.scenarios
    rb.scenarios = lambda robust, names: [s for i, s in enumerate(orig(robust, names))
                                          if i in keep]
    try:
        R = rb.scaled_robust(Robust(), fraction)
        res = rb.optimise_robust(problem, robust=R, time_limit=600.0)
        scs = rb.scenarios(R, wf.model_for(problem).joint_names)
    finally:
        rb.scenarios = orig
    L = problem.limits
    tight = dataclasses.replace(
        L, M_max=tuple(x * (1 - margin) for x in L.M_max),
        dM_max=tuple(x * (1 - margin) for x in L.dM_max), omega_max=L.omega_max * (1 - margin),
        theta_max=_shift(L.theta_max, -angle), theta_min=_shift(L.theta_min, angle),
        beta_max=L.beta_max - angle, beta_min=L.beta_min + angle,
        pole_moment_max=L.pole_moment_max * (1 - margin),
        pole_force_max=L.pole_force_max * (1 - margin),
        release_pole_angle_max=L.release_pole_angle_max - angle,
        release_phi_max=L.release_phi_max - angle, release_body_min=L.release_body_min + angle,
        work_fraction_max=L.work_fraction_max * (1 - margin))
    tp = dataclasses.replace(problem, limits=tight)
    run = Run(problem, None, 300.0, 500)
    out = [f"{len(keep)} scenarios x {fraction:.3g}: worst {res.robust['worst_height_m']:.3f} m, "
           f"every scenario valid: {res.robust['all_valid']}"]
    # the scenarios checked against the tightened limits: what they break is what they are at
    for e in rb.robustness_of(run, tp, res.profile, scs, float(res.T)):
        out.append(f"  {e['case']}: {e['resimulated_peak_height_m'] or float('nan'):.3f} m, "
                   f"{e['outcome']}; within {margin:.0%} / {angle} rad of: "
                   + ("; ".join(e["limits_broken"]) or "none"))
    return out


def _shift(v, d):
    return tuple(x + d for x in v) if isinstance(v, tuple) else v + d


def _line(r: dict) -> str:
    cases = ", ".join(f"{e['case']} {e['height_m'] or float('nan'):.3f} m"
                      + ("" if e["valid"] else f" NOT valid ({'; '.join(e['broken'][:1])})")
                      for e in r["scenarios"])
    how = ("continuation" if r["continuation"] else "from the plain optimum") + \
        f", mesh {r['mesh_intervals']}"
    verdict = (f"valid, worst {r['worst_height_m']:.3f} m ({r['worst_case']})" if r["all_valid"]
               else "NO valid profile found")
    steps = "; ".join(f"x{c['fraction']:.2g}: " + (f"{c['worst_m']:.3f} m" if c["worst_m"]
                                                   else "failed") for c in r["steps"])
    return (f"subset {r['subset']} ({how}, {r['wall_s']:.0f} s): {verdict}\n    {cases}\n"
            f"    continuation steps: {steps or '-'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subsets", nargs="*", default=list(DEFAULT_SUBSETS))
    ap.add_argument("--checks", nargs="*", default=list(CHECKS),
                    help="subsets re-run from the plain optimum and on mesh 24")
    ap.add_argument("--mesh", type=int, help="intervals of the subsets' runs (default: the "
                    "reference problem's 12)")
    ap.add_argument("--fine-mesh", type=int, default=24)
    ap.add_argument("--mechanism", default="0,5,6:0.6667",
                    help="SUBSET:FRACTION whose scenarios' nearly active limits are listed")
    ap.add_argument("--out", default=str(Path(__file__).with_name("robust_bound_results.json")))
    a = ap.parse_args(argv)
    print(machine_line())
    print(versions_line())
    problem = load_problem(REF)

    def meshed(n):
        return dataclasses.replace(problem, optimisation=dataclasses.replace(
            problem.optimisation, mesh_intervals=n))
    fine = meshed(a.fine_mesh)
    if a.mesh:
        problem = meshed(a.mesh)
    rows = []
    for s in a.subsets:
        rows.append(run_subset(problem, [int(i) for i in s.split(",")]))
        print(_line(rows[-1]), flush=True)
    for s in a.checks:
        keep = [int(i) for i in s.split(",")]
        rows.append(run_subset(problem, keep, continuation=False))
        print(_line(rows[-1]), flush=True)
        rows.append(run_subset(fine, keep))
        print(_line(rows[-1]), flush=True)
    if a.mechanism:
        sub, frac = a.mechanism.split(":")
        print("\n".join(near_limits(problem, [int(i) for i in sub.split(",")], float(frac))))
    plain = rows[0]["plain_height_m"] if rows else float("nan")
    print(f"plain optimum (re-simulated) {plain:.3f} m; height target (plain - 0.25 m) "
          f"{plain - 0.25:.3f} m")
    Path(a.out).write_text(json.dumps(dict(machine=machine_line(), versions=versions_line(),
                                           rows=rows), indent=1))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
