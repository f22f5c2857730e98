"""Single-shooting baseline of the optimiser (benchmark only; not part of the package).

The same problem as ``vaultopt.optimise`` (max peak height, fixed pole), transcribed by single
shooting instead of collocation:

* decision variables: the release time T (s) and the torques U (N+1, nu) at the N+1 points of a
  uniform grid on [0, T] (N = optimisation.mesh_intervals, 40 by default: the same grid as the
  collocation's first mesh), piecewise linear in between (held after T); scaled as T and U / M_max;
* every function value is one forward simulation with vaultopt's own ``Simulator`` (IDAS,
  rtol = atol = 1e-10, 500 Hz output, release at chord = 0.99 L), so the comparison isolates the
  transcription;
* gradients by forward differences (one simulation per variable; backward where the forward
  point fails);
* ``scipy.optimize.minimize(method="SLSQP")`` with the limits of collocation.py:
    - torque bounds: box bounds on U; T in [T_min, T_max];
    - torque rate |dU/dt| <= dM_max: linear inequality constraints in (U, T) (exact Jacobian);
    - path limits checked on the simulation's output samples, linearly interpolated to a fixed
      grid of 4 points per grid interval (the density of the collocation's mesh + 3 Radau points):
      Rn in [Rn_min, pole_force_max], bending moment <= pole_moment_max, lowest point above
      ground, shoulder angle in [theta_min, theta_max], wrist angle change in [beta_min,
      beta_max], |dphi|, |dtheta|, |dbeta| <= omega_max, Hill torque-velocity limits;
    - release (the simulation's last sample): the chord 0.99 L is reached (the simulation releases
      by that criterion, and T must equal the release time: the grid spans the pole phase), pole
      within release_pole_angle_max of vertical, |phi| <= release_phi_max, body angle in
      [release_body_min, pi + 0.6], CoM moving towards the mat (vx <= 0) and up (vy >= 0), peak
      1 cm inside the bar zone;
    - total positive joint work <= work_fraction_max * take-off energy (above ground);
* objective: -peak height + the collocation's small torque-change regularisation.

A run is capped by wall time and number of simulations; the best feasible point seen (max scaled
violation <= FEAS_TOL) is reported together with the final one.
"""
from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import minimize

from vaultopt.solve import workflows as wf
from vaultopt.problem import TorqueProfile
import dataclasses

from vaultopt.model.constants import GROUND_Y
from vaultopt.solve.simulate import Simulator

BAR_MARGIN = 0.01
FEAS_TOL = 1e-4     # scaled units (1e-4 rad, 1e-4 s, 0.1 N, 0.01 J ...)
FD_STEP = 1e-5      # in the scaled variables (T in s, U / M_max)



def best_within(trace, tols=(1e-4, 1e-3, 1e-2)):
    """Best height among the iterates whose max scaled violation is <= tol, for each tol."""
    out = {}
    for tol in tols:
        ok = [t for t in trace if t["violation"] <= tol and np.isfinite(t["height_m"])]
        b = max(ok, key=lambda t: t["height_m"]) if ok else None
        out[f"{tol:.0e}"] = None if b is None else dict(height_m=b["height_m"],
                                                          iteration=b["iteration"],
                                                          violation=b["violation"],
                                                          n_sims=b["n_sims"], time_s=b["time_s"])
    return out


class Budget(Exception):
    pass


class Shooting:
    def __init__(self, problem, max_wall_s=1200.0, max_sims=20000, log=print, intervals=None):
        self.p = problem
        o, lim = problem.optimisation, problem.limits
        self.o, self.lim = o, lim
        self.m = wf.model_for(problem)
        self.nu = self.m.nu
        self.N = int(intervals or o.mesh_intervals)
        s = problem.simulation
        self.sim = Simulator(self.m, rtol=s.rtol, atol=s.atol)
        base = problem.simulation
        self.opts = dataclasses.replace(base, t_max=max(base.t_max, 1.5 * o.T_max))
        self.bar = wf.bar_zone(problem)
        self.x0 = problem.takeoff_state
        self.Mmax = np.asarray(lim.M_max[:self.nu], float)
        self.dMmax = np.asarray(lim.dM_max[:self.nu], float)
        self.s_grid = np.linspace(0.0, 1.0, 4 * self.N + 1)
        self.max_wall_s, self.max_sims = max_wall_s, max_sims
        self.log = log
        self.n_sims = 0
        self.t0 = None
        self._cache = {}
        self.best = None          # (height, v, info) of the best feasible point
        self.trace = []
        self.n_g = None

    # ------------------------------------------------------------------ variables
    def split(self, v):
        T = float(v[0])
        U = np.asarray(v[1:], float).reshape(self.N + 1, self.nu) * self.Mmax
        return T, U

    def profile(self, v):
        T, U = self.split(v)
        return TorqueProfile(np.linspace(0.0, T, self.N + 1), U)

    def guess(self):
        """The hand-tuned profile sampled on the grid over its (clipped) release time."""
        hand = wf.simulate_problem(self.p)
        T0 = float(np.clip(hand.release_time, self.o.T_min, self.o.T_max))
        t = np.linspace(0.0, T0, self.N + 1)
        U = np.array([self.p.torques.value(tt) for tt in t]).reshape(self.N + 1, self.nu)
        U = np.clip(U, -0.999 * self.Mmax, 0.999 * self.Mmax)
        return np.concatenate([[T0], (U / self.Mmax).ravel()]), hand

    def bounds(self):
        return ([(self.o.T_min, self.o.T_max)]
                + [(-1.0, 1.0)] * ((self.N + 1) * self.nu))

    # ------------------------------------------------------------------ one simulation
    def simulate(self, v):
        if self.t0 is not None:
            if time.perf_counter() - self.t0 > self.max_wall_s:
                raise Budget(f"wall-time cap {self.max_wall_s:.0f} s reached")
            if self.n_sims >= self.max_sims:
                raise Budget(f"simulation cap {self.max_sims} reached")
        self.n_sims += 1
        return self.sim.run(self.p.pole, self.x0, self.profile(v), self.opts, self.bar)

    def evaluate(self, v):
        """(peak height, constraint vector g >= 0 (scaled; equality entry first), sim)."""
        key = np.asarray(v, float).tobytes()
        if key in self._cache:
            return self._cache[key]
        r = self.simulate(v)
        out = self._measures(v, r)
        if len(self._cache) > 400:
            self._cache.clear()
        self._cache[key] = out
        return out

    def _measures(self, v, r):
        lim = self.lim
        T, U = self.split(v)
        if not r.released:
            return float("nan"), None, r
        c = r.columns
        t = c["time_s"]
        tr = float(r.release_time)
        tq = self.s_grid * tr

        def at(name):
            return np.interp(tq, t, c[name])

        Rn, bend, low = at("Rn_N"), at("max_bending_Nm"), at("lowest_y_m")
        th = at("theta_rad")
        beta = at("beta_rad") - c["beta_rad"][0]
        dphi, dth, dbeta = at("dphi_radps"), at("dtheta_radps"), at("dbeta_radps")
        M = [at(f"M{j + 1}_Nm") for j in range(self.nu)]
        speeds = [dbeta, dth]
        w = lim.omega_max
        g = [np.array([(tr - T) * 10.0])]          # equality: T is the release time
        g += [(Rn - lim.Rn_min) / 1000.0, (lim.pole_force_max - Rn) / 1000.0,
              (lim.pole_moment_max - bend) / 1000.0,
              low - (GROUND_Y + lim.ground_clearance)]
        lo, hi = lim.theta_range(0)
        g += [th - lo, hi - th, beta - lim.beta_min, lim.beta_max - beta]
        for om in (dphi, dth, dbeta):
            g += [(w - om) / 10.0, (w + om) / 10.0]
        for j in range(self.nu):
            M0, w0 = lim.M_max[j], lim.M_omega0[j]
            g += [(M0 * (1 - speeds[j] / w0) - M[j]) / 100.0,
                  (M0 * (1 + speeds[j] / w0) + M[j]) / 100.0]
        s = r.summary
        pa = s["pole_angle_release_rad"] - math.pi / 2
        phi, body = s["phi_release_rad"], s["body_angle_release_rad"]
        vx, vy = s["com_vx_release_mps"], s["com_vy_release_mps"]
        E0 = s["energy_takeoff_J"]   # above ground
        Wpos = sum(s[f"W{j + 1}_pos_J"] for j in range(self.nu))
        g.append(np.array([
            lim.release_pole_angle_max - pa, lim.release_pole_angle_max + pa,
            lim.release_phi_max - phi, lim.release_phi_max + phi,
            body - lim.release_body_min, math.pi + 0.6 - body,
            -vx, vy,
            s["peak_x_m"] - (lim.bar_x_min + BAR_MARGIN), (lim.bar_x_max - BAR_MARGIN) - s["peak_x_m"],
            (lim.work_fraction_max * E0 - Wpos) / 100.0]))
        g = np.concatenate(g)
        if self.n_g is None:
            self.n_g = g.size
            k = self.s_grid.size
            names = ["T = release time"]
            for nm in ["Rn >= Rn_min", "Rn <= pole_force_max", "bending <= max",
                       "lowest point above ground", "theta >= min", "theta <= max",
                       "beta change >= min", "beta change <= max", "dphi <= w", "dphi >= -w",
                       "dtheta <= w", "dtheta >= -w", "dbeta <= w", "dbeta >= -w"]:
                names += [f"{nm} at t/T = {x:.3f}" for x in self.s_grid]
            for j in range(self.nu):
                names += [f"Hill + joint {j + 1} at t/T = {x:.3f}" for x in self.s_grid]
                names += [f"Hill - joint {j + 1} at t/T = {x:.3f}" for x in self.s_grid]
            names += ["release pole angle <= max", "release pole angle >= -max",
                      "release phi <= max", "release phi >= -max", "release body >= min",
                      "release body <= pi + 0.6", "release vx <= 0", "release vy >= 0",
                      "peak x >= bar_x_min + 1 cm", "peak x <= bar_x_max - 1 cm",
                      "positive work <= fraction of take-off energy"]
            assert len(names) == g.size, (len(names), g.size, k)
            self.g_names = names
        return float(s["peak_height_m"]), g, r

    # ------------------------------------------------------------------ NLP functions
    def reg(self, v):
        _, U = self.split(v)
        return 1e-3 * float(np.sum((np.diff(U, axis=0) / self.Mmax) ** 2)) / self.N

    def reg_grad(self, v):
        u = np.asarray(v[1:], float).reshape(self.N + 1, self.nu)
        d = np.diff(u, axis=0)
        gu = np.zeros_like(u)
        gu[1:] += 2 * d
        gu[:-1] -= 2 * d
        return np.concatenate([[0.0], 1e-3 * gu.ravel() / self.N])

    def f(self, v):
        h, g, _ = self.evaluate(v)
        return (-h if np.isfinite(h) else 10.0) + self.reg(v)

    def g_eq(self, v):
        _, g, _ = self.evaluate(v)
        return np.array([-1.0]) if g is None else g[:1]

    def g_in(self, v):
        _, g, _ = self.evaluate(v)
        return np.full(self.n_g - 1 if self.n_g else 1, -1.0) if g is None else g[1:]

    def _fd(self, v):
        """Forward-difference Jacobian of (height, g) (backward where the forward point fails)."""
        key = ("jac", np.asarray(v, float).tobytes())
        if key in self._cache:
            return self._cache[key]
        h0, g0, _ = self.evaluate(v)
        n = len(v)
        if g0 is None:  # a failed simulation: no information (SLSQP will not accept it)
            return np.zeros(n), np.zeros((self.n_g, n))
        Jh = np.zeros(n)
        Jg = np.zeros((g0.size, n))
        lb = np.array([b[0] for b in self.bounds()])
        ub = np.array([b[1] for b in self.bounds()])
        for i in range(n):
            for sgn in (1.0, -1.0):
                step = sgn * FD_STEP
                if not (lb[i] <= v[i] + step <= ub[i]):
                    continue
                vp = np.array(v, float)
                vp[i] += step
                r = self.simulate(vp)
                h1, g1, _ = self._measures(vp, r)
                if g1 is not None and np.isfinite(h1):
                    Jh[i] = (h1 - h0) / step
                    Jg[:, i] = (g1 - g0) / step
                    break
        self._cache[key] = (Jh, Jg)
        return Jh, Jg

    def f_jac(self, v):
        return -self._fd(v)[0] + self.reg_grad(v)

    def g_eq_jac(self, v):
        return self._fd(v)[1][:1]

    def g_in_jac(self, v):
        return self._fd(v)[1][1:]

    def rate_constraints(self):
        """|U_{i+1} - U_i| <= dM_max T / N as linear g >= 0, scaled by 1 / (dM_max T_ref / N)."""
        N, nu = self.N, self.nu
        rows = []
        for j in range(nu):
            for i in range(N):
                for sgn in (1.0, -1.0):
                    a = np.zeros(1 + (N + 1) * nu)
                    a[0] = self.dMmax[j] / N
                    a[1 + (i + 1) * nu + j] -= sgn * self.Mmax[j]
                    a[1 + i * nu + j] += sgn * self.Mmax[j]
                    rows.append(a / (self.dMmax[j] / N))
        A = np.array(rows)
        return {"type": "ineq", "fun": lambda v: A @ v, "jac": lambda v: A}

    def violation(self, v):
        """Largest scaled constraint violation at v (inf for a failed simulation)."""
        _, g, _ = self.evaluate(v)
        if g is None:
            return float("inf")
        lin = self.rate_constraints()["fun"](v)
        return float(max(abs(g[0]), max(0.0, -float(np.min(g[1:]))),
                         max(0.0, -float(np.min(lin)))))

    def worst(self, v, top=5):
        """The largest scaled violations at v, in words."""
        _, g, r = self.evaluate(v)
        if g is None:
            return [f"simulation failed: {r.outcome} ({r.reason})"]
        viol = np.concatenate([[abs(g[0])], -g[1:]])
        lin = self.rate_constraints()["fun"](v)
        out = [(viol[i], self.g_names[i]) for i in np.argsort(-viol)[:top] if viol[i] > FEAS_TOL]
        if np.min(lin) < -FEAS_TOL:
            out.append((-float(np.min(lin)), "torque rate"))
        return [f"{n} (scaled violation {x:.2e})" for x, n in sorted(out, reverse=True)]

    # ------------------------------------------------------------------ run
    def run(self, maxiter=1000):
        self.t0 = time.perf_counter()
        v0, hand = self.guess()
        self.evaluate(v0)
        lin = self.rate_constraints()
        cons = [{"type": "eq", "fun": self.g_eq, "jac": self.g_eq_jac},
                {"type": "ineq", "fun": self.g_in, "jac": self.g_in_jac}, lin]
        state = {"v": v0, "it": 0}

        def note(v):
            h, g, r = self.evaluate(v)
            viol = self.violation(v)
            el = time.perf_counter() - self.t0
            self.trace.append(dict(iteration=state["it"], height_m=h, violation=viol,
                                   n_sims=self.n_sims, time_s=el))
            if viol <= FEAS_TOL and np.isfinite(h) and (self.best is None or h > self.best[0]):
                self.best = (h, np.array(v), r.outcome)

        note(v0)

        def callback(v):
            state["it"] += 1
            state["v"] = np.array(v)
            note(v)
            if state["it"] % 5 == 0:
                t = self.trace[-1]
                self.log(f"  shooting it {state['it']:4d}: height {t['height_m']:.4f} m, max "
                         f"violation {t['violation']:.2e}, {self.n_sims} simulations, "
                         f"{t['time_s']:.0f} s")

        stop, res = "", None
        try:
            res = minimize(self.f, v0, jac=self.f_jac, method="SLSQP", bounds=self.bounds(),
                           constraints=cons, callback=callback,
                           options={"maxiter": maxiter, "ftol": 1e-7})
            stop = f"SLSQP: {res.message} (status {res.status})"
        except Budget as e:
            stop = f"stopped: {e}"
        wall = time.perf_counter() - self.t0
        self.t0 = None  # no cap for the final evaluations
        v_last = np.array(res.x) if res is not None else state["v"]
        self.final_v = v_last
        h_last, _, r_last = self.evaluate(v_last)
        out = dict(stop=stop, wall_time_s=wall, n_sims=self.n_sims, iterations=state["it"],
                   start_height_m=self.trace[0]["height_m"], start_outcome=hand.outcome,
                   final_height_m=h_last, final_violation=self.violation(v_last),
                   final_outcome=r_last.outcome, final_T=float(v_last[0]),
                   best_feasible_height_m=self.best[0] if self.best else float("nan"),
                   best_feasible_outcome=self.best[2] if self.best else "",
                   best_feasible_v=self.best[1] if self.best else None,
                   n_constraints=(self.n_g or 0) + lin["fun"](v0).size,
                   best_within=best_within(self.trace),
                   n_variables=v0.size, trace=self.trace,
                   success=bool(res.success) if res is not None else False)
        return out
