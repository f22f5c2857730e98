"""Forward simulation of a vault: take-off state + torque profile -> trajectory, release, flight.

Method: the index-1 DAE of vault.py (pole unknowns as algebraic states) integrated by SUNDIALS
IDAS through CasADi (variable order BDF, error control on the states; the quadratures are
integrated on the same steps, ``quad_err_con`` off: measured the same to ~3e-6), chunk by chunk
between torque knots so that the piecewise-linear torque is smooth inside each call. The work of
the joints is integrated as quadratures (W_j = int P_j dt, P1 = M1 dbeta/dt, P2 = M2 dtheta/dt),
which makes the energy balance (kinetic + potential + strain - W1 - W2 = const) an independent
check of the whole model. A fixed-step RK4 (the thesis's scheme, 4.6) with a warm-started Newton
pole solve at every stage is available for comparison.

The positive work of joint j is W_j + int max(-P_j, 0) dt, the negative part a quadrature too:
exact, never below the net work, independent of the output rate.

Events (docs/model.md, "Events, independent of the output rate"): the release, when the chord
reaches ``release_chord_ratio`` * L, or at ``release_time``; failures (the pole in tension, a
body point below ground, the pole past vertical, a lost pole solution). In the first output
sample interval where any has happened, each is located inside it (the release by the cubic
Hermite interpolant of the chord, failures by the Illinois method on their event functions with
the integrator) and the earliest wins; the outcome and its time do not depend on the output
rate. Failed vaults are results, classified in ``outcome``; decathlon points only for a valid
one (``SimResult.set_outcome``).

``Simulator(compiled=True)``: the same IDAS with its functions compiled to machine code
(compiled.py, cached on disk), the same vault to ~1e-10 m in about 35 % less time.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

import vaultopt._interrupt as interrupt
from vaultopt._runtime import native_stderr
from vaultopt.model.constants import BAR_ZONE, G, GROUND_Y
from vaultopt.model.flight import (bar_clearance, body_point_names, decathlon_points, flight,
                                   release_function)
from vaultopt.model.pole import PoleProperties, PoleSolver
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import NPAR, VaultModel
from vaultopt.problem.types import Simulation
from vaultopt.solve import compiled as compiled_mod

#: rad past vertical that the pole chord may rotate before release counts as a failure
PAST_VERTICAL_MARGIN = 0.35

#: events of the pole-support phase, in the order that breaks a tie in time: the pole solution
#: lost (non-finite values), the pole in tension (Rn < 0), a body point below ground, the pole
#: past vertical, the release chord reached
EVENT_KINDS = ("lost", "tension", "ground", "past_vertical", "release")
#: the outcome of each failure event
EVENT_OUTCOMES = {"lost": "no_pole_solution", "tension": "no_pole_solution",
                  "ground": "below_ground", "past_vertical": "pole_past_vertical"}

#: outcomes of a simulated vault; only "valid" is a successful vault in the sense of thesis 6.1
OUTCOMES = {
    "valid": "released with the CoM moving towards the mat and the peak in the bar zone",
    "peak_outside_bar_zone": "released, but the peak of the flight is outside the bar zone",
    "thrown_back": "released moving back towards the runway (the pole threw the athlete back)",
    "pole_past_vertical": "the pole rotated past vertical before it straightened",
    "below_ground": "a part of the athlete went below ground",
    "no_pole_solution": "no compressive pole solution: the pole would pull on the box",
    "no_release": "the pole did not straighten within the simulated time",
    "integration_failure": "the integrator failed",
}


@dataclass
class SimResult:
    """A simulated vault. ``columns`` holds the trajectory (SI, unit in each name)."""

    columns: dict
    outcome: str
    reason: str
    release_time: float
    released: bool
    summary: dict = field(default_factory=dict)

    @property
    def t(self):
        return self.columns["time_s"]

    def set_outcome(self, outcome: str, reason: str) -> None:
        """Classify the vault (``OUTCOMES``): the outcome, its reason and, in the summary, the
        outcome keys and the decathlon points, which only a valid vault scores (None otherwise,
        with the reason in ``decathlon_points_reason``)."""
        self.outcome, self.reason = outcome, reason
        s = self.summary
        s["outcome"], s["outcome_reason"] = outcome, reason
        if outcome == "valid":
            s["decathlon_points"] = decathlon_points(s["peak_height_m"])
            s["decathlon_points_reason"] = None
        else:
            s["decathlon_points"] = None
            s["decathlon_points_reason"] = f"not a valid vault ({outcome}): {reason}"


def as_profile(torques, n_joints):
    """The torques as a TorqueProfile (None: no torque at any joint)."""
    return TorqueProfile.zeros(n_joints) if torques is None else torques


class Simulator:
    """Builds the integrators for one athlete once; ``run`` simulates a vault."""

    CHUNK = 0.25  # s, longest integrator call (restarts cost ~1 ms each)
    #: s, width of the bracket to which a failure event is located inside a sample interval
    EVENT_TOL = 1e-10
    #: Hz, the least rate at which the events are looked for (below it, at this rate with the
    #: output samples a subset): an event that begins and ends within 1 / EVENT_RATE can pass
    #: unseen, and only at output rates below this is that independent of the output rate
    EVENT_RATE = 500.0
    #: output counts of compiled integrators: a call's count is rounded up to one of these, so
    #: that a handful of integrators (compiled once, cached on disk) serve every chunk
    COMPILED_SIZES = (1, 4, 8, 12, 16, 24, 32, 48, 64, 96, 128)

    def __init__(self, model: VaultModel, rtol=1e-10, atol=1e-10, compiled=False):
        """``compiled``: IDAS with machine-code functions (compiled.py; about 35-40 % less time per
        vault, the same results; about 0.5 s per integrator the first time on a machine, then
        cached)."""
        self.model = model
        self.rtol, self.atol = rtol, atol
        self.compiled = compiled
        self.compiled_error = ""
        m = model
        x, z = ca.SX.sym("x", m.nx), ca.SX.sym("z", m.nz)
        nu = m.nu
        # parameters: t_a, h, u_a (nu), slope (nu), par (NPAR)
        p = ca.SX.sym("p", 2 + 2 * nu + NPAR)
        tau = ca.SX.sym("tau")
        h, ua, sl, par = p[1], p[2:2 + nu], p[2 + nu:2 + 2 * nu], p[2 + 2 * nu:]
        u = ua + sl * (h * tau)
        xdot, r = m.dae_f(x, z, u, par)
        # quadratures: the model's (beta dM1/dt for W1 by parts, M_j dtheta_j/dt for j >= 2)
        # and the negative part of every joint power, max(-P_j, 0), so that the positive work
        # W_j+ = W_j + int max(-P_j, 0) dt is exact and never below the net work W_j
        s = m.sym
        neg = ca.fmax(-ca.vertcat(*m.expr["powers"]), 0.0)
        self._quad_f = ca.Function("vault_quads", [s.x, s.z, s.u, s.ud, s.par],
                                   [ca.vertcat(m.quad_f(s.x, s.z, s.u, s.ud, s.par), neg)])
        quad = self._quad_f(x, z, u, sl, par)
        self._dae = {"x": x, "z": z, "p": p, "t": tau, "ode": h * xdot, "alg": r,
                     "quad": h * quad}
        self._integrators = {}
        self._maps = {}
        self.nquad = 2 * nu

    def _map(self, f, n):
        """f.map(n), cached (building a map costs about as much as evaluating it)."""
        key = (f.name(), n)
        if key not in self._maps:
            self._maps[key] = f.map(n)
        return self._maps[key]

    def _n_out(self, n):
        """The output count an integrator call actually uses for a request of n."""
        if not self.compiled:
            return n
        return next((s for s in self.COMPILED_SIZES if s >= n), n)

    def _integrator(self, n_out):
        if n_out not in self._integrators:
            grid = np.linspace(0.0, 1.0, n_out + 1)[1:]
            opts = {"abstol": self.atol, "reltol": self.rtol, "calc_ic": True,
                    "max_num_steps": 20000, "show_eval_warnings": False,
                    "disable_internal_warnings": True}
            f = None
            if self.compiled:
                f, why = compiled_mod.integrator("vault_idas", self._dae, grid, opts)
                if f is None:   # same results without: fall back, and say why once
                    self.compiled, self.compiled_error = False, why
            if f is None:
                f = ca.integrator("vault_idas", "idas", self._dae, 0.0, grid, opts)
            self._integrators[n_out] = f
        return self._integrators[n_out]

    # ---------------------------------------------------------------------------------------
    def run(self, pole: PoleProperties, x0, torques: TorqueProfile | None = None,
            settings: Simulation | None = None, bar_zone=BAR_ZONE) -> "SimResult":
        """Simulate one vault from take-off to release (or failure).

        Parameters
        ----------
        pole : PoleProperties
            Stiffness (N m^2), length (m), optional axial stiffness (N).
        x0 : array_like, shape (nx,)
            Take-off state (q, qd), ordered as ``VaultModel.state_names``.
        torques : TorqueProfile, optional
            Joint torques (N m); None: no torque.
        settings : Simulation, optional
            Release criterion, method, tolerances, output rate ([simulation] of a problem).
        bar_zone : (float, float)
            x range (m) in which the peak must lie for a valid vault.

        Returns
        -------
        SimResult
            The trajectory (SI columns), its outcome and summary numbers.
        """
        opt = settings or Simulation()
        bar = tuple(bar_zone)
        m = self.model
        prof = as_profile(torques, m.nu)
        par = np.array([pole.stiffness, pole.length, pole.inv_axial, *pole.spring_par])
        x0 = np.asarray(x0, float)
        polesolver = PoleSolver(pole)
        chord0 = self._chord(x0)
        sol0 = polesolver.solve(chord0, prof.value(0.0)[0])
        if not sol0.ok:
            cols = self._columns(np.array([0.0]), x0[:, None], np.full((3, 1), np.nan),
                                 prof, par, np.zeros((self.nquad, 1)))
            return self._finish(cols, "no_pole_solution",
                                f"no compressive pole solution at take-off: {sol0.message}",
                                0.0, False, pole, opt, bar)
        if opt.method == "rk4":
            return self._run_rk4(polesolver, pole, x0, sol0.z, prof, par, opt, bar)
        res = self._run_idas(pole, x0, sol0.z, prof, par, opt, bar)
        res.summary["integrator"] = ("idas, compiled" if self.compiled else
                                     f"idas (compiled unavailable: {self.compiled_error})"
                                     if self.compiled_error else "idas")
        return res

    def propagate(self, pole: PoleProperties, x, z, t0: float, t1: float, torques):
        """State (x, z) at t1 from (x, z) at t0 under ``torques`` (piecewise linear), by IDAS
        (split at the torque knots in between), or None if the integration fails. No events:
        for the local error of one collocation interval (optimise.py)."""
        prof = as_profile(torques, self.model.nu)
        par = np.array([pole.stiffness, pole.length, pole.inv_axial, *pole.spring_par])
        x, z = np.asarray(x, float), np.asarray(z, float)
        edges = [t0] + [t for t in prof.time if t0 < t < t1] + [t1]
        for a, b in zip(edges[:-1], edges[1:]):
            seg = self._integrate(x, z, a, b - a, prof, par, 1)
            if seg is None:
                return None
            x, z = seg[1][:, -1], seg[2][:, -1]
        return x, z

    def _chord(self, x):
        """Chord (m) from the pin to the hands."""
        return self._chord_rates(x)[0]

    def _chunks(self, prof, t_end, h_max):
        knots = [t for t in prof.time if 0.0 < t < t_end]
        edges = [0.0] + knots + [t_end]
        out = []
        for a, b in zip(edges[:-1], edges[1:]):
            n = max(1, int(math.ceil((b - a) / h_max - 1e-12)))
            out += [(a + (b - a) * i / n, a + (b - a) * (i + 1) / n) for i in range(n)]
        return out

    def _p(self, ta, h, prof, par):
        ua = prof.value(ta)
        sl = prof.slope(ta + 1e-12)
        return np.concatenate([[ta, h], ua, sl, par])

    def _integrate(self, x, z, ta, h, prof, par, n_out):
        """One integrator call over [ta, ta + h]; returns (t, X, Z, Q) at n_out points or None."""
        n_out = self._n_out(n_out)
        f = self._integrator(n_out)
        try:
            # a failed call is split and retried, or ends the vault with a reason in words:
            # IDAS's own messages on stderr would only confuse (kept when the call succeeds)
            with native_stderr() as cap:
                res = f(x0=x, z0=z, p=self._p(ta, h, prof, par))
        except RuntimeError:
            # a signal inside IDAS is run by CasADi's interrupt check and surfaces as a failed
            # call: stop, rather than split and retry (the signal was lost: measured, a Ctrl-C
            # 0.7 s into `vaultopt simulate` and the run went on to write its result)
            interrupt.check()
            return None
        if cap.text and not native_stderr.active():   # an outer capture has it already
            sys.stderr.write(cap.text)
        tg = ta + h * np.linspace(0.0, 1.0, n_out + 1)[1:]
        return tg, np.asarray(res["xf"]), np.asarray(res["zf"]), np.asarray(res["qf"])

    def _run_idas(self, pole, x0, z0, prof, par, opt, bar):
        m = self.model
        L = pole.total_length
        t_end = opt.release_time if opt.release_time is not None else opt.t_max
        ts, xs, zs, qs = [0.0], [x0], [np.asarray(z0, float)], [np.zeros(self.nquad)]
        x, z, qacc = x0, np.asarray(z0, float), np.zeros(self.nquad)
        outcome, reason, released = None, "", False
        ie = {n: i for i, n in enumerate(m.event_names)}
        queue = list(self._chunks(prof, t_end, self.CHUNK))
        target = L * opt.release_chord_ratio
        e_last = np.asarray(m.events_f(x0, z, prof.value(0.0), par)).ravel()
        while queue:
            ta, tb = queue.pop(0)
            if opt.release_time is None:
                # end the call shortly after the predicted release: integrating far into the
                # near-straight region (no pole solution beyond the compressive range) fails,
                # slowly; predict by a quadratic in time to a chord slightly past the target
                dt_rel = self._time_to_chord(x, z, prof.value(ta), par,
                                             target + 0.3 * (L - target))
                if dt_rel < tb - ta:
                    t_cut = ta + max(2e-3, 0.5 * dt_rel if dt_rel > 4e-3 else dt_rel)
                    if t_cut < tb - 1e-9:
                        queue.insert(0, (t_cut, tb))
                        tb = t_cut
            h = tb - ta
            n_out = max(2, int(math.ceil(h * opt.output_rate)))
            # events are looked for at least at EVENT_RATE, whatever the output rate: below it,
            # every k-th point of the call is an output sample
            k = max(1, int(math.ceil(math.ceil(h * self.EVENT_RATE) / n_out)))
            seg = self._integrate(x, z, ta, h, prof, par, n_out * k)
            if seg is None:
                if h > 2e-4:  # split and retry: an event may lie before the failure
                    queue[:0] = [(ta, ta + h / 4), (ta + h / 4, tb)]
                    continue
                outcome, reason = self._classify_loss(x, z, ta, prof, par, L)
                break
            tg, X, Z, Qd = seg
            Qd = Qd + qacc[:, None]
            out = (np.arange(tg.size) % k == k - 1 if tg.size == n_out * k
                   else np.ones(tg.size, bool))   # (compiled: the call's own count, all kept)
            u = prof.value(tg).T
            E = np.asarray(self._map(m.events_f, tg.size)(X, Z, u,
                                                           np.tile(par[:, None], tg.size)))
            _, hit = self._event_values(E, ie, opt)
            flagged = np.flatnonzero(np.any([hit[k] for k in EVENT_KINDS], axis=0))
            if flagged.size:
                i = int(flagged[0])
                # the sample interval (t_lo, tg[i]] holds the first event: locate each flagged
                # event's time in it and take the earliest (independent of the output rate)
                lo = ((ta, x, z, qacc, e_last) if i == 0 else
                      (tg[i - 1], X[:, i - 1], Z[:, i - 1], Qd[:, i - 1], E[:, i - 1]))
                hi = (tg[i], X[:, i], Z[:, i], Qd[:, i], E[:, i])
                kind, te, st = self._first_event([k for k in EVENT_KINDS if hit[k][i]], lo, hi,
                                                 prof, par, opt, ie, target)
                if kind == "release":
                    # the released state by one call from the chunk start (as every sample)
                    seg1 = self._integrate(x, z, ta, te - ta, prof, par, 1)
                    st = (seg1[1][:, 0], seg1[2][:, 0], seg1[3][:, 0] + qacc)
                    released, outcome = True, "released"
                else:
                    outcome = EVENT_OUTCOMES[kind]
                    reason = f"{_event_message(kind, st[3], ie)} at t = {te:.3f} s"
                keep = np.flatnonzero(out[:i])
                ts += list(tg[keep]) + [te]
                xs += list(X[:, keep].T) + [st[0]]
                zs += list(Z[:, keep].T) + [st[1]]
                qs += list(Qd[:, keep].T) + [st[2]]
                break
            ts += list(tg[out]); xs += list(X[:, out].T); zs += list(Z[:, out].T)
            qs += list(Qd[:, out].T)
            x, z, qacc, e_last = X[:, -1], Z[:, -1], Qd[:, -1], E[:, -1]
        if outcome is None:
            if opt.release_time is not None:
                released, outcome = True, "released"
            else:
                outcome = "no_release"
                reason = (f"the chord stayed below {opt.release_chord_ratio:.3f} L "
                          f"until t_max = {opt.t_max} s")
        cols = self._columns(np.array(ts), np.array(xs).T, np.array(zs).T, prof, par,
                             np.array(qs).T)
        return self._finish(cols, outcome, reason, ts[-1], released, pole, opt, bar)

    def _chord_rates(self, x, xd=None):
        """Chord l (m), its rate (m/s) and, given xdot, its acceleration (m/s^2)
        (``VaultModel.chord_f``)."""
        l, ld, ldd = (float(v) for v in self.model.chord_f(x, np.zeros(self.model.nx)
                                                          if xd is None else xd))
        return l, ld, (0.0 if xd is None else ldd)

    def _time_to_chord(self, x, z, u, par, target):
        """Predicted time (s) until the chord reaches ``target``: quadratic in t (inf if never)."""
        xd = np.asarray(self.model.dae_f(x, z, u, par)[0]).ravel()
        l, ld, ldd = self._chord_rates(x, xd)
        d = target - l
        if d <= 0:
            return 0.0
        linear = d / ld if ld > 0 else math.inf
        if abs(ldd) < 1e-9:
            return linear
        disc = ld * ld + 2 * ldd * d
        roots = [(-ld + sg * math.sqrt(disc)) / ldd for sg in (1, -1)] if disc >= 0 else []
        pos = [r for r in roots if r > 0]
        # the chord may decelerate now and accelerate later: never trust more than linear
        return min(pos + [linear])

    def _classify_loss(self, x, z, t, prof, par, L):
        ratio = self._chord(x) / L
        return "no_pole_solution", (f"no compressive pole solution beyond t = {t:.3f} s "
                                    f"(chord {ratio:.4f} L, M1 = {prof.value(t)[0]:.0f} N m): "
                                    "the pole would have to pull on the box or straighten "
                                    "under an end moment")

    def _locate_release(self, xa, za, xb, zb, ta, tb, prof, par, target):
        """Release time in [ta, tb] from the cubic Hermite interpolant of the chord (its rates
        from the states); the interpolation error is O(h^4), about 1e-12 m at 500 Hz."""
        la, lda, _ = self._chord_rates(xa)
        lb, ldb, _ = self._chord_rates(xb)
        h = tb - ta

        def g(s):
            h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
            h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
            return h00 * la + h10 * h * lda + h01 * lb + h11 * h * ldb - target

        lo, hi = 0.0, 1.0
        if g(lo) >= 0:
            return ta
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if g(mid) >= 0:
                hi = mid
            else:
                lo = mid
        return ta + h * hi

    def _event_values(self, E, ie, opt):
        """Event functions of the columns of E (``events_f``), by kind (``EVENT_KINDS``), and
        where each event has happened. Every function is continuous in time and crosses zero
        at its event: release chord_ratio - release_chord_ratio (happened at >= 0; never with
        a given ``release_time``), tension -Rn (> 0, or the elastica's xh <= 0), ground
        GROUND_Y - lowest point (> 0), past vertical pole angle - (pi/2 + margin) (> 0); "lost":
        a non-finite value (no function: located by bisection)."""
        with np.errstate(invalid="ignore"):
            lost = ~np.all(np.isfinite(E), axis=0)
            g = {"lost": np.where(lost, 1.0, -1.0),
                 "tension": -E[ie["Rn_N"]],
                 "ground": GROUND_Y - E[ie["lowest_y_m"]],
                 "past_vertical": E[ie["pole_angle_rad"]] - (math.pi / 2 + PAST_VERTICAL_MARGIN),
                 "release": (E[ie["chord_ratio"]] - opt.release_chord_ratio
                             if opt.release_time is None else np.full(E.shape[1], -np.inf))}
            hit = {"lost": lost,
                   "tension": (g["tension"] > 0.0) | (E[ie["pole_xh_nondim"]] <= 0.0),
                   "ground": g["ground"] > 0.0,
                   "past_vertical": g["past_vertical"] > 0.0,
                   "release": g["release"] >= 0.0}
        return g, hit

    def _events(self, E, ie, opt):
        """The first event among the columns of E, classified in the fixed order of
        ``EVENT_KINDS`` (RK4, whose steps are its samples): (index, kind, msg) or None."""
        _, hit = self._event_values(E, ie, opt)
        flagged = np.flatnonzero(np.any([hit[k] for k in EVENT_KINDS], axis=0))
        if flagged.size == 0:
            return None
        i = int(flagged[0])
        kind = next(k for k in EVENT_KINDS if hit[k][i])
        if kind == "release":
            return i, "release", ""
        return i, EVENT_OUTCOMES[kind], _event_message(kind, E[:, i], ie)

    def _first_event(self, kinds, lo, hi, prof, par, opt, ie, target):
        """The earliest of the events ``kinds`` that have happened by the sample ``hi`` but not
        at the sample ``lo`` ((t, x, z, q, events) each): (kind, time, (x, z, q, events)).

        Each event's time is located separately: the release chord by the cubic Hermite
        interpolant of the chord between the two samples (``_locate_release``), every other
        event by the Illinois method on its event function, each value by one integrator call
        from ``lo`` (``EVENT_TOL``). A lost pole solution (non-finite values) is located first,
        by bisection; the events that have happened at the last finite state are then located
        before it."""
        t_lo, x_lo, z_lo, q_lo, _ = lo

        def at(t):
            """(x, z, q, events) at t from the sample lo, or None if the integrator fails."""
            seg = self._integrate(x_lo, z_lo, t_lo, t - t_lo, prof, par, 1)
            if seg is None:
                return None
            xc, zc, qc = seg[1][:, 0], seg[2][:, 0], seg[3][:, 0] + q_lo
            return xc, zc, qc, np.asarray(self.model.events_f(xc, zc, prof.value(t),
                                                               par)).ravel()

        if "lost" in kinds:
            t_a, s_a, t_b, s_b = self._root("lost", lo, hi, at, opt, ie)
            _, hit = self._event_values(s_a[3][:, None], ie, opt)
            kinds = [k for k in EVENT_KINDS if k != "lost" and hit[k][0]]
            if not kinds:      # the last finite state ends the trajectory
                return "lost", t_b, s_a
            hi = (t_a,) + tuple(s_a)
        found = []
        for k in kinds:
            if k == "release":
                tr = self._locate_release(lo[1], lo[2], hi[1], hi[2], lo[0], hi[0], prof, par,
                                          target)
                found.append((tr, EVENT_KINDS.index(k), k, None))
            else:
                _, _, t_b, s_b = self._root(k, lo, hi, at, opt, ie)
                found.append((t_b, EVENT_KINDS.index(k), k, s_b))
        te, _, kind, st = min(found, key=lambda f: f[:2])
        return kind, te, st

    def _root(self, kind, lo, hi, at, opt, ie):
        """Bracket [t_a, t_b] of width <= EVENT_TOL round the zero of ``kind``'s event function
        between the samples lo (not happened) and hi (happened): (t_a, state_a, t_b, state_b),
        state = (x, z, q, events). Illinois (regula falsi with halving of a retained end's
        value; Dowell & Jarratt 1971), bisection where a value is not finite or the
        integrator fails (a failure counts as "happened")."""
        def value(ev):
            g, hit = self._event_values(ev[:, None], ie, opt)
            return float(g[kind][0]), bool(hit[kind][0])

        t_a, s_a = lo[0], tuple(lo[1:])
        t_b, s_b = hi[0], tuple(hi[1:])
        f_a, f_b = value(s_a[3])[0], value(s_b[3])[0]
        side = 0
        for it in range(100):
            w = t_b - t_a
            if w <= self.EVENT_TOL:
                break
            if kind != "lost" and np.isfinite(f_a) and np.isfinite(f_b) and f_b > f_a \
                    and it % 8 != 7:
                c = t_b - f_b * w / (f_b - f_a)
                c = min(max(c, t_a + 1e-3 * w), t_b - 1e-3 * w)
            else:
                c = t_a + 0.5 * w
            s_c = at(c)
            if s_c is None:
                f_c, happened = math.nan, True
            else:
                f_c, happened = value(s_c[3])
                happened = happened or not np.isfinite(f_c)
            if happened:
                t_b, f_b, s_b = c, f_c, s_c
                if side == 1:
                    f_a *= 0.5
                side = 1
            else:
                t_a, f_a, s_a = c, f_c, s_c
                if side == -1:
                    f_b *= 0.5
                side = -1
        if s_b is None or not np.all(np.isfinite(s_b[3])):
            s_b = s_a       # the trajectory ends at the last finite state
        return t_a, s_a, t_b, s_b

    # ---------------------------------------------------------------------------------------
    def _run_rk4(self, polesolver, pole, x0, z0, prof, par, opt, bar):
        m = self.model
        h = opt.rk4_step
        t_end = opt.release_time if opt.release_time is not None else opt.t_max
        f = m.dae_f
        ie = {n: i for i, n in enumerate(m.event_names)}

        def rhs(t, x, zg):
            u = prof.value(t)
            s = polesolver.solve(self._chord(x), u[0], z0=zg)
            if not s.ok:
                raise _PoleLost(s.message)
            xd = np.asarray(f(x, s.z, u, par)[0]).ravel()
            w = np.asarray(self._quad_f(x, s.z, u, prof.slope(t), par)).ravel()
            return xd, s.z, w

        def step(t, x, z, W, hh):
            """One RK4 step; None if the pole is lost inside it."""
            try:
                k1, z1, w1 = rhs(t, x, z)
                k2, z2, w2 = rhs(t + hh / 2, x + hh / 2 * k1, z1)
                k3, z3, w3 = rhs(t + hh / 2, x + hh / 2 * k2, z2)
                k4, z4, w4 = rhs(t + hh, x + hh * k3, z3)
            except _PoleLost:
                return None
            xn = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s = polesolver.solve(self._chord(xn), prof.value(t + hh)[0], z0=z4)
            if not s.ok:
                return None
            return xn, s.z, W + hh / 6 * (w1 + 2 * w2 + 2 * w3 + w4)

        target = pole.total_length * opt.release_chord_ratio
        ts, xs, zs, qs = [0.0], [x0], [np.asarray(z0)], [np.zeros(self.nquad)]
        x, z, W, t = x0, np.asarray(z0), np.zeros(self.nquad), 0.0
        outcome, reason, released = None, "", False
        while t < t_end - 1e-12:
            hh = min(h, t_end - t)
            res = step(t, x, z, W, hh)
            if (res is None or self._chord(res[0]) >= target) and opt.release_time is None:
                # the step crosses the release chord (or the pole is lost beyond it): shorten
                # the step to land on the release chord (secant on the step length)
                a, ga = 0.0, self._chord(x) - target
                b = hh
                gb = (self._chord(res[0]) - target) if res is not None else None
                for _ in range(60):
                    c = 0.5 * (a + b) if gb is None else a - ga * (b - a) / (gb - ga)
                    c = min(max(c, a + 1e-3 * (b - a)), b - 1e-3 * (b - a))
                    rc = step(t, x, z, W, c)
                    if rc is None:
                        b, gb = c, None
                        continue
                    gc = self._chord(rc[0]) - target
                    if abs(gc) < 1e-10 or (b - a) < 1e-12:
                        res, hh = rc, c
                        break
                    if gc < 0:
                        a, ga = c, gc
                    else:
                        b, gb = c, gc
                    res, hh = rc, c
            if res is None:
                outcome, reason = "no_pole_solution", (
                    f"no compressive pole solution in the RK4 step from t = {t:.3f} s")
                break
            x, z, W = res
            t += hh
            ts.append(t); xs.append(x); zs.append(z); qs.append(W)
            E = np.asarray(m.events_f(x, z, prof.value(t), par))
            ev = self._events(E, ie, opt)
            if ev is None and opt.release_time is None and self._chord(x) >= target - 1e-9:
                ev = (0, "release", "")
            if ev is not None:
                _, kind, msg = ev
                if kind == "release":
                    released, outcome = True, "released"
                else:
                    outcome, reason = kind, f"{msg} at t = {t:.3f} s"
                break
        else:
            if opt.release_time is not None:
                released, outcome = True, "released"
            else:
                outcome, reason = "no_release", "the pole did not straighten before t_max"
        cols = self._columns(np.array(ts), np.array(xs).T, np.array(zs).T, prof, par,
                             np.array(qs).T)
        return self._finish(cols, outcome, reason, ts[-1], released, pole, opt, bar)

    # ---------------------------------------------------------------------------------------
    def _columns(self, t, X, Z, prof, par, W):
        m = self.model
        u = prof.value(t).T
        # torque rates from the left (the interval a sample belongs to), so that the last row,
        # at release, is not given the zero rate of the torques held after the last knot
        ud = np.where((t > 0)[:, None], prof.slope(np.maximum(t - 1e-12, 0.0)),
                      prof.slope(t)).T
        n = t.size
        Y = np.asarray(self._map(m.outputs_f, n)(X, Z, u, ud, np.tile(par[:, None], n)))
        cols = {"time_s": t}
        for i, name in enumerate(m.output_names):
            cols[name] = Y[i]
        # W1 = int M1 dbeta = [M1 beta] - int beta dM1 (by parts; exact with the quadrature)
        M1, beta = cols["M1_Nm"], cols["beta_rad"]
        cols["W1_J"] = M1 * beta - M1[0] * beta[0] - W[0]
        cols["W1_J"][0] = 0.0   # by definition (also where beta(0) is not finite)
        for j in range(1, m.nu):
            cols[f"W{j + 1}_J"] = W[j]
        for j in range(m.nu):  # positive work: net work + the quadrature of max(-P, 0)
            cols[f"W{j + 1}_pos_J"] = cols[f"W{j + 1}_J"] + W[m.nu + j]
        return cols

    def _finish(self, cols, outcome, reason, t_rel, released, pole, opt, bar):
        m = self.model
        summ = summarise(cols, m, pole, released, bar)
        if released:
            if summ["com_vx_release_mps"] > 0.0:
                outcome = "thrown_back"
                reason = (f"at release the CoM moves back towards the runway "
                          f"(vx = {summ['com_vx_release_mps']:+.2f} m/s)")
            elif not summ["in_bar_zone"]:
                outcome = "peak_outside_bar_zone"
                reason = (f"the peak lies at x = {summ['peak_x_m']:+.2f} m, outside the bar zone "
                          f"[{bar[0]:.2f}, {bar[1]:.2f}] m")
            else:
                outcome, reason = "valid", OUTCOMES["valid"]
        res = SimResult(columns=cols, outcome=outcome, reason=reason, release_time=t_rel,
                        released=released, summary=summ)
        res.set_outcome(outcome, reason)
        return res


class _PoleLost(Exception):
    pass


def _event_message(kind, e, ie):
    """The reason of a failure event ``kind`` (EVENT_KINDS), from the event values e there."""
    if kind == "lost":
        return "the pole solution was lost (non-finite forces)"
    if kind == "tension":
        rn = e[ie["Rn_N"]]
        how = f"Rn = {rn:.0f} N" if rn < -0.5 else "Rn falls to 0 N"
        return f"no compressive pole solution ({how}): the pole would pull on the box"
    if kind == "ground":
        return (f"the athlete went below ground (lowest point y = {e[ie['lowest_y_m']]:.3f} m)")
    return (f"the pole rotated {math.degrees(e[ie['pole_angle_rad']] - math.pi / 2):.0f} deg "
            "past vertical before it straightened")


def summarise(cols, model, pole, released, bar_zone=BAR_ZONE):
    """Summary numbers of a trajectory: flight, works, powers, extreme pole loads, energies.

    ``energy_takeoff_J`` is the take-off energy above ground (kinetic + potential above
    y = GROUND_Y + pole strain), the reference of the work limit and of ``efficiency_ratio``;
    the trajectory's ``E_total_J`` and the energy balance measure potential energy from the
    origin (the pin, 0.20 m below ground). The decathlon points are set once the outcome is
    known (``SimResult.set_outcome``)."""
    last = {k: float(v[-1]) for k, v in cols.items()}
    fl = flight(last["com_x_m"], last["com_y_m"], last["com_vx_mps"], last["com_vy_mps"],
                last["y1_m"], last["vy1_mps"], bar_x=bar_zone)
    if not released:
        fl = dict(peak_height_m=float("nan"), peak_x_m=float("nan"), time_to_peak_s=float("nan"),
                  in_bar_zone=False, peak_height_arms_m=float("nan"))
    E0 = float(cols["E_total_J"][0])
    W = sum(float(cols[f"W{j + 1}_J"][-1]) for j in range(model.nu))
    # the balance in the energies of the columns (potential energy from the origin)
    balance = cols["E_total_J"] - sum(cols[f"W{j + 1}_J"] for j in range(model.nu)) - E0
    M_total = model.chain.total_mass
    # the take-off energy above ground, as the work limit and the efficiency (thesis 3.2) use
    E0_ground = E0 - M_total * G * GROUND_Y
    eff = (M_total * G * fl["peak_height_m"] / (E0_ground + W)) if released else float("nan")
    s = dict(peak_height_m=fl["peak_height_m"], peak_x_m=fl["peak_x_m"],
             peak_height_arms_m=fl.get("peak_height_arms_m", float("nan")),
             time_to_peak_s=fl["time_to_peak_s"], in_bar_zone=fl["in_bar_zone"],
             release_time_s=last["time_s"], released=released,
             decathlon_points=None,   # only for a valid vault: SimResult.set_outcome
             decathlon_points_reason="the outcome is not classified yet",
             efficiency_ratio=eff,
             min_chord_ratio=float(np.min(cols["chord_ratio"])),
             max_Rn_N=float(np.max(cols["Rn_N"])), max_pole_force_N=float(np.max(cols["pole_force_N"])),
             max_bending_moment_Nm=float(np.max(cols["max_bending_Nm"])),
             max_E_pole_J=float(np.max(cols["E_pole_J"])),
             energy_takeoff_J=E0_ground,
             energy_balance_max_abs_J=float(np.max(np.abs(balance))),
             com_vx_release_mps=last["com_vx_mps"], com_vy_release_mps=last["com_vy_mps"],
             com_x_release_m=last["com_x_m"], com_y_release_m=last["com_y_m"],
             pole_angle_release_rad=last["pole_angle_rad"], chord_ratio_release=last["chord_ratio"],
             phi_release_rad=last["phi_rad"], body_angle_release_rad=last["body_angle_rad"],
             E_kin_release_J=last["E_kin_J"], E_pot_release_J=last["E_pot_J"],
             E_pole_release_J=last["E_pole_J"])
    # every joint's angle at release by name (theta<k>, k >= 2) and the bar every body point
    # clears with the posture frozen after release (model.flight.bar_clearance)
    s["joint_names"] = list(model.joint_names)
    for j, nm in enumerate(model.joint_names[1:], 1):
        s[f"{nm}_angle_release_rad"] = float(cols[model.state_names[2 + j]][-1])
    s["bar_clearance"] = release_clearance(cols, model, bar_zone) if released else None
    if "spring_length_m" in cols:   # the spring at the bottom (thesis ch. 7)
        i = int(np.argmax(cols["spring_compression_m"]))
        s.update(min_spring_length_m=float(cols["spring_length_m"][i]),
                 max_spring_compression_m=float(cols["spring_compression_m"][i]),
                 max_spring_compression_time_s=float(cols["time_s"][i]),
                 max_spring_energy_J=float(np.max(cols["spring_energy_J"])),
                 spring_energy_share_at_max_E_pole=float(
                     cols["spring_energy_J"][int(np.argmax(cols["E_pole_J"]))]
                     / max(float(np.max(cols["E_pole_J"])), 1e-300)))
    t = cols["time_s"]
    for j in range(model.nu):
        P = cols[f"P{j + 1}_W"]
        Mj = cols[f"M{j + 1}_Nm"]
        s[f"W{j + 1}_net_J"] = float(cols[f"W{j + 1}_J"][-1])
        s[f"W{j + 1}_pos_J"] = float(cols[f"W{j + 1}_pos_J"][-1])
        s[f"P{j + 1}_peak_W"] = float(np.max(P)) if P.size else 0.0
        i = int(np.argmax(np.abs(Mj)))
        s[f"M{j + 1}_peak_Nm"] = float(Mj[i])
        s[f"M{j + 1}_peak_time_s"] = float(t[i])
    return s


#: model.flight.release_function of each chain (a CasADi Function; release_clearance)
_RELEASE_F: dict = {}


def release_clearance(cols, model, bar_zone=BAR_ZONE, bar_x=None):
    """The bar every body point passes above after release with the posture frozen, from the
    last row of a trajectory (``model.flight.bar_clearance``; docs/optimisation.md)."""
    nq = model.nq
    x = [float(cols[n][-1]) for n in model.state_names]
    key = id(model.chain)
    if key not in _RELEASE_F or _RELEASE_F[key][0] is not model.chain:
        _RELEASE_F[key] = (model.chain, release_function(model.chain))   # built once per chain
    P, c, v, w = _RELEASE_F[key][1](x[:nq], x[nq:])
    return bar_clearance(np.asarray(P), np.asarray(c), np.asarray(v), float(w),
                         body_point_names(model.chain), bar_x=bar_x, bar_zone=bar_zone)
