"""The model's numbers of docs/validation.md, from result directories and sweeps (nothing by hand).

For an ``optimise`` or ``simulate`` result directory: the energy gained during the pole phase
(J/kg; from the trajectory's total energy, the energy balance E_total(T) - E_total(0) = W_net),
the energy the plant took, the largest chord shortening (1 - min chord / L), the pole-support
time, the take-off angle (arms' CoM and whole-body CoM), the whole-body CoM at release (height
above ground, vertical speed, the free upward flight v^2 / 2g after release), the body's
orientation at release and the peak height. For a sweep directory (``vaultopt sweep ... --vary
takeoff.vx=...``): the least-squares slope of the peak height against the take-off speed of the
valid points (m per m/s), the speed being the problem's (before the plant).

Run:
    python problems/tools/validation_numbers.py results/reijne2016 [more result dirs]
    python problems/tools/validation_numbers.py --sweep DIR [DIR ...]
"""
from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np

from vaultopt import load_result
from vaultopt.model.constants import G, GROUND_Y


def result_numbers(path) -> dict:
    r = load_result(path)
    t = r.trajectory
    p = r.problem
    m = p.athlete.mass
    E = np.asarray(t["E_total_J"], float)
    s = r.summary
    plant = s.get("plant") or {}
    vx1, vy1 = float(t["vx1_mps"][0]), float(t["vy1_mps"][0])
    cvx, cvy = float(t["com_vx_mps"][0]), float(t["com_vy_mps"][0])
    vy_rel = float(t["com_vy_mps"][-1])
    body = float(t["body_angle_rad"][-1])
    lost = float(plant.get("energy_lost_J", 0.0))
    return {
        "result": str(path),
        "peak CoM height above ground (m)": s.get("resimulated_peak_height_m",
                                                  s.get("peak_height_m")),
        "energy gained in the pole phase, E_total(T) - E_total(0) (J/kg)": (E[-1] - E[0]) / m,
        "energy gained from before the plant (J/kg)": (E[-1] - E[0] - lost) / m,
        "energy lost at the plant (J, fraction of the kinetic energy)":
            (lost, plant.get("energy_loss", 0.0)),
        "positive joint work (J, J/kg)": (s["W1_pos_J"] + s["W2_pos_J"],
                                          (s["W1_pos_J"] + s["W2_pos_J"]) / m),
        "largest chord shortening (1 - min chord / L)": 1.0 - float(np.min(t["chord_ratio"])),
        "pole-support time, take-off to release (s)": float(t["time_s"][-1]),
        "take-off angle of the arms' CoM (deg)": math.degrees(math.atan2(vy1, -vx1)),
        "take-off angle of the whole-body CoM (deg)": math.degrees(math.atan2(cvy, -cvx)),
        "take-off speed of the arms' CoM, pole phase (m/s)": math.hypot(vx1, vy1),
        "whole-body CoM at release, above ground (m)": float(t["com_y_m"][-1]) - GROUND_Y,
        "vertical CoM speed at release (m/s)": vy_rel,
        "free upward flight after release, vy^2 / 2g (m)": max(vy_rel, 0.0) ** 2 / (2 * G),
        "body angle at release (deg from hanging; 180 = inverted)": math.degrees(body),
        "short of inverted at release (deg)": 180.0 - math.degrees(body),
    }


def sweep_slope(path) -> dict:
    """Slope (m per m/s) of peak height against take-off speed over the valid re-optimised
    points of a takeoff.vx sweep; the speed of (vx, vy) with the problem's vy."""
    path = Path(path)
    rows = list(csv.DictReader(open(path / "sweep.csv")))
    prob = load_result_problem(path)
    vy = prob.takeoff.vy
    pts = [(math.hypot(float(r["takeoff.vx"]), vy), float(r["peak_height_m"])) for r in rows
           if r["technique"] == "reoptimised" and r["outcome"] == "valid"
           and r["converged"] == "true" and r["verified"] == "true"]
    pts.sort()
    out = {"sweep": str(path), "energy_loss": prob.takeoff.energy_loss,
           "points (speed m/s, height m)": [(round(a, 3), round(b, 3)) for a, b in pts],
           "all points": len([r for r in rows if r["technique"] == "reoptimised"])}
    if len(pts) >= 2:
        x, y = np.array(pts).T
        out["slope (m per m/s)"] = float(np.polyfit(x, y, 1)[0])
    return out


def load_result_problem(path):
    from vaultopt.problem import load_problem
    return load_problem(Path(path) / "problem.toml")


def main(argv) -> int:
    if not argv:
        print(__doc__)
        return 2
    if argv[0] == "--sweep":
        for d in argv[1:]:
            for k, v in sweep_slope(d).items():
                print(f"{k}: {v}")
            print()
        return 0
    for d in argv:
        for k, v in result_numbers(d).items():
            if isinstance(v, float):
                v = f"{v:.3f}"
            elif isinstance(v, tuple):
                v = ", ".join(f"{x:.3f}" for x in v)
            print(f"{k}: {v}")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
