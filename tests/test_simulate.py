"""Forward simulation: energy balance, release location, failure classes, RK4, inverse dynamics.

The energy balance is the model's strongest test: kinetic + potential + pole strain energy minus
the joint work must stay at its take-off value, which only holds if the TMT dynamics, the hand
Jacobian mapping of the pole force, the elastica's forces and its strain energy, and the wrist
angle used for the work of M1 are all mutually consistent (none of them is derived from another).
"""

import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from vaultopt.model.athlete import REIJNE2016_SEGMENTS
from vaultopt.solve.inverse import inverse_dynamics
from vaultopt.model.pole import PoleProperties
from vaultopt.model.flight import decathlon_points, flight
from vaultopt.model.torques import TorqueProfile as PiecewiseLinear
from vaultopt.model.vault import VaultModel
from vaultopt.problem import load_problem, load_torques_csv, problem_from_dict
from vaultopt.problem.types import Simulation as SimOptions
from vaultopt.solve import workflows as wf
from vaultopt.solve.simulate import PAST_VERTICAL_MARGIN, Simulator

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
X0 = np.array([3.57, 1.72, 0.4, 0.0, -8.7, 1.2, 0.2, 0.0])
POLE = PoleProperties(2522.0, 4.57)
PROFILE = PiecewiseLinear([0, 0.3, 0.6, 1.0], [[0, 0], [100, 200], [100, 300], [0, 100]])


@pytest.fixture(scope="module")
def model():
    return VaultModel(REIJNE2016_SEGMENTS)


@pytest.fixture(scope="module")
def sim(model):
    return Simulator(model, rtol=1e-10, atol=1e-10)


@pytest.fixture(scope="module")
def ref(sim):
    return sim.run(POLE, X0, PROFILE, SimOptions())


def test_takeoff_numbers(ref):
    """Reference notes: take-off CoM (3.361, 1.227) at (-8.799, 1.242) m/s, energy 3968.3 J."""
    c = ref.columns
    assert c["com_x_m"][0] == pytest.approx(3.361, abs=5e-4)
    assert c["com_y_m"][0] == pytest.approx(1.227, abs=5e-4)
    assert c["com_vx_mps"][0] == pytest.approx(-8.799, abs=5e-4)
    assert c["com_vy_mps"][0] == pytest.approx(1.242, abs=5e-4)
    assert c["E_total_J"][0] == pytest.approx(3968.3, abs=0.05)
    assert c["chord_ratio"][0] == pytest.approx(0.9346, abs=5e-5)


def test_energy_balance_with_torques(ref):
    """(E_kin + E_pot + E_pole) - (W1 + W2) stays within 1e-6 (relative) of the take-off energy
    over a whole vault with non-zero torques (measured: ~5e-6 J of 3968 J)."""
    c = ref.columns
    assert ref.released and ref.release_time > 0.5
    W = c["W1_J"] + c["W2_J"]
    assert np.max(np.abs(W)) > 500.0          # the torques really do work
    bal = c["E_kin_J"] + c["E_pot_J"] + c["E_pole_J"] - W - c["E_total_J"][0]
    assert np.max(np.abs(bal)) < 1e-6 * c["E_total_J"][0]


def test_energy_balance_detects_a_wrong_work(ref):
    """The balance is sensitive: ignoring the wrist work (W1) breaks it by far more than 1e-6."""
    c = ref.columns
    bal = c["E_kin_J"] + c["E_pot_J"] + c["E_pole_J"] - c["W2_J"] - c["E_total_J"][0]
    assert np.max(np.abs(bal)) > 1.0


def test_release_located_on_the_chord(ref):
    """Release at chord 0.99 L to 1e-8, the trajectory dense (>= 200 rows per second)."""
    c = ref.columns
    assert c["chord_ratio"][-1] == pytest.approx(0.99, abs=1e-8)
    assert np.all(c["chord_ratio"][:-1] < 0.99)
    assert c["time_s"].size / ref.release_time >= 200
    assert np.all(np.diff(c["time_s"]) > 0)


def test_summary_and_flight(ref):
    """Summary numbers follow from the release state by the ballistic formulas (4.73-4.76)."""
    s, c = ref.summary, ref.columns
    vy, vx = c["com_vy_mps"][-1], c["com_vx_mps"][-1]
    assert s["peak_height_m"] == pytest.approx(c["com_y_m"][-1] + vy * vy / (2 * 9.81) - 0.2)
    assert s["peak_x_m"] == pytest.approx(c["com_x_m"][-1] + vx * vy / 9.81)
    assert s["decathlon_points"] == decathlon_points(s["peak_height_m"])
    assert ref.outcome == "valid" and s["in_bar_zone"]
    assert s["W2_pos_J"] >= s["W2_net_J"] - 1e-9


def test_decathlon_points():
    """Deviation D7: 5.00 m gives 910 points; below 1 m none."""
    assert decathlon_points(5.00) == 910
    assert decathlon_points(0.5) == 0


def test_flight_without_rise():
    f = flight(0.1, 5.0, -1.0, -2.0)
    assert f["peak_height_m"] == pytest.approx(4.8) and f["peak_x_m"] == pytest.approx(0.1)


def test_rk4_thesis_scheme_agrees(sim, ref):
    """Fixed-step RK4 at 0.02 s (thesis 4.6) lands within 2 cm of the adaptive solution and its
    energy error is larger but bounded."""
    r = sim.run(POLE, X0, PROFILE, SimOptions(method="rk4"))
    assert r.released
    assert r.summary["peak_height_m"] == pytest.approx(ref.summary["peak_height_m"], abs=0.02)
    assert r.release_time == pytest.approx(ref.release_time, abs=0.01)
    assert r.summary["energy_balance_max_abs_J"] < 20.0


@pytest.mark.parametrize("case,outcome", [
    ("zero torques", "thrown_back"),
    ("fast run-up", "pole_past_vertical"),
    ("stiff pole", "thrown_back"),
    ("large wrist torque", "no_pole_solution"),
    ("downward take-off", "below_ground"),
])
def test_failed_vaults_are_classified(model, case, outcome):
    """Failed vaults are results with a classified outcome and a reason, not exceptions."""
    sim = Simulator(model, rtol=1e-8, atol=1e-8)
    x0, prof, pole = X0.copy(), None, POLE
    if case == "fast run-up":
        x0[4] *= 1.25
    elif case == "stiff pole":
        pole = PoleProperties(2822.0, 4.57)   # thesis 6.4: the stiffer pole throws back
    elif case == "large wrist torque":
        prof = PiecewiseLinear([0, 0.2], [[0, 0], [1500, 0]])
    elif case == "downward take-off":
        x0[5] = -3.6
    r = sim.run(pole, x0, prof, SimOptions())
    assert r.outcome == outcome, r.reason
    assert r.reason
    assert r.columns["time_s"].size > 2


def test_release_at_given_time(sim):
    r = sim.run(POLE, X0, PROFILE, SimOptions(release_time=0.5))
    assert r.released and r.columns["time_s"][-1] == pytest.approx(0.5)


def test_inverse_dynamics_reproduces_prescribed_motion(model):
    """Thesis 6.2.2: torques from prescribed-motion inverse dynamics, fed to the forward model,
    give back the prescribed angles (checks inverse and forward use one set of equations)."""
    def angles(t):
        return 0.4 + 0.2 * t + 0.05 * ca.sin(3 * t) ** 2, 1.0 * t * t
    inv = inverse_dynamics(model, POLE, X0, angles, 0.4, n_out=400)
    assert inv.ok
    prof = PiecewiseLinear(inv.t, inv.M.T)
    sim = Simulator(model, rtol=1e-10, atol=1e-10)
    x0 = inv.x[:, 0]
    r = sim.run(POLE, x0, prof, SimOptions(release_time=0.4))
    t = r.columns["time_s"]
    phi_p = 0.4 + 0.2 * t + 0.05 * np.sin(3 * t) ** 2
    th_p = 1.0 * t * t
    # piecewise-linear sampling of the torques at 1 ms leaves a small drift
    assert np.max(np.abs(r.columns["phi_rad"] - phi_p)) < 1e-4
    assert np.max(np.abs(r.columns["theta_rad"] - th_p)) < 1e-4
    assert np.max(np.abs(r.columns["x1_m"] - np.interp(t, inv.t, inv.x[0]))) < 1e-4


def test_wrist_rate_is_the_time_derivative_of_the_wrist_angle(ref):
    """dbeta/dt (implicit-function theorem with the closed-form elliptic derivatives) equals the
    numerical derivative of beta along the trajectory. Left out of the finite difference: the
    last 30 ms, where beta steepens as the pole straightens, and 5 ms round the torque knots,
    where dbeta/dt jumps with dM1/dt."""
    c = ref.columns
    t, b, bd = c["time_s"], c["beta_rad"], c["dbeta_radps"]
    fd = np.gradient(b, t, edge_order=2)
    near_knot = np.min(np.abs(t[:, None] - PROFILE.time[None, :]), axis=1) < 0.005
    inner = (t > t[0] + 0.01) & (t < t[-1] - 0.03) & ~near_knot
    assert np.max(np.abs(bd[inner] - fd[inner])) < 1e-3 * max(1.0, np.max(np.abs(bd[inner])))
    assert np.max(np.abs(bd)) > 1.0      # the wrist does move


def test_propagate_matches_the_simulated_trajectory(sim, ref):
    """Simulator.propagate (one collocation interval's local error in optimise.py) from a sample
    of the trajectory reaches the trajectory's later state, across a torque knot."""
    c = ref.columns
    names = ["x1_m", "y1_m", "phi_rad", "theta_rad", "vx1_mps", "vy1_mps", "dphi_radps",
             "dtheta_radps"]
    i, j = 100, 200          # 0.2 s and 0.4 s: the knot at 0.3 s lies between
    x = np.array([c[n][i] for n in names])
    z = np.array([c[n][i] for n in ("pole_p_nondim", "pole_k_nondim", "pole_phi_top_rad")])
    xe, ze = sim.propagate(POLE, x, z, c["time_s"][i], c["time_s"][j], PROFILE)
    assert np.max(np.abs(xe - np.array([c[n][j] for n in names]))) < 1e-7
    assert np.all(np.isfinite(ze))


def test_compiled_integrators_give_the_same_vault(model, ref, tmp_path, monkeypatch):
    """Simulator(compiled=True) (IDAS with machine-code functions, vaultopt.compiled) gives the
    same vault as the interpreted default; a second Simulator loads the cached integrators; no
    jit file is left in the working directory."""
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler (gcc) on this machine: the compiled mode falls back")
    cache, work = tmp_path / "cache", tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)                      # CasADi's jit writes into the working directory
    monkeypatch.setenv("VAULTOPT_CACHE", str(cache))
    s1 = Simulator(model, rtol=1e-10, atol=1e-10, compiled=True)
    r = s1.run(POLE, X0, PROFILE, SimOptions())
    assert s1.compiled, s1.compiled_error
    cached = sorted(p.name for p in cache.iterdir())
    assert cached and all(n.startswith("idas-") and n.endswith(".casadi") for n in cached)
    assert r.outcome == ref.outcome
    assert abs(r.summary["peak_height_m"] - ref.summary["peak_height_m"]) < 1e-8
    assert abs(r.release_time - ref.release_time) < 1e-9
    assert r.summary["energy_balance_max_abs_J"] < 1e-4
    s2 = Simulator(model, rtol=1e-10, atol=1e-10, compiled=True)
    r2 = s2.run(POLE, X0, PROFILE, SimOptions())
    assert s2.compiled and sorted(p.name for p in cache.iterdir()) == cached
    assert r2.summary["peak_height_m"] == r.summary["peak_height_m"]
    assert list(work.iterdir()) == []            # nothing left behind, compiling or loading


def test_compiled_falls_back_with_the_reason(model, ref, tmp_path, monkeypatch):
    """With an unusable cache directory the simulator says why and runs interpreted, with the
    same result."""
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("")
    monkeypatch.setenv("VAULTOPT_CACHE", str(blocker))
    s = Simulator(model, rtol=1e-10, atol=1e-10, compiled=True)
    r = s.run(POLE, X0, PROFILE, SimOptions())
    assert not s.compiled and s.compiled_error
    assert r.summary["peak_height_m"] == pytest.approx(ref.summary["peak_height_m"], abs=1e-12)


# ------------------------------------------------------------------ events and output rate
#: issue 10: the optimum (mesh 40) of a lighter, slower athlete, its torques rounded to 1 N m.
#: At release (chord 0.99 L, Rn = 60 N) the box force falls to zero about a millisecond later;
#: at 100 and 500 Hz both happen inside one output sample, and classifying that sample in a
#: fixed order reported no_pole_solution (Rn = -42 N) at t = 0.924 s instead of the valid
#: 6.303 m vault of 20 kHz.
LIGHT_T = np.linspace(0.0, 0.92282, 41)
LIGHT_M1 = [445, 330, 445, 480, 493, 493, 496, 478, 380, 265, 225, 340, 392, 397, 282, 167, 282,
            397, 466, 463, 442, 351, 236, 120, 5, -21, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 37, 152,
            268, 383, 498]
LIGHT_M2 = [-336, -221, -105, 0, -109, -207, -91, 24, 0, 0, 0, 83, 115, 0, 0, 0, 11, 126, 241,
            322, 276, 264, 278, 313, 360, 409, 447, 473, 489, 488, 474, 430, 389, 339, 299, 414,
            346, 231, 115, 0, 0]
RATES = (100.0, 500.0, 20000.0)


def light_athlete():
    """problems/reijne2016.toml with arms 19 kg, body 46 kg (5.2 kg m^2), take-off vx -8.6 m/s."""
    d = load_problem(REF).to_dict()
    arms, body = d["athlete"]["segments"]
    arms["mass"], body["mass"], body["inertia"] = 19.0, 46.0, 5.2
    d["takeoff"]["vx"] = -8.6
    return problem_from_dict(d, path=str(REF))


def replays(problem, torques=None, **kw):
    return [wf.simulate_problem(problem, torques, output_rate=r, **kw) for r in RATES]


def test_release_and_failure_in_one_sample_are_located():
    """Issue 10: when one output sample holds both the release and the pole's loss of
    compression, each event is located inside the sample and the earlier (the release) wins:
    the same valid vault at 100, 500 and 20000 Hz (measured: release times within 1e-12 s,
    heights within 1e-10 m; the bar is 1 cm)."""
    prob = light_athlete()
    runs = replays(prob, PiecewiseLinear(LIGHT_T, np.column_stack([LIGHT_M1, LIGHT_M2])))
    for r in runs:
        assert r.outcome == "valid", (r.reason, r.columns["time_s"].size)
        assert r.columns["chord_ratio"][-1] == pytest.approx(0.99, abs=1e-9)
        assert r.columns["Rn_N"][-1] > 0.0
    h = [r.summary["peak_height_m"] for r in runs]
    assert h[0] == pytest.approx(6.303, abs=1e-3)
    assert max(h) - min(h) < 1e-6
    assert max(r.release_time for r in runs) - min(r.release_time for r in runs) < 1e-6


def test_shipped_optimum_replays_the_same_at_any_output_rate():
    """`vaultopt simulate problems/reijne2016.toml --torques results/reijne2016/torques.csv`:
    the same release (within 1e-6 s) and height (within 1 cm; measured 1e-10 m) at 100, 500 and
    20000 Hz."""
    prob = load_problem(REF)
    prof = load_torques_csv(ROOT / "results" / "reijne2016" / "torques.csv", prob.n_joints)
    runs = replays(prob, prof)
    assert all(r.outcome == "valid" for r in runs)
    tr = [r.release_time for r in runs]
    h = [r.summary["peak_height_m"] for r in runs]
    assert max(tr) - min(tr) < 1e-6
    assert max(h) - min(h) < 1e-6


@pytest.mark.parametrize("case,outcome", [
    ("large wrist torque", "no_pole_solution"),
    ("fast run-up", "pole_past_vertical"),
    ("downward take-off", "below_ground"),
])
def test_failures_are_located_whatever_the_output_rate(case, outcome):
    """A failure is located by root finding on its event function inside the output sample
    where it is first seen (Rn = 0, lowest point at ground level, chord 0.35 rad past
    vertical): the same outcome and time (within 1e-6 s) at 100, 500 and 20000 Hz, and the last
    row lies on the event. The large wrist torque spins the athlete round the pole top: Rn is
    below zero for only 2.5 ms (0.6102-0.6127 s) before the continuation turns compressive
    again, shorter than a 100 Hz sample; events are looked for at least at 500 Hz
    (Simulator.EVENT_RATE)."""
    prob = load_problem(REF)
    x0, prof = X0.copy(), PROFILE
    if case == "large wrist torque":
        prof = PiecewiseLinear([0, 0.2], [[0, 0], [1500, 0]])
    elif case == "fast run-up":
        x0[4] *= 1.25
    else:
        x0[5] = -3.6
    runs = replays(prob, prof, x0=x0)
    for r in runs:
        assert r.outcome == outcome, r.reason
        c = r.columns
        assert all(np.isfinite(v[-1]) for v in c.values())
        if outcome == "no_pole_solution":
            assert abs(c["Rn_N"][-1]) < 1e-3 and "Rn falls to 0 N" in r.reason
        elif outcome == "below_ground":
            assert c["lowest_y_m"][-1] == pytest.approx(0.20, abs=1e-9)
        else:
            assert c["pole_angle_rad"][-1] == pytest.approx(math.pi / 2 + PAST_VERTICAL_MARGIN,
                                                            abs=1e-9)
    t = [r.release_time for r in runs]
    assert max(t) - min(t) < 1e-6
    assert len({r.reason for r in runs}) == 1


# ------------------------------------------------------------------ work and summary (issue 9)
@pytest.mark.parametrize("case", ["large wrist torque", "stiff pole B = 9000", "zero torques",
                                  "pole lost at take-off"])
def test_net_work_never_exceeds_positive_work(model, case):
    """Issue 9: a failed vault reported more net than positive wrist work (net 55371 J,
    positive 55173 J for the large wrist torque at 500 Hz): the last row lay beyond the
    failure, where the tension-branch continuation gives another wrist rate, and the positive
    work was a trapezoid of max(P, 0) on the output grid while the net work is exact. Now the
    last row is at the event and the positive work is W + int max(-P, 0) dt, a quadrature of
    the integrator: W_net <= W_pos on every row of every joint, at any output rate."""
    sim = Simulator(model, rtol=1e-10, atol=1e-10)
    pole, prof = POLE, PROFILE
    if case == "large wrist torque":
        prof = PiecewiseLinear([0, 0.2], [[0, 0], [1500, 0]])
    elif case == "stiff pole B = 9000":
        pole = PoleProperties(9000.0, 4.57)
    elif case == "zero torques":
        prof = None
    else:
        prof = PiecewiseLinear([0.0], [[3000.0, 0.0]])
    for rate in (100.0, 500.0):
        r = sim.run(pole, X0, prof, SimOptions(output_rate=rate))
        assert r.outcome != "valid"
        c, s = r.columns, r.summary
        for j in (1, 2):
            net, pos = c[f"W{j}_J"], c[f"W{j}_pos_J"]
            assert np.all(np.isfinite(net)) and np.all(np.isfinite(pos))
            assert np.all(net <= pos + 1e-9 * (1.0 + np.abs(pos))), (case, j)
            assert s[f"W{j}_net_J"] <= s[f"W{j}_pos_J"] + 1e-9 * (1.0 + abs(s[f"W{j}_pos_J"]))
        assert np.all(np.isfinite(c["W1_J"]))


def test_positive_work_is_the_integral_of_the_positive_power(ref):
    """W_pos (an integrator quadrature) is the integral of max(P, 0): the trapezoid on a
    20 kHz grid agrees within 0.05 J (measured 0.031 J wrist, 0.002 J shoulder; the wrist
    rate jumps at the torque knots, so the trapezoid converges only at first order). At the
    500 Hz output rate the trapezoid, the former method, was 1.2 J off at the wrist."""
    fine = Simulator(VaultModel(REIJNE2016_SEGMENTS)).run(POLE, X0, PROFILE,
                                                         SimOptions(output_rate=20000.0))
    c = fine.columns
    for j in (1, 2):
        Pp = np.maximum(c[f"P{j}_W"], 0.0)
        trap = float(np.sum(0.5 * (Pp[1:] + Pp[:-1]) * np.diff(c["time_s"])))
        assert c[f"W{j}_pos_J"][-1] == pytest.approx(trap, abs=0.05)
        assert ref.summary[f"W{j}_pos_J"] == pytest.approx(fine.summary[f"W{j}_pos_J"],
                                                           abs=1e-6)


def test_decathlon_points_only_for_a_valid_vault(sim, ref):
    """Issue 9: no points for a thrown-back vault (it scored 1166) or a peak outside the bar
    zone (1192): None, and the reason in decathlon_points_reason (null / text in JSON)."""
    assert ref.summary["decathlon_points"] == decathlon_points(ref.summary["peak_height_m"])
    assert ref.summary["decathlon_points_reason"] is None
    back = sim.run(POLE, X0, None, SimOptions())
    outside = sim.run(POLE, X0, PROFILE, SimOptions(), bar_zone=(0.5, 1.0))
    assert (back.outcome, outside.outcome) == ("thrown_back", "peak_outside_bar_zone")
    for r in (back, outside):
        s = r.summary
        assert r.released and math.isfinite(s["peak_height_m"])
        assert s["decathlon_points"] is None
        assert r.outcome in s["decathlon_points_reason"]
    lost = sim.run(POLE, X0, PiecewiseLinear([0, 0.2], [[0, 0], [1500, 0]]), SimOptions())
    assert lost.summary["decathlon_points"] is None and "Rn" in \
        lost.summary["decathlon_points_reason"]
    # a later reclassification (optimise: released at T short of the straight pole) too
    r = sim.run(POLE, X0, PROFILE, SimOptions())
    r.set_outcome("no_release", "short of the release chord")
    assert r.summary["outcome"] == "no_release" and r.summary["decathlon_points"] is None


def test_takeoff_energy_is_measured_above_ground(ref):
    """Issue 9: energy_takeoff_J is the take-off energy above ground (3831.0 J for the
    reference take-off: 3968.3 J from the origin less m g 0.20 m), the reference of the work
    limit and the efficiency; the trajectory and the energy balance keep the origin."""
    s, c = ref.summary, ref.columns
    assert s["energy_takeoff_J"] == pytest.approx(3831.0, abs=0.05)
    assert c["E_total_J"][0] - s["energy_takeoff_J"] == pytest.approx(70 * 9.81 * 0.20)
    W = s["W1_net_J"] + s["W2_net_J"]
    assert s["efficiency_ratio"] == pytest.approx(
        70 * 9.81 * s["peak_height_m"] / (s["energy_takeoff_J"] + W))
    assert s["energy_balance_max_abs_J"] < 1e-4


def test_no_raw_integrator_messages_on_stderr(capfd):
    """A vault whose integrator calls fail (a shoulder torque ten times the athlete's, so IDAS
    stops with 'the corrector convergence failed' and the simulator splits and retries) prints
    nothing of SUNDIALS's own to stderr: the simulator says in words how the vault ended."""
    problem = load_problem(REF)
    tq = problem.torques
    wild = PiecewiseLinear(tq.time, np.column_stack([tq.M[:, 0], 10.0 * tq.M[:, 1]]))
    capfd.readouterr()
    res = wf.simulate_problem(problem, torques=wild)
    err = capfd.readouterr().err
    assert res.outcome, res.outcome
    assert "corrector" not in err and "At t =" not in err, err


def test_native_stderr_captures_and_restores(capfd):
    """What C code writes to file descriptor 2 inside the block is captured (nested blocks
    share it) and the descriptor is restored afterwards."""
    import os
    import sys
    from vaultopt._runtime import native_stderr
    with native_stderr() as outer:
        os.write(2, b"one\n")
        with native_stderr() as inner:
            os.write(2, b"two\n")
            print("three", file=sys.stderr)   # CasADi's error stream goes through sys.stderr
    os.write(2, b"after\n")
    assert outer.text == "one\ntwo\nthree\n" and inner.text == "two\nthree\n"
    assert capfd.readouterr().err == "after\n"


def test_a_signal_inside_idas_stops_the_run(model, monkeypatch):
    """CasADi runs Python's signal handler inside IDAS and reports the call as failed
    (RuntimeError "res failed: KeyboardInterrupt"): the simulator raises Interrupted at once
    instead of splitting the call and retrying (which lost the signal)."""
    import os
    import signal
    import time
    from vaultopt._interrupt import Interrupted, handle_signals
    sim = Simulator(model, rtol=1e-10, atol=1e-10)
    calls = []

    def fake_integrator(n_out):
        def f(**kw):
            calls.append(n_out)
            try:                       # the handler runs inside the call, as in CasADi's check
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
            except Interrupted:
                raise RuntimeError("res failed: KeyboardInterrupt") from None
            raise AssertionError("no signal arrived")
        return f

    monkeypatch.setattr(sim, "_integrator", fake_integrator)
    with handle_signals():
        with pytest.raises(Interrupted):
            sim.run(POLE, X0, PROFILE, SimOptions())
    assert len(calls) == 1, calls      # no split-and-retry after the signal
