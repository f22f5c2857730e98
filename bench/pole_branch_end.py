"""The end of the elastica's compressive branch at a large end moment (docs/benchmarks.md, "The
grid, sixth round"): why feasibility phases whose vaults release with a large wrist torque are
ill-conditioned.

    python bench/pole_branch_end.py [--moment 500] [--stiffness 2800] [--length 4.6]

Follows the compressive family of the pinned elastica at a fixed end moment M by continuation
in p = lambda L (from the Euler side, p = 3.3, down to where Newton loses the family), solving
the residuals of ``vaultopt.model.pole.residuals`` for (k, phi_t, chord) at each p. Prints the
chord ratio l/L, the normal force Rn and the smallest singular value of the residuals'
Jacobian in z = (p, k, phi_t), the block the collocation NLP carries at every point. Near the
end of the branch the chord hardly changes while Rn falls to zero: a release at 0.99 L with a
large moment lies there.
"""
from __future__ import annotations

import argparse

import casadi as ca
import numpy as np

from vaultopt.model import pole as P


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moment", type=float, default=500.0, help="end moment M1, N m")
    ap.add_argument("--stiffness", type=float, default=2800.0, help="B, N m^2")
    ap.add_argument("--length", type=float, default=4.6, help="bending length L, m")
    a = ap.parse_args()
    B, L, M = a.stiffness, a.length, a.moment
    z, l = ca.SX.sym("z", 3), ca.SX.sym("l")
    par = ca.vertcat(l, M, B, L, 0, 0, 0)
    r = P.RESIDUAL_F(z, par)
    f = ca.Function("f", [z, l], [r, ca.jacobian(r, z), P.OUTPUTS_F(z, par)])
    g = ca.Function("g", [ca.vertcat(z[1], z[2], l), z[0]], [r])
    newton = ca.rootfinder("newton", "newton", g, {"error_on_fail": False, "abstol": 1e-12})
    x = np.array([0.6, 1.4, 0.6 * L])
    print(f"B = {B:g} N m^2, L = {L:g} m, M = {M:g} N m (B/L = {B / L:.0f} N m)")
    print("    p      k   phi_t     l/L      Rn (N)  sigma_min(dr/dz)")
    for p in np.arange(3.3, 0.3, -0.05):
        x = np.asarray(newton(x, p)).ravel()
        res, J, out = f([p, x[0], x[1]], x[2])
        if not np.all(np.isfinite(np.asarray(res))) or np.abs(np.asarray(res)).max() > 1e-8:
            print(f"p = {p:.2f}: Newton lost the family (the branch ends near Rn = 0)")
            break
        smin = np.linalg.svd(np.asarray(J), compute_uv=False)[-1]
        print(f"{p:5.2f} {x[0]:6.3f} {x[1]:7.3f} {x[2] / L:8.5f} {float(out[0]):9.0f}  {smin:.2e}")


if __name__ == "__main__":
    main()
