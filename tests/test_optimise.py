"""Optimiser: convergence on a coarse mesh, verification by re-simulation, limits on the
re-simulated trajectory, the replay of torques.csv, words for violated limits, warm start."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import optimise
from vaultopt.problem import load_problem, load_torques_csv, problem_from_dict
from vaultopt.results import init_from_result, load_result, write_optimisation

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
MESH = 12


def coarse(**changes):
    d = load_problem(REF).to_dict()
    d.setdefault("optimisation", {})["mesh_intervals"] = MESH
    for sec, kv in changes.items():
        d.setdefault(sec, {}).update(kv)
    return problem_from_dict(d, path=str(REF))


@pytest.fixture(scope="module")
def problem():
    return coarse()


@pytest.fixture(scope="module")
def result(problem):
    return optimise(problem)


@pytest.fixture(scope="module")
def written(problem, result, tmp_path_factory):
    out = tmp_path_factory.mktemp("opt") / "reijne2016"
    write_optimisation(problem, result, out)
    return out


def test_converges_and_verifies(result):
    assert result.converged, result.message
    assert result.stats["verified"]
    assert abs(result.peak_height_m - result.resimulated_peak_height_m) < 0.01
    assert result.sim.outcome == "valid", result.sim.reason


def test_beats_hand_tuned(problem, result):
    hand = wf.simulate_problem(problem)
    assert hand.outcome == "valid"
    assert result.resimulated_peak_height_m > hand.summary["peak_height_m"] + 0.05


def test_limits_hold_on_the_resimulated_trajectory(problem, result):
    """Every limit holds on the dense re-simulated trajectory, not only at the NLP's points
    (a small tolerance for what happens between collocation points)."""
    lim, c, s = problem.limits, result.sim.columns, result.sim.summary
    assert np.max(np.abs(c["M1_Nm"])) <= lim.M1_max + 1e-6
    assert np.max(np.abs(c["M2_Nm"])) <= lim.M2_max + 1e-6
    dM1 = np.diff(result.profile.M[:, 0]) / np.diff(result.profile.time)
    assert np.max(np.abs(dM1)) <= lim.dM1_max * (1 + 1e-6)
    lo, hi = lim.theta_range(0)
    assert lo - 0.02 <= np.min(c["theta_rad"]) and np.max(c["theta_rad"]) <= hi + 0.02
    dbeta = c["beta_rad"] - c["beta_rad"][0]
    assert lim.beta_min - 0.02 <= np.min(dbeta) and np.max(dbeta) <= lim.beta_max + 0.02
    w = lim.omega_max * 1.05
    for n in ("dphi_radps", "dtheta_radps", "dbeta_radps"):
        assert np.max(np.abs(c[n])) <= w, n
    assert np.min(c["Rn_N"]) >= lim.Rn_min - 20.0
    assert np.max(c["Rn_N"]) <= lim.pole_force_max
    assert np.max(c["max_bending_Nm"]) <= lim.pole_moment_max + 20.0
    assert np.min(c["lowest_y_m"]) >= 0.2 - 0.005
    # Hill torque-velocity, wrist and shoulder: |M| <= M0 (1 - |w| / w0) when concentric
    for M, w, M0, w0 in ((c["M1_Nm"], c["dbeta_radps"], lim.M1_max, lim.M1_omega0),
                         (c["M2_Nm"], c["dtheta_radps"], lim.M2_max, lim.M2_omega0)):
        conc = np.maximum(M - M0 * (1 - w / w0), -M - M0 * (1 + w / w0))
        assert np.max(conc) <= 25.0
    # muscle work within 20 % of the take-off energy (above ground)
    E0 = c["E_total_J"][0] - 70 * 9.81 * 0.2
    assert s["W1_pos_J"] + s["W2_pos_J"] <= lim.work_fraction_max * E0 * 1.02
    # release: pole nearly straight and near vertical, arms up, body inverted, towards the mat
    assert abs(s["pole_angle_release_rad"] - math.pi / 2) <= lim.release_pole_angle_max + 0.01
    assert abs(s["phi_release_rad"]) <= lim.release_phi_max + 0.01
    assert s["body_angle_release_rad"] >= lim.release_body_min - 0.01
    assert s["com_vx_release_mps"] < 0 and s["in_bar_zone"]


def test_limits_hold_at_takeoff(problem, result):
    """At t = 0 (no Radau point there; the state fixed, the torque and its rate free) the
    wrist's torque-velocity and rate limits hold on the re-simulation as at every other mesh
    point: before they were imposed there, the reference optimum exceeded the wrist's
    torque-velocity limit by 85 N m at take-off."""
    lim, c = problem.limits, result.sim.columns
    M1, w = c["M1_Nm"][0], c["dbeta_radps"][0]
    excess = max(M1 - lim.M1_max * (1 - w / lim.M1_omega0),
                 -M1 - lim.M1_max * (1 + w / lim.M1_omega0))
    assert excess <= 0.5, excess
    assert abs(w) <= lim.omega_max * (1 + 1e-3)


def test_the_optimum_starts_with_the_take_offs_pole_energy(problem, result):
    """The wrist torque at t = 0 is part of the take-off (``Problem.takeoff_wrist_torque``: the
    hand-tuned profile's -11 N m): with the take-off chord it fixes the pole's bend, so the
    optimum starts with the strain energy of the hand-tuned vault's take-off. Before, M1(0)
    was free and the optimum chose 406 N m: 383 J in the planted pole against 362 J, energy
    no run-up paid for, worth 3.6 cm of its 6.609 m (6.573 m without it)."""
    hand = wf.simulate_problem(problem)
    assert problem.takeoff_wrist_torque == -11.0
    c = result.sim.columns
    assert c["M1_Nm"][0] == pytest.approx(-11.0, abs=1e-9)
    assert c["E_pole_J"][0] == pytest.approx(hand.columns["E_pole_J"][0], abs=1e-6)
    # the robust NLP's shared profile starts there too (its scenarios scale it from there)
    assert result.profile.M[0, 0] == pytest.approx(-11.0, abs=1e-9)


def test_no_free_energy(result):
    """The optimum does not create energy: with the work it adds, the balance closes."""
    s = result.sim.summary
    assert s["energy_balance_max_abs_J"] < 1e-3


def test_solution_files_and_replay(problem, result, written, tmp_path):
    """solution.json has the documented keys; `vaultopt simulate --torques torques.csv`
    reproduces the reported height within 1 cm."""
    sol = json.loads((written / "solution.json").read_text())
    for k in ("converged", "status", "peak_height_m", "resimulated_peak_height_m", "peak_x_m",
              "release_time_s", "pole", "takeoff", "objective", "W1_pos_J", "W2_pos_J",
              "P1_peak_W", "P2_peak_W", "min_chord_ratio", "max_Rn_N", "max_bending_moment_Nm",
              "solver", "versions"):
        assert k in sol, k
    assert sol["solver"]["iterations"] > 0 and sol["solver"]["wall_time_s"] > 0
    head = (written / "torques.csv").read_text().splitlines()[0]
    assert head == "time_s,M1_Nm,M2_Nm"
    prof = load_torques_csv(written / "torques.csv", 2)
    replay = wf.simulate_problem(problem, torques=prof)
    assert abs(replay.summary["peak_height_m"] - sol["peak_height_m"]) < 0.01
    out = tmp_path / "replay"
    r = subprocess.run([sys.executable, "-m", "vaultopt", "simulate", str(REF), "--torques",
                        str(written / "torques.csv"), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert abs(s["peak_height_m"] - sol["peak_height_m"]) < 0.01
    assert load_result(written).kind == "optimise"


def test_warm_start_from_result(problem, result, written):
    init = init_from_result(written, problem)
    again = optimise(problem, init=init)
    assert again.converged
    assert again.stats["iterations"] < result.stats["iterations"]
    assert again.peak_height_m == pytest.approx(result.peak_height_m, abs=5e-3)


def test_infeasible_problem_reports_violated_limits_in_words():
    """Shoulder torque capped at 40 N m cannot invert the body: not converged; the feasibility
    phase finds the closest vault, and the report names what it misses, with numbers and units
    (the limits are stricter than the simulator's own valid-vault criterion, so its
    re-simulation may still be called valid). No finer mesh is allowed here
    (verdict_max_mesh = 12): the verdict says it is not proven."""
    p = coarse(limits={"M2_max": 40.0}, optimisation={"verdict_max_mesh": MESH})
    r = optimise(p, diagnose=False)
    assert not r.converged and not r.valid
    assert r.stats["solved"] == "infeasible", r.message
    assert r.violations, r.message
    assert r.message.startswith("no valid vault found, not proven infeasible")
    assert "closest vault found" in r.message
    assert r.stats["verdict"]["meshes"] == [MESH]
    text = " ".join(r.violations)
    assert any(u in text for u in (" N m", " rad", " m/s", " J", " L", " m"))


def test_feasibility_phase_recovers_a_feasible_problem(problem, result):
    """On a feasible problem the elastic phase meets every limit (zero slacks), and the solve
    from its solution converges to the optimum found directly."""
    from vaultopt.solve.optimise import FEASIBLE_SLACK, _Run, _elastic
    sim0 = wf.simulate_problem(problem)
    run = _Run(problem, None, None, None)
    el, oe = _elastic(run, None, (sim0.columns, problem.torques, float(sim0.release_time)))
    assert oe["success"] and max(el.slacks(oe["w"]).values()) <= FEASIBLE_SLACK
    tr = run.transcription(None)
    out = run.solve(tr, tr.pack(el.unpack(oe["w"])), "from the feasibility phase")
    assert out["success"]
    assert float(tr.report_f(out["w"])[0]) == pytest.approx(result.peak_height_m, abs=0.01)


def test_free_pole_keeps_the_takeoff_chord_ratio():
    """With B and L free the optimum stays in their bounds, verifies, and the take-off moves so
    that the initial chord ratio is the file's (posture, height and velocity unchanged)."""
    p = coarse(optimisation={"free": ["stiffness", "length"],
                             "stiffness_bounds": [2000.0, 3000.0], "length_bounds": [4.3, 5.0]})
    r = optimise(p)
    assert r.converged and r.stats["verified"], r.message
    # (within Ipopt's bound_relax_factor, 1e-8: the length may sit on its lower bound)
    tol = 1e-7
    assert 2000.0 * (1 - tol) <= r.pole.stiffness <= 3000.0 * (1 + tol)
    assert 4.3 * (1 - tol) <= r.pole.length <= 5.0 * (1 + tol)
    c = r.sim.columns
    assert c["chord_ratio"][0] == pytest.approx(p.takeoff_chord_ratio, abs=1e-9)
    t = p.takeoff
    assert r.x0[1] == pytest.approx(t.y) and r.x0[2] == pytest.approx(t.phi)
    assert r.x0[4] == pytest.approx(t.vx) and r.x0[5] == pytest.approx(t.vy)
    # the command says which pole it chose
    from vaultopt.cli.optimise import summary_lines
    lines = summary_lines(p, r)
    assert f"chosen pole: stiffness {r.pole.stiffness:.0f} N m^2, length {r.pole.length:.3f} m" \
        in lines, lines


def test_mesh_refinement_when_verification_fails():
    """On a too coarse mesh the re-simulation disagrees; the mesh is refined and re-solved."""
    p = coarse(optimisation={"mesh_intervals": 5, "verify_tolerance": 0.001,
                             "max_refinements": 4})
    r = optimise(p)
    h = r.stats["history"]
    assert len(h) >= 2, h
    assert all(b["mesh_intervals"] > a["mesh_intervals"] for a, b in zip(h, h[1:]))
    assert h[-1]["difference_m"] <= 0.001 and r.stats["verified"]


def test_refined_meshes_stop_at_the_looser_acceptable_level(monkeypatch):
    """The solves on refined meshes get ``optimise.REFINED_OPTIONS`` (Ipopt's acceptable level
    looser, the constraints still to 1e-6: their optimum creeps, docs/optimisation.md "When a
    refined mesh's solve stops"), the first mesh Ipopt's own; the refined optimum still holds
    the NLP's constraints to 1e-6 and verifies."""
    import vaultopt.solve.optimise as opt
    from vaultopt.solve import collocation as co
    seen = []
    solve = co.Transcription.solve

    def spy(self, w0, **kw):
        seen.append((self.N, dict(kw.get("options") or {})))
        return solve(self, w0, **kw)
    monkeypatch.setattr(co.Transcription, "solve", spy)
    p = coarse(optimisation={"mesh_intervals": 5, "verify_tolerance": 0.001,
                             "max_refinements": 4})
    r = optimise(p)
    assert len(seen) >= 2 and seen[0][0] == 5, seen
    assert not set(opt.REFINED_OPTIONS) & set(seen[0][1]), seen[0]
    for n, o in seen[1:]:
        assert n > 5 and {k: o.get(k) for k in opt.REFINED_OPTIONS} == opt.REFINED_OPTIONS
    assert opt.REFINED_OPTIONS["acceptable_constr_viol_tol"] <= 1e-6
    assert r.converged and r.stats["verified"], r.message
    assert r.stats["constraint_violation"] <= 1e-6


def test_three_segment_athlete_is_data():
    """A further segment and joint torque is data: a three-segment athlete (arms, trunk, legs)
    simulates with a closed energy balance and optimises with the same code."""
    d = load_problem(REF).to_dict()
    d["athlete"]["segments"] = [
        {"name": "arms", "mass": 20.0, "inertia": 2.96, "length": 0.75, "com": 0.40},
        {"name": "trunk", "mass": 30.0, "inertia": 1.5, "length": 0.5, "com": 0.25},
        {"name": "legs", "mass": 20.0, "inertia": 1.2, "length": 0.6, "com": 0.25}]
    d["takeoff"]["theta"], d["takeoff"]["dtheta"] = [0.0, 0.0], [0.0, 0.0]
    d["torques"]["M3"] = [0.0] * len(d["torques"]["time"])
    d.setdefault("optimisation", {})["mesh_intervals"] = 10
    p = problem_from_dict(d)
    s = wf.simulate_problem(p)
    assert s.released and s.summary["energy_balance_max_abs_J"] < 1e-3
    assert "M3_Nm" in s.columns and "theta3_rad" in s.columns and "W3_J" in s.columns
    r = optimise(p)
    assert r.converged and r.stats["verified"], r.message
    assert r.sim.outcome == "valid"


def test_other_objectives(result):
    """height_at_bar puts the CoM's path over the bar position; min_work reaches a target height
    with less positive work than the highest vault needs."""
    bar = optimise(coarse(optimisation={"objective": "height_at_bar", "bar_x": -0.3}))
    assert bar.converged and bar.sim.outcome == "valid"

    def height_at(sim, x):
        c = sim.columns
        vx, vy = c["com_vx_mps"][-1], c["com_vy_mps"][-1]
        tb = (x - c["com_x_m"][-1]) / vx
        assert tb > 0
        return c["com_y_m"][-1] + vy * tb - 9.81 * tb * tb / 2 - 0.2

    # at x = -0.30 m the bar optimum is higher than the highest-peak optimum (whose peak is
    # at x = -0.01 m, so it passes -0.30 m on its way down)
    assert height_at(bar.sim, -0.3) > height_at(result.sim, -0.3) + 0.01
    easy = optimise(coarse(optimisation={"objective": "min_work", "target_height": 6.3}))
    assert easy.converged and easy.resimulated_peak_height_m >= 6.3 - 0.005
    s, s0 = easy.sim.summary, result.sim.summary
    assert s["W1_pos_J"] + s["W2_pos_J"] < s0["W1_pos_J"] + s0["W2_pos_J"] - 100.0


def test_release_short_of_straight_is_not_valid(problem):
    """A re-simulation released at T with the pole still bent is reported as no_release."""
    from vaultopt.solve.optimise import _check_release_chord
    sim = wf.simulate_problem(problem, release_time=0.85)
    assert sim.columns["chord_ratio"][-1] < 0.98
    _check_release_chord(sim, 0.99)
    assert sim.outcome == "no_release" and "not straight" in sim.reason
    assert sim.summary["outcome"] == "no_release"


def test_nlp_derivatives_equal_casadi_own(problem):
    """The NLP's Jacobian (generated block by block) and exact Hessian of the Lagrangian (with the
    elliptic integrals as variables) equal CasADi's own MX derivatives of the same NLP, at the
    initial guess with random multipliers (mesh of 3 intervals)."""
    from vaultopt.solve.collocation import Transcription
    from vaultopt.solve.optimise import _spec, guess_from_trajectory
    import casadi as ca
    d = problem.to_dict()
    d["optimisation"]["mesh_intervals"] = 3
    p3 = problem_from_dict(d, path=str(REF))
    tr = Transcription(_spec(p3))
    sim0 = wf.simulate_problem(p3)
    w0 = guess_from_trajectory(tr, sim0.columns, p3.torques, float(sim0.release_time))
    _, fns = tr.derivatives()
    lam = np.random.default_rng(1).normal(size=tr.g.shape[0])
    J = np.asarray(fns["jac_g"](w0, tr.p)[1].full())
    H = np.asarray(fns["hess_lag"](w0, tr.p, 0.7, lam).full())
    Jr = np.asarray(ca.Function("j", [tr.w, tr.p_sym],
                                [ca.jacobian(tr.g, tr.w)])(w0, tr.p).full())
    Lag = 0.7 * tr.J + ca.dot(ca.DM(lam), tr.g)
    Hr = np.asarray(ca.Function("h", [tr.w, tr.p_sym],
                                [ca.triu(ca.hessian(Lag, tr.w)[0])])(w0, tr.p).full())
    assert np.max(np.abs(J - Jr)) < 1e-9 * max(1.0, np.max(np.abs(Jr)))
    assert np.max(np.abs(H - Hr)) < 1e-9 * max(1.0, np.max(np.abs(Hr)))
    assert np.count_nonzero(H) > 0 and np.count_nonzero(J) > 0


def test_verification_asks_a_valid_resimulation():
    """A converged solution verifies only if its re-simulated vault is valid as well as close in
    height; a least-violation solution only needs the heights and a straight pole at T."""
    from types import SimpleNamespace
    from vaultopt.solve.optimise import _verified
    ok, short = SimpleNamespace(outcome="valid"), SimpleNamespace(outcome="no_release")
    outside = SimpleNamespace(outcome="peak_outside_bar_zone")
    assert _verified(0.002, ok, True, 0.01)
    assert not _verified(0.02, ok, True, 0.01)
    assert not _verified(0.002, short, True, 0.01)
    assert not _verified(0.002, outside, True, 0.01)
    assert _verified(0.002, outside, False, 0.01)
    assert not _verified(0.002, short, False, 0.01)
    assert not _verified(float("nan"), ok, True, 0.01)
