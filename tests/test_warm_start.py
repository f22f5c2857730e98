"""Starts of a solve (issue 11, fast repeated solves): a guess from a trajectory meets the joint
powers' split at every point where the NLP splits them, and a solution's columns carry its
powers at the mesh points; the bar clearance after release is the same computed at once for
every bar position as one position at a time."""
import math

import numpy as np

from vaultopt.model.constants import G, GROUND_Y
from vaultopt.model.flight import bar_clearance, frozen_point
from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.solve import workflows as wf
from vaultopt.solve.collocation import Transcription
from vaultopt.solve.optimise import _solution_columns, _spec, guess_from_trajectory

from test_fourseg import FOUR
from test_nlp_reuse import tiny


def _block_residual(tr, w, name):
    g = np.asarray(tr.g_f(w)).ravel()
    b = next(b for b in tr._blocks if b.name == name)
    return float(np.max(np.abs(g[b.start:b.start + b.size] * b.scale)))


def test_guess_meets_the_power_split_everywhere():
    """P+ - P- = M w at the mesh and between points in the guess (they were 0 before: the
    split started up to 3.4 kW off, and a feasibility phase on 24 intervals from such a start
    ran for minutes); the split variables are non-negative and one of each pair is 0."""
    p = tiny()
    tr = Transcription(_spec(p))
    sim0 = wf.simulate_problem(p)
    w = guess_from_trajectory(tr, sim0.columns, p.torques, float(sim0.release_time))
    sizes = []
    for name, (pos, neg) in Transcription.POWER_SPLITS.items():
        assert _block_residual(tr, w, name) < 1e-9, name
        v = tr.unpack(w)
        assert np.all(v[pos] >= 0) and np.all(v[neg] >= 0)
        assert np.all(np.minimum(v[pos], v[neg]) == 0)
        assert np.max(v[pos] + v[neg]) > 1.0       # real powers (W), not all zero
        sizes.append(v[pos].size)
    assert all(sizes)
    # the other blocks are untouched: the same guess without the split differs only there
    w0 = tr.pack({k: a for k, a in tr.unpack(w).items()
                   if k not in sum(Transcription.POWER_SPLITS.values(), ())})
    assert np.max(np.abs(tr.with_power_split(w0) - w)) < 1e-12


def test_solution_columns_carry_the_mesh_points_powers():
    """The columns of a solution (a warm start of a finer mesh) give the joint powers at the
    mesh points from the collocation points' (linear interpolation), not 0."""
    p = tiny()
    tr = Transcription(_spec(p))
    sim0 = wf.simulate_problem(p)
    w = guess_from_trajectory(tr, sim0.columns, p.torques, float(sim0.release_time))
    sol = tr.unpack(w)
    cols = _solution_columns(tr, sol)
    T = float(sol["T"][0])
    Pc = sol["P_pos"] - sol["P_neg"]
    for j in range(tr.m.nu):
        at_mesh = np.interp(tr.mesh_t * T, cols["time_s"], cols[f"P{j + 1}_W"])
        expect = np.interp(tr.mesh_t, tr.t_col, Pc[:, j])
        assert np.allclose(at_mesh, expect, rtol=0, atol=1e-9)
        assert np.max(np.abs(at_mesh)) > 1.0


def _bar_one_at_a_time(P, c, v, omega, xb, samples=4001):
    """Each point's lowest height where it crosses x = xb: samples and scalar bisection."""
    t = np.linspace(0.0, max(2.0 * v[1] / G, 0.0), samples)
    out = []
    for i in range(P.shape[1]):
        x = frozen_point(P[:, i], c, v, omega, t, np.cos, np.sin)[0] - xb
        best = math.inf
        for k in np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) <= 0)[0]:
            lo, hi, flo = t[k], t[k + 1], x[k]
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                fm = frozen_point(P[:, i], c, v, omega, mid)[0] - xb
                if (fm <= 0) == (flo <= 0):
                    lo, flo = mid, fm
                else:
                    hi = mid
            best = min(best, frozen_point(P[:, i], c, v, omega, 0.5 * (lo + hi))[1])
        out.append(None if best == math.inf else best - GROUND_Y)
    return out


def test_bar_clearance_at_once_equals_one_position_at_a_time():
    rng = np.random.default_rng(3)
    names = ["hands", "shoulder", "feet"]
    for trial in range(12):
        c = np.array([rng.uniform(-0.3, 0.2), rng.uniform(5.0, 6.5)])
        P = c[:, None] + rng.normal(0.0, 0.6, (2, 3))
        v = np.array([rng.uniform(-1.5, 0.2), rng.uniform(0.2, 2.0)])
        omega = rng.uniform(-4.0, 4.0)
        xb = float(rng.uniform(-0.4, 0.3))
        got = bar_clearance(P, c, v, omega, names, bar_x=xb)
        ref = _bar_one_at_a_time(P, c, v, omega, xb)
        for n, h in zip(names, ref):
            x = got["points"][n]["height_over_bar_m"]
            assert (x is None) == (h is None)
            if h is not None:
                assert abs(x - h) < 1e-12


def test_power_split_layout_with_several_joints():
    """Four segments (three joints beyond the wrist, split per point and joint): from any
    point w, ``with_power_split`` meets both split blocks exactly (the hand-tuned guess of the
    four-segment problem has zero powers there, so a random point is used)."""
    d = load_problem(FOUR).to_dict()
    d["optimisation"]["mesh_intervals"] = 3
    tr = Transcription(_spec(problem_from_dict(d, path=str(FOUR))))
    w = np.random.default_rng(5).uniform(0.2, 1.0, tr.w.shape[0])
    w2 = tr.with_power_split(w)
    for name, (pos, neg) in Transcription.POWER_SPLITS.items():
        assert _block_residual(tr, w2, name) < 1e-9, name
        assert _block_residual(tr, w, name) > 1.0
        assert tr.unpack(w2)[pos].shape[1] == 3
