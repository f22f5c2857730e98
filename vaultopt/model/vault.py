"""The coupled vault: athlete chain + elastica pole, written once in CasADi symbolics.

Variables (ordering used everywhere, opty-style):

* x = (q, qd), q = (x1, y1, phi, theta[, theta3, ...]) (m, rad), qd their rates (m/s, rad/s)
* z = (p, k, phi_t): the pole unknowns (load parameter, modulus, top amplitude), algebraic
* u = (M1, M2[, M3, ...]) (N m): wrist torque on the pole top, shoulder (and further) joint torques
* ud = du/dt (N m/s): only needed for the rate of the wrist angle (power of M1)
* w = (F(phi_t,k), D(phi_t,k), K(k), D(k)): the pole's elliptic integrals (pole.elliptic_values).
  ``expr_w`` holds the expressions with w as symbols (the collocation carries w as algebraic
  variables, tied by ``w_def`` = 0); ``expr`` the same expressions with w = elliptic_values(z)
  substituted (simulator). Derivatives of w enter only through their closed form
  (pole.elliptic_jacobian), in the wrist rate below.
* par = (B, L, 1/EA, 1/K, l0, s): pole stiffness (N m^2), length (m), axial compliance (1/N),
  symbolic so the optimiser can treat B and L as decision variables; then the spring at the
  bottom (thesis ch. 7; ``PoleProperties.spring_par``): compliance 1/K (m/N), rest length l0 (m),
  s = 1 inserted (bending length L - l0, total L), 0 added (bending length L, total L + l0); all
  three 0 for the plain pole. ``NPAR`` entries.

Equations: the DAE

    qd' = (T'MT)^-1 (T'(f - M h) + J_hand' F_pole + tau(u))      (thesis 4.24, deviations D1-D2)
    0   = r_pole(z; l(q), M1, B, L)                               (pole.residuals, deviations D3-D4)

with l = |hands| the chord from the pin (the origin) and F_pole = Rn u_c + Rt n_c the force of the
pole on the hands, u_c = hands / l, n_c = u_c rotated +90 deg, Rt = -M1 / l (4.25). The same
expressions feed the forward simulator (simulate.py) and the collocation (collocation.py).

Derived quantities (see ``OUTPUTS``): whole-body CoM, the wrist angle

    beta = (pi/2 - (lambda + psi_top)) - phi

(the pole-top tangent's clockwise angle from vertical minus the arms' angle; lambda the chord's
angle from +X), chosen so that the wrist power is M1 * dbeta/dt (eq. 6.14) and the shoulder power
M2 * dtheta/dt (6.15); energies per segment (deviation D5); the force of the box on the pole
(Fx, Fy) = F_pole (eq. 6.7-6.8; see docs/model.md for the sign of the Rt terms).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from vaultopt.model import pole as pole_mod
from vaultopt.model.athlete import Chain


@dataclass
class Symbols:
    q: ca.SX
    qd: ca.SX
    z: ca.SX
    u: ca.SX
    ud: ca.SX
    par: ca.SX
    w: ca.SX

    @property
    def x(self):
        return ca.vertcat(self.q, self.qd)


def state_names(n_segments: int) -> list[str]:
    """Names (with units) of the state x = (q, qd) of an athlete of ``n_segments`` segments:
    ``x1_m, y1_m, phi_rad, theta_rad, [theta3_rad, ...], vx1_mps, vy1_mps, dphi_radps,
    dtheta_radps, ...`` -- the trajectory columns and the order of x everywhere."""
    th = ["theta" if j == 1 else f"theta{j + 1}" for j in range(1, n_segments)]
    return (["x1_m", "y1_m", "phi_rad"] + [f"{t}_rad" for t in th]
            + ["vx1_mps", "vy1_mps", "dphi_radps"] + [f"d{t}_radps" for t in th])


#: length of the parameter vector par (B, L, 1/EA, 1/K, l0, inserted)
NPAR = 6


def pole_lengths(par):
    """(bending length L_b, total length) (m) from par: L - s l0 and L + (1 - s) l0."""
    L, l0, s = par[1], par[4], par[5]
    return L - s * l0, L + (1.0 - s) * l0


#: names of the pole unknowns z = (p, k, phi_t) in the trajectory columns
POLE_NAMES = ["pole_p_nondim", "pole_k_nondim", "pole_phi_top_rad"]


class VaultModel:
    """The coupled vault in CasADi symbolics for one athlete (pole properties stay symbolic).

    Parameters
    ----------
    segments : sequence of Segment
        The athlete's chain from the hands outwards (arms first).
    spring : bool
        The pole has a spring at the bottom (thesis ch. 7): adds the outputs
        ``spring_length_m``, ``spring_compression_m`` and ``spring_energy_J`` (the equations
        are the same for every pole; the spring is in ``par``).

    Attributes
    ----------
    dae_f : casadi.Function
        (x, z, u, par) -> (xdot, r): the ODE right-hand side (thesis 4.24, deviations D1, D2)
        and the pole residuals (``pole.residuals``).
    implicit_f : casadi.Function
        (x, z, u, qdd, par) -> (M(q) qdd - Q, r): the implicit form the collocation uses.
    outputs_f : casadi.Function
        (x, z, u, ud, par) -> every output of ``output_names`` (SI units in each name).
    events_f, quad_f, chord_f : casadi.Function
        Event quantities of the simulator, the work quadratures, the chord and its rates.
    expr, expr_w : dict
        The expressions themselves, with the elliptic integrals computed from z (simulator) or
        as symbols w (collocation).
    """

    def __init__(self, segments, spring: bool = False):
        self.spring = bool(spring)
        self.chain = Chain(segments)
        self.segments = self.chain.segments
        self.nq = self.chain.nq
        self.nx = 2 * self.nq
        self.nz = 3
        self.nu = self.chain.n_seg
        s = Symbols(q=ca.SX.sym("q", self.nq), qd=ca.SX.sym("qd", self.nq),
                    z=ca.SX.sym("z", 3), u=ca.SX.sym("u", self.nu), ud=ca.SX.sym("ud", self.nu),
                    par=ca.SX.sym("par", NPAR), w=ca.SX.sym("w", 4))
        self.sym = s
        self.expr_w = self._expressions(s.q, s.qd, s.z, s.u, s.ud, s.par, s.w)
        wz = pole_mod.elliptic_values(s.z)
        self.w_def = s.w - wz
        self.expr = _substitute(self.expr_w, s.w, wz)
        e = self.expr
        ins, names = [s.x, s.z, s.u, s.par], ["x", "z", "u", "par"]
        #: (x, z, u, par) -> (xdot, r): explicit ODE right-hand side and pole residual
        self.dae_f = ca.Function("vault_dae", ins, [e["xdot"], e["r"]], names, ["xdot", "r"])
        #: (x, z, u, qdd, par) -> implicit dynamics residual M(q) qdd - Q, for collocation
        qdd = ca.SX.sym("qdd", self.nq)
        self.implicit_f = ca.Function(
            "vault_implicit", [s.x, s.z, s.u, qdd, s.par],
            [ca.mtimes(e["Mbar"], qdd) - e["Q"], e["r"]], ["x", "z", "u", "qdd", "par"],
            ["dyn", "r"])
        # chord l = |hands|, its rate and acceleration from the state and its derivative
        xd_s = ca.SX.sym("xdot", self.nx)
        chord = e["chord"]
        chord_d = ca.jtimes(chord, s.x, ca.vertcat(s.qd, xd_s[self.nq:]))
        chord_dd = ca.jtimes(chord_d, s.x, ca.vertcat(s.qd, xd_s[self.nq:]))
        #: (x, xdot) -> (l, dl/dt, d2l/dt2) (m, m/s, m/s^2)
        self.chord_f = ca.Function("chord_rates", [s.x, xd_s], [chord, chord_d, chord_dd])
        outs = e["outputs"]
        #: cheap event quantities for the simulator
        self.event_names = ["chord_ratio", "Rn_N", "pole_xh_nondim", "lowest_y_m", "pole_angle_rad"]
        self.events_f = ca.Function("vault_events", [s.x, s.z, s.u, s.par],
                                    [ca.vertcat(*[outs[n] for n in self.event_names])])
        #: quadrature integrands: beta * dM1/dt (W1 by parts) and M_j dtheta_j/dt (j >= 2)
        self.quad_f = ca.Function("vault_quad", [s.x, s.z, s.u, s.ud, s.par],
                                  [ca.vertcat(e["beta"] * s.ud[0], *e["powers"][1:])])
        self.output_names = list(e["outputs"].keys())
        self.outputs_f = ca.Function("vault_outputs", [s.x, s.z, s.u, s.ud, s.par],
                                     [ca.vertcat(*e["outputs"].values())],
                                     ["x", "z", "u", "ud", "par"], ["y"])

    # ---------------------------------------------------------------------------------------
    def _expressions(self, q, qd, z, u, ud, par, w):
        ch = self.chain
        B, iEA, iK, l0 = par[0], par[2], par[3], par[4]
        L, L_total = pole_lengths(par)      # L: the bending length L_b (= L without a spring)
        pts = ch.points(q)
        hands = pts["hands"]
        l = ca.sqrt(hands[0] ** 2 + hands[1] ** 2)
        uc = hands / l
        nc = ca.vertcat(-uc[1], uc[0])
        lam = ca.atan2(hands[1], hands[0])
        M1 = u[0]
        terms = pole_mod.elastica_terms(z, B, L, w)
        r = pole_mod.residuals(z, l, M1, B, L, iEA, terms, iK, l0)
        po = pole_mod.pole_outputs(z, l, M1, B, L, iEA, terms, iK, l0)
        F = po["Rn"] * uc + po["Rt"] * nc
        Mbar, Qbar = ch.tmt(q, qd)
        Q = Qbar + ca.mtimes(ch.hand_jacobian(q).T, F) + ch.torque_force(u)
        qdd = ca.solve(Mbar, Q)
        xdot = ca.vertcat(qd, qdd)

        # wrist angle and its rate (implicit function theorem for dz/dt); total derivatives in z
        # with dw/dz in closed form
        beta = ca.pi / 2 - (lam + po["psi_top"]) - q[2]
        wz = pole_mod.elliptic_jacobian(z, w)
        rz = ca.jacobian(r, z) + ca.mtimes(ca.jacobian(r, w), wz)
        zd = -ca.solve(rz, ca.jtimes(r, q, qd) + ca.jacobian(r, u[0]) * ud[0])
        bz = ca.jacobian(beta, z) + ca.mtimes(ca.jacobian(beta, w), wz)
        betad = ca.jtimes(beta, q, qd) + ca.mtimes(bz, zd)

        com = ch.com(q)
        comd = ca.jtimes(com, q, qd)
        trans, rot, pot = ch.energies(q, qd)
        E_kin = sum(trans) + sum(rot)
        E_pot = sum(pot)
        powers = [M1 * betad] + [u[j] * qd[2 + j] for j in range(1, self.nu)]

        out = {}
        for i, n in enumerate(self.state_names):
            out[n] = ca.vertcat(q, qd)[i]
        for j in range(self.nu):
            out[f"M{j + 1}_Nm"] = u[j]
        out["chord_m"] = l
        out["chord_ratio"] = l / L_total
        out["pole_angle_rad"] = lam
        out["Rn_N"], out["Rt_N"] = po["Rn"], po["Rt"]
        out["Fx_N"], out["Fy_N"] = F[0], F[1]
        out["pole_force_N"] = po["R"]
        out["max_bending_Nm"] = po["max_bending"]
        out["com_x_m"], out["com_y_m"] = com[0], com[1]
        out["com_vx_mps"], out["com_vy_mps"] = comd[0], comd[1]
        out["hand_x_m"], out["hand_y_m"] = hands[0], hands[1]
        out["shoulder_x_m"], out["shoulder_y_m"] = pts["shoulder"][0], pts["shoulder"][1]
        lowest = pts["cm"] + pts["distal"] + [hands]
        out["lowest_y_m"] = ca.mmin(ca.vertcat(*[p[1] for p in lowest]))
        out["beta_rad"], out["dbeta_radps"] = beta, betad
        # the body line, from the feet (distal end of the last segment) to the shoulder: its
        # angle from vertical, as the last segment's angle minus the line's angle from that
        # segment (the body segment itself for two segments; no wrap at pi)
        a_last = pts["angles"][-1]
        u = pts["shoulder"] - pts["distal"][-1]
        e_last = ca.vertcat(ca.sin(a_last), ca.cos(a_last))
        out["body_angle_rad"] = a_last - ca.atan2(e_last[0] * u[1] - e_last[1] * u[0],
                                                  ca.dot(e_last, u))
        # every further joint and the feet, by name (hip_x_m, knee_x_m, ..., feet_x_m)
        for j, nm in enumerate(self.chain.joint_names[2:], 2):
            out[f"{nm}_x_m"], out[f"{nm}_y_m"] = pts["proximal"][j][0], pts["proximal"][j][1]
        out["feet_x_m"], out["feet_y_m"] = pts["distal"][-1][0], pts["distal"][-1][1]
        for j, s in enumerate(self.segments):
            out[f"E_trans_{s.name}_J"] = trans[j]
            out[f"E_rot_{s.name}_J"] = rot[j]
            out[f"E_pot_{s.name}_J"] = pot[j]
        out["E_kin_J"], out["E_rot_J"], out["E_pot_J"], out["E_pole_J"] = E_kin, sum(rot), E_pot, po["U"]
        out["E_total_J"] = E_kin + E_pot + po["U"]
        for j in range(self.nu):
            out[f"P{j + 1}_W"] = powers[j]
        out["pole_p_nondim"], out["pole_k_nondim"], out["pole_phi_top_rad"] = z[0], z[1], z[2]
        out["pole_xh_nondim"] = po["xh"]
        if self.spring:
            out["spring_length_m"] = po["spring_length"]
            out["spring_compression_m"] = l0 - po["spring_length"]
            out["spring_energy_J"] = po["U_spring"]
        return dict(r=r, rz=rz, xdot=xdot, Mbar=Mbar, Q=Q, F=F, chord=l, beta=beta, betad=betad,
                    com=com, comd=comd, powers=powers, po=po, pts=pts, outputs=out,
                    E_kin=E_kin, E_pot=E_pot)

    @property
    def joint_names(self) -> list[str]:
        """Joint k (1-based, the torque M<k>): "wrist" (hands on the pole), then each joint
        named after the segments it joins ("shoulder" between arms and body in the thesis
        athlete; "arms-trunk" style names otherwise, from ``athlete.joint_name``)."""
        return self.chain.joint_names

    @property
    def state_names(self) -> list[str]:
        """Names (with units) of the state x = (q, qd) (``state_names``)."""
        return state_names(self.nu)



def _substitute(tree, sym, value):
    """The expression tree (dicts / lists of SX) with ``sym`` replaced by ``value`` throughout."""
    leaves = []

    def collect(t):
        if isinstance(t, dict):
            return {k: collect(v) for k, v in t.items()}
        if isinstance(t, (list, tuple)):
            return [collect(v) for v in t]
        leaves.append(t)
        return len(leaves) - 1

    skeleton = collect(tree)
    new = ca.substitute(leaves, [sym], [value])

    def rebuild(t):
        if isinstance(t, dict):
            return {k: rebuild(v) for k, v in t.items()}
        if isinstance(t, list):
            return [rebuild(v) for v in t]
        return new[t]

    return rebuild(skeleton)
