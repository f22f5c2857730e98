"""Planar chain of rigid segments and its TMT equations of motion (thesis 4.3-4.4, deviation D1).

Notation (after Schwab & van der Linde 1997, as used in thesis 4.4):

* generalised coordinates q = (x1, y1, phi, theta_2, ..., theta_n): the first (arms) segment's
  centre of mass (m), its angle phi from vertical (rad, clockwise with X right / Y up), and each
  further segment's angle relative to the previous one (rad);
* segment j has absolute angle a_j = phi + theta_2 + ... + theta_j and unit vector
  e_j = (sin a_j, cos a_j) pointing from its distal to its proximal end (the proximal end is the
  one nearer the hands);
* hands = cm_1 + c_1 e_1;  joint j (distal end of j-1) = proximal end of j;
  cm_j = proximal_j - c_j e_j;  distal_j = proximal_j - len_j e_j      (4.1-4.8, deviation D1)
  with c_j the centre-of-mass distance from the proximal end;
* x = g(q) stacks (x_cm, y_cm, a) per segment; T = dg/dq (4.10); h = (dT/dq qd) qd (4.13);
  the reduced mass matrix is T' M T and the reduced force T' (f - M h) (4.20-4.24).

Joint torques: M_j (j >= 2) acts on segment j in the sense of increasing theta_j and its reaction on
segment j-1, so its generalised force is +M_j on theta_j; the wrist torque M1 is the moment the
athlete applies to the pole top (positive clockwise), whose reaction on the arms gives -M1 on phi
(eq. 4.23, deviation D2).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from vaultopt.model.constants import G


@dataclass(frozen=True)
class Segment:
    """One rigid segment: mass (kg), inertia about its CoM (kg m^2), length (m), com (m from the
    proximal end)."""

    name: str
    mass: float
    inertia: float
    length: float
    com: float

    @property
    def com_distal(self) -> float:
        """Distance (m) from the centre of mass to the distal end, ``length - com``."""
        return self.length - self.com


#: thesis table 6.1: arms l1 = 0.40, l2 = 0.35; body l3 = 0.40 (body length 1.10 m assumed)
REIJNE2016_SEGMENTS = (Segment("arms", 20.0, 2.96, 0.75, 0.40),
                       Segment("body", 50.0, 5.67, 1.10, 0.40))


def hand_position(arms: Segment, x1, y1, phi):
    """The hands (pole top), (x, y) in m: arms' CoM + com1 (sin phi, cos phi) (eq. 4.3-4.4,
    deviation D1). Floats or CasADi expressions."""
    return x1 + arms.com * ca.sin(phi), y1 + arms.com * ca.cos(phi)


#: anatomical names of the joint between two segments, by the segments' names
_JOINT_BY_SEGMENTS = {("arms", "body"): "shoulder", ("arms", "trunk"): "shoulder",
                      ("arms", "torso"): "shoulder", ("trunk", "thighs"): "hip",
                      ("torso", "thighs"): "hip", ("thighs", "shanks"): "knee",
                      ("body", "legs"): "hip", ("trunk", "legs"): "hip"}


def joint_name(proximal: str, distal: str) -> str:
    """Name of the joint between two segments: anatomical where known ("shoulder", "hip",
    "knee"), else "<proximal>-<distal>"."""
    return _JOINT_BY_SEGMENTS.get((proximal, distal), f"{proximal}-{distal}")


def joint_names(segments) -> list[str]:
    """The joints of a chain of segments, in torque order: joint k-1 is driven by M<k>, the
    wrist first, then one per pair of neighbouring segments."""
    segs = tuple(segments)
    return ["wrist"] + [joint_name(a.name, b.name) for a, b in zip(segs[:-1], segs[1:])]


class Chain:
    """Symbolic kinematics and TMT dynamics of a planar open chain hanging from the hands
    (thesis 4.3-4.4; notation in the module docstring).

    Parameters
    ----------
    segments : sequence of Segment
        From the hands outwards: arms first, then each further segment.
    """

    def __init__(self, segments):
        self.segments = tuple(segments)
        if len(self.segments) < 1:
            raise ValueError("a chain needs at least one segment")
        self.n_seg = len(self.segments)
        self.nq = self.n_seg + 2
        self.total_mass = sum(s.mass for s in self.segments)
        #: joint k-1 is driven by the torque M<k>: the wrist, then one per pair of segments
        self.joint_names = joint_names(self.segments)

    # -- kinematics ------------------------------------------------------------------------
    def angles(self, q):
        """Absolute angles a_j (rad, clockwise from vertical) of all segments."""
        a = [q[2]]
        for j in range(1, self.n_seg):
            a.append(a[-1] + q[2 + j])
        return a

    def points(self, q):
        """Dict of 2-vectors: hands, cm_j, proximal_j, distal_j (list per segment), shoulder."""
        a = self.angles(q)
        e = [ca.vertcat(ca.sin(aj), ca.cos(aj)) for aj in a]
        s0 = self.segments[0]
        cm = [ca.vertcat(q[0], q[1])]
        prox = [ca.vertcat(*hand_position(s0, q[0], q[1], q[2]))]
        dist = [prox[0] - s0.length * e[0]]
        for j in range(1, self.n_seg):
            sj = self.segments[j]
            prox.append(dist[j - 1])
            cm.append(prox[j] - sj.com * e[j])
            dist.append(prox[j] - sj.length * e[j])
        out = dict(hands=prox[0], cm=cm, proximal=prox, distal=dist, angles=a)
        out["shoulder"] = dist[0]
        return out

    def com(self, q):
        """Whole-body centre of mass (m)."""
        cm = self.points(q)["cm"]
        return sum((s.mass * c for s, c in zip(self.segments, cm)), ca.DM.zeros(2)) / self.total_mass

    def g(self, q):
        """Stacked segment coordinates x_i = (x_cm, y_cm, a) per segment (eq. 4.8)."""
        p = self.points(q)
        return ca.vertcat(*[ca.vertcat(c, a) for c, a in zip(p["cm"], p["angles"])])

    def mass_diag(self):
        d = []
        for s in self.segments:
            d += [s.mass, s.mass, s.inertia]
        return ca.DM(d)

    # -- dynamics --------------------------------------------------------------------------
    def tmt(self, q, qd):
        """Reduced mass matrix T'MT and reduced gravity/convective force T'(f - M h)."""
        x = self.g(q)
        T = ca.jacobian(x, q)
        h = ca.jtimes(T @ qd, q, qd)           # convective accelerations (4.13)
        Md = self.mass_diag()
        f = ca.vertcat(*[ca.vertcat(0, -s.mass * G, 0) for s in self.segments])
        Mbar = T.T @ ca.diag(Md) @ T
        Qbar = T.T @ (f - Md * h)
        return Mbar, Qbar

    def torque_force(self, M):
        """Generalised force of the torques M = (M1, M2, ..., Mn) (eq. 4.23)."""
        return ca.vertcat(0, 0, -M[0], *[M[j] for j in range(1, self.n_seg)])

    def hand_jacobian(self, q):
        return ca.jacobian(self.points(q)["hands"], q)

    # -- energies --------------------------------------------------------------------------
    def energies(self, q, qd):
        """Per-segment translational and rotational kinetic and potential energy (J).

        Each segment with its own CoM velocity and absolute angular rate (deviation D5); the
        potential is m g y measured from the origin (0.20 m below ground).
        """
        x = self.g(q)
        xd = ca.jacobian(x, q) @ qd
        trans, rot, pot = [], [], []
        for j, s in enumerate(self.segments):
            vx, vy, w = xd[3 * j], xd[3 * j + 1], xd[3 * j + 2]
            trans.append(0.5 * s.mass * (vx * vx + vy * vy))
            rot.append(0.5 * s.inertia * w * w)
            pot.append(s.mass * G * x[3 * j + 1])
        return trans, rot, pot
