"""Massless elastica pole, pinned in the box, end moment at the hands (thesis 4.5, deviations D3, D4, D10).

Frames and signs
----------------
Chord frame: origin at the pin (box), xi along the chord towards the hands, eta to its
counter-clockwise side, which is the side the pole bows to. psi(s) is the tangent angle from
the chord, s the arc length from the pin (0) to the hands (L). M is the moment the athlete applies
to the pole top, positive clockwise (the sense of increasing phi); a positive M bends the pole
further. The box pushes the pole, and the pole pushes the hands, with the force

    F = Rn * u + Rt * n,      u = chord direction, n = u rotated +90 deg,   Rt = -M / l   (4.25)

Rn > 0 is compression (the pole pushes the hands away from the box).

Closed form (Love 1944; thesis 4.26-4.63 with the deviations D3, D4 (docs/model.md))
---------------------------------------------------------
With the tangent angle theta measured from the direction of the total force R and
lambda = sqrt(R / B), the pinned elastica is sin(theta/2) = -k sn(lambda s - K(k), k). Its
amplitude runs from -pi/2 at the pin (zero moment) to phi_t at the hands, so that

    p := lambda L = F(phi_t, k) + K(k)                                     (deviation D3)
    lambda X = 2 (E(phi_t, k) + E(k)) - (F(phi_t, k) + K(k))  =: xh        (4.59, deviation D4)
    lambda Y = 2 k cos(phi_t)                                 =: yh        (4.63, deviation D4)
    M = 2 k lambda B cos(phi_t)                                            (4.65)

where (X, Y) is the top relative to the pin in the force frame; the chord is l = |(X, Y)|.
The unknowns z = (p, k, phi_t) are fixed by three residuals (see ``residuals``), scaled to order
one. Derived quantities:

    Rn = lambda B xh / l,   Rt = -M / l,   R = lambda^2 B
    U  = 2 lambda B (E(phi_t,k) + E(k) - (1 - k^2) p)   (strain energy, int B psi'^2 / 2 ds)
    psi_L = -2 asin(k sin phi_t) + atan2(-yh, xh)        (top tangent from the chord)
    max bending moment = 2 |k| lambda B if phi_t >= 0 else |M|

Axial compliance (optional, thesis ch. 7 with the spring along the chord and zero rest length):
the elastica chord is l_e = l + Rn L / EA, which with Rn = lambda B xh / l_e has the closed form
l_e = (l + sqrt(l^2 + 4 p B xh / EA)) / 2; the spring stores Rn^2 L / (2 EA).

Pole with a spring (optional, thesis ch. 7, eq. 7.1-7.9): a linear spring of rest length l0 and
stiffness K (N/m) at the bottom, aligned with the chord and in series with the elastica, either
inserted (part of L: only L_b = L - l0 bends) or added (L_b = L, the assembly L + l0 long). The
spring carries the elastica's normal force, l_s = l0 - Rn / K (7.1, F = Rn, 7.2), and the chord
is l = l_e + l_s (7.6); with Rn = lambda B xh / l_e (lambda = p / L_b) and the axial compliance,
l_e = (l - l0) + Rn (1/K + L_b/EA), again a quadratic:

    l_e = ((l - l0) + sqrt((l - l0)^2 + 4 p B xh (1/EA + 1/(K L_b)))) / 2

In the functions below L is the bending length L_b; the spring stores Rn^2 / (2 K). Without a
spring (1/K = 0, l0 = 0) every expression is the plain pole's, bit for bit.

Solution branch: the compressive one on the counter-clockwise side, xh > 0 (the chord lies ahead
of the pin along the force) and p > 0 (p = 0 is a spurious root at M = 0). For M != 0 there is a
largest chord above which only the tension branch (Rn < 0: the pole would pull on the box)
exists; ``solve`` reports that as ``compressive = False``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from vaultopt.model.elliptic import ELLIP_KE, ellip_fd, ellip_KD, fd_partials

#: bounds of the pole unknowns used by solvers and the NLP. p = L sqrt(R/B) stays below 2 pi (the
#: second Euler mode) on the fundamental, stable family: at M = 0 it rises from pi (straight) to
#: about 4.6 (chord -> 0), and with a reverse moment to about 5 at the family's turning point;
#: Newton from a distant warm start can otherwise land on a higher-mode (unstable) S-shape.
#: Likewise phi_t: the family's turning point (the largest reverse moment a chord can carry) lies
#: at phi_t = 3.30-3.35 for chords 0.9-0.99 L (measured); beyond it the solutions are unstable.
P_MIN, P_MAX = 0.5, 2.0 * math.pi
K_MAX = 0.995
PHI_MIN, PHI_MAX = -math.pi / 2, 3.5


#: where a spring sits: "inserted" (part of the pole length) or "added" (below it)
SPRING_PLACEMENTS = ("inserted", "added")


@dataclass(frozen=True)
class Spring:
    """Linear spring at the bottom of the pole, along the chord (thesis ch. 7, eq. 7.1).

    stiffness K (N/m), uncompressed length l0 (m), placement "inserted" (part of the pole
    length L, only L - l0 bends) or "added" (L + l0 in all), optional ``min_length`` (m): the
    length at which it bottoms out (thesis 7.4), imposed as a limit (docs/pole.md).
    """

    stiffness: float
    length: float
    placement: str = "inserted"
    min_length: float | None = None

    @property
    def inserted(self) -> float:
        """1.0 if inserted, 0.0 if added (the entry of the model's parameter vector)."""
        return 1.0 if self.placement == "inserted" else 0.0


@dataclass(frozen=True)
class PoleProperties:
    """Pole data: bending stiffness B (N m^2), length L (m), optional axial stiffness EA (N),
    optional ``spring`` at the bottom (thesis ch. 7)."""

    stiffness: float
    length: float
    axial_stiffness: float | None = None
    spring: Spring | None = None

    @property
    def bending_length(self) -> float:
        """L_b (m): the part of the pole that bends (L - l0 with an inserted spring, else L)."""
        s = self.spring
        return self.length - s.length if s is not None and s.placement == "inserted" \
            else self.length

    @property
    def total_length(self) -> float:
        """Length of the unloaded pole from the box to the top hand (m): L + l0 with an added
        spring, else L. Chord ratios (release, reports) are measured against it."""
        s = self.spring
        return self.length + s.length if s is not None and s.placement == "added" \
            else self.length

    @property
    def spring_par(self) -> tuple:
        """(1/K (m/N), l0 (m), inserted 1/0): the spring entries appended to the vault's
        parameter vector ``par`` (all 0 without a spring)."""
        s = self.spring
        return (0.0, 0.0, 0.0) if s is None else (1.0 / s.stiffness, s.length, s.inserted)

    @property
    def euler_load(self) -> float:
        """pi^2 B / L_b^2 (N): the buckling load of the pinned-pinned bending part."""
        return math.pi ** 2 * self.stiffness / self.bending_length ** 2

    @property
    def inv_axial(self) -> float:
        """1 / EA (1/N), 0 for an inextensible pole."""
        return 0.0 if not self.axial_stiffness else 1.0 / self.axial_stiffness


# ----------------------------------------------------------------------------- symbolic core
def elliptic_values(z):
    """w = (F(phi_t, k), D(phi_t, k), K(k), D(k)) for z = (p, k, phi_t) (elliptic.ellip_fd)."""
    K, Dc = ellip_KD(z[1])
    Ft, Dt = ellip_fd(z[2], z[1], (K, Dc))
    return ca.vertcat(Ft, Dt, K, Dc)


def elliptic_jacobian(z, w):
    """dw/dz (4 x 3) in closed form from the values w (elliptic.fd_partials; dw/dp = 0)."""
    P = fd_partials(z[2], z[1], w[0], w[1], w[2], w[3])
    return ca.horzcat(ca.SX.zeros(4, 1) if isinstance(z, ca.SX) else ca.DM.zeros(4, 1),
                      P[:, 1], P[:, 0])


def elastica_terms(z, B, L, w=None):
    """Closed-form pieces of the elastica for z = (p, k, phi_t); returns a dict of expressions.

    ``w``: the elliptic integrals (elliptic_values), given as symbols by the collocation, which
    carries them as algebraic variables; by default computed from z.
    """
    p, k, ph = z[0], z[1], z[2]
    w = elliptic_values(z) if w is None else w
    Ft, Dt, K, Dc = w[0], w[1], w[2], w[3]
    Et, Ek = Ft - k * k * Dt, K - k * k * Dc
    Fs, Es = Ft + K, Et + Ek
    xh = 2.0 * Es - Fs
    yh = 2.0 * k * ca.cos(ph)
    lam = p / L
    return dict(p=p, k=k, phi_t=ph, Fs=Fs, Es=Es, xh=xh, yh=yh, lam=lam,
                U_bend=2.0 * lam * B * (Es - (1.0 - k * k) * p),
                R=lam * lam * B)


def elastica_chord(t, l, B, inv_EA, inv_K=0.0, l0=0.0, L=1.0):
    """Elastica chord l_e (m) for total chord l with a series axial spring of compliance L/EA
    and a spring of rest length l0 and compliance 1/K (eq. 7.9 solved for l_e; L = L_b)."""
    a = l - l0
    return (a + ca.sqrt(a * a + 4.0 * t["p"] * B * t["xh"] * (inv_EA + inv_K / L))) / 2.0


def residuals(z, l, M, B, L, inv_EA=0.0, terms=None, inv_K=0.0, l0=0.0):
    """Residuals r(z; l, M) = 0 of the pinned elastica, each of order one (dimensionless).

    r1 = F(phi_t,k) + K(k) - p                   arc length (deviation D3, exact)
    r2 = (xh^2 + yh^2) / p^2 - (l_e / L)^2       chord from the pin (deviation D4)
    r3 = 2 k p cos(phi_t) - M L / B              end moment (4.65)

    L is the bending length L_b; with a spring (compliance ``inv_K`` = 1/K, rest length ``l0``)
    l_e is the elastica's part of the chord (eq. 7.9, module docstring).
    """
    t = elastica_terms(z, B, L) if terms is None else terms
    le = elastica_chord(t, l, B, inv_EA, inv_K, l0, L)
    return ca.vertcat(t["Fs"] - t["p"],
                      (t["xh"] ** 2 + t["yh"] ** 2) / t["p"] ** 2 - (le / L) ** 2,
                      t["yh"] * t["p"] - M * L / B)


def pole_outputs(z, l, M, B, L, inv_EA=0.0, terms=None, inv_K=0.0, l0=0.0):
    """Forces (N), energy (J), top tangent (rad) and strength measures from a solved z; with a
    spring also its length l_s = l0 - Rn/K (m, eq. 7.1) and energy Rn^2/(2K) (J), included in U."""
    t = elastica_terms(z, B, L) if terms is None else terms
    le = elastica_chord(t, l, B, inv_EA, inv_K, l0, L)
    Rn = t["lam"] * B * t["xh"] / le
    Rt = -M / l
    psi_top = -2.0 * ca.asin(t["k"] * ca.sin(t["phi_t"])) + ca.atan2(-t["yh"], t["xh"])
    U_spring = Rn * Rn * inv_K / 2.0
    U = t["U_bend"] + Rn * Rn * L * inv_EA / 2.0 + U_spring
    m_fict = 2.0 * ca.fabs(t["k"]) * t["lam"] * B
    max_bending = ca.if_else(t["phi_t"] >= 0, m_fict, ca.fabs(M))
    return dict(Rn=Rn, Rt=Rt, R=ca.sqrt(Rn * Rn + Rt * Rt), U=U, psi_top=psi_top,
                chord_elastica=le, xh=t["xh"], max_bending=max_bending,
                spring_length=l0 - Rn * inv_K, U_spring=U_spring)


OUTPUT_NAMES = ("Rn", "Rt", "R", "U", "psi_top", "chord_elastica", "xh", "max_bending",
                "spring_length", "U_spring")
#: entries of the pole functions' parameter vector (RESIDUAL_F, OUTPUTS_F, SOLVE_F)
POLE_PAR = ("l", "M", "B", "L_b", "inv_EA", "inv_K", "l0")


def _build_functions():
    z = ca.SX.sym("z", 3)
    l, M, B, L, iEA, iK, l0 = (ca.SX.sym(n) for n in POLE_PAR)
    par = ca.vertcat(l, M, B, L, iEA, iK, l0)
    # the elliptic integrals and the elastica's terms built once for the three functions (each
    # build of the Carlson expressions costs ~10 ms of every run's imports)
    w = elliptic_values(z)
    t = elastica_terms(z, B, L, w)
    r = residuals(z, l, M, B, L, iEA, t, iK, l0)
    out = pole_outputs(z, l, M, B, L, iEA, t, iK, l0)
    res_f = ca.Function("pole_residual", [z, par], [r], ["z", "par"], ["r"])
    out_f = ca.Function("pole_outputs", [z, par], [ca.vertcat(*[out[n] for n in OUTPUT_NAMES])])
    # fast_newton: the same Newton iteration, a leaner implementation (measured ~30 % faster
    # per call than "newton"); convergence is judged from the residual afterwards
    newton = ca.rootfinder("pole_newton", "fast_newton", res_f,
                           {"abstol": 1e-12, "max_iter": 30, "error_on_fail": False})
    # one call from Python: Newton, then residual and outputs at the result
    z0, parm = ca.MX.sym("z0", 3), ca.MX.sym("par", len(POLE_PAR))
    zs = newton(z0, parm)
    solve = ca.Function("pole_solve", [z0, parm],
                        [zs, ca.norm_inf(res_f(zs, parm)), out_f(zs, parm)])
    ell_f = ca.Function("elliptic_values", [z], [w], ["z"], ["w"])
    return res_f, out_f, solve, ell_f


#: z (3, n) -> w (4, n) of ELLIPTIC_F: the elliptic integrals of elliptic_values, numerically
#: (use .map)
RESIDUAL_F, OUTPUTS_F, SOLVE_F, ELLIPTIC_F = _build_functions()


# ----------------------------------------------------------------------------- numerics
def euler_start(chord_ratio: float) -> np.ndarray:
    """Zero-moment solution z = (p, k, pi/2) at chord l/L (symmetric elastica, 2E/K - 1 = l/L)."""
    c = float(chord_ratio)
    if not 0.0 < c < 1.0:
        raise ValueError(f"chord ratio {c} outside (0, 1)")
    # 2E(k)/K(k) - 1 decreases from 1 (k = 0) through 0 (k = 0.9089) to -1 (k -> 1): bisection
    # in k on [0, 0.99] (Carlson's K, E of model/elliptic.py, accurate there to ~1e-14; a start
    # for Newton, which solves the residuals). Not scipy: its import costs ~0.6 s of a CLI run.
    def f(k):
        K, E = (float(v) for v in ELLIP_KE(k))
        return 2.0 * E / K - 1.0 - c

    lo, hi = 0.0, 0.99
    if c >= 1.0 - 1e-14:
        hi = 0.0
    while hi - lo > 1e-15:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0.0 else (lo, mid)
    k = 0.5 * (lo + hi)
    return np.array([2.0 * float(ELLIP_KE(k)[0]), k, math.pi / 2])


#: arithmetic-geometric-mean steps of ``jacobi_amplitude``: c_n falls quadratically, below 1e-17
#: after 7 steps for k <= 0.9999 (K_MAX = 0.995)
AGM_STEPS = 7


def jacobi_amplitude(u, k):
    """Jacobi amplitude am(u, k) (rad) and the complete integral K(k), modulus 0 <= k < 1, by
    the arithmetic-geometric mean (Abramowitz & Stegun 16.4.2-16.4.3, the method of Cephes'
    ``ellpj`` behind scipy.special.ellipj): a_0 = 1, b_0 = sqrt(1 - k^2), c_0 = k,
    a_n = (a + b)/2, b_n = sqrt(a b), c_n = (a - b)/2; phi_N = 2^N a_N u,
    phi_(n-1) = (phi_n + asin(c_n / a_n sin phi_n)) / 2, am = phi_0; K = pi / (2 a_N).
    numpy, broadcasting u against k (e.g. k of shape (R, 1), u of shape (R, n))."""
    k = np.asarray(k, float)
    a, b = np.ones_like(k), np.sqrt(1.0 - k * k)
    ratios = []
    for _ in range(AGM_STEPS):
        a, b, c = 0.5 * (a + b), np.sqrt(a * b), 0.5 * (a - b)
        ratios.append(c / a)
    phi = 2.0 ** AGM_STEPS * a * np.asarray(u, float)
    for r in reversed(ratios):
        phi = 0.5 * (phi + np.arcsin(np.clip(r * np.sin(phi), -1.0, 1.0)))
    return phi, math.pi / (2.0 * a)


def internal_forces(Rn, Rt, psi, amp, k, lam, B) -> dict:
    """The internal forces along the elastica (numpy, broadcasting): N (axial, compression
    positive), V (shear), m (bending moment, N m, counter-clockwise positive on the part nearer
    the pin) from the box force (Rn, Rt) (N), the tangent angle psi from the chord (rad), the
    Jacobi amplitude amp, the modulus k, lam = p / L (1/m) and the stiffness B (N m^2). The box
    force acts on the pin end; the internal force on the part [0, s] from the outer part is
    -(Rn, Rt), so the compression along the tangent is (Rn, Rt).t; m = B dpsi/ds."""
    return dict(N=Rn * np.cos(psi) + Rt * np.sin(psi), V=-Rn * np.sin(psi) + Rt * np.cos(psi),
                m=-2.0 * k * lam * B * np.cos(amp))


@dataclass
class PoleSolution:
    """A solved pole state. Forces in N, moments in N m, energy in J, angles in rad."""

    z: np.ndarray
    chord: float
    moment: float
    converged: bool
    compressive: bool
    residual: float
    normal_force: float = float("nan")
    tangential_force: float = float("nan")
    total_force: float = float("nan")
    strain_energy: float = float("nan")
    top_tangent: float = float("nan")
    chord_elastica: float = float("nan")
    max_bending_moment: float = float("nan")
    spring_length: float = float("nan")
    spring_energy: float = float("nan")
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.converged and self.compressive

    def as_dict(self) -> dict:
        return dict(normal_force_N=self.normal_force, tangential_force_N=self.tangential_force,
                    total_force_N=self.total_force, strain_energy_J=self.strain_energy,
                    max_bending_moment_Nm=self.max_bending_moment,
                    top_tangent_rad=self.top_tangent, chord_m=self.chord,
                    moment_Nm=self.moment, load_parameter_p=float(self.z[0]),
                    modulus_k=float(self.z[1]), amplitude_top_rad=float(self.z[2]),
                    compressive=self.compressive, converged=self.converged,
                    message=self.message)

    def spring_dict(self) -> dict:
        """The spring's length (m) and energy (J) (thesis eq. 7.1), for a pole with a spring."""
        return dict(spring_length_m=self.spring_length, spring_energy_J=self.spring_energy)


@dataclass
class PoleSolver:
    """Numerical front end of the elastica of one pole: warm-started Newton solves, shape and
    internal forces.

    Parameters
    ----------
    props : PoleProperties
        Stiffness B (N m^2), length L (m), optional axial stiffness EA (N).

    Notes
    -----
    Keeps the last compressive solution as the next warm start (a vault solves the pole at
    slowly varying chords and moments).
    """

    props: PoleProperties
    _last: np.ndarray | None = field(default=None, repr=False)
    _io: tuple | None = field(default=None, repr=False, compare=False)

    def par(self, chord: float, moment: float) -> np.ndarray:
        """Parameter vector (l, M, B, L_b, 1/EA, 1/K, l0) of the CasADi pole functions."""
        pr = self.props
        iK, l0, _ = pr.spring_par
        return np.array([chord, moment, pr.stiffness, pr.bending_length, pr.inv_axial, iK, l0])

    # -- solving ------------------------------------------------------------------------
    def _buffers(self):
        """SOLVE_F called through CasADi's function buffer: numpy arrays bound once as its inputs
        and outputs, so that a call converts nothing (measured: 30 us per warm-started solve
        against 64 us through the ordinary call, which converts every argument to DM)."""
        buf, ev = SOLVE_F.buffer()
        io = dict(z0=np.zeros(3), par=np.zeros(len(POLE_PAR)), z=np.zeros(3), res=np.zeros(1),
                  out=np.zeros(len(OUTPUT_NAMES)))
        for i, n in enumerate(("z0", "par")):
            buf.set_arg(i, memoryview(io[n]))
        for i, n in enumerate(("z", "res", "out")):
            buf.set_res(i, memoryview(io[n]))
        self._io = (buf, ev, io)   # buf keeps the binding alive
        return self._io

    def _newton(self, z0, par):
        _, ev, io = self._io if self._io is not None else self._buffers()
        io["z0"][:] = z0
        io["par"][:] = par
        ev()
        res = float(io["res"][0])
        return io["z"].copy(), res if math.isfinite(res) else float("inf")

    def _acceptable(self, z, res):
        # k > 0: the pole bows to its own (counter-clockwise) side; k < 0 is the mirror image
        p, k, ph = z[0], z[1], z[2]
        return (res < 1e-9 and P_MIN < p < P_MAX and 0.0 <= k < 1.0
                and PHI_MIN - 1e-9 <= ph < PHI_MAX)

    def solve(self, chord: float, moment: float, z0=None) -> PoleSolution:
        """Solve the pole at a chord and an end moment (thesis 4.5; deviations D3, D4, D10).

        Newton from ``z0`` (or the last solution), then from the Euler (zero-moment) solution at
        the same chord, then by continuation in the moment from it.

        Parameters
        ----------
        chord : float
            Distance l (m) from the pin (box) to the hands.
        moment : float
            End moment M (N m) the athlete applies to the pole top, positive clockwise (bends the
            pole further).
        z0 : array_like, optional
            Start (p, k, phi_t) for Newton.

        Returns
        -------
        PoleSolution
            ``ok`` only for a converged compressive solution on the pole's own side; otherwise
            ``message`` says why (outside the compressive range, chord >= L, ...).
        """
        L = self.props.total_length
        ratio = chord / L
        if not (0.0 < ratio < 1.0):
            why = ("the pole cannot be straighter than straight" if ratio >= 1.0
                   else "the chord must be positive")
            return self._fail(chord, moment, f"chord ratio {ratio:.4f} outside (0, 1): {why}")
        par = self.par(chord, moment)
        starts = [z0] if z0 is not None else ([self._last] if self._last is not None else [])
        for s in starts:
            z, res = self._newton(np.asarray(s, float), par)
            if self._acceptable(z, res):
                return self._finish(z, chord, moment, res)
        if self.props.spring is not None:
            ze = self._spring_start(chord, moment)
            if ze is None:
                return self._fail(chord, moment, "no compressive elastica solution on the pole's "
                                  "side with the spring (below the buckling load with too small "
                                  "a moment the pole stays straight and only the spring "
                                  "shortens)")
            z, res = self._newton(ze, par)
            return self._finish(z, chord, moment, res) if self._acceptable(z, res) else \
                self._fail(chord, moment, "Newton failed from the spring start", z=z, res=res)
        ze = euler_start(min(ratio, 1.0 - 1e-9))
        z, res = self._newton(ze, par)
        if self._acceptable(z, res):
            return self._finish(z, chord, moment, res)
        # continuation in the moment from the Euler start
        z = ze
        for frac in np.linspace(0.0, 1.0, 33)[1:]:
            zn, res = self._newton(z, self.par(chord, frac * moment))
            if not self._acceptable(zn, res):
                return self._fail(chord, moment, "no compressive elastica solution on the pole's "
                                  f"side (continuation in the moment failed at {frac:.0%} of M)",
                                  z=zn, res=res)
            z = zn
        return self._finish(z, chord, moment, res)

    def _spring_start(self, chord, moment):
        """Start with a spring: the plain elastica of the bending part (no EA) at the elastica
        chord l_e where its normal force compresses the spring to fit, l_e + l0 - Rn/K = l
        (bracketed root in l_e; each evaluation a plain-pole solve). None if there is none
        (e.g. M = 0 below the buckling load: the pole is straight, the spring alone shortens)."""
        pr = self.props
        Lb, sp = pr.bending_length, pr.spring
        inner = PoleSolver(PoleProperties(pr.stiffness, Lb))

        def g(le):
            s_ = inner.solve(le, moment)
            return (le + sp.length - s_.normal_force / sp.stiffness - chord) if s_.ok else None

        lo = max(0.05 * Lb, min(chord - sp.length, 0.999 * Lb))
        g_lo = g(lo)
        if g_lo is None or g_lo > 0.0:
            return None
        prev = lo
        for c in 1.0 - np.geomspace(1.0 - lo / Lb, 1e-7, 60)[1:]:
            gc = g(c * Lb)
            if gc is None:
                break
            if gc >= 0.0:
                from scipy.optimize import brentq   # (not at module level: docs/architecture.md)
                le = brentq(lambda x: g(x), prev, c * Lb, xtol=1e-13)
                inner.solve(le, moment)
                return inner._last
            prev = c * Lb
        return None

    def _fail(self, chord, moment, msg, z=None, res=float("inf")):
        z = np.full(3, np.nan) if z is None else z
        return PoleSolution(z=z, chord=chord, moment=moment, converged=False, compressive=False,
                            residual=res, message=msg)

    def _finish(self, z, chord, moment, res):
        o = dict(zip(OUTPUT_NAMES, self._io[2]["out"].tolist()))   # of the last _newton
        compressive = bool(o["xh"] > 0.0 and o["Rn"] >= 0.0)
        sol = PoleSolution(z=z, chord=chord, moment=moment, converged=True,
                           compressive=compressive, residual=res, normal_force=o["Rn"],
                           tangential_force=o["Rt"], total_force=o["R"], strain_energy=o["U"],
                           top_tangent=o["psi_top"], chord_elastica=o["chord_elastica"],
                           max_bending_moment=o["max_bending"],
                           spring_length=o["spring_length"], spring_energy=o["U_spring"])
        if compressive:
            self._last = z
        else:
            sol.message = ("outside the compressive range: only a tension solution exists "
                           f"(Rn = {o['Rn']:.1f} N); the pole would pull on the box")
        return sol

    # -- shape and internal forces ---------------------------------------------------------
    def loads(self, sols, n: int = 201) -> dict:
        """The internal forces of ``profile`` (N, V, m; the same conventions) of several solved
        states at once, arrays (len(sols), n) over s = linspace(0, bending length, n): the
        amplitude by ``jacobi_amplitude`` and the force direction from ``OUTPUTS_F`` (Carlson's
        forms, model/elliptic.py), numpy and CasADi only -- no scipy, whose import costs ~0.3 s of
        a CLI run, and one array pass instead of a Python loop per state (the pole envelope of
        every trajectory row). tests/test_pole.py checks it against ``profile`` (scipy.special)."""
        B, L = self.props.stiffness, self.props.bending_length
        z = np.array([np.asarray(x.z, float) for x in sols]).reshape(-1, 3)
        p, k, ph = z[:, :1], z[:, 1:2], z[:, 2]
        lam = p / L
        s = np.linspace(0.0, L, n)[None, :]
        _, Kk = jacobi_amplitude(0.0, k)
        amp, _ = jacobi_amplitude(lam * s - Kk, k)      # amplitude from -pi/2 at the pin
        # xh, the top's distance along the force from the pin (elastica_terms), from the pole's
        # own output function
        par = np.array([self.par(x.chord, x.moment) for x in sols]).T
        xh = np.asarray(OUTPUTS_F.map(len(sols))(z.T, par))[OUTPUT_NAMES.index("xh")]
        yh = 2.0 * k.ravel() * np.cos(ph)
        alpha = np.arctan2(-yh, xh)[:, None]                 # force direction from the chord
        psi = -2.0 * np.arcsin(np.clip(k * np.sin(amp), -1.0, 1.0)) + alpha
        Rn = np.array([x.normal_force for x in sols], float)[:, None]
        Rt = np.array([x.tangential_force for x in sols], float)[:, None]
        return internal_forces(Rn, Rt, psi, amp, k, lam, B)

    def profile(self, sol: PoleSolution, n: int = 201) -> dict:
        """Deformed shape and internal forces along the arc length (numerical, numpy).

        Returns arrays: s (m, along the bending part, from its bottom), xi, eta (m, chord frame;
        with a spring the bending part starts at xi = spring length), psi (rad, tangent from chord),
        N (axial force, compression positive), V (shear), m (bending moment, N m,
        counter-clockwise positive on the part nearer the pin).
        """
        import scipy.special as sps    # (not at module level: docs/architecture.md)
        B, L = self.props.stiffness, self.props.bending_length
        p, k, ph = (float(v) for v in sol.z)
        lam = p / L
        m_par = k * k
        s = np.linspace(0.0, L, n)
        Kk = sps.ellipk(m_par)
        _, _, _, amp = sps.ellipj(lam * s - Kk, m_par)  # amplitude from -pi/2 at the pin
        Fa, Ea = sps.ellipkinc(amp, m_par), sps.ellipeinc(amp, m_par)
        Ek = sps.ellipe(m_par)
        X = (2.0 * (Ea + Ek) - (Fa + Kk)) / lam
        Y = 2.0 * k * np.cos(amp) / lam
        xh, yh = float(2.0 * (sps.ellipeinc(ph, m_par) + Ek) - (sps.ellipkinc(ph, m_par) + Kk)), \
            2.0 * k * math.cos(ph)
        alpha = math.atan2(-yh, xh)  # force direction from the chord
        ca_, sa_ = math.cos(alpha), math.sin(alpha)
        # force frame -> chord frame: v_chord = rot(alpha) v_force
        xi, eta = ca_ * X - sa_ * Y, sa_ * X + ca_ * Y
        scale = sol.chord_elastica / max(math.hypot(xi[-1], eta[-1]), 1e-300)
        xi, eta = xi * scale, eta * scale
        if self.props.spring is not None:   # the elastica starts at the top of the spring
            xi = xi + sol.spring_length
        theta = -2.0 * np.arcsin(np.clip(k * np.sin(amp), -1.0, 1.0))
        psi = theta + alpha
        forces = internal_forces(sol.normal_force, sol.tangential_force, psi, amp, k, lam, B)
        return dict(s=s, xi=xi, eta=eta, psi=psi, **forces)
