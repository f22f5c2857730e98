"""`vaultopt pole-curves`: the pole on its own (thesis ch. 5) — chord and bending stiffness
curves as CSV and figures. Parsing and printing only; the curves are computed in
vaultopt.solve.pole_curves, the files made in vaultopt.reporting.pole_figures."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from vaultopt.cli.errors import UserError
from vaultopt.model.pole import PoleProperties
from vaultopt.reporting.pole_figures import write_pole_curves


def _check(a):
    for name in ("stiffness", "length"):
        v = getattr(a, name)
        if not (v > 0 and math.isfinite(v)):
            raise UserError(f"--{name}: must be > 0 (got {v})")
    if a.axial_stiffness is not None and not (a.axial_stiffness > 0
                                              and math.isfinite(a.axial_stiffness)):
        raise UserError(f"--axial-stiffness: must be > 0 (got {a.axial_stiffness})")
    if a.moments is not None and not all(math.isfinite(m) for m in a.moments):
        raise UserError("--moments: must be finite numbers (N m)")
    if a.forces is not None and not all(f >= 0 and math.isfinite(f) for f in a.forces):
        raise UserError("--forces: normal forces must be >= 0 (compression, N)")
    out = Path(a.out)
    if out.exists() and not a.force:
        raise UserError(f"{out}: already exists; not overwritten (use --force to replace it)")
    return out


def cmd_pole_curves(a) -> int:
    out = _check(a)
    props = PoleProperties(a.stiffness, a.length, a.axial_stiffness)
    _, s = write_pole_curves(props, out, a.moments, a.forces, force=a.force, argv=sys.argv,
                             vector=None if a.vector == "none" else a.vector)
    print(f"pole B = {a.stiffness:g} N m^2, L = {a.length:g} m"
          + (f", EA = {a.axial_stiffness:g} N" if a.axial_stiffness else "")
          + f": Euler load {s['euler_load_N']:.1f} N, B/L = {s['moment_unit_B_over_L_Nm']:.1f} N m")
    print("chord stiffness (Rn against chord shortening):")
    for c in s["chord_stiffness"]:
        edge = c["largest_compressive_chord_ratio"]
        print(f"  M = {c['moment_Nm']:8.1f} N m: {c['points']:3d} points"
              + (f", compressive up to a chord of {edge:.4f} L" if edge is not None else ""))
    print("bending stiffness (M against top rotation at fixed Rn); small-angle slope against "
          "the linear beam-column solution:")
    for c in s["small_angle_check"]:
        r = c["ratio"]
        print(f"  Rn = {c['normal_force_N']:8.1f} N ({c['normal_force_ratio']:.2f} P_E): "
              f"{c['elastica_stiffness_Nmprad']:9.1f} N m/rad, linear "
              f"{c['linear_stiffness_Nmprad']:9.1f}" + (f" (ratio {r:.8f})" if r else ""))
    print(f"wrote {out}/ (chord_stiffness.csv, bending_stiffness.csv, pole_curves.json, "
          "figures/)")
    return 0


def register(add):
    s = add("pole-curves", "the pole on its own: chord stiffness (normal force against chord "
            "shortening at fixed end moments) and bending stiffness (end moment against top "
            "rotation at fixed normal forces), CSV and figures")
    s.add_argument("--stiffness", type=float, required=True, help="bending stiffness B (N m^2)")
    s.add_argument("--length", type=float, required=True, help="pole length L (m)")
    s.add_argument("--moments", type=float, nargs="+", metavar="M",
                   help="end moments of the chord-stiffness curves (N m, positive bends further; "
                   "default -1, -0.5, 0, 0.5, 1 times B/L)")
    s.add_argument("--forces", type=float, nargs="+", metavar="RN",
                   help="normal forces of the bending-stiffness curves (N, >= 0; default 0, "
                   "0.25, 0.5, 0.75, 1, 1.25, 1.5 times the Euler load)")
    s.add_argument("--axial-stiffness", type=float, default=None, help="EA in series (N)")
    s.add_argument("--out", metavar="DIR", required=True, help="output directory")
    s.add_argument("--vector", choices=("svg", "pdf", "none"), default="svg",
                   help="vector format of the figures besides PNG (default svg)")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
    s.set_defaults(func=cmd_pole_curves)
