"""Build the hand-tuned torque profile of problems/reijne2016.toml the way the thesis did (6.2.2).

1. Prescribe the athlete's angles phi(t), theta(t) (smooth, C2 quintic Hermite segments; shape as
   thesis fig. 6.1: the arms swing up towards the chord, then return to ~0 as the pole rises; the
   body rotates at a roughly constant rate to inverted) and compute the torques that produce them
   by prescribed-motion inverse dynamics (vaultopt.inverse). A handful of shape parameters are
   searched (Nelder-Mead) for a realistic vault in the sense of thesis 6.1: pole straight and
   near vertical at the chord-0.99 L release, body inverted, CoM moving towards the mat, peak in
   the bar zone, |M| within 500 N m.
2. Sample those torques on a coarse knot grid (what a person would tune by hand) and adjust the
   knot values (Nelder-Mead on forward simulations) until the *forward* simulation is realistic
   again, since the coarse profile does not reproduce the prescribed motion exactly.

Prints the [torques] table to paste into the problem file. Run:
    python problems/tools/build_handtuned.py            # inverse dynamics, then adjust
    python problems/tools/build_handtuned.py --refine   # second pass from the shipped profile
Each takes a few minutes on 2 cores.
"""
from __future__ import annotations

import math
import sys

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from vaultopt.model.athlete import REIJNE2016_SEGMENTS
from vaultopt.solve.inverse import inverse_dynamics
from vaultopt.model.pole import PoleProperties
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.types import Simulation
from vaultopt.solve.simulate import Simulator
from vaultopt.model.vault import VaultModel

POLE = PoleProperties(2522.0, 4.57)
X0 = np.array([3.57, 1.72, 0.4, 0.0, -8.7, 1.2, 0.2, 0.0])
MODEL = VaultModel(REIJNE2016_SEGMENTS)
PAR = [POLE.stiffness, POLE.length, 0.0]
M_LIMIT = 450.0
BODY_WEIGHT = 2.0   # weight of the body's inversion at release in the realism penalty
SMOOTH = 0.0        # weight of the squared torque steps between knots


def quintic(t, knots):
    """C2 piecewise quintic through (t_i, y_i, dy_i) with zero second derivative at the knots."""
    expr = knots[-1][1] + knots[-1][2] * (t - knots[-1][0])
    for (ta, ya, da), (tb, yb, db) in reversed(list(zip(knots[:-1], knots[1:]))):
        h = tb - ta
        s = (t - ta) / h
        H0 = 1 - 10 * s ** 3 + 15 * s ** 4 - 6 * s ** 5
        H1 = s - 6 * s ** 3 + 8 * s ** 4 - 3 * s ** 5
        H5 = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        H4 = -4 * s ** 3 + 7 * s ** 4 - 3 * s ** 5
        expr = ca.if_else(t < tb, H0 * ya + H1 * h * da + H5 * yb + H4 * h * db, expr)
    return expr


def prescribed(p):
    t1, phi1, T, phiT, thmid, wmid, thT = p

    def angles(t):
        phi = quintic(t, [(0.0, 0.4, 0.2), (t1, phi1, 0.0), (T, phiT, 0.0)])
        th = quintic(t, [(0.0, 0.0, 0.0), (0.5 * T, thmid, wmid), (T, thT, 0.0)])
        return phi, th
    return angles


def realism(y, M):
    """Penalty (0 = realistic) of a state at release; y = dict of model outputs."""
    pen = 10 * (y["pole_angle_rad"] - math.pi / 2 + 0.05) ** 2
    pen += BODY_WEIGHT * (y["body_angle_rad"] - math.pi) ** 2
    pen += 5 * max(0.0, y["com_vx_mps"] + 0.3) ** 2
    pen += 1e-4 * max(0.0, np.max(np.abs(M)) - M_LIMIT) ** 2
    return pen


def outputs(x, z, u):
    return dict(zip(MODEL.output_names, np.asarray(MODEL.outputs_f(x, z, u, [0, 0], PAR)).ravel()))


def inverse_cost(p):
    if not (0.1 < p[0] < p[2] - 0.1 and 0.6 < p[2] < 1.4):
        return 1e3
    r = inverse_dynamics(MODEL, POLE, X0, prescribed(p), min(p[2] + 0.3, 1.6), n_out=90)
    ys = [outputs(r.x[:, i], r.z[:, i], r.M[:, i]) for i in range(r.t.size)]
    idx = next((i for i, y in enumerate(ys) if y["chord_ratio"] >= 0.99 and i > 5), None)
    if idx is None:
        best = max(y["chord_ratio"] for y in ys)
        return 100 + 100 * (0.99 - best)
    y = ys[idx]
    height = y["com_y_m"] + max(y["com_vy_mps"], 0) ** 2 / 19.62 - 0.2
    return realism(y, r.M[:, :idx + 1]) - 0.05 * height


def forward_cost(vals, knots, sim, verbose=False):
    M = vals.reshape(2, -1).T
    res = sim.run(POLE, X0, TorqueProfile(knots, M), Simulation(t_max=1.6))
    s = res.summary
    if not res.released:
        return 50 + 10 * (0.99 - s["min_chord_ratio"] if False else 1.0)
    last = {k: v[-1] for k, v in res.columns.items()}
    pen = realism(last, M)
    pen += 20 * max(0.0, s["peak_x_m"] + 0.15) ** 2 + 20 * max(0.0, -0.65 - s["peak_x_m"]) ** 2
    # within what elite vaulters add by muscle work (~20 % of the take-off energy, 766 J here)
    pen += 1e-4 * max(0.0, s["W1_pos_J"] + s["W2_pos_J"] - 700.0) ** 2
    pen += SMOOTH * float(np.sum(np.diff(M, axis=0) ** 2))
    if verbose:
        print(f"{res.outcome}: peak {s['peak_height_m']:.3f} m at x = {s['peak_x_m']:+.2f} m; "
              f"release pole angle {last['pole_angle_rad']:.3f} rad, body "
              f"{last['body_angle_rad']:.3f} rad; positive work {s['W1_pos_J']:.0f} + "
              f"{s['W2_pos_J']:.0f} J", flush=True)
    return pen - 0.05 * s["peak_height_m"]


def refine(path="problems/reijne2016.toml", maxfev=1500):
    """Second pass: start from the problem's current profile, weight the body's inversion more
    and penalise jagged torques (a coach's profile is smooth)."""
    from vaultopt.problem import load_problem
    global BODY_WEIGHT, SMOOTH
    BODY_WEIGHT, SMOOTH = 10.0, 2e-6
    prof = load_problem(path).torques
    knots, M = prof.time, prof.M.T.copy()
    sim = Simulator(MODEL, rtol=1e-8, atol=1e-8)
    forward_cost(M.ravel(), knots, sim, verbose=True)
    r2 = minimize(forward_cost, M.ravel(), args=(knots, sim), method="Nelder-Mead",
                  options={"maxfev": maxfev, "xatol": 0.5, "fatol": 1e-5, "adaptive": True})
    return knots, np.round(r2.x.reshape(2, -1), 1), sim


def main():
    p0 = np.array([0.244885048, 0.565605857, 1.06898116, -1.53510427e-04, 1.62161488,
                   5.08017717, 2.88121158])  # from an earlier search (300 evaluations)
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    if n > 0:
        r = minimize(inverse_cost, p0, method="Nelder-Mead",
                     options={"maxfev": n, "xatol": 1e-3, "fatol": 1e-4})
        print("prescribed-motion parameters", r.x, "cost", r.fun, flush=True)
        p0 = r.x
    p = p0
    inv = inverse_dynamics(MODEL, POLE, X0, prescribed(p), min(p[2] + 0.3, 1.6), n_out=90)
    ys = [outputs(inv.x[:, i], inv.z[:, i], inv.M[:, i]) for i in range(inv.t.size)]
    idx = next((i for i, y in enumerate(ys) if y["chord_ratio"] >= 0.99 and i > 5),
               int(np.argmax([y["chord_ratio"] for y in ys])))
    t_rel = inv.t[idx]
    knots = np.round(np.linspace(0.0, t_rel, 11), 3)
    M = np.array([np.interp(knots, inv.t, inv.M[j]) for j in range(2)])
    sim = Simulator(MODEL, rtol=1e-8, atol=1e-8)
    print("forward simulation of the sampled inverse-dynamics torques:")
    forward_cost(M.ravel(), knots, sim, verbose=True)
    sys.stdout.flush()
    r2 = minimize(forward_cost, M.ravel(), args=(knots, sim), method="Nelder-Mead",
                  options={"maxfev": 1500, "xatol": 0.5, "fatol": 1e-5, "adaptive": True})
    M = np.round(r2.x.reshape(2, -1), 1)
    print("adjusted:")
    forward_cost(M.ravel(), knots, sim, verbose=True)
    print("[torques]")
    print("time = [" + ", ".join(f"{t:.3f}" for t in knots) + "]")
    print("M1 = [" + ", ".join(f"{v:.1f}" for v in M[0]) + "]")
    print("M2 = [" + ", ".join(f"{v:.1f}" for v in M[1]) + "]")


if __name__ == "__main__":
    if "--refine" in sys.argv:
        knots, M, sim = refine()
        print("refined:")
        forward_cost(M.ravel(), knots, sim, verbose=True)
        print("[torques]")
        print("time = [" + ", ".join(f"{t:.3f}" for t in knots) + "]")
        print("M1 = [" + ", ".join(f"{v:.1f}" for v in M[0]) + "]")
        print("M2 = [" + ", ".join(f"{v:.1f}" for v in M[1]) + "]")
    else:
        main()
