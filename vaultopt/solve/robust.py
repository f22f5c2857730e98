"""Robust optimal control: one torque profile that stays a valid vault when it is performed a
little differently ([optimisation.robust], docs/optimisation.md "The robust optimum").

**Scenarios.** The nominal vault and each perturbation of ``[optimisation.robust]``: each
joint's torque and all torques x (1 -/+ torque_scale), the whole profile earlier and later by
time_shift, the pole stiffness x (1 -/+ stiffness_scale), the take-off speed -/+ speed_shift
(a perturbation of 0 is no scenario). For two joints and the defaults 1 + 6 + 2 = 9, the cases
of the report's robustness table (reporting/report.py builds its profiles with
:func:`perturbed_profile`).

**One NLP.** Every scenario is a transcription of its own (collocation.Transcription: its own
states, pole unknowns, release time T_k and peak; every limit of the problem, the bar zone
included); they share only the torque profile, and Ipopt sees them all at once. Objective
"worst": maximise z subject to z <= h_k for every scenario (epigraph variable z, Ipopt needs a
smooth problem, not min_k h_k); "mean": the mean of the h_k (for other objectives the same
with the objective's own term).

**The shared profile and the time shift.** The profile has its knots on a uniform grid
t_i = i h (i = 0..n_p), the spacing h a decision variable, the torques P_i at the knots; it is
held constant before the first and after the last knot (model.torques.TorqueProfile). Scenario
k performs s_k * P(t - delta_k) (scale s_k per joint, shift delta_k). Its collocation mesh is
made of the shifted knots that fall in (0, T_k): the points 0, i h + delta_k (i = i0..j_k) and
its release T_k, so that the torque is linear on every one of its intervals and the forward
simulator gets exactly the profile the NLP used (``perturbed_profile``). The interval lengths
are tied to h (``robust_interval``), the scenario's torques at its mesh points to the shared
knots (``robust_torque``: equal to s_k P_i at a knot, the linear interpolation of the segment at
t = 0 for an earlier profile and at the release), and the release is kept inside its knot
segment, T_k - delta_k in [j_k h + eps, (j_k + 1) h] (``robust_window``). Which segment
(j_k) is fixed for one solve, from the warm start; when a solve ends on a segment's edge the
segment is moved and the problem solved again (``_relayout``). The nominal vault releases
inside its last segment too, so its last knot lies after its release.

**Warm start** from the plain optimum (solve.optimise) on this grid and its scenario
re-simulations: the full set straight from there (``_direct``), and only when that fails a
continuation in the size of the perturbations (``_continuation``); **verification** per
scenario as for the plain optimum: the perturbed profile, pole and take-off re-simulated by the
forward integrator, releasing at the scenario's T_k,
reproduces its height within ``verify_tolerance`` and keeps every limit at every instant
(limits_check). Otherwise the knot grid is halved (h / 2: the same profile, twice the knots)
and the problem solved again from the solution.

When no profile keeps every scenario valid (the first solve fails): the feasibility phase of
every scenario at once (each scenario's limits with their slacks, collocation.Spec(elastic)),
which names the scenario and the limit, and the closest profile found.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from vaultopt.model.pole import PoleProperties
from vaultopt.model.takeoff import plant, speed_angle, velocity
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.types import Problem, Robust
from vaultopt.solve import workflows as wf
from vaultopt.solve.collocation import Block, Spec, Transcription
from vaultopt.solve.limits_check import VERIFY_REL, check_limits
from vaultopt.solve.optimise import (CAP_STATUSES, FEASIBLE_SLACK, FIRST_SOLVE_SHARE,
                                     OptimiseResult, Run, call, check_release_chord,
                                     guess_from_trajectory, optimise, solution_columns)
from vaultopt.solve.simulate import OUTCOMES

log = logging.getLogger(__name__)

#: s, the lower bound of a scenario's interval lengths (they are tied to the knots; the first
#: interval of a later profile is its shift, which the continuation makes small)
H_MIN = 1e-4
EPS = 2e-3          #: s, the shortest collocation interval of a scenario (release after a knot)
NEARLY_FEASIBLE = 1e-3   #: scaled violation of a timed-out solve worth continuing
EDGE = 1e-5         #: s, a release this close to its segment's edge moves to the next segment
#: Ipopt options of the robust NLP. MUMPS's pivot tolerance raised from Ipopt's 1e-6: the
#: scenarios are near copies of each other (the same dynamics, nearly the same states), and
#: with small pivots the factorisation of their KKT system was inaccurate enough that Ipopt
#: corrected its inertia at nearly every iteration (lg(rg) -2..1, also with a limited-memory
#: Hessian, which rules out the curvature) and crept to the optimum with short steps. Measured on
#: the 3-scenario test case (shift -/+5 ms, 9 knot intervals): 736 iterations (212 s, under
#: load) at 1e-6, 37 iterations (4.8 s) at 1e-3, the same optimum within 1 cm.
#: The bound multipliers start at mu / (distance to the bound) ("mu-based") instead of 1: the
#: start (the perturbed re-simulations) lies far inside many bounds. Measured on the half set
#: (9 scenarios, mesh 10, straight from the plain optimum): 76 iterations against 99, to a
#: higher optimum (worst case 6.249 m against 6.237 m, nominal 6.380 m against 6.357 m); the
#: 3-scenario test case 74 against 73 iterations, the same optimum.
IPOPT_OPTIONS = {"mumps_pivtol": 1e-3, "bound_mult_init_method": "mu-based"}
#: How far inside omega_max the robust NLP keeps every angular velocity (a fraction). The
#: scenarios push the wrist rate at release onto its limit, and there the re-simulation differs
#: most from the collocation (near the straight pole the wrist rate rises like 1/sqrt(L - l):
#: small state errors are amplified); the verification allows 1 % (limits_check.VERIFY_REL).
#: Measured without it: -10.2 rad/s re-simulated against the NLP's -10 (3 scenarios, mesh 8)
#: and -10.4 to -10.56 (9 scenarios at a third of the default perturbations, mesh 8).
OMEGA_MARGIN = 0.06
#: Ipopt options of the solve again with a release moved (a start from the solution before):
#: a small initial barrier parameter. Measured (half set, 9 scenarios, mesh 10): 42 iterations
#: with Ipopt's mu_init 0.1, 33 with 1e-4, 37 with 1e-3, 58 with 1e-4 and the start pushed
#: only 1e-6 inside its bounds (bound_push, bound_frac).
RELAYOUT_OPTIONS = {"mu_init": 1e-4}
#: the steps of the continuation in the size of the perturbations (``_continuation``)
CONTINUATION = (1 / 3, 1 / 2, 2 / 3)
#: The full set is first solved straight from the plain optimum (``_direct``), within this
#: share of the time left and DIRECT_ITER iterations; the continuation runs only when that
#: fails. Measured (half set, 9 scenarios, mesh 10, from the plain optimum): 76 iterations
#: (99 before the multipliers' start of IPOPT_OPTIONS); the defaults from the plain optimum
#: did not converge: a local infeasibility after 341 iterations (before the margin and the
#: continuation), 164 iterations in 159 s (its share of 0.25 then, under load) now.
DIRECT_SHARE = 0.1
DIRECT_ITER = 200
#: the share of the time left that one continuation step may take (measured: a failing step,
#: x 2/3 of the defaults, took 578 s for 66 iterations; a converging one 20-45 s)
STEP_SHARE = 0.25
MAX_RELAYOUTS = 1   #: re-solves with the releases moved to other knot segments (measured: a
#: second move can undo the first, a release that wants to sit on a knot)


# ============================================================================ scenarios
@dataclass(frozen=True)
class Scenario:
    """One way of performing the profile: the torques x ``scale`` (per joint), the whole
    profile moved by ``shift`` (s, negative: earlier), the pole stiffness x
    ``stiffness_factor``, the take-off speed + ``speed_shift`` (m/s)."""

    case: str
    description: str
    scale: tuple
    shift: float = 0.0
    stiffness_factor: float = 1.0
    speed_shift: float = 0.0

    def as_dict(self) -> dict:
        return dict(case=self.case, description=self.description,
                    torque_scale=list(self.scale), time_shift_s=self.shift,
                    stiffness_factor=self.stiffness_factor, speed_shift_mps=self.speed_shift)


def scenarios(robust: Robust, joint_names) -> list[Scenario]:
    """The nominal vault, then each perturbation of ``robust`` (docs/optimisation.md): each
    joint's torque -/+ torque_scale, all torques -/+, the profile earlier / later by time_shift,
    the stiffness -/+, the take-off speed -/+. Names as the report's robustness table."""
    nj = len(joint_names)
    one = (1.0,) * nj
    out = [Scenario("nominal", "as planned", one)]
    s = robust.torque_scale
    if s > 0:
        pct = f"{s * 100:g}"
        for j in range(nj):
            for f in (1 - s, 1 + s):
                sc = list(one)
                sc[j] = f
                sign = "+" if f > 1 else "-"
                out.append(Scenario(f"M{j + 1} {sign}{pct}%",
                                    f"{joint_names[j]} torque {sign}{pct} %", tuple(sc)))
        for f in (1 - s, 1 + s):
            sign = "+" if f > 1 else "-"
            out.append(Scenario(f"all {sign}{pct}%", f"all torques {sign}{pct} %", (f,) * nj))
    d = robust.time_shift
    if d > 0:
        ms = f"{d * 1000:g}"
        for dd in (-d, d):
            out.append(Scenario(f"shift {'-' if dd < 0 else '+'}{ms} ms",
                                f"all torques {ms} ms {'earlier' if dd < 0 else 'later'}", one,
                                shift=dd))
    b = robust.stiffness_scale
    if b > 0:
        pct = f"{b * 100:g}"
        for f in (1 - b, 1 + b):
            sign = "+" if f > 1 else "-"
            out.append(Scenario(f"B {sign}{pct}%", f"pole stiffness {sign}{pct} %", one,
                                stiffness_factor=f))
    v = robust.speed_shift
    if v > 0:
        for dv in (-v, v):
            sign = "+" if dv > 0 else "-"
            out.append(Scenario(f"speed {sign}{v:g} m/s", f"take-off speed {sign}{v:g} m/s",
                                one, speed_shift=dv))
    return out


def perturbed_profile(profile: TorqueProfile, sc: Scenario) -> TorqueProfile:
    """The profile as scenario ``sc`` performs it: s_k * P(t - delta_k) (the one definition,
    used by the NLP's verification and the report's robustness table)."""
    return TorqueProfile(np.asarray(profile.time) + sc.shift,
                         np.asarray(profile.M) * np.asarray(sc.scale, float)[None, :])


def perturbed_pole(pole: PoleProperties, sc: Scenario) -> PoleProperties:
    """The pole of scenario ``sc`` (stiffness x stiffness_factor)."""
    if sc.stiffness_factor == 1.0:
        return pole
    return PoleProperties(pole.stiffness * sc.stiffness_factor, pole.length,
                          pole.axial_stiffness)


def perturbed_takeoff(x0, nq: int, sc: Scenario) -> np.ndarray:
    """The take-off state of scenario ``sc``: the speed + speed_shift, its direction kept."""
    x = np.array(x0, float)
    if sc.speed_shift:
        sp, an = speed_angle(x[nq], x[nq + 1])
        vx, vy = velocity(float(sp) + sc.speed_shift, float(an))
        x[nq], x[nq + 1] = float(vx), float(vy)
    return x


# ============================================================================ layout
@dataclass
class _Layout:
    """Where scenario k's mesh lies on the knot grid: the first knot after t = 0 (i0) and the
    knot segment of its release (j): mesh points 0, i h + delta (i = i0..j), T_k."""

    i0: int
    j: int

    def points(self, h: float, shift: float, T: float) -> np.ndarray:
        return np.array([0.0] + [i * h + shift for i in range(self.i0, self.j + 1)] + [T])


def _first_knot(h: float, shift: float) -> int:
    """The first knot i of the shifted grid strictly inside the scenario (i h + shift > 0)."""
    if shift == 0.0:
        return 1
    if shift > 0.0:
        return 0
    i = max(1, math.ceil(-shift / h))
    while i * h + shift < EPS:
        i += 1
    return i


def _layout(h: float, shift: float, T: float) -> _Layout:
    """The layout of a scenario releasing at about T on the grid of spacing h."""
    i0 = _first_knot(h, shift)
    j = max(i0, int(math.floor((T - shift - EPS) / h)))
    return _Layout(i0, j)


# ============================================================================ the NLP
class RobustNLP(Transcription):
    """The NLP of every scenario at once: the shared knot spacing h and knot torques P, the
    epigraph variable z ("worst"), then each scenario's variables, and the links between them
    (module docstring). Reuses Transcription's Ipopt call (``solve``) with its own derivatives.

    Scenarios that differ only in their torques (same number of intervals, pole and take-off)
    are the same function of their own variables: one transcription, one SX function and one
    derivative generation per such signature, called on each scenario's slice of the decision
    vector (7 of the 9 default scenarios share one or two signatures).
    """

    def __init__(self, problem: Problem, scs: list, layouts: list, n_knots: int, h0: float,
                 elastic: bool = False):
        o = problem.optimisation
        self.problem, self.scs, self.layouts = problem, scs, layouts
        self.n_p, self.h0, self.elastic = n_knots - 1, h0, elastic
        self.objective = (o.robust or Robust()).objective
        base = _spec(problem, None, elastic)
        self.spec, self.m = base, base.model
        nu = self.m.nu
        self.Mmax = np.array(problem.limits.M_max[:nu])
        self.N, self.d = self.n_p, o.degree
        # what Transcription.solve needs of an NLP: no parameters (each scenario's numbers are
        # fixed into its functions), a solver per option set, built here (never reused)
        self.p, self.p_sym = np.zeros(0), ca.MX.sym("p", 0)
        self._solvers, self._lock = {}, threading.RLock()
        self.nlp_source, self.cache_note = "built", ""
        worst = self.objective == "worst"
        # -- one transcription per signature (intervals, pole, take-off)
        self.sigs, self.trs = {}, []
        for sc, lay in zip(scs, layouts):
            nk = len(lay.points(h0, sc.shift, 10.0)) - 1
            key = (nk, sc.stiffness_factor, sc.speed_shift)
            if key not in self.sigs:
                self.sigs[key] = _signature(problem, nk, sc, elastic)
            self.trs.append(self.sigs[key].tr)
        # -- the decision vector: shared (h, P, z), then each scenario's
        n_sh = 1 + n_knots * nu + (1 if worst else 0)
        self.n_shared = n_sh
        sizes = [tr.w.shape[0] for tr in self.trs]
        self.offsets = list(np.cumsum([n_sh] + sizes[:-1]))
        n = n_sh + sum(sizes)
        W = ca.MX.sym("w", n)
        Wsx = ca.SX.sym("w", n)
        self.w = W
        lb_sh = np.concatenate([[0.5], -np.ones(n_knots * nu), [-np.inf] if worst else []])
        ub_sh = np.concatenate([[2.0], np.ones(n_knots * nu), [np.inf] if worst else []])
        # the shared profile starts at the take-off's wrist torque (collocation.Spec.
        # takeoff_torque); each scenario performs it scaled or shifted from there
        lb_sh[1] = ub_sh[1] = problem.takeoff_wrist_torque / self.Mmax[0]
        self.lbw = np.concatenate([lb_sh] + [tr.lbw for tr in self.trs])
        self.ubw = np.concatenate([ub_sh] + [tr.ubw for tr in self.trs])

        def shared(X):
            h = X[0] * h0
            P = ca.reshape(X[1:1 + n_knots * nu] * np.tile(self.Mmax, n_knots), nu, n_knots).T
            z = X[n_sh - 1] if worst else None
            return h, P, z

        self.h, self.P, _ = shared(Wsx)
        # -- the scenarios' constraints (MX, calls of the signature functions)
        gs, lbg, ubg, blocks, ng = [], [], [], [], 0
        self.rows = []   # (row offset, n rows of g used) per scenario
        objs, regs, viols = [], [], []
        _, _, zmx = shared(W)
        for k, (sc, tr) in enumerate(zip(scs, self.trs)):
            sig = self.sigs_of(tr)
            Wk = W[self.offsets[k]:self.offsets[k] + sizes[k]]
            G, O = sig.F(Wk)
            ngk = tr.g.shape[0]
            gk = G[:ngk] if not worst else ca.vertcat(G[:ngk], G[ngk] - zmx)
            gs.append(gk)
            lbg.append(tr.lbg)
            ubg.append(tr.ubg)
            for b in tr._blocks:
                blocks.append(dataclasses.replace(b, start=b.start + ng,
                                                  name=f"{sc.case}: {b.name}",
                                                  words=f"{sc.case}: {b.words}"))
            if worst:
                lbg.append([-np.inf])
                ubg.append([0.0])
                blocks.append(Block("robust_worst", "", ng + ngk, 1, np.full(1, np.nan),
                                    np.full(1, -np.inf), np.zeros(1), 1.0,
                                    f"{sc.case}: objective beyond the worst case"))
            self.rows.append((ng, ngk + (1 if worst else 0)))
            ng += ngk + (1 if worst else 0)
            objs.append(O[0])
            regs.append(O[1])
            viols.append(O[2])
        # -- the links (SX in the whole decision vector: small, differentiated once)
        links = []
        for k, (sc, tr, lay) in enumerate(zip(scs, self.trs, layouts)):
            parts = self.sigs_of(tr).parts(Wsx[self.offsets[k]:self.offsets[k] + sizes[k]])
            links += self._links(sc, tr, lay, dict(zip(_PARTS, parts)))
        if o.free:
            p0 = dict(zip(_PARTS, self.sigs_of(self.trs[0]).parts(
                Wsx[self.offsets[0]:self.offsets[0] + sizes[0]])))
            for k, (sc, tr) in enumerate(zip(scs, self.trs)):
                if k == 0:
                    continue
                pk = dict(zip(_PARTS, self.sigs_of(tr).parts(
                    Wsx[self.offsets[k]:self.offsets[k] + sizes[k]])))
                for f in o.free:
                    key = {"stiffness": "B", "length": "L"}.get(f, f)
                    target = (p0[key] * sc.stiffness_factor if f == "stiffness" else
                              p0[key] + sc.speed_shift if f == "speed" else p0[key])
                    links.append(("robust_design", pk[key] - target, 0.0, 0.0,
                                  1000.0 if f == "stiffness" else 1.0, "",
                                  f"{sc.case}: {f} as the nominal's"))
        lg, llb, lub = [], [], []
        for name, expr, lo, hi, scale, unit, words in links:
            expr = ca.vec(expr)
            m_ = expr.shape[0]
            lo = np.full(m_, -np.inf) if lo is None else np.full(m_, float(lo))
            hi = np.full(m_, np.inf) if hi is None else np.full(m_, float(hi))
            lg.append(expr / scale)
            llb.append(lo / scale)
            lub.append(hi / scale)
            blocks.append(Block(name, unit, ng, m_, np.full(m_, np.nan), lo, hi, scale, words))
            ng += m_
        Lsx = ca.vertcat(*lg)
        lam_l = ca.SX.sym("lam_l", Lsx.shape[0])
        self.link_f = ca.Function("links", [Wsx], [Lsx])
        self.link_jac = ca.Function("links_jac", [Wsx], [ca.jacobian(Lsx, Wsx)])
        self.link_hess = ca.Function("links_hess", [Wsx, lam_l],
                                     [ca.triu(ca.hessian(ca.dot(lam_l, Lsx), Wsx)[0])])
        self.n_links = Lsx.shape[0]
        self.link_row = ng - self.n_links
        gs.append(self.link_f(W))
        lbg += llb
        ubg += lub
        # -- objective
        K = len(scs)
        reg = sum(regs) / K
        Jp = (zmx + reg) if worst else (sum(objs) / K + reg)
        self.J = (sum(viols) + 1e-3 * Jp) if elastic else Jp
        self.g = ca.vertcat(*gs)
        self.lbg = np.concatenate([np.ravel(a) for a in lbg])
        self.ubg = np.concatenate([np.ravel(a) for a in ubg])
        self._blocks, self._ng = blocks, ng
        self.report_f = ca.Function("report", [W], [ca.mmin(ca.vertcat(*[
            -o_ for o_ in objs]))])
        self.g_f = ca.Function("g", [W], [self.g])
        self.obj_f = ca.Function("objectives", [W], [ca.vertcat(*objs)])
        self.sizes = sizes

    def solve(self, w0, options=None, **kw):
        """Transcription.solve with the robust NLP's Ipopt options (``IPOPT_OPTIONS``)."""
        return super().solve(w0, options={**IPOPT_OPTIONS, **(options or {})}, **kw)

    def objective_value(self, w) -> float:
        """The robust objective's own term at w, without the regularisation (lower is better):
        the largest scenario objective ("worst"), or their mean."""
        objs = np.asarray(call(self.obj_f, w)).ravel()
        return float(np.max(objs) if self.objective == "worst" else np.mean(objs))

    def sigs_of(self, tr):
        return next(s for s in self.sigs.values() if s.tr is tr)

    def derivatives(self):
        """The combined NLP's derivatives, assembled from each signature's SX derivatives
        (block diagonal) and those of the links; the Hessian of the Lagrangian is exact."""
        W = self.w
        p = self.p_sym
        f, g = self.J, self.g
        grad_f = ca.Function("nlp_grad_f", [W, p], [f, ca.gradient(f, W)], ["x", "p"],
                             ["f", "grad_f_x"])
        worst = self.objective == "worst"
        K = len(self.trs)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self._ng)
        jblocks, hblocks = [], []
        zcol = self.n_shared - 1
        for k, tr in enumerate(self.trs):
            sig = self.sigs_of(tr)
            Wk = W[self.offsets[k]:self.offsets[k] + self.sizes[k]]
            r0, nr = self.rows[k]
            ngk = tr.g.shape[0]
            JG = sig.JG(Wk)
            jblocks.append(JG if worst else JG[:ngk, :])
            lamG = lam_g[r0:r0 + ngk]
            # the objective pieces (J_objective, regularisation, violation) with their weights
            c_obj = lam_g[r0 + ngk] if worst else lam_f / K * (1e-3 if self.elastic else 1.0)
            c_reg = lam_f / K * (1e-3 if self.elastic else 1.0)
            c_vio = lam_f if self.elastic else ca.MX(0)
            hblocks.append(sig.HL(Wk, ca.vertcat(lamG, c_obj), ca.vertcat(0, c_reg, c_vio)))
        nsh = self.n_shared
        Jsc = ca.diagcat(*jblocks)
        # the epigraph rows' -1 in the z column
        Zc = np.zeros((Jsc.shape[0], nsh))
        if worst:
            for k in range(K):
                r0, nr = self.rows[k]
                Zc[r0 + nr - 1, zcol] = -1.0
        Jtop = ca.horzcat(ca.sparsify(ca.DM(Zc)), Jsc)
        jac = ca.vertcat(Jtop, self.link_jac(W))
        jac_g = ca.Function("nlp_jac_g", [W, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])
        Hsc = ca.diagcat(ca.MX(nsh, nsh), *hblocks)
        lam_l = lam_g[self.link_row:]
        hess = Hsc + self.link_hess(W, lam_l)
        hess_lag = ca.Function("nlp_hess_l", [W, p, lam_f, lam_g], [hess],
                               ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        return ({"x": W, "f": f, "g": g},
                {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag})

    def _links(self, sc, tr, lay, v) -> list:
        """Scenario k's torques and interval lengths tied to the shared knots (SX)."""
        h, P = self.h, self.P
        s = ca.DM(np.asarray(sc.scale, float)).T      # (1, nu)
        U, H, T = v["U"], v["H"], v["T"]
        d, i0, j = sc.shift, lay.i0, lay.j

        def interp(i, f):      # P on segment i at fraction f (row)
            return P[i, :] + f * (P[i + 1, :] - P[i, :])

        start = interp(i0 - 1, -d / h - (i0 - 1)) if d < 0 else P[0, :]
        rows = [start] + [P[i, :] for i in range(i0, j + 1)] + [interp(j, (T - d) / h - j)]
        target = ca.vertcat(*rows) * ca.repmat(s, len(rows), 1)
        Msc = ca.repmat(ca.DM(self.Mmax).T, len(rows), 1)
        out = [("robust_torque", (U - target) / Msc, 0.0, 0.0, 1.0, "M_max",
                f"{sc.case}: torque from the shared profile")]
        first = d if d > 0 else (h if d == 0 else i0 * h + d)
        ties = [H[0] - first] + [H[m] - h for m in range(1, tr.N - 1)]
        out.append(("robust_interval", ca.vertcat(*ties), 0.0, 0.0, 0.1, "s",
                    f"{sc.case}: interval on the knot grid"))
        out.append(("robust_window", H[tr.N - 1] - h, None, 0.0, 0.1, "s",
                    f"{sc.case}: release inside its knot segment"))
        if d < 0 and i0 >= 2:
            out.append(("robust_start", (i0 - 1) * h + d, None, 0.0, 0.1, "s",
                        f"{sc.case}: start inside its knot segment"))
        return out

    # ------------------------------------------------------------------ packing
    def split(self, w) -> tuple:
        """(h (s), P (n_knots, nu) N m, z or None, [w_k of each scenario])."""
        w = np.asarray(w, float).ravel()
        nu = self.m.nu
        n = (self.n_p + 1) * nu
        h = float(w[0]) * self.h0
        P = w[1:1 + n].reshape(self.n_p + 1, nu) * self.Mmax[None, :]
        z = float(w[1 + n]) if self.objective == "worst" else None
        off, ws = self.n_shared, []
        for tr in self.trs:
            m = tr.w.shape[0]
            ws.append(w[off:off + m])
            off += m
        return h, P, z, ws

    def pack_all(self, h, P, ws) -> np.ndarray:
        parts = [[h / self.h0], (np.asarray(P) / self.Mmax[None, :]).ravel()]
        if self.objective == "worst":
            objs = [float(call(ca.Function("o", [tr.w, tr.p_sym], [tr.J_objective]), wk,
                               tr.p))
                    for tr, wk in zip(self.trs, ws)]
            parts.append([max(objs)])
        return np.concatenate([np.ravel(p) for p in parts] + list(ws))

    def profile(self, w) -> TorqueProfile:
        h, P, _, _ = self.split(w)
        return TorqueProfile(np.arange(self.n_p + 1) * h, P)

    def unpack(self, w) -> dict:
        """The nominal scenario's solution (physical values)."""
        return self.trs[0].unpack(self.split(w)[3][0])

    def violations(self, w, top=5) -> list:
        """The largest violations, scenario by scenario ("M2 -5%: ..."), largest first."""
        out = []
        for sc, tr, wk in zip(self.scs, self.trs, self.split(w)[3]):
            out += [f"{sc.case}: {t}" for t in call(tr.violations, wk, top=2)]
        return out[:top]

    def slack_words(self, w, top=3) -> list:
        """Elastic mode: each scenario's largest slacks in words, scenarios with none left out."""
        out = []
        for sc, tr, wk in zip(self.scs, self.trs, self.split(w)[3]):
            out += [f"{sc.case}: {t}" for t in call(tr.slack_words, wk, top=top)]
        return out

    def largest_slack(self, w) -> float:
        return max((max(call(tr.slacks, wk).values(), default=0.0)
                    for tr, wk in zip(self.trs, self.split(w)[3])), default=0.0)


_PARTS = ("U", "H", "T", "B", "L", "speed", "angle")

#: The signatures built in this process, the most recently used last (``_signature``).
#: A signature depends on the problem, its number of intervals, its pole and take-off, never on
#: the torque scales or the time shift (those are in the links), so the steps of the
#: continuation, a moved release and a later robust run of the same problem reuse it instead of
#: generating its derivatives again (measured: 1.3 s per signature, two for the 9 scenarios).
SIGNATURES = OrderedDict()
SIGNATURES_KEPT = 4   #: signatures kept (each a few tens of MB of SX functions)
_SIGNATURES_LOCK = threading.Lock()


def _signature(problem: Problem, nk: int, sc: Scenario, elastic: bool) -> "_Signature":
    """The signature of scenario ``sc`` on ``nk`` intervals, from ``SIGNATURES`` or built."""
    key = (problem, nk, sc.stiffness_factor, sc.speed_shift, bool(elastic), OMEGA_MARGIN, H_MIN)
    with _SIGNATURES_LOCK:
        sig = SIGNATURES.get(key)
        if sig is not None:
            SIGNATURES.move_to_end(key)
            return sig
    o = problem.optimisation
    sp = dataclasses.replace(
        _spec(problem, np.full(nk, 1.0 / nk), elastic),
        stiffness=problem.pole.stiffness * sc.stiffness_factor,
        x0=perturbed_takeoff(problem.takeoff_state_before_plant,
                             wf.model_for(problem).nq, sc),
        interval_bounds=(H_MIN, o.T_max))
    tr = call(Transcription, sp, reuse=False)   # its own numbers, kept
    sig = _Signature(tr)
    with _SIGNATURES_LOCK:
        SIGNATURES[key] = sig
        while len(SIGNATURES) > SIGNATURES_KEPT:
            SIGNATURES.popitem(last=False)
    return sig


class _Signature:
    """One scenario transcription as SX functions of its own variables: its constraints and
    objective pieces, their derivatives (generated once) and its variables in physical units."""

    def __init__(self, tr: Transcription):
        self.tr = tr
        x = ca.SX.sym("x", tr.w.shape[0])
        # the transcription's numbers (its parameters p, collocation.parameter_values) are
        # this scenario's: fixed into its functions
        wmx, pnum = ca.MX.sym("w", tr.w.shape[0]), ca.DM(tr.p)
        Fp = ca.Function("scenario_p", [tr.w, tr.p_sym],
                         [ca.vertcat(tr.g, tr.J_objective),
                          ca.vertcat(tr.J_objective, tr.J_regularisation, tr.violation)])
        F = ca.Function("scenario", [wmx], Fp(wmx, pnum)).expand()
        G, O = F(x)
        self.F = F
        self.JG = ca.Function("scenario_jac", [x], [ca.jacobian(G, x)])
        lg, lo = ca.SX.sym("lg", G.shape[0]), ca.SX.sym("lo", 3)
        self.HL = ca.Function("scenario_hess", [x, lg, lo],
                              [ca.triu(ca.hessian(ca.dot(lg, G) + ca.dot(lo, O), x)[0])])
        v = tr.sym
        Pp = ca.Function("parts_p", [tr.w, tr.p_sym], [v[k] for k in _PARTS])
        self.parts = ca.Function("parts", [wmx], Pp(wmx, pnum)).expand()


def _spec(problem: Problem, mesh, elastic=False) -> Spec:
    # the angular-velocity limit OMEGA_MARGIN inside its bound in the NLP (verification: the
    # problem's own limit)
    lim = dataclasses.replace(problem.limits,
                              omega_max=problem.limits.omega_max * (1.0 - OMEGA_MARGIN))
    return Spec(model=wf.model_for(problem), stiffness=problem.pole.stiffness,
                length=problem.pole.length, inv_axial=problem.pole.inv_axial,
                x0=problem.takeoff_state_before_plant, limits=lim,
                opt=problem.optimisation,
                release_chord_ratio=problem.simulation.release_chord_ratio, mesh=mesh,
                elastic=elastic, energy_loss=problem.takeoff.energy_loss,
                spring=problem.pole.spring)


# ============================================================================ workflow
def _resample(profile: TorqueProfile, h: float, n_knots: int) -> np.ndarray:
    return np.asarray(profile.value(np.arange(n_knots) * h), float).reshape(n_knots, -1)


def _simulate_scenario(run: Run, problem: Problem, prof: TorqueProfile, sc: Scenario,
                       release_time=None, T_hint=1.0):
    """Scenario ``sc`` of profile ``prof`` re-simulated (release at ``release_time``, or as
    the pole straightens when None): (profile, pole, x0, SimResult)."""
    pk = perturbed_profile(prof, sc)
    pole = perturbed_pole(problem.pole, sc)
    # the speed perturbed before the plant, the pole phase after it (as the NLP)
    xb = perturbed_takeoff(problem.takeoff_state_before_plant,
                           len(problem.takeoff_state) // 2, sc)
    nq = len(xb) // 2
    x0 = np.concatenate([xb[:nq], np.asarray(plant(xb[nq:], problem.takeoff.energy_loss),
                                             float).ravel()])
    t_max = max(problem.simulation.t_max, 1.5 * (release_time or T_hint))
    kw = dict(release_time=release_time) if release_time is not None else {}
    sim = run.simulate(torques=pk, pole=pole, x0=x0, t_max=t_max, **kw)
    if release_time is not None:
        check_release_chord(sim, problem.simulation.release_chord_ratio)
    return pk, pole, x0, sim


def _guesses(run, problem, scs, prof, T0, nominal_cols):
    """Each scenario's warm start from the re-simulation of ``prof`` perturbed: (columns,
    perturbed profile, release time); a scenario that does not release (or not within the
    phase-duration bounds) starts from the nominal vault."""
    o = problem.optimisation
    out = []
    for sc in scs:
        pk, _, _, sim = _simulate_scenario(run, problem, prof, sc, T_hint=T0)
        if sim.released and o.T_min < sim.release_time < o.T_max:
            out.append((sim.columns, pk, float(sim.release_time)))
        else:
            out.append((nominal_cols, pk, T0))
    return out


def _scenario_report(problem, sc, pk, pole, x0, sim, h_nlp=None, px_nlp=None, T=None,
                     tol=None) -> dict:
    """One scenario's entry of the ``robust`` block."""
    violations = check_limits(problem, sim, torques=pk, rel=VERIFY_REL)
    broken = [v.words for v in violations]
    rh = sim.summary.get("peak_height_m", float("nan")) if sim.released else float("nan")
    d = sc.as_dict()
    d.update(peak_height_m=h_nlp, resimulated_peak_height_m=float(rh) if rh == rh else None,
             peak_x_m=px_nlp, resimulated_peak_x_m=(float(sim.summary.get("peak_x_m"))
                                                   if sim.released else None),
             release_time_s=float(T if T is not None else sim.release_time),
             outcome=sim.outcome, outcome_reason=sim.reason, limits_broken=broken,
             limit_violations=[v.to_dict() for v in violations],
             valid=bool(sim.outcome == "valid" and not broken))
    if h_nlp is not None:
        diff = abs(h_nlp - rh) if rh == rh else float("inf")
        d["difference_m"] = diff if math.isfinite(diff) else None
        d["verified"] = bool(d["valid"] and diff <= tol)
    return d


def _evaluate(run, problem, nlp: RobustNLP, w) -> list:
    """Every scenario of a solution re-simulated, releasing at its T_k: (entry, sims)."""
    prof = nlp.profile(w)
    entries, sims = [], []
    tol = problem.optimisation.verify_tolerance
    for sc, tr, wk in zip(nlp.scs, nlp.trs, nlp.split(w)[3]):
        rep = call(tr.report_f, wk)
        hk, pxk, Tk = float(rep[0]), float(rep[1]), float(rep[4])
        pk, pole, x0, sim = _simulate_scenario(run, problem, prof, sc, release_time=Tk)
        entries.append(_scenario_report(problem, sc, pk, pole, x0, sim, hk, pxk, Tk, tol))
        sims.append((pk, pole, x0, sim))
    return entries, sims


def _scenario_guesses(nlp: RobustNLP, w) -> list:
    """(columns, perturbed profile, T_k) of every scenario of a solution (a warm start)."""
    prof = nlp.profile(w)
    out = []
    for sc, tr, wk in zip(nlp.scs, nlp.trs, nlp.split(w)[3]):
        sol = tr.unpack(wk)
        T = float(sol["T"][0])
        # the scenario's own mesh (its interval lengths), not the signature's uniform fractions
        frac = np.asarray(sol["H"], float) / T
        mesh_t = np.concatenate([[0.0], np.cumsum(frac)])
        t_col = np.concatenate([mesh_t[i] + tr.tau[1:] * frac[i] for i in range(tr.N)])
        on_mesh = SimpleNamespace(m=tr.m, mesh_t=mesh_t, t_col=t_col, N=tr.N)
        out.append((solution_columns(on_mesh, sol), perturbed_profile(prof, sc), T))
    return out


def _build(run, problem, scs, prof, h, guesses, elastic=False, layouts=None):
    """The robust NLP on the grid of spacing h for these guesses, and its start vector."""
    if layouts is None:
        layouts = [_layout(h, sc.shift, T) for sc, (_, _, T) in zip(scs, guesses)]
    n_knots = max(lay.j for lay in layouts) + 2
    nlp = call(RobustNLP, problem, scs, layouts, n_knots, h, elastic)
    ws = [_guess(tr, lay, sc, h, *g) for tr, lay, sc, g in zip(nlp.trs, layouts, scs, guesses)]
    return nlp, nlp.pack_all(h, _resample(prof, h, n_knots), ws)


def _guess(tr: Transcription, lay: _Layout, sc: Scenario, h: float, cols, prof, T):
    """A scenario's start vector from a trajectory, on its own mesh (the layout's points for a
    release at T), with optimise.guess_from_trajectory."""
    pts = lay.points(h, sc.shift, T)
    frac = np.diff(pts) / T
    mesh_t = pts / T
    t_col = np.concatenate([mesh_t[i] + tr.tau[1:] * frac[i] for i in range(len(frac))])
    on_mesh = SimpleNamespace(m=tr.m, mesh_t=mesh_t, t_col=t_col, frac=frac, spec=tr.spec,
                              pack=tr.pack, with_power_split=tr.with_power_split)
    return call(guess_from_trajectory, on_mesh, cols, prof, T)


def _relayout(nlp: RobustNLP, w) -> list | None:
    """New layouts when a release ends on the edge of its knot segment (None: none does): its
    last interval on its upper bound (the segment's end, ``robust_window``) or on its lower
    bound ``H_MIN`` (the knot). A release inside its segment stays, however close to the knot
    (measured, half set: the shift +10 ms release 1.25 ms after its knot, within EPS, was moved
    a segment earlier, and that solve, 33 iterations, ended at a lower optimum)."""
    h, _, _, ws = nlp.split(w)
    new, moved = [], False
    for sc, tr, lay, wk in zip(nlp.scs, nlp.trs, nlp.layouts, ws):
        H = tr.unpack(wk)["H"]
        j = lay.j
        if H[-1] >= h - EDGE:
            j += 1
        elif H[-1] <= H_MIN + EDGE and j > lay.i0:
            j -= 1
        moved |= j != lay.j
        new.append(_Layout(lay.i0, j))
    return new if moved else None


def robustness_of(run, problem, prof, scs, T_hint) -> list:
    """The scenarios of a profile whose planned release is at ``T_hint`` (s) re-simulated, as
    the report's robustness table: the nominal one released at ``T_hint`` (the vault the
    profile's verification passed), the others as the pole straightens. One entry per
    scenario."""
    out = []
    for sc in scs:
        kw = dict(release_time=T_hint) if sc.case == "nominal" else dict(T_hint=T_hint)
        pk, pole, x0, sim = _simulate_scenario(run, problem, prof, sc, **kw)
        out.append(_scenario_report(problem, sc, pk, pole, x0, sim))
    return out


def _heights(entries, key="resimulated_peak_height_m") -> dict:
    hs = [e[key] for e in entries]
    ok = [x for x in hs if x is not None]
    worst = min(ok) if len(ok) == len(hs) else None
    k = int(np.argmin(ok)) if worst is not None else None
    return dict(nominal_height_m=hs[0], worst_height_m=worst,
                worst_case=entries[k]["case"] if k is not None else None,
                mean_height_m=float(np.mean(ok)) if len(ok) == len(hs) else None,
                all_valid=all(e["valid"] for e in entries),
                invalid=[e["case"] for e in entries if not e["valid"]])


#: the robust NLP's Ipopt iteration cap per solve, in units of ``optimisation.max_iter``
ITER_FACTOR = 1


def optimise_robust(problem: Problem, robust: Robust | None = None, init=None, progress=None,
                    time_limit=None, max_iter=None) -> OptimiseResult:
    """The robust optimum of ``problem`` over the scenarios of ``robust`` (default:
    ``problem.optimisation.robust``, else the defaults); see the module docstring.

    Returns the nominal scenario as an :class:`~vaultopt.solve.optimise.OptimiseResult`
    (profile, its re-simulation, stats), with ``robust`` the block of solution.json: every
    scenario's height (the NLP's and re-simulated), outcome and broken limits, the worst and
    mean heights, and the plain optimum's scenarios for comparison.
    """
    robust = robust or problem.optimisation.robust or Robust()
    o = problem.optimisation
    t_start = time.perf_counter()
    run = Run(problem, progress, time_limit, max_iter)
    names = wf.model_for(problem).joint_names
    scs = scenarios(robust, names)
    # 1. the plain optimum: the warm start, and the comparison
    plain = call(optimise, problem, init=init, diagnose=False, time_limit=run.left(),
                 max_iter=max_iter)
    run.solves += [dict(s, what=f"plain optimum: {s['what']}") for s in plain.stats["solves"]]
    T0 = float(plain.T)
    # the robust solves get ITER_FACTOR times the per-solve cap (measured since the free
    # power-split direction and the pivot tolerance were fixed: 37-89 iterations for a
    # converging robust solve, 3 and 9 scenarios, mesh 8-9; 341 for the failed full set)
    run.max_iter *= ITER_FACTOR
    plain_rob = robustness_of(run, problem, plain.profile, scs, T0)
    log.info("plain optimum %.3f m; its scenarios: %s", plain.peak_height_m,
             ", ".join(f"{e['case']} {e['resimulated_peak_height_m'] or float('nan'):.3f} m "
                       f"{'valid' if e['valid'] else 'NOT valid'}" for e in plain_rob))
    # 2. the knot grid: the nominal release in the middle of its last segment
    N = plain.stats["mesh_intervals"]
    h = T0 / (N - 0.5)
    prof = TorqueProfile(np.arange(N + 2) * h, _resample(plain.profile, h, N + 2))
    nominal_cols = plain.sim.columns
    guesses = _guesses(run, problem, scs, prof, T0, nominal_cols)
    notes, history = [], []
    # 3. the full set straight from the plain optimum's scenario re-simulations; only when that
    # fails, the continuation in the size of the perturbations (from the same start)
    first, direct = _direct(run, problem, scs, prof, h, guesses)
    continuation = []
    if first is None:
        prof, h, guesses, continuation = _continuation(run, problem, robust, names, scs, prof,
                                                       h, guesses)
    stuck = bool(continuation) and continuation[-1]["nlp_worst_height_m"] is None
    layouts = None
    nlp = None
    kept = None    # (nlp, out, entries, sims, how) of the last converged, evaluated solve
    for attempt in range(o.max_refinements + 1):
        relayouts, ok_solve = 0, None
        while True:
            if first is not None and attempt == 0 and relayouts == 0:
                nlp, out = first        # the direct solve converged: its solution
            else:
                nlp, w0 = _build(run, problem, scs, prof, h, guesses, layouts=layouts)
                log.info(f"robust NLP: {len(scs)} scenarios, {nlp.n_p} knot intervals of "
                         f"{h * 1000:.1f} ms, {nlp.w.shape[0]} variables, {nlp.g.shape[0]} "
                         "constraints")
                if attempt == 0 and relayouts == 0 and stuck:
                    # a smaller set already failed: straight to the feasibility phase of the
                    # full set (which solves the problem itself when it finds every slack
                    # zero); measured, the direct solve after a failed x 2/3 step ran 484 s
                    # without a verdict and left the feasibility phase 42 s
                    log.info("a continuation step failed: the full set goes to its "
                             "feasibility phase")
                    out = dict(w=w0, success=False, iterations=0,
                               status="Not_Solved (a smaller perturbation set failed)",
                               constraint_violation=call(nlp.max_violation, w0),
                               n_variables=int(nlp.w.shape[0]),
                               n_constraints=int(nlp.g.shape[0]))
                    break
                opts = run.options
                if relayouts:    # from the solution before, its release moved: a warm start
                    run.options = {**opts, **RELAYOUT_OPTIONS}
                try:
                    out = run.solve(nlp, w0, ("robust" if attempt == 0 else
                                              "robust, finer knots")
                                    + (", a release moved" if relayouts else ""),
                                    share=(FIRST_SOLVE_SHARE if attempt == 0 and relayouts == 0
                                           else 1.0))
                finally:
                    run.options = opts
            if not out["success"]:
                if ok_solve is not None:   # a moved release failed: the solve before stays
                    nlp, out = ok_solve
                    notes.append("moving a release to the next knot segment failed; the solve "
                                 "before is kept")
                break
            if ok_solve is not None and nlp.objective_value(out["w"]) > \
                    ok_solve[0].objective_value(ok_solve[1]["w"]):
                # the moved release converged to a lower local optimum (measured on the half
                # set while a release within EPS of its knot still moved: worst case 6.230 m
                # in the NLP against 6.249 m): the solve before, as valid a profile, stays
                notes.append("moving a release to the next knot segment converged to a lower "
                             "optimum; the solve before is kept")
                nlp, out = ok_solve
                break
            ok_solve = (nlp, out)
            new = _relayout(nlp, out["w"])
            if new is None or relayouts >= MAX_RELAYOUTS or run.expired():
                break
            relayouts += 1
            log.info("a release ended on the edge of its knot segment: solving again with "
                     "it in the next segment")
            layouts, guesses = new, _scenario_guesses(nlp, out["w"])
            prof, h = nlp.profile(out["w"]), nlp.split(out["w"])[0]
        how = "direct"
        if not out["success"] and kept is not None:
            notes.append(f"the solve on {nlp.n_p} knot intervals failed ({out['status']}); "
                         f"the solution on {kept[0].n_p} knot intervals is kept")
            break
        if (not out["success"] and CAP_STATUSES.get(out["status"]) == "time"
                and out["constraint_violation"] <= NEARLY_FEASIBLE and not run.expired()):
            # stopped by its share of the time while nearly feasible: go on from there (the
            # feasibility phase from the start found a worse local least violation)
            log.info("the robust solve stopped by its share of the time, nearly feasible: "
                     "going on from its last iterate")
            o2 = run.solve(nlp, out["w"], "robust, continued")
            if o2["success"] or o2["constraint_violation"] < out["constraint_violation"]:
                out = o2
        if not out["success"]:
            out, how, words, nlp = _feasibility(run, problem, scs, nlp, guesses, prof, h, out)
            if how == "infeasible":
                notes.append("no torque profile found that keeps every scenario a valid vault "
                             "within every limit; the closest profile found (least violation "
                             "of the limits over all scenarios) misses: " + "; ".join(words))
        entries, sims = _evaluate(run, problem, nlp, out["w"])
        ok = all(e.get("verified") for e in entries)
        history.append(dict(knot_intervals=nlp.n_p, knot_spacing_s=nlp.split(out["w"])[0],
                            status=out["status"], solved=how, iterations=out["iterations"],
                            verified=ok, worst_resimulated_m=_heights(entries)["worst_height_m"]))
        kept = (nlp, out, entries, sims, how)
        if ok or not out["success"] or attempt == o.max_refinements or run.expired():
            break
        bad = [e["case"] for e in entries if not e.get("verified")]
        log.info("not verified (%s): halving the knot spacing", ", ".join(bad))
        w = out["w"]
        prof, h = nlp.profile(w), nlp.split(w)[0] / 2
        guesses = _scenario_guesses(nlp, w)
        layouts = [_Layout(_first_knot(h, sc.shift), 2 * lay.j + 1
                           if (T - sc.shift) - (2 * lay.j + 1) * h > EPS else 2 * lay.j)
                   for sc, lay, (_, _, T) in zip(scs, nlp.layouts, guesses)]
    nlp, out, entries, sims, how = kept
    w = out["w"]
    converged = bool(out["success"])
    prof = nlp.profile(w)
    sol0 = nlp.unpack(w)
    rep0 = call(nlp.trs[0].report_f, nlp.split(w)[3][0])
    pk0, pole0, x00, sim0 = sims[0]
    heights = _heights(entries)
    nlp_heights = _heights(entries, "peak_height_m")
    verified = all(e.get("verified") for e in entries) and converged
    msg = list(notes)
    if converged and not heights["all_valid"]:
        msg.append("converged, but the re-simulations of " + ", ".join(
            f"{e['case']} ({e['outcome']}" + (f"; {e['limits_broken'][0]}" if e["limits_broken"]
                                              else "") + ")"
            for e in entries if not e["valid"]) + " are not valid vaults within every limit")
    elif converged and not verified:
        msg.append("the re-simulations do not reproduce the heights of "
                   + ", ".join(f"{e['case']} ({(e['difference_m'] or float('inf')) * 100:.1f} cm)"
                               for e in entries if not e.get("verified")))
    if not converged and how != "infeasible":
        msg.append(f"no robust optimum: stopped by the time limit of {run.time_limit:g} s"
                   if run.cap == "time" else
                   f"no robust optimum: Ipopt did not converge ({out['status']})")
        msg += nlp.violations(w)
    if not (converged and heights["all_valid"]):
        ok = [c for c in continuation if c.get("all_valid")]
        if ok:
            c = ok[-1]
            r = scaled_robust(robust, c["fraction"])
            msg.append(f"every scenario a valid vault (re-simulated) up to the perturbations x "
                       f"{c['fraction']:.2g} ({_settings_words(r)}): worst case "
                       f"{c['worst_resimulated_m']:.3f} m ({c['worst_case']}), nominal "
                       f"{c['nominal_resimulated_m']:.3f} m")
    block = dict(objective=nlp.objective,
                 settings=dict(torque_scale=robust.torque_scale, time_shift_s=robust.time_shift,
                               stiffness_scale=robust.stiffness_scale,
                               speed_shift_mps=robust.speed_shift),
                 n_scenarios=len(scs), scenarios=entries, **heights,
                 nlp_worst_height_m=nlp_heights["worst_height_m"],
                 knots=dict(n_knots=nlp.n_p + 1, spacing_s=nlp.split(w)[0],
                            release_segments=[lay.j for lay in nlp.layouts]),
                 verified=bool(verified), history=history, direct=direct,
                 continuation=continuation,
                 plain=dict(peak_height_m=plain.peak_height_m,
                            resimulated_peak_height_m=plain.resimulated_peak_height_m,
                            valid=bool(plain.valid), release_time_s=T0, scenarios=plain_rob,
                            **_heights(plain_rob)),
                 message="; ".join(msg))
    wall = time.perf_counter() - t_start
    stats = dict(iterations=sum(s["iterations"] for s in run.solves), status=out["status"],
                 wall_time_s=wall, constraint_violation=out["constraint_violation"],
                 mesh_intervals=nlp.trs[0].N, degree=nlp.d, scheme=o.scheme,
                 n_variables=out["n_variables"], n_constraints=out["n_constraints"],
                 verified=bool(verified), solved=how, history=history, limits_broken=[
                     b for e in entries for b in (f"{e['case']}: {x}" for x in
                                                  e["limits_broken"])],
                 time_limit_s=run.time_limit, max_iter=run.max_iter, cap=run.cap,
                 solves=run.solves, robust=True)
    viol = [] if converged else nlp.violations(w)
    return OptimiseResult(converged=converged and heights["all_valid"], status=out["status"],
                          message="; ".join(msg), profile=prof, pole=pole0, x0=x00,
                          T=float(sol0["T"][0]), peak_height_m=float(rep0[0]),
                          peak_x_m=float(rep0[1]), sim=sim0, stats=stats, violations=viol,
                          nlp=dict(Wpos=np.asarray(rep0[2]).ravel().tolist()),
                          solver_log="".join(run.stderr), robust=block)


def _settings_words(r: Robust) -> str:
    """The perturbations of ``r`` in words ("torques -/+2.5 %, the profile -/+10 ms")."""
    out = []
    if r.torque_scale > 0:
        out.append(f"torques -/+{r.torque_scale * 100:.3g} %")
    if r.time_shift > 0:
        out.append(f"the profile -/+{r.time_shift * 1000:.3g} ms")
    if r.stiffness_scale > 0:
        out.append(f"pole stiffness -/+{r.stiffness_scale * 100:.3g} %")
    if r.speed_shift > 0:
        out.append(f"take-off speed -/+{r.speed_shift:.3g} m/s")
    return ", ".join(out)


def scaled_robust(robust: Robust, fraction: float) -> Robust:
    """``robust`` with every perturbation x ``fraction`` (the steps of the continuation)."""
    return dataclasses.replace(robust, torque_scale=robust.torque_scale * fraction,
                               time_shift=robust.time_shift * fraction,
                               stiffness_scale=robust.stiffness_scale * fraction,
                               speed_shift=robust.speed_shift * fraction)


def _direct(run, problem, scs, prof, h, guesses):
    """The full scenario set solved straight from the plain optimum's scenario re-simulations
    (``guesses``), within ``DIRECT_SHARE`` of the time left and ``DIRECT_ITER`` iterations.
    Returns ((nlp, solve output) if it converged, else None; the record of the attempt for
    solution.json). Measured (half set, 9 scenarios, mesh 10): 76 iterations, against 5 solves
    of 231 iterations with the continuation, and a worst case as high or higher."""
    nlp, w0 = _build(run, problem, scs, prof, h, guesses)
    log.info(f"robust NLP: {len(scs)} scenarios, {nlp.n_p} knot intervals of {h * 1000:.1f} "
             f"ms, {nlp.w.shape[0]} variables, {nlp.g.shape[0]} constraints; straight from "
             "the plain optimum")
    cap, max_iter = run.cap, run.max_iter
    run.max_iter = min(max_iter, DIRECT_ITER)
    try:
        out = run.solve(nlp, w0, "robust, straight from the plain optimum", share=DIRECT_SHARE)
    finally:
        run.max_iter = max_iter
    if not run.expired():
        run.cap = cap    # a cap of this attempt alone is no cap of the run
    record = dict(status=out["status"], iterations=out["iterations"],
                  converged=bool(out["success"]))
    if out["success"]:
        return (nlp, out), record
    log.info("the full set straight from the plain optimum did not converge (%s): the "
             "continuation in the size of the perturbations", out["status"])
    return None, record


def _continuation(run, problem, robust, names, scs, prof, h, guesses):
    """Continuation in the size of the perturbations: the robust NLP solved with every
    perturbation x CONTINUATION[0], then x CONTINUATION[1], ..., each from the solution before
    (its profile, knot spacing and every scenario's states); the full problem then starts from
    the last converged step. Measured on the defaults (mesh 8): the full problem from the plain
    optimum ended Infeasible_Problem_Detected after 341 iterations (378 s under load); a
    third of the perturbations converged in 69 iterations (24 s). A failed step ends the
    continuation (the full problem starts from the step before). Returns (profile, h, guesses,
    record of the steps)."""
    record = []
    for frac in CONTINUATION:
        if run.expired():
            break
        scs_a = scenarios(scaled_robust(robust, frac), names)
        g_a = [(c, perturbed_profile(prof, sc), T) for (c, _, T), sc in zip(guesses, scs_a)]
        nlp, w0 = _build(run, problem, scs_a, prof, h, g_a)
        out = run.solve(nlp, w0, f"robust, perturbations x {frac:.2g}", share=STEP_SHARE)
        step = dict(fraction=frac, status=out["status"], iterations=out["iterations"],
                    nlp_worst_height_m=None)
        record.append(step)
        if not out["success"]:
            log.info("continuation: perturbations x %.2g did not converge (%s); the full problem "
                     "starts from the step before", frac, out["status"])
            break
        step["nlp_worst_height_m"] = float(call(nlp.report_f, out["w"]))
        # re-simulated, as the final answer is: the largest perturbations survived so far
        entries, _ = _evaluate(run, problem, nlp, out["w"])
        hs = _heights(entries)
        step.update(all_valid=hs["all_valid"], verified=all(e.get("verified") for e in entries),
                    worst_resimulated_m=hs["worst_height_m"], worst_case=hs["worst_case"],
                    nominal_resimulated_m=hs["nominal_height_m"])
        g = _scenario_guesses(nlp, out["w"])
        prof, h = nlp.profile(out["w"]), nlp.split(out["w"])[0]
        guesses = [(c, perturbed_profile(prof, sc), T) for (c, _, T), sc in zip(g, scs)]
        log.info("continuation: perturbations x %.2g converged (%d iterations), worst case "
                 "%.3f m (NLP), re-simulated %s", frac, out["iterations"],
                 step["nlp_worst_height_m"],
                 "every scenario valid" if hs["all_valid"] else "NOT valid: "
                 + ", ".join(hs["invalid"]))
    return prof, h, guesses, record


def _feasibility(run, problem, scs, nlp, guesses, prof, h, first):
    """After a failed robust solve: every scenario's limits with slacks (elastic mode), least
    violation, its releases moved to other knot segments while one ends on a segment's edge.
    Every slack zero: solved again from there ("recovered"). Otherwise the closest profile, and
    in words which scenario misses which limit ("infeasible")."""
    layouts = nlp.layouts
    # start from the failed solve's last iterate (its guesses otherwise): measured, the failed
    # solve had come closer to every limit than the start
    guesses = _scenario_guesses(nlp, first["w"])
    prof, h = nlp.profile(first["w"]), nlp.split(first["w"])[0]
    done = None    # the last converged feasibility solve: (elastic NLP, its output)
    for _ in range(MAX_RELAYOUTS + 1):
        el, w0 = _build(run, problem, scs, prof, h, guesses, elastic=True, layouts=layouts)
        if run.expired():
            break
        oe = run.solve(el, w0, "robust feasibility phase (least violation over the scenarios)")
        if not oe["success"]:
            if done is None:
                return first, "failed", [f"the feasibility phase failed too ({oe['status']})"], nlp
            break   # with a release moved it failed (measured: timed out): the one before stays
        done = (el, oe)
        new = _relayout(el, oe["w"])
        if new is None or run.expired():
            break
        layouts, guesses = new, _scenario_guesses(el, oe["w"])
        prof, h = el.profile(oe["w"]), el.split(oe["w"])[0]
    if done is None:
        return first, "failed", [], nlp
    el, oe = done
    prof, h = el.profile(oe["w"]), el.split(oe["w"])[0]
    guesses = _scenario_guesses(el, oe["w"])
    if el.layouts is not nlp.layouts:
        nlp, _ = _build(run, problem, scs, prof, h, guesses, layouts=el.layouts)
    h2, P, _, ws = el.split(oe["w"])
    wfull = nlp.pack_all(h2, P, [tr.pack(etr.unpack(wk)) for tr, etr, wk in
                                 zip(nlp.trs, el.trs, ws)])
    if el.largest_slack(oe["w"]) <= FEASIBLE_SLACK:
        out = run.solve(nlp, wfull, "robust, from the feasibility phase's profile")
        if out["success"]:
            return out, "recovered", [], nlp
    words = el.slack_words(oe["w"])
    out = dict(oe, w=wfull, success=False, status="Infeasible (least-violation profile)",
               constraint_violation=call(nlp.max_violation, wfull))
    return out, "infeasible", words, nlp


def outcome_words(entry: dict) -> str:
    """A scenario's outcome in words (for the terminal and the report)."""
    if entry["valid"]:
        return "valid"
    if entry["outcome"] != "valid":
        return f"{entry['outcome']} ({OUTCOMES.get(entry['outcome'], '')})"
    lb = entry["limits_broken"]
    more = f" and {len(lb) - 1} more" if len(lb) > 1 else ""
    return f"breaks {lb[0]}{more}"
