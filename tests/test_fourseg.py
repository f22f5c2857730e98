"""Four segments: the athlete from body mass and height (de Leva 1996), the thesis athlete split
into four segments, joint names, the frozen-posture bar clearance of every body point, and the
energy balance of a four-segment vault.

Each piece is checked against something that does not share its code: the de Leva table's own
fractions, the chain's TMT mass matrix (a straight four-segment chain moves like the merged rigid
body), a finite-difference angular momentum, and a brute-force sampling of the flight in complex
arithmetic.
"""

import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from vaultopt.cli import main
from vaultopt.model.anthropometry import (DE_LEVA_MALE, merge, segments_from_anthropometry,
                                         split_body)
from vaultopt.model.athlete import REIJNE2016_SEGMENTS, Chain
from vaultopt.model.constants import G, GROUND_Y
from vaultopt.model.flight import (bar_clearance, body_point_names, frozen_point,
                                   release_function)
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import VaultModel
from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.problem.validate import ProblemError
from vaultopt.solve import workflows as wf

ROOT = Path(__file__).resolve().parents[1]
FOUR = ROOT / "problems" / "reijne2016-4seg.toml"
MH = ROOT / "problems" / "athlete-78kg-186cm.toml"


# -------------------------------------------------------------------- anthropometry
def test_segments_follow_the_de_leva_fractions():
    """Masses are de Leva's fractions (arms 2 x (2.71 + 1.62 + 0.61) %, trunk + head 50.40 %,
    thighs 28.32 %, shanks + feet 11.40 %) and sum to the body mass; lengths scale with height,
    inertias with mass x height^2."""
    a = segments_from_anthropometry(78.0, 1.86)
    assert [s.name for s in a] == ["arms", "trunk", "thighs", "shanks"]
    assert sum(s.mass for s in a) == pytest.approx(78.0, rel=1e-12)
    frac = [s.mass / 78.0 for s in a]
    assert frac == pytest.approx([0.0988, 0.5040, 0.2832, 0.1140], abs=1e-12)
    assert sum(p.mass for p in DE_LEVA_MALE.values() if p is not DE_LEVA_MALE["head"]) * 2 \
        - DE_LEVA_MALE["trunk"].mass + DE_LEVA_MALE["head"].mass == pytest.approx(1.0, abs=1e-9)
    # the thigh segment: 2 de Leva thighs, CoM 40.95 % from the hip, r = 0.329 l
    th = a[2]
    l = 0.4222 * 1.86 / 1.741
    assert th.length == pytest.approx(l)
    assert th.com == pytest.approx(0.4095 * l)
    assert th.inertia == pytest.approx(2 * 0.1416 * 78.0 * (0.329 * l) ** 2)
    b = segments_from_anthropometry(2 * 78.0, 2 * 1.86)
    for s, t in zip(a, b):
        assert t.length == pytest.approx(2 * s.length) and t.com == pytest.approx(2 * s.com)
        assert t.inertia == pytest.approx(8 * s.inertia)


def test_two_segment_body_is_the_merged_four_segment_body():
    """The two-segment model's body is the straight trunk + thighs + shanks of the four-segment
    model (same pieces, composed once)."""
    four = segments_from_anthropometry(70.0, 1.75)
    two = segments_from_anthropometry(70.0, 1.75, "two-segment")
    assert two[0] == four[0]
    m = merge(four[1:])
    for k in ("mass", "inertia", "length", "com"):
        assert getattr(two[1], k) == pytest.approx(getattr(m, k), rel=1e-12)


def test_straight_four_segment_chain_moves_like_the_merged_body():
    """Independent check of ``merge`` through the chain's own TMT dynamics: with the hip and the
    knee straight, the four-segment mass matrix restricted to (x1, y1, phi, theta) equals the
    two-segment athlete's with the merged body (same kinetic energy for every such motion)."""
    four = (REIJNE2016_SEGMENTS[0],) + split_body(REIJNE2016_SEGMENTS[1])
    two = (REIJNE2016_SEGMENTS[0], merge(four[1:]))
    q4, q2 = [3.1, 1.9, 0.7, 0.4, 0.0, 0.0], [3.1, 1.9, 0.7, 0.4]
    M4, M2 = (np.array(ca.Function("M", [q, qd], [Chain(segs).tmt(q, qd)[0]])(qv, qv * 0))
              for segs, q, qd, qv in ((four, ca.SX.sym("q", 6), ca.SX.sym("qd", 6), np.array(q4)),
                                      (two, ca.SX.sym("q", 4), ca.SX.sym("qd", 4), np.array(q2))))
    S = np.zeros((6, 4))
    S[:4, :4] = np.eye(4)          # straight hip and knee: theta3 = theta4 = 0 fixed
    assert S.T @ M4 @ S == pytest.approx(M2, rel=1e-12, abs=1e-12)
    # and the split keeps the thesis body's mass and CoM
    assert sum(s.mass for s in four[1:]) == pytest.approx(50.0)
    assert merge(four[1:]).com == pytest.approx(0.40)


def test_athlete_from_mass_and_height_in_a_problem_file():
    p = load_problem(MH)
    assert p.athlete.anthropometry == (78.0, 1.86, "four-segment")
    assert p.athlete.segments == segments_from_anthropometry(78.0, 1.86)
    d = p.to_dict()        # written back as explicit segments: the same problem
    assert problem_from_dict(d) == p
    d = load_problem(ROOT / "problems" / "reijne2016.toml").to_dict()
    d["athlete"] = {"mass": 60.0, "height": 1.45, "model": "two-segment"}
    assert problem_from_dict(d).athlete.names == ("arms", "body")
    d["athlete"] = {"mass": 70.0, "height": 175.0}
    with pytest.raises(ProblemError, match=r"athlete.height: must be a stature in m"):
        problem_from_dict(d)
    d["athlete"] = {"mass": 70.0, "height": 1.75, "model": "three"}
    with pytest.raises(ProblemError, match=r"athlete.model: must be one of"):
        problem_from_dict(d)


def test_cli_athlete_prints_the_segment_table(capsys):
    assert main(["athlete", "--mass", "78", "--height", "1.86"]) == 0
    out = capsys.readouterr().out
    for word in ("arms", "trunk", "thighs", "shanks", "wrist, shoulder, hip, knee", "de Leva"):
        assert word in out
    assert "  78.000" in out
    assert main(["athlete", "--mass", "78", "--height", "186"]) == 2


# -------------------------------------------------------------------- names
def test_four_segment_names():
    p = load_problem(FOUR)
    m = VaultModel(p.athlete.segments)
    assert m.joint_names == ["wrist", "shoulder", "hip", "knee"]
    assert body_point_names(m.chain) == ["hands", "shoulder", "hip", "knee", "feet"]
    for n in ("theta3_rad", "dtheta4_radps", "M4_Nm", "P3_W", "hip_x_m", "knee_y_m", "feet_y_m"):
        assert n in m.output_names or n in m.state_names


def test_body_angle_is_the_body_line():
    """The release's "body inverted" angle is the line from the feet to the shoulder: for two
    segments the body segment's angle; with a bent knee not the shanks' angle."""
    p = load_problem(FOUR)
    m = VaultModel(p.athlete.segments)
    x = np.concatenate([[0.1, 4.0, -0.5, 2.6, 0.8, -0.9], np.zeros(6)])
    y = dict(zip(m.output_names, np.array(m.outputs_f(x, [0.5, 0.9, 0.1], np.zeros(4),
                                                          np.zeros(4), [2522.0, 4.57, 0.0, 0.0, 0.0, 0.0])).ravel()))
    u = (y["shoulder_x_m"] - y["feet_x_m"], y["shoulder_y_m"] - y["feet_y_m"])
    assert y["body_angle_rad"] == pytest.approx(math.atan2(u[0], u[1]) % (2 * math.pi))
    assert abs(y["body_angle_rad"] - (-0.5 + 2.6 + 0.8 - 0.9)) > 0.05


# -------------------------------------------------------------------- flight clearance
def _release_state():
    p = load_problem(FOUR)
    q = [0.2, 4.3, -0.6, 3.0, 0.7, -0.8]
    qd = [-1.6, 6.8, -1.5, 2.0, -1.0, 1.5]
    return p, Chain(p.athlete.segments), q, qd


def test_frozen_angular_velocity_is_the_angular_momentum_over_inertia():
    """omega = H / I with H from finite differences of the segment positions (not the chain's
    Jacobians); with every joint rate zero, omega is the arms' own rate dphi."""
    p, ch, q, qd = _release_state()
    _, c, v, w = release_function(ch)(q, qd)
    eps = 1e-6

    def gq(qq):
        return np.array(ch.g(qq)).ravel()

    g0 = gq(q)
    gd = (gq(np.add(q, eps * np.array(qd))) - gq(np.subtract(q, eps * np.array(qd)))) / (2 * eps)
    M = sum(s.mass for s in ch.segments)
    cx = sum(s.mass * g0[3 * j] for j, s in enumerate(ch.segments)) / M
    cy = sum(s.mass * g0[3 * j + 1] for j, s in enumerate(ch.segments)) / M
    vx = sum(s.mass * gd[3 * j] for j, s in enumerate(ch.segments)) / M
    vy = sum(s.mass * gd[3 * j + 1] for j, s in enumerate(ch.segments)) / M
    H = I = 0.0
    for j, s in enumerate(ch.segments):
        dx, dy = g0[3 * j] - cx, g0[3 * j + 1] - cy
        H += s.mass * (dx * (gd[3 * j + 1] - vy) - dy * (gd[3 * j] - vx)) - s.inertia * gd[3 * j + 2]
        I += s.inertia + s.mass * (dx * dx + dy * dy)
    assert float(w) == pytest.approx(-H / I, rel=1e-7)
    assert np.array(c).ravel() == pytest.approx([cx, cy], rel=1e-9)
    assert np.array(v).ravel() == pytest.approx([vx, vy], rel=1e-6)
    rigid = [qd[0], qd[1], qd[2], 0.0, 0.0, 0.0]
    assert float(release_function(ch)(q, rigid)[3]) == pytest.approx(qd[2], rel=1e-12)


def test_bar_clearance_against_brute_force_sampling():
    """Each body point's height over the bar from ``bar_clearance`` (sampling + bisection) equals
    a brute-force computation: the flight in complex numbers (the offset turned by
    exp(-i omega t)) on 400 001 samples, crossings by linear interpolation."""
    p, ch, q, qd = _release_state()
    P, c, v, w = [np.array(a, float) for a in release_function(ch)(q, qd)]
    c, v, w = c.ravel(), v.ravel(), float(w.ravel()[0])
    names = body_point_names(ch)
    xb = float(np.min(P[0])) - 0.1     # every point on the runway side at release
    res = bar_clearance(P, c, v, w, names, bar_x=xb)
    t = np.linspace(0.0, 2 * v[1] / G, 400001)
    zc = (c[0] + v[0] * t) + 1j * (c[1] + v[1] * t - G * t * t / 2)
    for i, n in enumerate(names):
        z = zc + complex(P[0, i] - c[0], P[1, i] - c[1]) * np.exp(-1j * w * t)
        f = z.real - xb
        k = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
        got = res["points"][n]["height_over_bar_m"]
        if k.size == 0:
            assert got is None
            continue
        a = f[k] / (f[k] - f[k + 1])
        ys = z.imag[k] + a * (z.imag[k + 1] - z.imag[k])
        assert got == pytest.approx(float(np.min(ys)) - GROUND_Y, abs=1e-6), n
    heights = [x["height_over_bar_m"] for x in res["points"].values()]
    assert None not in heights        # this release carries every point over the bar
    assert res["bar_height_m"] == pytest.approx(min(heights))
    # frozen_point at t = 0 is the release position
    assert frozen_point(P[:, 0], c, v, w, 0.0) == pytest.approx(tuple(P[:, 0]))


# -------------------------------------------------------------------- energy balance
def test_four_segment_energy_balance():
    """kinetic + potential + pole strain - the four joints' work stays at its take-off value
    within 1e-6 J over a four-segment vault with torques at every joint, at the shipped
    problem's own simulation settings (IDAS at 1e-12, its [simulation]; measured 1.6e-7 J)."""
    p = load_problem(FOUR)
    assert (p.simulation.rtol, p.simulation.atol) == (1e-12, 1e-12)
    prof = TorqueProfile([0, 0.3, 0.6, 0.9], [[0, 0, 0, 0], [150, 150, 40, 30],
                                              [-50, 250, -60, 40], [0, 150, 20, -20]])
    r = wf.simulate_problem(p, torques=prof)
    c = r.columns
    W = sum(c[f"W{k}_J"] for k in range(1, 5))
    assert min(float(np.max(np.abs(c[f"W{k}_J"]))) for k in range(1, 5)) > 5.0
    bal = c["E_kin_J"] + c["E_pot_J"] + c["E_pole_J"] - W - c["E_total_J"][0]
    assert float(np.max(np.abs(bal))) <= 1e-6


# -------------------------------------------------------------------- between the points
def test_work_rule_between_the_points():
    """The finer positive-work rule: exact for polynomials to degree 6 (Radau d = 3) and 7
    (Legendre); positive weights for Radau (Legendre's are not: it keeps the collocation rule);
    nearer the true positive part of a power that changes sign inside an interval than the
    collocation points alone."""
    from vaultopt.solve.collocation import BETWEEN_TAU, between_quadrature, collocation_matrices
    for scheme, deg in (("radau", 6), ("legendre", 7)):
        tau, _, _, Bq = collocation_matrices(3, scheme)
        nodes, w = between_quadrature(tau[1:], BETWEEN_TAU)
        assert np.all(w > 0) == (scheme == "radau")
        for k in range(deg + 1):
            assert float(np.dot(w, nodes ** k)) == pytest.approx(1.0 / (k + 1), abs=1e-12)
    tau, _, _, Bq = collocation_matrices(3, "radau")
    nodes, w = between_quadrature(tau[1:], BETWEEN_TAU)
    P = lambda x: np.sin(2 * np.pi * x + 2.0)      # changes sign inside the interval
    exact = np.mean(np.maximum(P(np.linspace(0, 1, 200001)), 0.0))
    fine = float(np.dot(w, np.maximum(P(nodes), 0.0)))
    coarse = float(np.dot(Bq[1:], np.maximum(P(tau[1:]), 0.0)))
    assert abs(fine - exact) < abs(coarse - exact)


def _two_interval_transcription():
    """(model, Transcription) of the reference problem on a 2-interval mesh."""
    from vaultopt.solve.collocation import Spec, Transcription
    p = load_problem(ROOT / "problems" / "reijne2016.toml")
    d = p.to_dict()
    d.setdefault("optimisation", {})["mesh_intervals"] = 2
    p = problem_from_dict(d)
    m = VaultModel(p.athlete.segments)
    tr = Transcription(Spec(model=m, stiffness=p.pole.stiffness, length=p.pole.length,
                            inv_axial=0.0, x0=p.takeoff_state, limits=p.limits,
                            opt=p.optimisation))
    return m, tr


def test_joint_limits_hold_between_the_points():
    """The shoulder's torque-velocity, range and rate limits are also imposed on the state
    polynomial between the collocation points; the interpolation there is exact for the
    interval's polynomial (a cubic in time reproduced at the extra points)."""
    from vaultopt.solve.collocation import BETWEEN_TAU
    m, tr = _two_interval_transcription()
    names = {b.name for b in tr._blocks}
    for n in ("hill_pos2_between", "hill_neg2_between", "theta2_between", "omega1_between"):
        assert n in names
    # theta (state 3) following the cubic c(t) = 1 + t - t^2 + 0.5 t^3 on every point
    T = 1.0
    cubic = lambda t: 1 + t - t * t + 0.5 * t ** 3
    tm = tr.mesh_t * T
    Xm = np.zeros((tr.N + 1, m.nx))
    Xc = np.zeros((tr.N * tr.d, m.nx))
    Xm[:, 3] = cubic(tm)
    Xc[:, 3] = cubic(tr.t_col * T)
    w = tr.pack({"T": [T], "H": tr.frac * T, "X_mesh": Xm, "X_col": Xc})
    g = np.asarray(tr.g_f(w)).ravel()
    b = next(b for b in tr._blocks if b.name == "theta2_between")
    got = g[b.start:b.start + b.size] * b.scale
    te = np.array([tr.mesh_t[i] + t * tr.frac[i] for i in range(tr.N) for t in BETWEEN_TAU])
    assert got == pytest.approx(cubic(te * T), abs=1e-12)


def test_violation_words_say_between_the_points_once_and_without_exponents():
    """The NLP's violation words (an infeasible verdict's "misses ..."): a limit broken between
    the collocation points says so (the stiff-pole verdict read "shoulder torque above its
    torque-velocity limit by 985 N m at t = 0.217 s; ... by 981 N m at t = 0.222 s", the same
    words twice), no text is listed twice, and no number reads "1.03e+03"."""
    m, tr = _two_interval_transcription()
    n_knots = tr.unpack(tr.pack({"T": [1.0]}))["U"].shape[0]
    U = np.zeros((n_knots, m.nu))
    U[:, 1] = 1500.0                     # shoulder torque far beyond every Hill limit
    Xm = np.zeros((tr.N + 1, m.nx))
    Xc = np.zeros((tr.N * tr.d, m.nx))
    Xm[:, m.nq + 3] = Xc[:, m.nq + 3] = 10.0   # the shoulder turning at 10 rad/s, shortening
    w = tr.pack({"T": [1.0], "H": tr.frac, "X_mesh": Xm, "X_col": Xc, "U": U})
    words = tr.violations(w, top=50)
    hill = [t for t in words if "torque-velocity limit" in t]
    assert any(t.endswith("(between collocation points)") for t in hill), words
    assert len(words) == len(set(words))
    assert not any("e+0" in t for t in words), words
    work = next(t for t in words if t.startswith("total positive joint work"))
    assert re.fullmatch(r"total positive joint work beyond 20% of the take-off energy by \d+ J",
                        work), work                  # it read "1875 J > 0 J": a 0 J limit


# -------------------------------------------------------------------- the bar_clearance objective
def test_bar_clearance_objective_raises_the_bar_every_point_clears():
    """Optimised for bar_clearance, the re-simulated vault carries every body point over a bar
    (checked by the independent sampling of model.flight.bar_clearance, not by the NLP) far
    higher than the highest-CoM optimum does (none in the bar zone, results/reijne2016); at the optimum
    more than one point is close to the bar (the crossing constraints balance)."""
    from vaultopt import optimise
    d = load_problem(ROOT / "problems" / "reijne2016.toml").to_dict()
    d.setdefault("optimisation", {}).update(objective="bar_clearance", mesh_intervals=10)
    r = optimise(problem_from_dict(d))
    assert r.converged and r.sim.outcome == "valid", r.message
    bc = r.sim.summary["bar_clearance"]
    assert np.isfinite(bc["bar_height_m"]) and bc["bar_height_m"] > 5.5
    assert bc["bar_height_m"] < r.sim.summary["peak_height_m"]
    near = [n for n, p in bc["points"].items() if p["clearance_m"] is not None
            and p["clearance_m"] < 0.05]
    assert len(near) >= 2, bc


def test_torque_smoothing_is_a_setting_of_the_nlp_structure():
    """[optimisation] torque_smoothing: default 1e-3 (the weight used before it was a setting),
    0.1 in the four-segment thesis problem, never negative, and part of the NLP's structure."""
    from vaultopt.solve.collocation import structure_key
    from vaultopt.solve.optimise import _spec
    p = load_problem(FOUR)
    assert p.optimisation.torque_smoothing == 0.1 and p.optimisation.degree == 5
    d = p.to_dict()
    d["optimisation"].pop("torque_smoothing")
    base = problem_from_dict(d, str(FOUR))
    assert base.optimisation.torque_smoothing == 1e-3
    assert structure_key(_spec(base)) != structure_key(_spec(p))
    d["optimisation"]["torque_smoothing"] = -0.1
    with pytest.raises(ProblemError, match="torque_smoothing"):
        problem_from_dict(d, str(FOUR))


def test_mumps_pivtol_is_an_ipopt_option_of_every_solve():
    """[optimisation] mumps_pivtol: Ipopt's default 1e-6 adds no option (the reference NLP's
    solver unchanged); another value goes to every solve of the run, warm runs keep it beside
    their own options; out of (0, 1) is refused, naming the key."""
    from vaultopt.solve.optimise import IPOPT_ORDERING, _Run
    p = load_problem(FOUR)
    assert p.optimisation.mumps_pivtol == 1e-3
    assert _Run(p, None, None, None).options == {"mumps_pivtol": 1e-3}
    d = p.to_dict()
    d["optimisation"].pop("mumps_pivtol")
    base = problem_from_dict(d, str(FOUR))
    assert base.optimisation.mumps_pivtol == 1e-6 and _Run(base, None, None, None).options == {}
    assert {**_Run(p, None, None, None).options, **IPOPT_ORDERING}["mumps_pivtol"] == 1e-3
    d["optimisation"]["mumps_pivtol"] = 1.5
    with pytest.raises(ProblemError, match="mumps_pivtol"):
        problem_from_dict(d, str(FOUR))
