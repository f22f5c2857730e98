"""Direct collocation of the vault with the elastica as implicit algebraic constraints.

Method (Biegler, "Nonlinear Programming", SIAM 2010, ch. 10; Kelly, SIAM Review 59, 2017):
orthogonal collocation on N mesh intervals of a free phase duration T (take-off to release),
Lagrange polynomials of degree d through Radau IIA (default) or Gauss-Legendre points. The model
(vault.py) enters in implicit form at every collocation point,

    xdot_j = (1/h) sum_k C[k, j] x_k          (derivative of the state polynomial)
    xdot_j[:nq] = qd_j
    T'MT(q_j) xdot_j[nq:] - Q(x_j, z_j, W_j, u_j) = 0
    r_pole(z_j, W_j; l(q_j), M1_j, B, L) = 0  (elastica residuals: no inner Newton solve)
    W_j - elliptic_values(z_j) = 0            (the pole's elliptic integrals, as variables)

Decision vector ``self.w`` (in this order, each block scaled to order one):
    T (s); H (N interval lengths, tied to T); free design parameters (B N m^2, L m, take-off
    speed m/s, angle rad: before the plant, Spec.energy_loss); X_mesh (N+1, nx); X_col (N, d, nx); Z_mesh (N+1, 3); Z_col (N, d, 3);
    W_mesh (N+1, 4); W_col (N, d, 4) (F, D of the top amplitude, K, D(k); pole.elliptic_values);
    U (N+1, nu) torques at the mesh points, piecewise linear in between (the exported profile);
    U[0, 0], the wrist torque at take-off, fixed to Spec.takeoff_torque when that is given;
    P+ and P- (N, d, nu): positive and negative parts of the joint powers (for positive work);
    in elastic mode (Spec.elastic) one slack per limit block, after the variables it relaxes.

With W as variables, every expression of the NLP is elementary in (x, z, W, u) except the four
Carlson forms of ``W_j - elliptic_values(z_j)``; the wrist rate (implicit-function theorem)
uses the closed-form dW/dz. See ``derivatives`` for what this does to the NLP's build time.

Every constraint block is registered with a name, unit and the times it applies at, so that a
violation can be said in words ("shoulder torque 612 N m > 600 N m at t = 0.42 s").

Parameters ``p`` of the NLP (``self.p_sym``; values ``self.p``): every number of the problem,
in the order of ``parameter_values`` (used in the build as ``self.P[name]``). They enter the
expressions, the bounds (lbw, ubw, lbg, ubg are functions of p, ``_numbers_f``) and the scales,
so one built NLP serves every problem of its structure (``structure_key``, ``STRUCTURES``).
"""
from __future__ import annotations

import math
import threading
import time as _time
from dataclasses import dataclass, fields, is_dataclass, replace

import casadi as ca
import numpy as np

import vaultopt._interrupt as interrupt
from vaultopt.model.constants import G, GROUND_Y
from vaultopt.model.flight import body_point_names, frozen_point, peak, release_function
from vaultopt.model.pole import K_MAX, P_MAX, P_MIN, PHI_MAX, PHI_MIN, Spring
from vaultopt.model.takeoff import arms_x_for_length, plant, speed_angle, velocity
from vaultopt.model.vault import VaultModel, pole_lengths
from vaultopt.problem.tables import limit_words
from vaultopt.problem.types import Limits, Optimisation
from vaultopt.solve import nlp_cache

BAR_MARGIN = 0.01  #: m, the optimum's peak is kept this far inside the bar zone
#: How far inside its bound the NLP keeps a limit, so that the re-simulated vault -- which leaves
#: the collocation polynomial between its points -- keeps it at every instant within the
#: verification's tolerance (limits_check.VERIFY_REL, 1 %). Measured
#: without margins on the reference optima (mesh 12): torque-velocity exceeded by up to 4.2 N m
#: (2 % of its speed-dependent bound), rates by 0.2 %, release angles by 1.9e-4 rad, work by
#: 0.035 % of the take-off energy; only the first needs a margin (docs/optimisation.md).
LIMIT_MARGINS = {
    "torque_velocity": 0.01,  # - (fraction of the joint's M_max)
    "omega": 0.0,             # - (fraction of omega_max)
    "release_angle": 0.0,     # rad
    "work": 0.0,              # - (fraction of work_fraction_max)
    # m: a spring held at its bottoming-out length at a point dipped 14-16 um below it between
    # the points (reijne2016-spring-free, its 8- and 12-interval optima)
    "spring_length": 1e-4,
}
#: interval fractions between the collocation points where the joints' linear limits are also
#: imposed (``Transcription._between_points``)
BETWEEN_TAU = (0.08, 0.4, 0.82)
MU_STRATEGY = "adaptive"  #: Ipopt barrier update (measured: 180 iterations against 224 monotone)


def collocation_matrices(d, scheme):
    """Points tau (d+1, with 0), derivative matrix C, continuity vector D, quadrature B."""
    tau = np.append(0.0, ca.collocation_points(d, scheme))
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    Bq = np.zeros(d + 1)
    for j in range(d + 1):
        p = np.poly1d([1.0])
        for r in range(d + 1):
            if r != j:
                p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        for r in range(d + 1):
            C[j, r] = dp(tau[r])
        Bq[j] = np.polyint(p)(1.0)
    return tau, C, D, Bq


def between_quadrature(tau, between):
    """Nodes and weights of the interpolatory quadrature on [0, 1] through 0, the collocation
    points ``tau`` and the points ``between`` (and 1 when it is not a collocation point), in
    that order: the rule of the joints' positive work (``Transcription._work_between``)."""
    taus = list(tau)
    end_is_col = abs(taus[-1] - 1.0) < 1e-12
    nodes = [0.0] + taus + list(between) + ([] if end_is_col else [1.0])
    order = np.argsort(nodes)
    xs = np.array(nodes)[order]
    V = np.vander(xs, len(xs), increasing=True).T
    w_sorted = np.linalg.solve(V, 1.0 / np.arange(1, len(xs) + 1))
    w = np.empty(len(xs))
    w[order] = w_sorted
    return np.array(nodes), w


@dataclass
class Block:
    name: str
    unit: str
    start: int
    size: int
    times: np.ndarray          # time fractions (0..1 of T) for each entry, or nan
    lb: np.ndarray
    ub: np.ndarray
    scale: float
    words: str = ""            # e.g. "shoulder torque"


@dataclass
class Spec:
    """What the transcription needs, from a problem (SI units)."""

    model: VaultModel
    stiffness: float
    length: float
    inv_axial: float
    x0: np.ndarray             # take-off state (q, qd), before the plant (energy_loss)
    limits: Limits
    opt: Optimisation
    release_chord_ratio: float = 0.99
    mesh: np.ndarray | None = None   # interval fractions summing to 1 (None: uniform)
    elastic: bool = False      # feasibility phase: every limit block gets a slack (see below)
    least_work: bool = False   # diagnosis: no work limit, the least positive work minimised
    energy_loss: float = 0.0   # fraction of the kinetic energy lost at the plant (model.takeoff)
    spring: Spring | None = None   # the spring at the bottom of the pole (thesis ch. 7;
    #                                 structure: not in parameter_values)
    #: robust scenarios (solve/robust.py): (lower, upper) bounds (s) of the N interval lengths,
    #: which are then tied only by sum(H) = T here and to the shared torque knots by the caller;
    #: None: H = T * mesh fractions (the plain NLP)
    interval_bounds: tuple | None = None
    #: the wrist torque M1 (N m) at t = 0, part of the take-off state (with the chord it fixes
    #: the pole's bend and strain energy: Problem.takeoff_wrist_torque); its value is a
    #: parameter, whether it is fixed structure. None: free (the robust scenarios, whose
    #: shared profile fixes it instead, solve/robust.py)
    takeoff_torque: float | None = None


# ---------------------------------------------------------------------- the NLP's parameters
def _num(x, default=0.0):
    return default if x is None else x


def parameter_values(spec: Spec) -> dict:
    """Every number of a problem that enters the NLP, by name: the CasADi parameters ``p`` of
    the NLP (``Transcription.p_sym``), gathered in this one place.

    They enter the expressions (the pole's B, L and 1/EA, the take-off state and its speed and
    angle, the Hill limit, the work limit, the bar position), the bounds of the constraints and
    of the variables (every other limit, the bounds of the free designs and of T) and the
    variables' scales (B, L, speed, torques), and the mesh's interval fractions (``mesh``: a
    refined mesh of N intervals reuses the NLP of any other mesh of N intervals). Changing any
    of them changes no shape: the same built NLP (``structure_key``) solves every problem that
    differs only here. Everything else of the spec (the athlete, the number of mesh intervals,
    the degree and scheme, the objective, which designs are free, ``elastic``, ``least_work``,
    and any field not listed here) is structure.
    """
    m, lim, o = spec.model, spec.limits, spec.opt
    nq, nu = m.nq, m.nu
    x0 = np.asarray(spec.x0, float)
    mesh = mesh_fractions(spec)
    speed0, angle0 = (float(v) for v in speed_angle(x0[nq], x0[nq + 1]))
    th = [lim.theta_range(j) for j in range(nu - 1)]
    return dict(
        B=spec.stiffness, L=spec.length, inv_axial=spec.inv_axial, x0=x0,
        M1_takeoff=_num(spec.takeoff_torque),
        speed0=speed0, angle0=angle0, arms_com=m.segments[0].com,
        stiffness_bounds=_num(o.stiffness_bounds, (0.0, 0.0)),
        length_bounds=_num(o.length_bounds, (0.0, 0.0)),
        speed_bounds=_num(o.speed_bounds, (0.0, 0.0)),
        angle_bounds=_num(o.angle_bounds, (0.0, 0.0)),
        T_min=o.T_min, T_max=o.T_max, bar_x=_num(o.bar_x), target_height=_num(o.target_height),
        release_chord_ratio=spec.release_chord_ratio,
        M_max=lim.M_max[:nu], dM_max=lim.dM_max[:nu], M_omega0=lim.M_omega0[:nu],
        omega_max=lim.omega_max, theta_min=[a for a, _ in th] or [0.0],
        theta_max=[b for _, b in th] or [0.0], beta_min=lim.beta_min, beta_max=lim.beta_max,
        pole_moment_max=lim.pole_moment_max, pole_force_max=lim.pole_force_max,
        Rn_min=lim.Rn_min, ground_clearance=lim.ground_clearance,
        release_pole_angle_max=lim.release_pole_angle_max,
        release_phi_max=lim.release_phi_max, release_body_min=lim.release_body_min,
        bar_x_min=lim.bar_x_min, bar_x_max=lim.bar_x_max,
        work_fraction_max=lim.work_fraction_max, mesh=mesh)


def mesh_fractions(spec: Spec) -> np.ndarray:
    """The mesh's interval lengths as fractions of T (summing to 1; uniform when ``spec.mesh``
    is None)."""
    if spec.mesh is None:
        n = spec.opt.mesh_intervals
        return np.full(n, 1.0 / n)
    fr = np.asarray(spec.mesh, float)
    return fr / fr.sum()


#: fields of the spec, its Limits and its Optimisation that reach the NLP only through
#: ``parameter_values`` (or not at all: the solver settings): not part of its structure
PARAMETER_FIELDS = {
    "spec": {"stiffness", "length", "inv_axial", "x0", "release_chord_ratio", "mesh",
             "takeoff_torque"},
    # named one by one: a Limits field added later is structure until it is made a parameter
    "limits": {"M_max", "dM_max", "M_omega0", "omega_max", "theta_min", "theta_max",
               "beta_min", "beta_max", "pole_moment_max", "pole_force_max", "Rn_min",
               "ground_clearance", "release_pole_angle_max", "release_phi_max",
               "release_body_min", "bar_x_min", "bar_x_max", "work_fraction_max"},
    "opt": {"stiffness_bounds", "length_bounds", "speed_bounds", "angle_bounds", "T_min",
            "T_max", "bar_x", "target_height",
            # solver settings and caps of optimise.py, not of the NLP
            "max_iter", "time_limit", "verdict_max_mesh", "tol", "verify_tolerance",
            "max_refinements"},
}


def _canonical(v) -> str:
    """A value as exact text for a key (arrays by their bytes, floats by repr)."""
    if isinstance(v, np.ndarray):
        return f"array{v.shape}{v.dtype.str}:{v.tobytes().hex()}"
    if isinstance(v, (list, tuple)):
        return "(" + ",".join(_canonical(x) for x in v) + ")"
    if isinstance(v, VaultModel):
        return "model" + _canonical(tuple(v.segments)) + f",spring={bool(v.spring)}"
    if is_dataclass(v) and not isinstance(v, type):
        return type(v).__name__ + "(" + ",".join(
            f"{f.name}={_canonical(getattr(v, f.name))}" for f in fields(v)) + ")"
    return repr(v)


def structure_key(spec: Spec) -> str:
    """What fixes the NLP's shape (and every number not in ``parameter_values``): the athlete,
    the number of mesh intervals (their lengths are parameters), degree, scheme, objective, the
    free designs, the elastic and least-work flags, whether the pole is extensible, and every
    field of the spec, its limits and its optimisation settings that ``PARAMETER_FIELDS`` does
    not name -- so a field added later is structure until it is made a parameter. Two specs
    with the same key share one built NLP."""
    o = spec.opt
    parts = [f"mesh={o.mesh_intervals if spec.mesh is None else len(spec.mesh)}",
             f"axial={bool(spec.inv_axial)}",
             # a given bar x is a parameter, a free one (bar_clearance) a variable
             f"bar_x_given={o.bar_x is not None}",
             f"takeoff_torque_fixed={spec.takeoff_torque is not None}"]
    for f in fields(spec):
        if f.name in PARAMETER_FIELDS["spec"]:
            continue
        v = getattr(spec, f.name)
        if f.name in ("limits", "opt"):
            v = ",".join(f"{g.name}={_canonical(getattr(v, g.name))}" for g in fields(v)
                         if g.name not in PARAMETER_FIELDS[f.name])
        parts.append(f"{f.name}={_canonical(v)}")
    return ";".join(parts)


class _Structures:
    """Built NLPs of this process by ``structure_key`` (least recently used dropped first;
    ~90 MB each at 12 intervals; a refined mesh shares the NLP of its interval count), and how
    many were built (``builds``: the sweep's test counts them)."""

    #: a sweep point at the edge of the valid region uses up to 8 structures (the NLP on
    #: 12, 18, 27 intervals, the feasibility phases on 12, 24, 48, the least-work solve, the
    #: refined mesh's feasibility phase); with 6 the points of the 11 x 8 pole grid rebuilt
    #: evicted ones (about 13 s of its 588 s, docs/benchmarks.md "The grid, ninth round")
    SIZE = 12

    def __init__(self):
        self.items, self.builds = {}, 0

    def get(self, key):
        tr = self.items.pop(key, None)
        if tr is not None:
            self.items[key] = tr
        return tr

    def put(self, key, tr):
        self.items[key] = tr
        while len(self.items) > self.SIZE:
            self.items.pop(next(iter(self.items)))

    def clear(self):
        self.items.clear()


#: the built NLPs of this process (``Transcription`` reuses them)
STRUCTURES = _Structures()


def _broadcast(x, shape) -> ca.MX:
    """A number, array or MX (one entry, one per column, or all) as an MX column of prod(shape)
    entries in row-major order."""
    n = int(np.prod(shape))
    if isinstance(x, ca.MX):
        if x.numel() == 1:
            return ca.repmat(x, n, 1)
        if x.numel() == n:
            return ca.vec(x)
        return ca.vec(ca.repmat(ca.vec(x), 1, n // x.numel()))   # one per column
    return ca.MX(ca.DM(np.broadcast_to(np.asarray(x, float), shape).ravel()))


def _uniform(frac) -> bool:
    """Whether mesh fractions (summing to 1) are all equal."""
    return bool(np.allclose(frac, frac[0], rtol=0, atol=1e-15))


def _finite(b) -> bool:
    """Whether a bound is there (a parameter bound always is)."""
    return b is not None and (isinstance(b, ca.MX) or bool(np.any(np.isfinite(b))))


#: constraint blocks that are the model and the transcription, never relaxed by ``elastic``
EQUATIONS = ("takeoff", "mesh", "continuity", "dynamics", "pole", "pole_mesh", "elliptic",
             "pole_stable", "power_split", "power_split_mesh", "power_split_between")
#: how far from the fold of the elastica's branch (det(dr/dz) = 0) a pole with a spring must
#: stay: det <= -POLE_STABLE_MARGIN. At the fold dz/dt, and with it the wrist rate, is
#: unbounded and the NLP degenerate (reijne2016-spring-free with det <= 0: 380 iterations at
#: infeasibility 1e-8 without converging, the spring at the stiffness where the release is just
#: reachable). The states the simulator follows on the shipped vaults: det <= -0.023 for every
#: vault but two hand-tuned spring vaults in their last milliseconds before the simulator loses
#: the pole at a fold (-0.014, -0.003).
POLE_STABLE_MARGIN = 0.01
#: weight of a limit's slack in the elastic objective (scaled units); the release chord defines
#: the release and is the last thing to give up
ELASTIC_WEIGHTS = {"release_chord": 100.0}


def _max_height(tr, end):
    return -tr.peak_h


def _height_at_bar(tr, end):
    tb = (tr.P["bar_x"] - end["com_x"]) / end["com_vx"]   # vx < 0 at release
    tr._con("bar_reach", tb, 0.0, None, 1.0, "s", 1.0, "time to reach the bar")
    return -(end["com_y"] + end["com_vy"] * tb - G * tb * tb / 2 - GROUND_Y)


def _min_work(tr, end):
    tr._con("target", tr.peak_h, tr.P["target_height"], None, 1.0, "m", 1.0,
            "peak height (target)")
    return tr.Wpos_total / 1000.0


def _bar_clearance(tr, end):
    """The highest bar every body point passes above after release, the posture frozen
    (model.flight.frozen_point): per body point a crossing time t_i with x_i(t_i) = bar x and
    y_i(t_i) >= bar height h above ground, t_i within the flight until the CoM is back at its
    release height; h maximised. The bar x is optimisation.bar_x or free in the bar zone."""
    m, o, par = tr.m, tr.spec.opt, tr.P
    xT = tr.sym["Xm"][tr.N, :].T
    P, c, v, w = release_function(m.chain)(xT[:m.nq], xT[m.nq:])
    n = len(body_point_names(m.chain))
    # whether bar_x is given is structure (structure_key); its value a parameter
    xb = (par["bar_x"] if o.bar_x is not None else
          tr._var("bar_x", (1,), par["bar_x_min"], par["bar_x_max"], 1.0)[0])
    h = tr._var("bar_height", (1,), 0.0, 10.0, 1.0)[0]
    tc = tr._var("bar_times", (n,), 0.0, 2.0, 1.0)
    xy = [frozen_point(P[:, i], c, v, w, tc[i], ca.cos, ca.sin) for i in range(n)]
    tr._con("bar_cross", ca.vertcat(*[p[0] for p in xy]) - xb, 0.0, 0.0, 1.0, "m", 1.0,
            "body point at the bar's x")
    tr._con("bar_clear", ca.vertcat(*[p[1] for p in xy]) - GROUND_Y - h, 0.0, None, 1.0, "m",
            1.0, "body point above the bar")
    tr._con("bar_window", tc - 2.0 * v[1] / G, None, 0.0, 1.0, "s", 1.0,
            "bar crossing before the CoM is back at its release height")
    tr.bar_height = h
    return -h


#: the NLP term of each objective of problem/tables.py OBJECTIVE_TABLE (scaled to order one;
#: minimised), with the constraints it needs
OBJECTIVE_TERMS = {"max_height": _max_height, "height_at_bar": _height_at_bar,
                   "min_work": _min_work, "bar_clearance": _bar_clearance}


class Transcription:
    """The NLP of one problem on one mesh.

    Built once per structure (``structure_key``) and process: a second spec of the same
    structure reuses the built NLP (``STRUCTURES``), its numbers (``parameter_values``) passed
    as the NLP's parameters ``p`` and its bounds evaluated from them (``_bind``); the
    derivative functions are also cached on disk, compiled (``solve/nlp_cache.py``).
    ``reuse=False`` builds anew. ``nlp_source`` says where this one's NLP came from: "built",
    "memory" (reused in this process) or "compiled" (``nlp_cache``); ``cache_note`` what went
    wrong with the disk cache, if anything (the NLP was then built).
    """

    def __init__(self, spec: Spec, reuse: bool = True):
        key = structure_key(spec)
        built = STRUCTURES.get(key) if reuse else None
        if built is None:
            self.cache_note = ""
            self._structure(spec)
            STRUCTURES.builds += 1
            STRUCTURES.put(key, self)
            self.nlp_source = "built"
        else:
            self.__dict__.update(built.__dict__)   # the built NLP, shared (never mutated)
            self.nlp_source, self.cache_note = "memory", ""
        self.key = key
        self._bind(spec)

    def _structure(self, spec: Spec):
        """The symbolic NLP of a structure (numbers of ``spec`` only as parameters)."""
        self.spec = spec
        m = spec.model
        self.m = m
        o = spec.opt
        N = o.mesh_intervals if spec.mesh is None else len(spec.mesh)
        self.N, self.d = N, o.degree
        # the structure is built on the uniform mesh: the interval fractions enter the NLP as
        # the parameter P["mesh"]; the times of the blocks (fractions of T) are those of the
        # uniform mesh, mapped onto the spec's mesh by _bind
        self.frac = np.full(N, 1.0 / N)
        self.tau, self.C, self.D, self.Bq = collocation_matrices(self.d, o.scheme)
        self.mesh_t = np.concatenate([[0.0], np.cumsum(self.frac)])
        self._vars, self._blocks, self._g, self._lbg, self._ubg = [], [], [], [], []
        self._slacks = []
        self._slack_info = {}
        self._ng = 0
        # the parameters: one symbol per entry of parameter_values, in its order
        self._p_layout, self.P, off = [], {}, 0
        for name, val in parameter_values(spec).items():
            n = int(np.size(val))
            self._p_layout.append((name, n))
            off += n
        self.p_sym = ca.MX.sym("p", off)
        off = 0
        for name, n in self._p_layout:
            self.P[name] = self.p_sym[off:off + n] if n > 1 else self.p_sym[off]
            off += n
        self._derivs = {}      # derivative functions (``derivatives``), once built or loaded
        self.compile_s = 0.0   # s spent compiling the NLP in this run (VAULTOPT_NLP_COMPILE=wait)
        self._solvers = {}     # nlpsol objects by Ipopt options (``solve``)
        # one solve at a time on the shared solver and callback (a Dask worker may run its tasks
        # in several threads)
        self._lock = threading.RLock()
        self._build()

    def _bind(self, spec: Spec):
        """This spec's numbers: the parameter vector ``p``, the bounds and scales, the blocks'
        bounds in physical units."""
        self.spec = spec
        pv = parameter_values(spec)
        if [(k, int(np.size(v))) for k, v in pv.items()] != self._p_layout:
            raise ValueError("the spec's parameters do not fit the built NLP")  # a key bug
        self.p = np.concatenate([np.atleast_1d(np.asarray(v, float)).ravel()
                                 for v in pv.values()])
        lbw, ubw, scw, lbg, ubg = (np.asarray(x, float).ravel() for x in self._numbers_f(self.p))
        self.lbw, self.ubw, self._scale_w, self.lbg, self.ubg = lbw, ubw, scw, lbg, ubg
        self.Mmax = np.array(spec.limits.M_max[:self.m.nu], float)
        # the spec's mesh: its points and the blocks' times on it
        self.frac = pv["mesh"]
        self.mesh_t = np.concatenate([[0.0], np.cumsum(self.frac)])
        self.mesh_t[-1] = 1.0
        on_mesh = self._on_mesh
        self.t_col = on_mesh(self._t_col0)
        self._blocks = [replace(b, lb=lbg[b.start:b.start + b.size] * b.scale,
                                ub=ubg[b.start:b.start + b.size] * b.scale,
                                times=on_mesh(b.times),
                                words=b.words(spec) if callable(b.words) else b.words)
                        for b in self._blocks0]

    def _on_mesh(self, t_uniform):
        """Times (fractions of T) of the uniform mesh the structure was built on, on this
        spec's mesh: a point at fraction tau of interval i stays there (piecewise linear in the
        interval index; nan stays nan)."""
        N = self.N
        t = np.asarray(t_uniform, float)
        if _uniform(self.frac):
            return t
        return np.interp(t * N, np.arange(N + 1), self.mesh_t)

    @staticmethod
    def _sp(a):
        """Numeric matrix as a sparse DM (structural zeros dropped: small expanded graphs)."""
        return ca.sparsify(ca.DM(a))

    # ------------------------------------------------------------------ variable bookkeeping
    def _var(self, name, shape, lb, ub, scale):
        """A block of decision variables; ``lb``, ``ub`` and ``scale`` are numbers, arrays or
        parameter expressions (``self.P``), broadcast to ``shape``."""
        n = int(np.prod(shape))
        sym = ca.MX.sym(name, n)
        sc = _broadcast(scale, shape)
        self._vars.append(dict(name=name, shape=shape, sym=sym, lb=_broadcast(lb, shape),
                               ub=_broadcast(ub, shape), scale=sc))
        # physical value = scale * decision variable
        return ca.reshape(sym * sc, shape[::-1]).T if len(shape) == 2 else sym * sc

    def _con(self, name, expr, lb, ub, scale=1.0, unit="", times=None, words=""):
        """A constraint block lb <= expr <= ub (bounds: None, numbers, arrays or parameter
        expressions); ``words`` may be a function of the spec (a bound in its words)."""
        expr = ca.vec(expr)
        if self.spec.elastic and name not in EQUATIONS:
            # one slack per limit block (scaled units): lb - s <= g <= ub + s
            s = self._var(f"slack_{name}", (1,), 0.0, np.inf, 1.0)[0]
            self._slacks.append((name, s))
            self._slack_info[name] = (scale, unit, words or name)
            if _finite(ub):
                self._add(name, expr - s * scale, None, ub, scale, unit, times, words)
            if _finite(lb):
                self._add(name + "_lower", expr + s * scale, lb, None, scale, unit, times,
                          words)
            return
        self._add(name, expr, lb, ub, scale, unit, times, words)

    def _add(self, name, expr, lb, ub, scale, unit, times, words):
        n = expr.shape[0]
        self._g.append(expr / scale)
        self._lbg.append(_broadcast(-np.inf if lb is None else lb, (n,)) / scale)
        self._ubg.append(_broadcast(np.inf if ub is None else ub, (n,)) / scale)
        t = np.full(n, np.nan) if times is None else np.broadcast_to(np.asarray(times, float), (n,))
        # bounds in physical units: filled in for each spec by _bind
        self._blocks.append(Block(name, unit, self._ng, n, t.copy(), None, None, scale,
                                  words or name))
        self._ng += n

    # ------------------------------------------------------------------ build
    def _build(self):
        """The NLP: variables, the model's equations, the limits, release, objective."""
        v = self._variables()
        self._takeoff(v)
        pts = self._points(v)
        self._equations(v, pts)
        self._path_limits(v, pts)
        self._joint_limits(v, pts)
        self._between_points(v, pts)
        self._work_limit(v, pts)
        self._release(v, pts)
        self._objective(v, pts)
        self._assemble(v)

    def _limit(self, name, key, expr, lb, ub, scale, times, words=None):
        """A limit block worded from the settings table (``problem/tables.py``)."""
        w, unit = limit_words(key)
        self._con(name, expr, lb, ub, scale, unit, times, words or w)

    def _variables(self) -> dict:
        """Decision variables in the order of the class docstring (physical values)."""
        m, o, P = self.m, self.spec.opt, self.P
        N, d, nx, nq, nu = self.N, self.d, m.nx, m.nq, m.nu
        free = set(o.free)
        v = {}
        v["T"] = self._var("T", (1,), P["T_min"], P["T_max"], 1.0)[0]
        # interval lengths as variables tied to T: keeps T out of every collocation equation
        # (a dense Jacobian column that made derivative generation slow)
        # (scaled by the uniform mesh's fractions: the same NLP for every mesh of N intervals)
        fr = P["mesh"]
        if self.spec.interval_bounds is None:
            v["H"] = self._var("H", (N,), P["T_min"] * fr, P["T_max"] * fr, self.frac)
        else:   # robust scenarios: lengths tied to the shared torque knots (solve/robust.py;
            # the bounds are structure)
            v["H"] = self._var("H", (N,), *self.spec.interval_bounds, self.frac)
        # a free design: a variable scaled by the problem's value; else the parameter itself
        v["B"] = (self._var("B", (1,), P["stiffness_bounds"][0], P["stiffness_bounds"][1],
                            P["B"])[0] if "stiffness" in free else P["B"])
        v["L"] = (self._var("L", (1,), P["length_bounds"][0], P["length_bounds"][1],
                            P["L"])[0] if "length" in free else P["L"])
        v["speed"] = (self._var("speed", (1,), P["speed_bounds"][0], P["speed_bounds"][1],
                                P["speed0"])[0] if "speed" in free else P["speed0"])
        v["angle"] = (self._var("angle", (1,), P["angle_bounds"][0], P["angle_bounds"][1],
                                1.0)[0] if "angle" in free else P["angle0"])
        xsc = np.array([2.0, 2.0] + [1.0] * (nq - 2) + [5.0] * nq)
        inf = np.inf
        v["Xm"] = self._var("X_mesh", (N + 1, nx), -inf, inf, xsc)
        v["Xc"] = self._var("X_col", (N * d, nx), -inf, inf, xsc)
        zlb, zub = [P_MIN, 0.0, PHI_MIN], [P_MAX, K_MAX, PHI_MAX]
        v["Zm"] = self._var("Z_mesh", (N + 1, 3), zlb, zub, 1.0)
        v["Zc"] = self._var("Z_col", (N * d, 3), zlb, zub, 1.0)
        v["Wm"] = self._var("W_mesh", (N + 1, 4), -inf, inf, 1.0)
        v["Wc"] = self._var("W_col", (N * d, 4), -inf, inf, 1.0)
        lbu, ubu = _broadcast(-P["M_max"], (N + 1, nu)), _broadcast(P["M_max"], (N + 1, nu))
        if self.spec.takeoff_torque is not None:   # the take-off's wrist torque (U[0, 0])
            lbu = ca.vertcat(P["M1_takeoff"], lbu[1:])
            ubu = ca.vertcat(P["M1_takeoff"], ubu[1:])
        v["U"] = self._var("U", (N + 1, nu), lbu, ubu, P["M_max"])
        v["Pp"] = self._var("P_pos", (N * d, nu), 0.0, inf, 1000.0)
        v["Pn"] = self._var("P_neg", (N * d, nu), 0.0, inf, 1000.0)
        # an inextensible pole (1/EA = 0, structure) keeps the axial terms out of the NLP:
        # CasADi drops them with the constant 0 (a third fewer operations in the derivatives)
        inv_ax = P["inv_axial"] if self.spec.inv_axial else 0.0
        sp = self.spec.spring
        if sp is not None:   # spring.stiffness / spring.length free like B and L (structure)
            v["K"] = (self._var("K", (1,), *o.spring_stiffness_bounds, sp.stiffness)[0]
                      if "spring.stiffness" in free else ca.MX(sp.stiffness))
            v["l0"] = (self._var("l0", (1,), *o.spring_length_bounds, sp.length)[0]
                       if "spring.length" in free else ca.MX(sp.length))
            v["par"] = ca.vertcat(v["B"], v["L"], inv_ax, 1.0 / v["K"], v["l0"], sp.inserted)
        else:
            v["par"] = ca.vertcat(v["B"], v["L"], inv_ax, 0.0, 0.0, 0.0)
        #: total length of the unloaded pole (L, or L + l0 with an added spring): chord ratios
        v["L_total"] = pole_lengths(v["par"])[1]
        self.sym = v
        return v

    def _takeoff(self, v):
        """The take-off state, consistent with a free length (the chord ratio kept, the hands
        at their height: model.takeoff), speed or angle; the speed and angle are those before
        the plant, and the pole phase starts after it (model.takeoff.plant, as
        Problem.takeoff_state does for the simulator). ``energy_loss`` is structure (not in
        ``parameter_values``)."""
        m, P = self.m, self.P
        nq, x0 = m.nq, self.P["x0"]
        x1 = arms_x_for_length(x0[0], x0[1], x0[2], P["arms_com"], P["L"], v["L"])
        vx, vy = velocity(v["speed"], v["angle"])
        qd = plant(ca.vertcat(vx, vy, x0[nq + 2:]), self.spec.energy_loss)
        xinit = ca.vertcat(x1, x0[1:nq], qd)
        self._con("takeoff", v["Xm"][0, :].T - xinit, 0.0, 0.0, 1.0, "", 0.0, "take-off state")
        self._xinit = xinit

    def _points(self, v) -> dict:
        """The model at every mesh and collocation point: the linear maps of the scheme and
        the model functions evaluated once for all points (``.map``)."""
        m = self.m
        N, d, nx, nq, nu = self.N, self.d, m.nx, m.nq, m.nu
        xs, zs, us, ps, ws = m.sym.x, m.sym.z, m.sym.u, m.sym.par, m.sym.w
        # the expressions with the elliptic integrals w as symbols: carried as variables
        e = m.expr_w
        out = e["outputs"]
        path_names = ["Rn", "max_bending", "chord", "lowest_y", "beta", "pole_angle", "com_x",
                      "com_y", "com_vx", "com_vy", "body_angle", "E_total"]
        path = ca.vertcat(out["Rn_N"], out["max_bending_Nm"], out["chord_m"], out["lowest_y_m"],
                          out["beta_rad"], out["pole_angle_rad"], out["com_x_m"], out["com_y_m"],
                          out["com_vx_mps"], out["com_vy_mps"], out["body_angle_rad"],
                          out["E_total_J"])
        if m.spring:   # the spring's length, for its bottoming-out limit, and the branch
            path_names = path_names + ["spring_length", "pole_branch"]
            path = ca.vertcat(path, out["spring_length_m"], ca.det(e["rz"]))
        if self.spec.limits.takeoff_pole_energy_max is not None:
            path_names = path_names + ["E_pole"]
            path = ca.vertcat(path, out["E_pole_J"])
        self.path_names = path_names
        Mg = m.chain.total_mass * G
        xdot_s = ca.SX.sym("xdot", nx)
        dyn_s = ca.mtimes(e["Mbar"], xdot_s[nq:]) - e["Q"]
        # the wrist rate dbeta/dt exactly (implicit-function theorem for dz/dt, needs dM1/dt,
        # which is constant on each interval of the piecewise-linear controls): a polynomial
        # fit through beta at the collocation points misses its steep rise as the pole
        # straightens (psi_top ~ sqrt(L - l))
        rw = ca.vertcat(e["r"], m.w_def)
        outs = ca.cse([ca.vertcat((xdot_s[:nq] - xs[nq:]) / 5.0, dyn_s / Mg), rw, path,
                       e["betad"]])   # common subexpressions shared: smaller derivatives
        point_f = ca.Function("point", [xs, xdot_s, zs, ws, us, m.sym.ud, ps], outs)
        # at the mesh points too (t = 0 included, where the state is fixed but the torque and
        # the wrist rate are not): every path limit is imposed there as well
        mesh_f = ca.Function("mesh_point", [xs, zs, ws, us, m.sym.ud, ps],
                             ca.cse([rw, path, e["betad"]]))

        # -- linear maps of the collocation scheme (numeric matrices)
        nc = N * d
        A = np.zeros((N + 1, nc))      # contribution of the interval-start state to xdot
        Bc = np.zeros((nc, nc))        # contribution of the collocation states
        Dm = np.zeros((nc, N))         # continuity: x_{i+1} = D0 x_i + sum_k D_k x_{i,k}
        Iu = np.zeros((N + 1, nc))     # linear control interpolation
        tc_all = np.zeros(nc)
        for i in range(N):
            for j in range(1, d + 1):
                c = i * d + j - 1
                A[i, c] = self.C[0, j]
                for k in range(1, d + 1):
                    Bc[i * d + k - 1, c] = self.C[k, j]
                Iu[i, c], Iu[i + 1, c] = 1 - self.tau[j], self.tau[j]
                tc_all[c] = self.mesh_t[i] + self.tau[j] * self.frac[i]
            for k in range(1, d + 1):
                Dm[i * d + k - 1, i] = self.D[k]
        self.t_col = self._t_col0 = tc_all
        XM, XC = v["Xm"].T, v["Xc"].T            # (nx, N+1), (nx, nc)
        ZM, ZC, UM = v["Zm"].T, v["Zc"].T, v["U"].T
        WM, WC = v["Wm"].T, v["Wc"].T
        UC = ca.mtimes(UM, self._sp(Iu))
        Sel = np.zeros((N, nc))
        for i in range(N):
            Sel[i, i * d:(i + 1) * d] = 1.0
        H, par = v["H"], v["par"]
        if self.spec.interval_bounds is None:
            self._con("mesh", H - v["T"] * self.P["mesh"], 0.0, 0.0, 1.0, "s",
                      self.mesh_t[:-1], "interval length")
        else:   # robust scenarios: the caller ties the lengths to the torque knots
            self._con("mesh", ca.sum1(H) - v["T"], 0.0, 0.0, 1.0, "s", 1.0,
                      "interval lengths summing to the release time")
        hinv = 1.0 / ca.mtimes(H.T, self._sp(Sel))  # (1, nc)
        XDOT = (ca.mtimes(XM, self._sp(A)) + ca.mtimes(XC, self._sp(Bc))) * ca.repmat(hinv, nx, 1)
        cont = XM[:, 1:] - (XM[:, :-1] * self.D[0] + ca.mtimes(XC, self._sp(Dm)))
        Gd = np.zeros((N + 1, nc))     # dU/dt on the interval of each collocation point
        for i in range(N):
            Gd[i + 1, i * d:(i + 1) * d] = 1.0
            Gd[i, i * d:(i + 1) * d] = -1.0
        UDC = ca.mtimes(UM, self._sp(Gd)) * ca.repmat(hinv, nu, 1)
        # dU/dt at the mesh points: the slope of the interval starting there (of the one ending
        # there for the last point); the wrist rate depends on dM1/dt
        Gm = np.zeros((N + 1, N + 1))
        SelM = np.zeros((N, N + 1))
        for i in range(N + 1):
            k = min(i, N - 1)
            Gm[k + 1, i], Gm[k, i] = 1.0, -1.0
            SelM[k, i] = 1.0
        hinvm = 1.0 / ca.mtimes(H.T, self._sp(SelM))  # (1, N+1)
        UDM = ca.mtimes(UM, self._sp(Gm)) * ca.repmat(hinvm, nu, 1)
        DYN, RWC, PC, BD = point_f.map(nc)(XC, XDOT, ZC, WC, UC, UDC, ca.repmat(par, 1, nc))
        RWM, PM, BDM = mesh_f.map(N + 1)(XM, ZM, WM, UM, UDM, ca.repmat(par, 1, N + 1))
        PA = ca.horzcat(PM, PC)
        return dict(XM=XM, XC=XC, UM=UM, UC=UC, cont=cont, DYN=DYN, RWC=RWC, RWM=RWM, BD=BD,
                    BDA=ca.horzcat(BDM, BD), UA=ca.horzcat(UM, UC),
                    PA=PA, XA=ca.horzcat(XM, XC), Sel=Sel, tc=tc_all,
                    tall=np.concatenate([self.mesh_t, tc_all]),
                    row={n: PA[i, :] for i, n in enumerate(path_names)},
                    end={n: PA[i, N] for i, n in enumerate(path_names)})

    def _equations(self, v, pts):
        """The model and the transcription: continuity, dynamics, pole, elliptic integrals."""
        nx, nq = self.m.nx, self.m.nq
        tc = pts["tc"]
        self._con("continuity", pts["cont"], 0.0, 0.0, 1.0, "", np.repeat(self.mesh_t[1:], nx),
                  "state continuity")
        self._con("dynamics", pts["DYN"], 0.0, 0.0, 1.0, "", np.repeat(tc, 2 * nq),
                  "equations of motion")
        self._con("pole", pts["RWC"][:3, :], 0.0, 0.0, 1.0, "", np.repeat(tc, 3),
                  "elastica equations")
        self._con("pole_mesh", pts["RWM"][:3, :], 0.0, 0.0, 1.0, "", np.repeat(self.mesh_t, 3),
                  "elastica equations")
        self._con("elliptic", ca.horzcat(pts["RWM"][3:, :], pts["RWC"][3:, :]), 0.0, 0.0, 1.0,
                  "", np.repeat(pts["tall"], 4), "elliptic integral values")

    def _path_limits(self, v, pts):
        """Limits on the pole, the ground, the joint angles and rates at every point."""
        lim, m = self.P, self.m     # the limits' numbers as parameters
        nq, nu = m.nq, m.nu
        row, tall, XA = pts["row"], pts["tall"], pts["XA"]
        self._limit("Rn", "pole_force_max", row["Rn"], lim["Rn_min"], lim["pole_force_max"],
                    1000.0, tall)
        self._limit("bending", "pole_moment_max", row["max_bending"], None,
                    lim["pole_moment_max"], 1000.0, tall)
        spec = self.spec   # the spring's limits are structure (not in parameter_values)
        if spec.limits.takeoff_pole_energy_max is not None:   # at t = 0 (the first mesh point)
            self._limit("takeoff_pole_energy", "takeoff_pole_energy_max", row["E_pole"][0],
                        None, spec.limits.takeoff_pole_energy_max, 1000.0, 0.0)
        if m.spring:
            # the elastica on its stable branch: det(dr/dz) < 0, the sign on every state the
            # simulator follows (continuation from take-off), shipped vaults with and without a
            # spring alike. With a spring in series the equations also hold for the straight
            # bending part above its buckling load (k = 0, p > pi), an unstable equilibrium
            # where the spring alone sets the force (det > 0); without this block the NLP
            # jumped onto it in the last interval (reijne2016-spring-free: 6.85 m, 6.63 m
            # re-simulated). Not relaxed in the feasibility phase (EQUATIONS). docs/pole.md
            self._con("pole_stable", row["pole_branch"], None, -POLE_STABLE_MARGIN, 1.0, "", tall,
                      "elastica on its stable branch (det of its Jacobian in z, at most "
                      f"-{POLE_STABLE_MARGIN:g})")
        if spec.spring is not None and spec.spring.min_length is not None:
            self._con("spring_min_length", row["spring_length"],
                      spec.spring.min_length + LIMIT_MARGINS["spring_length"], None,
                      1.0, "m", tall, "spring length (bottoming out)")
        self._con("chord", row["chord"] / v["L_total"], None, lim["release_chord_ratio"], 1.0,
                  "L", tall, "chord ratio")
        self._limit("ground", "ground_clearance", row["lowest_y"],
                    GROUND_Y + lim["ground_clearance"], None, 1.0, tall, "lowest body point")
        names = m.joint_names
        for jj in range(1, nu):
            lo, hi = lim["theta_min"][jj - 1], lim["theta_max"][jj - 1]
            self._limit(f"theta{jj + 1}", "theta_min", XA[2 + jj, :], lo, hi, 1.0, tall,
                        f"{names[jj]} angle")
        self._limit("beta", "beta_min", row["beta"] - row["beta"][0], lim["beta_min"],
                    lim["beta_max"], 1.0, tall)
        om = lim["omega_max"] * (1.0 - LIMIT_MARGINS["omega"])
        for jj in range(nq - 2):
            self._limit(f"omega{jj}", "omega_max", XA[nq + 2 + jj, :], -om, om, 10.0, tall,
                        "arm rotation rate" if jj == 0 else f"{names[jj]} angular velocity")
        self._limit("omega_beta", "omega_max", pts["BDA"], -om, om, 10.0, tall,
                    "wrist angular velocity")

    def _joint_limits(self, v, pts):
        """Per joint: Hill-type torque-velocity and the torque rate."""
        lim, m = self.P, self.m
        nq, nu = m.nq, m.nu
        UA, UM, tall = pts["UA"], pts["UM"], pts["tall"]
        names = m.joint_names
        # joint powers: wrist M1 dbeta/dt, joint jj >= 1: M_jj dtheta_jj/dt (collocation points)
        self.speeds = [pts["BD"]] + [pts["XC"][nq + 2 + jj, :] for jj in range(1, nu)]
        # the same speeds at the mesh and collocation points, for the torque-velocity limit
        speeds_all = [pts["BDA"]] + [pts["XA"][nq + 2 + jj, :] for jj in range(1, nu)]
        # Hill-type torque-velocity, linear: M <= M0 (1 - w/w0) while the joint shortens (M w > 0);
        # lengthening, the torque bound M0 itself applies (no eccentric rise modelled)
        hill, _ = limit_words("M{k}_omega0")
        for jj in range(nu):
            M0, w0 = lim["M_max"][jj], lim["M_omega0"][jj]
            Mj, wj = UA[jj, :], speeds_all[jj]
            gap = LIMIT_MARGINS["torque_velocity"] * M0
            self._con(f"hill_pos{jj + 1}", Mj - M0 * (1 - wj / w0) + gap, None, 0.0, 100.0,
                      "N m", tall, f"{names[jj]} {hill}")
            self._con(f"hill_neg{jj + 1}", -Mj - M0 * (1 + wj / w0) + gap, None, 0.0, 100.0,
                      "N m", tall, f"{names[jj]} {hill}")
        # torque rate (activation dynamics): |dM/dt| <= dM_max on every interval
        dfrac = 1.0 / v["H"].T
        rate, unit = limit_words("dM{k}_max")
        for jj in range(nu):
            dU = (UM[jj, 1:] - UM[jj, :-1]) * dfrac
            self._con(f"rate{jj + 1}", dU, -lim["dM_max"][jj], lim["dM_max"][jj], 1000.0, unit,
                      self.mesh_t[:-1], f"{names[jj]} {rate}")

    def _between_points(self, v, pts):
        """The joint limits that are linear in the variables -- torque-velocity, angle range and
        angular rate of every joint beyond the wrist -- also between the collocation points, on
        the state polynomial of each interval at ``BETWEEN_TAU`` (and the torques' linear
        interpolation there). Without them an optimiser can put a joint's speed peaks between
        the points, where nothing limits it (docs/optimisation.md, measured on four segments)."""
        m, lim = self.m, self.P     # the limits' numbers as parameters
        N, d, nq, nu = self.N, self.d, m.nq, m.nu
        if nu < 2 or not BETWEEN_TAU:
            return
        ne = len(BETWEEN_TAU)
        # Lagrange basis of the interval's points (0, tau_1..tau_d) at the extra points
        L = np.zeros((d + 1, ne))
        for e, te in enumerate(BETWEEN_TAU):
            for k in range(d + 1):
                L[k, e] = np.prod([(te - self.tau[r]) / (self.tau[k] - self.tau[r])
                                   for r in range(d + 1) if r != k])
        Ae, Be, Ie = np.zeros((N + 1, N * ne)), np.zeros((N * d, N * ne)), np.zeros((N + 1, N * ne))
        te_all = np.zeros(N * ne)
        for i in range(N):
            for e, te in enumerate(BETWEEN_TAU):
                c = i * ne + e
                Ae[i, c] = L[0, e]
                for k in range(1, d + 1):
                    Be[i * d + k - 1, c] = L[k, e]
                Ie[i, c], Ie[i + 1, c] = 1 - te, te
                te_all[c] = self.mesh_t[i] + te * self.frac[i]
        XE = ca.mtimes(pts["XM"], self._sp(Ae)) + ca.mtimes(pts["XC"], self._sp(Be))
        UE = ca.mtimes(pts["UM"], self._sp(Ie))
        self._between = dict(XE=XE, UE=UE, te=te_all)
        names = m.joint_names
        hill, _ = limit_words("M{k}_omega0")
        om = lim["omega_max"] * (1.0 - LIMIT_MARGINS["omega"])
        for jj in range(1, nu):
            M0, w0 = lim["M_max"][jj], lim["M_omega0"][jj]
            Mj, wj = UE[jj, :], XE[nq + 2 + jj, :]
            gap = LIMIT_MARGINS["torque_velocity"] * M0
            self._con(f"hill_pos{jj + 1}_between", Mj - M0 * (1 - wj / w0) + gap, None, 0.0,
                      100.0, "N m", te_all, f"{names[jj]} {hill}")
            self._con(f"hill_neg{jj + 1}_between", -Mj - M0 * (1 + wj / w0) + gap, None, 0.0,
                      100.0, "N m", te_all, f"{names[jj]} {hill}")
            lo, hi = lim["theta_min"][jj - 1], lim["theta_max"][jj - 1]
            self._limit(f"theta{jj + 1}_between", "theta_min", XE[2 + jj, :], lo, hi, 1.0,
                        te_all, f"{names[jj]} angle")
            self._limit(f"omega{jj}_between", "omega_max", wj, -om, om, 10.0, te_all,
                        f"{names[jj]} angular velocity")

    def _work_limit(self, v, pts):
        """Positive joint work (P = P+ - P-, quadrature of P+) within the work limit."""
        lim, m = self.P, self.m
        N, nu = self.N, m.nu
        UC, tc = pts["UC"], pts["tc"]
        PW = ca.vertcat(*[UC[jj, :] * self.speeds[jj] for jj in range(nu)])   # (nu, nc)
        self._con("power_split", PW - (v["Pp"].T - v["Pn"].T), 0.0, 0.0, 1000.0, "W",
                  np.repeat(tc, nu), "joint power split")
        wq = np.concatenate([self.Bq[1:] for i in range(N)])   # quadrature weights per h
        HW = ca.mtimes(v["H"].T, self._sp(pts["Sel"])) * ca.DM(wq).T   # (1, nc): h_i B_j
        self.Wpos = ca.mtimes(HW, v["Pp"])          # (1, nu) positive work per joint
        self.Wneg = ca.mtimes(HW, v["Pn"])
        self._work_between(v, pts)
        self.Wpos_total = ca.sum2(self.Wpos)
        # elite vaulters add ~20 % of their take-off energy (above ground) by muscle work
        E0 = pts["row"]["E_total"][0] - m.chain.total_mass * G * GROUND_Y
        self.E0 = E0
        if self.spec.least_work:
            return   # the diagnosis asks how much work a vault needs: the limit is left out
        frac = lim["work_fraction_max"] * (1.0 - LIMIT_MARGINS["work"])
        self._con("work", self.Wpos_total - frac * E0, None, 0.0, 100.0, "J",
                  1.0, lambda spec: "total positive joint work beyond "
                  f"{spec.limits.work_fraction_max:.0%} of the take-off energy")

    def _work_between(self, v, pts):
        """The positive work of every joint beyond the wrist by a finer rule: P+ and P- also at
        the mesh points and at ``BETWEEN_TAU``, and the interpolatory quadrature of all these
        nodes of an interval (positive weights, exact to degree 6 for Radau d = 3). The
        collocation points alone miss the positive work where the power changes sign inside an
        interval, and an optimiser then puts it there (torques through zero at every other
        knot; measured on four segments: 21.2 % of the take-off energy re-simulated against the
        20 % counted). The wrist keeps the collocation rule (its speed is not a state), and so
        does every joint when the rule is not positive (Gauss-Legendre points)."""
        if not hasattr(self, "_between"):
            return
        N, d, nq, nu = self.N, self.d, self.m.nq, self.m.nu
        te = BETWEEN_TAU
        ne = len(te)
        nodes, w = between_quadrature(self.tau[1:], te)
        if np.any(w <= 0):
            return   # not a positive rule (Gauss-Legendre points): the collocation rule stays
        end_is_col = len(nodes) == 1 + d + ne
        XE, UE = self._between["XE"], self._between["UE"]
        XM, UM = pts["XM"], pts["UM"]
        k = nu - 1
        # the mesh points the rule uses: all but the last when the interval's end is a
        # collocation point (Radau); a split there would be a free direction of the NLP (P+ and
        # P- rising together at no cost: measured, Ipopt steps of 1e5 and 1176 iterations of
        # the robust NLP, solve/robust.py)
        nm = N if end_is_col else N + 1
        PM = ca.vertcat(*[UM[jj, :nm] * XM[nq + 2 + jj, :nm] for jj in range(1, nu)])  # (k, nm)
        PE = ca.vertcat(*[UE[jj, :] * XE[nq + 2 + jj, :] for jj in range(1, nu)])   # (k, N ne)
        Ppm = self._var("P_pos_mesh", (nm, k), 0.0, np.inf, 1000.0)
        Pnm = self._var("P_neg_mesh", (nm, k), 0.0, np.inf, 1000.0)
        Ppe = self._var("P_pos_between", (N * ne, k), 0.0, np.inf, 1000.0)
        Pne = self._var("P_neg_between", (N * ne, k), 0.0, np.inf, 1000.0)
        self._con("power_split_mesh", PM - (Ppm.T - Pnm.T), 0.0, 0.0, 1000.0, "W",
                  np.repeat(self.mesh_t[:nm], k), "joint power split")
        self._con("power_split_between", PE - (Ppe.T - Pne.T), 0.0, 0.0, 1000.0, "W",
                  np.repeat(self._between["te"], k), "joint power split")
        # per interval: h_i (w0 P(mesh i) + sum w_c P(col) + sum w_e P(between) [+ w1 P(mesh i+1)]),
        # as H^T (Am Pmesh + Ac Pcol + Ae Pbetween) with the weights in sparse matrices (one
        # product per block instead of ~170 MX operations: 20 ms of every transcription)
        Am, Ac, Ae = np.zeros((N, nm)), np.zeros((N, N * d)), np.zeros((N, N * ne))
        for i in range(N):
            Am[i, i] = w[0]
            if not end_is_col:
                Am[i, i + 1] = w[-1]
            Ac[i, i * d:(i + 1) * d] = w[1:1 + d]
            Ae[i, i * ne:(i + 1) * ne] = w[1 + d:1 + d + ne]
        Am, Ac, Ae = self._sp(Am), self._sp(Ac), self._sp(Ae)
        Ht = v["H"].T

        def work(pm, pc, pe):
            return ca.mtimes(Ht, ca.mtimes(Am, pm) + ca.mtimes(Ac, pc[:, 1:]) + ca.mtimes(Ae, pe))

        self.Wpos = ca.horzcat(self.Wpos[0, 0], work(Ppm, v["Pp"], Ppe))
        self.Wneg = ca.horzcat(self.Wneg[0, 0], work(Pnm, v["Pn"], Pne))

    def _release(self, v, pts):
        """Release at T: the pole straight and near vertical, the body inverted, moving
        towards the mat and up, the peak inside the bar zone."""
        lim = self.P
        pe, xT = pts["end"], v["Xm"][self.N, :].T
        self._con("release_chord", pe["chord"] / v["L_total"], lim["release_chord_ratio"],
                  lim["release_chord_ratio"], 1.0, "L", 1.0, "chord ratio at release")
        da = LIMIT_MARGINS["release_angle"]
        self._limit("release_pole", "release_pole_angle_max", pe["pole_angle"] - math.pi / 2,
                    -lim["release_pole_angle_max"] + da, lim["release_pole_angle_max"] - da,
                    1.0, 1.0)
        self._limit("release_phi", "release_phi_max", xT[2], -lim["release_phi_max"] + da,
                    lim["release_phi_max"] - da, 1.0, 1.0)
        self._limit("release_body", "release_body_min", pe["body_angle"],
                    lim["release_body_min"] + da, math.pi + 0.6 - da, 1.0, 1.0)
        self._con("release_vx", pe["com_vx"], None, 0.0, 1.0, "m/s", 1.0,
                  "CoM horizontal velocity at release (towards the mat)")
        self._con("release_vy", pe["com_vy"], 0.0, None, 1.0, "m/s", 1.0,
                  "CoM vertical velocity at release")
        self.peak_h, self.peak_x, _ = peak(pe["com_x"], pe["com_y"], pe["com_vx"], pe["com_vy"])
        # 1 cm inside the bar zone, so that the re-simulated peak is inside too
        self._limit("peak_x", "bar_x_min", self.peak_x, lim["bar_x_min"] + BAR_MARGIN,
                    lim["bar_x_max"] - BAR_MARGIN, 1.0, 1.0)

    def _objective(self, v, pts):
        """The objective of ``OBJECTIVE_TERMS`` (scaled to order one) plus a small torque-rate
        regularisation; in elastic mode the weighted sum of the slacks first."""
        U, N = v["U"], self.N
        objective = self.spec.opt.objective
        if self.spec.least_work and objective != "min_work":
            # the least positive work of a vault meeting every other limit (min_work without a
            # target: a height is not asked, only a valid vault)
            J = self.Wpos_total / 1000.0
        else:
            J = OBJECTIVE_TERMS[objective](self, pts["end"])
        reg = sum(ca.sumsqr((U[i + 1, :] - U[i, :]) / self.P["M_max"].T)
                  for i in range(N))
        # optimisation.torque_smoothing (default 1e-3; structure, not a parameter)
        reg = self.spec.opt.torque_smoothing * reg / N
        # tiny cost on P+ + P- removes the degenerate direction of the power split
        split = 1e-4 * ca.sum2(self.Wpos + self.Wneg) / 1000.0
        self.J = J + reg + split
        self.J_objective = J    # the objective's own term and the regularisation, which
        self.J_regularisation = reg + split   # solve/robust.py combines over its scenarios
        self.violation = ca.MX(0.0)
        if self.spec.elastic:
            # feasibility phase: the weighted l1 sum of the limits' violations (exact penalty,
            # Nocedal & Wright 2006, 17.2; "elastic mode" as in SNOPT, Gill, Murray & Saunders,
            # SIAM Review 47, 2005), with the objective as a small tie-breaker
            viol = sum(ELASTIC_WEIGHTS.get(n, 1.0) * s for n, s in self._slacks)
            self.violation = viol
            self.J = viol + 1e-3 * self.J

    def _assemble(self, v):
        self.w = ca.vertcat(*[var["sym"] for var in self._vars])
        w, p = self.w, self.p_sym
        self._slack_fn = ca.Function("slacks", [w, p],
                                     [ca.vertcat(0.0, *[s for _, s in self._slacks])])
        self.g = ca.vertcat(*self._g)
        # the bounds (scaled) and the variables' scales as functions of the parameters
        # (broadcast again: CasADi 3.8 simplifies (x * c) / c with a constant column c to the
        # scalar x, e.g. the interval lengths' bounds T_min * frac / frac on a uniform mesh)
        self._numbers_f = ca.Function("numbers", [p], [
            ca.vertcat(*[_broadcast(var["lb"] / var["scale"], var["shape"])
                         for var in self._vars]),
            ca.vertcat(*[_broadcast(var["ub"] / var["scale"], var["shape"])
                         for var in self._vars]),
            ca.vertcat(*[var["scale"] for var in self._vars]),
            ca.vertcat(*self._lbg), ca.vertcat(*self._ubg)])
        self._blocks0 = self._blocks
        self._report_fn = ca.Function("report", [w, p], [self.peak_h, self.peak_x, self.Wpos,
                                                         self.Wneg, v["T"], self.E0])
        self._g_fn = ca.Function("g", [w, p], [self.g])
        self._x0_fn = ca.Function("x0", [w, p], [self._xinit])

    def report_f(self, w):
        """(peak height m, its x m, positive and negative work per joint J, T s, take-off
        energy J) at w."""
        return self._report_fn(w, self.p)

    def g_f(self, w):
        """The constraints (scaled) at w."""
        return self._g_fn(w, self.p)

    def x0_f(self, w):
        """The take-off state of the design in w (free length, speed, angle), whether or not
        an iterate meets the take-off equations."""
        return self._x0_fn(w, self.p)

    # ------------------------------------------------------------------ packing
    def _offsets(self):
        off, out = 0, {}
        for v in self._vars:
            n = v["sym"].shape[0]
            out[v["name"]] = (off, n, v)
            off += n
        return out

    def pack(self, values: dict) -> np.ndarray:
        """Scaled decision vector from physical values (missing blocks: midpoint of bounds or 0)."""
        w = np.zeros(self.w.shape[0])
        for name, (off, n, v) in self._offsets().items():
            sc = self._scale_w[off:off + n]
            if name in values:
                arr = np.asarray(values[name], float).ravel()
            else:
                lb, ub = self.lbw[off:off + n] * sc, self.ubw[off:off + n] * sc
                both = np.isfinite(lb) & np.isfinite(ub)
                arr = np.where(both, 0.5 * (np.where(both, lb, 0.0) + np.where(both, ub, 0.0)),
                               0.0)
            w[off:off + n] = arr / sc
        return w

    #: the power-split blocks and the variables (P+, P-) each splits
    POWER_SPLITS = {"power_split_mesh": ("P_pos_mesh", "P_neg_mesh"),
                    "power_split_between": ("P_pos_between", "P_neg_between")}

    def with_power_split(self, w) -> np.ndarray:
        """w with the joint powers' positive and negative parts at the mesh and between points
        (``_work_between``) set from w's own torques and speeds, P+ = max(P, 0), P- =
        max(-P, 0): the power-split equations met at the start (a guess from a trajectory has
        no values for them: 0 otherwise)."""
        w = np.array(w, float)
        offs = self._offsets()
        zero = w.copy()
        for pos, neg in self.POWER_SPLITS.values():
            for name in (pos, neg):
                if name in offs:
                    off, n, _ = offs[name]
                    zero[off:off + n] = 0.0
        g = np.asarray(self.g_f(zero)).ravel()
        for b in self._blocks:
            if b.name not in self.POWER_SPLITS:
                continue
            pos, neg = self.POWER_SPLITS[b.name]
            P = g[b.start:b.start + b.size] * b.scale       # W: the block is P - (P+ - P-)
            # the block's rows run joint by joint within each point (k joints), as the variables
            for name, part in ((pos, np.maximum(P, 0.0)), (neg, np.maximum(-P, 0.0))):
                off, n, v = offs[name]
                k = v["shape"][1]
                phys = part.reshape(-1, k)                  # (points, k)
                w[off:off + n] = phys.ravel() / self._scale_w[off:off + n]
        return w

    def slacks(self, w) -> dict:
        """Elastic mode: each relaxed limit block's slack (scaled units), by block name."""
        v = np.asarray(self._slack_fn(w, self.p)).ravel()[1:]
        return {n: float(x) for (n, _), x in zip(self._slacks, v)}

    def slack_words(self, w, top=3) -> list:
        """Elastic mode: the largest slacks in physical units and words, largest (scaled)
        first, e.g. "body angle at release (inverted) by 0.047 rad"."""
        sl = sorted(self.slacks(w).items(), key=lambda kv: -kv[1])
        out = []
        for name, x in sl[:top]:
            if x <= 1e-6:
                break
            scale, unit, words = self._slack_info[name]
            words = words(self.spec) if callable(words) else words
            out.append(f"{words} by {x * scale:.3g} {unit}".rstrip())
        return out

    def unpack(self, w) -> dict:
        w = np.asarray(w, float).ravel()
        out = {}
        for name, (off, n, v) in self._offsets().items():
            arr = w[off:off + n] * self._scale_w[off:off + n]
            out[name] = arr.reshape(v["shape"]) if len(v["shape"]) == 2 else arr
        spec = self.spec
        out.setdefault("B", np.array([spec.stiffness]))
        out.setdefault("L", np.array([spec.length]))
        if spec.spring is not None:
            out.setdefault("K", np.array([spec.spring.stiffness]))
            out.setdefault("l0", np.array([spec.spring.length]))
        return out

    # ------------------------------------------------------------------ diagnostics
    def violations(self, w, top=5):
        """Largest constraint violations at w, in words, largest first."""
        g = np.asarray(self.g_f(w)).ravel()
        Tval = float(self.unpack(w)["T"][0])
        found = []
        for b in self._blocks:
            sl = slice(b.start, b.start + b.size)
            val = g[sl] * b.scale
            lo, hi = b.lb, b.ub
            over = np.where(np.isfinite(hi), val - hi, -np.inf)
            under = np.where(np.isfinite(lo), lo - val, -np.inf)
            viol = np.maximum(over, under)
            k = int(np.argmax(viol))
            if viol[k] <= 1e-6 * max(1.0, b.scale):
                continue
            equation = bool(np.all(lo == hi))
            t = b.times[k] * Tval if np.isfinite(b.times[k]) else float("nan")
            when = f" at t = {t:.3f} s" if np.isfinite(t) else ""
            if over[k] >= under[k]:
                txt = f"{b.words} {val[k]:.4g} {b.unit} > {hi[k]:.4g} {b.unit}{when}"
            else:
                txt = f"{b.words} {val[k]:.4g} {b.unit} < {lo[k]:.4g} {b.unit}{when}"
            if b.name in ("pole", "pole_mesh"):
                txt = f"no compressive pole solution{when} (elastica residual {viol[k]:.2g})"
            elif b.name == "elliptic":
                txt = (f"pole equations not satisfied{when} (elliptic-integral residual "
                       f"{viol[k]:.2g})")
            elif b.name == "work":   # g = W - fraction E0 <= 0: the excess, not "> 0 J"
                txt = f"{b.words} by {val[k]:.0f} J"
            elif b.name.startswith("hill"):
                by = f"{val[k]:.0f}" if abs(val[k]) >= 1000 else f"{val[k]:.3g}"   # no 1.03e+03
                txt = f"{b.words} by {by} N m{when}"
            elif equation and b.unit:
                txt = f"{b.words} {val[k]:.4g} {b.unit} instead of {lo[k]:.4g} {b.unit}{when}"
            elif equation:
                txt = f"{b.words} not satisfied{when} (residual {viol[k]:.2g})"
            if b.name.endswith("_between"):   # the same limit as at the points, elsewhere
                txt += " (between collocation points)"
            # limits (inequalities) first: they say what the problem asks that cannot be met;
            # the equations' residuals follow
            found.append((0 if not equation or b.name.startswith("release") else 1,
                          -viol[k] / b.scale, txt))
        # torques held at their bounds (variable bounds, which Ipopt keeps): say so too
        U = self.unpack(w)["U"]
        for jj in range(U.shape[1]):
            Mmax = self.spec.limits.M_max[jj]
            at = int(np.sum(np.abs(U[:, jj]) >= 0.995 * Mmax))
            if at >= max(2, U.shape[0] // 2):
                nm = self.m.joint_names[jj]
                found.append((0, -1.0, f"{nm} torque at its limit ({Mmax:.0f} N m) at {at} of "
                                       f"{U.shape[0]} knots"))
        # bookkeeping equations (linear in w) are listed only when nothing else is violated
        book = ("take-off state", "interval length", "joint power split")
        main = [f for f in found if not f[2].startswith(book)]
        found = sorted(main) if main else sorted(found)
        texts = list(dict.fromkeys(t for _, _, t in found))   # two blocks can say the same
        return texts[:top]

    # ------------------------------------------------------------------ solving
    def derivatives(self):
        """The NLP (an SX function (x, p) -> (f, g)) and its derivative functions, for Ipopt's
        ``grad_f``/``jac_g``/``hess_lag``, all functions of (x, p): the scaled variables and the
        parameters (``parameter_values``).

        The Jacobian is generated block by block (one ``jacobian`` per constraint block,
        stacked): measured on the reference problem (mesh 12) 0.36 s against 1.1 s for CasADi's
        Jacobian of the whole g. The Hessian of the Lagrangian is exact.
        Generated once per structure and process (shared by every Transcription of the
        structure), and loaded from the compiled library of the structure when it is in the
        cache (``nlp_cache``; mesh uniform, ``nlp_source`` "compiled"); when it is not, the
        generated functions are compiled for the next run (``nlp_cache.start_compile``, in a
        detached process). A cache that cannot be read or written is noted in ``cache_note``.
        """
        d = self._derivs
        if not d:
            fns, why = nlp_cache.load(self.key) if self._to_disk() else (None, "")
            if fns is not None and self._fits(fns):
                self.nlp_source = "compiled"
            else:
                if fns is not None:
                    why = (f"compiled NLP {nlp_cache.path_for(self.key)} does not fit this "
                           "NLP; the NLP was built instead")
                fns = self._generate()
                if self._to_disk():
                    t0 = _time.perf_counter()
                    why = "; ".join(x for x in (why, nlp_cache.start_compile(self.key, fns))
                                    if x)
                    if nlp_cache.compile_mode() == "wait":
                        # compiled in this run: not counted in the solve's time limit (_solve)
                        self.compile_s = _time.perf_counter() - t0
            self.cache_note = why
            d.update(fns)
        return d["nlp"], {k: d[k] for k in ("grad_f", "jac_g", "hess_lag")}

    def _generate(self) -> dict:
        """The expanded NLP and its derivatives (see ``derivatives``)."""
        nlp_f = ca.Function("nlp", [self.w, self.p_sym], [self.J, self.g], ["x", "p"],
                            ["f", "g"]).expand()
        x = ca.SX.sym("x", self.w.shape[0])
        p = ca.SX.sym("p", self.p_sym.shape[0])
        f, g = nlp_f(x, p)
        grad_f = ca.Function("nlp_grad_f", [x, p], [f, ca.gradient(f, x)], ["x", "p"],
                             ["f", "grad_f_x"])
        jac = ca.vertcat(*[ca.jacobian(g[b.start:b.start + b.size], x) for b in self._blocks])
        jac_g = ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", self._ng)
        Lag = lam_f * f
        for b in self._blocks:
            sl = slice(b.start, b.start + b.size)
            Lag += ca.dot(lam_g[sl], g[sl])
        hess = ca.triu(ca.hessian(Lag, x)[0])
        hess_lag = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                               ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        return {"nlp": nlp_f, "grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag}

    def _fits(self, fns) -> bool:
        """Loaded functions have this NLP's sizes (a last guard against a wrong file)."""
        nx, npar, ng = self.w.shape[0], self.p_sym.shape[0], self._ng
        try:
            return (fns["nlp"].size1_in(0) == nx and fns["nlp"].size1_in(1) == npar
                    and fns["nlp"].size1_out(1) == ng
                    and fns["jac_g"].sparsity_out(1).shape == (ng, nx)
                    and fns["hess_lag"].sparsity_out(0).shape == (nx, nx)
                    and fns["grad_f"].size1_out(1) == nx)
        except Exception:
            return False

    def _to_disk(self) -> bool:
        """Only uniform meshes of at most nlp_cache.MAX_INTERVALS are compiled (nlp_cache)."""
        return self.N <= nlp_cache.MAX_INTERVALS and _uniform(self.frac)

    def max_violation(self, w) -> float:
        """Largest constraint violation at w (scaled units, as Ipopt sees it)."""
        g = np.asarray(self.g_f(w)).ravel()
        return float(np.max(np.maximum(0, np.maximum(self.lbg - g, g - self.ubg)))) if g.size \
            else 0.0

    def solve(self, w0, progress=None, max_iter=3000, tol=1e-8, print_level=0, deadline=None,
              options=None):
        """Ipopt from the scaled start w0, with the derivative functions of ``derivatives()``
        and this spec's parameters ``p`` and bounds.

        ``deadline``: ``time.perf_counter()`` value by which Ipopt must stop (None: no limit;
        checked by the iteration callback at every iteration, reported as Ipopt's
        "Maximum_WallTime_Exceeded"). ``options``: further Ipopt options.
        The solver is created once per structure and set of options and reused (``t_build_s``
        is then 0). An iteration callback is always installed: it reports progress (if
        ``progress`` is given), stops Ipopt at the deadline, and stops it at the next iteration
        once a signal was received (``vaultopt._interrupt``); after Ipopt returns,
        :func:`vaultopt._interrupt.check` raises :class:`~vaultopt._interrupt.Interrupted` so
        that nothing after an interrupt runs.
        """
        t0 = _time.perf_counter()
        ipopt = {"max_iter": int(max_iter), "tol": tol, "print_level": print_level, "sb": "yes",
                 "linear_solver": "mumps", "mu_strategy": MU_STRATEGY,
                 "acceptable_tol": 1e-6, "acceptable_iter": 10,
                 "nlp_scaling_method": "gradient-based"}
        ipopt.update(options or {})
        skey = repr(sorted(ipopt.items()))
        with self._lock:
            return self._solve(skey, ipopt, w0, progress, deadline, t0)

    def _solve(self, skey, ipopt, w0, progress, deadline, t0):
        compile_s = 0.0
        if skey not in self._solvers:
            self.compile_s = 0.0
            nlp, extra = self.derivatives()
            compile_s = self.compile_s
            if deadline is not None:
                deadline += compile_s     # VAULTOPT_NLP_COMPILE=wait: not in the time limit
            interrupt.check()
            cb = _Callback(self)
            opts = {"print_time": False, **extra, "ipopt": ipopt, "iteration_callback": cb,
                    "iteration_callback_step": 1}
            self._solvers[skey] = (ca.nlpsol("vault_nlp", "ipopt", nlp, opts), cb)
            interrupt.check()
        solver, cb = self._solvers[skey]
        cb.arm(self, progress, deadline)
        t_build = _time.perf_counter() - t0
        t0 = _time.perf_counter()
        try:
            sol = solver(x0=w0, p=self.p, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg,
                         ubg=self.ubg)
        except Exception:
            interrupt.check()   # an interrupt inside Ipopt can surface as a solver error
            raise
        finally:
            timed_out = cb.timed_out
            cb.arm(None, None, None)
        interrupt.check()
        t_solve = _time.perf_counter() - t0
        st = solver.stats()
        status = st["return_status"]
        if timed_out and status == "User_Requested_Stop":
            status = "Maximum_WallTime_Exceeded"
        w = np.asarray(sol["x"]).ravel()
        viol = self.max_violation(w)
        return dict(w=w, f=float(sol["f"]), success=bool(st["success"]),
                    status=status, iterations=int(st["iter_count"]),
                    t_build_s=t_build, t_solve_s=t_solve, compile_s=compile_s,
                    constraint_violation=viol,
                    n_variables=int(self.w.shape[0]), n_constraints=int(self.g.shape[0]),
                    nlp=self.nlp_source, cache_note=getattr(self, "cache_note", ""))


class _Callback(ca.Callback):
    """Ipopt iteration callback of one solver (reused by every solve with it; ``arm`` sets what
    a solve needs): stops Ipopt once a signal was received (``interrupt.requested()``) or at
    the deadline, and calls progress(iteration, peak height, infeasibility) every ``every``
    iterations if ``fn`` is given."""

    def __init__(self, tr: Transcription, every=10):
        ca.Callback.__init__(self)
        self.every = every
        self.nx, self.ng, self.np = tr.w.shape[0], tr.g.shape[0], tr.p_sym.shape[0]
        self.arm(None, None, None)
        self.construct("vault_iteration", {})

    def arm(self, tr, fn, deadline):
        """For the next solve: its transcription (bounds, parameters), progress, deadline."""
        self.tr, self.fn, self.deadline, self.it, self.timed_out = tr, fn, deadline, 0, False

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if n == "lam_p":
            return ca.Sparsity.dense(self.np)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if interrupt.requested():
            return [1]      # non-zero: Ipopt stops (User_Requested_Stop)
        if self.deadline is not None and _time.perf_counter() > self.deadline:
            self.timed_out = True
            return [1]
        if self.fn is not None and self.tr is not None and self.it % self.every == 0:
            w = np.asarray(arg[0]).ravel()
            g = np.asarray(arg[2]).ravel()
            inf = float(np.max(np.maximum(0, np.maximum(self.tr.lbg - g, g - self.tr.ubg))))
            h = float(self.tr.report_f(w)[0])
            self.fn(self.it, h, inf)
        self.it += 1
        return [0]
