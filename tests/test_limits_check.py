"""check_limits: every limit of problem.limits on a simulated vault, at every output sample.

(a) A synthetic trajectory that meets every limit, then broken at one instant for one limit at a
time: exactly that limit is reported. (b) The shipped optimiser results, re-simulated.
"""
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from vaultopt.model.torques import TorqueProfile
from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.problem.tables import LIMITS, limit_keys
from vaultopt.results.store import dumps_json
from vaultopt.solve import workflows as wf
from vaultopt.solve.limits_check import ABS_TOL, VERIFY_REL, Violation, check_limits
from vaultopt.solve.simulate import SimResult

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
T = np.linspace(0.0, 0.9, 451)
PROFILE = TorqueProfile([0.0, 0.3, 0.6, 0.9], [[0, 0], [100, 200], [100, 300], [0, 100]])
E0 = 3968.3          # J from the origin; above ground 3831.0 J, 20 % of it 766.2 J


@pytest.fixture(scope="module")
def problem():
    """The reference problem, with the optional take-off pole energy limit set (400 J)."""
    d = load_problem(REF).to_dict()
    d["limits"]["takeoff_pole_energy_max"] = 400.0
    return problem_from_dict(d, str(REF))


def clean_columns():
    """A vault that meets every default limit (2 joints, the reference athlete of 70 kg)."""
    n = T.size
    M = PROFILE.value(T)
    c = {"time_s": T.copy(), "M1_Nm": M[:, 0], "M2_Nm": M[:, 1],
         "dbeta_radps": np.full(n, 1.0), "dphi_radps": np.full(n, 1.0),
         "dtheta_radps": np.full(n, 2.0), "theta_rad": np.linspace(0.0, 3.0, n),
         "beta_rad": 1.3 + 0.5 * np.sin(5 * T), "Rn_N": np.full(n, 1000.0),
         "max_bending_Nm": np.full(n, 2000.0), "lowest_y_m": np.full(n, 0.5),
         "pole_angle_rad": np.full(n, math.pi / 2 + 0.1), "phi_rad": np.full(n, 0.3),
         "body_angle_rad": np.full(n, 3.0), "com_x_m": np.full(n, -0.1),
         "com_y_m": np.full(n, 4.5), "com_vx_mps": np.full(n, -1.0),
         "com_vy_mps": np.full(n, 1.0), "W1_pos_J": np.linspace(0, 100, n),
         "W2_pos_J": np.linspace(0, 500, n), "E_total_J": np.full(n, E0),
         "E_pole_J": np.full(n, 362.1)}
    return c


def sim_of(cols, released=True):
    return SimResult(columns=cols, outcome="valid", reason="", release_time=float(T[-1]),
                     released=released)


def _set(c, name, value, i=200):
    c[name] = c[name].copy()
    c[name][i] = value


def _knot(prof, t, j, value):
    """The profile with a knot at t where joint j has ``value`` (the others unchanged)."""
    i = int(np.searchsorted(prof.time, t))
    m = prof.value(t)
    m[j] = value
    return TorqueProfile(np.insert(prof.time, i, t), np.insert(prof.M, i, m, axis=0))


#: one broken limit per case: (the key reported, how the clean vault is broken)
BROKEN = {
    # lengthening (M1 w < 0), so that only the torque bound applies
    "M1_max": lambda c, p: (_set(c, "M1_Nm", -520.0), p)[1],
    "M2_max": lambda c, p: (_set(c, "M2_Nm", 510.0), _set(c, "dtheta_radps", -1.0), p)[2],
    "dM1_max": lambda c, p: _knot(p, 0.31, 0, 160.0),   # (160 - 100) / 0.01 s = 6000 N m/s
    "dM2_max": lambda c, p: _knot(p, 0.61, 1, 370.0),   # (370 - 300) / 0.01 s = 7000 N m/s
    "M1_omega0": lambda c, p: (_set(c, "dbeta_radps", 9.0), _set(c, "M1_Nm", 300.0), p)[2],
    "M2_omega0": lambda c, p: (_set(c, "dtheta_radps", 9.0), p)[1],   # 200 N m < M2 233 N m
    "omega_max": lambda c, p: (_set(c, "dphi_radps", -10.5), p)[1],
    "theta_min": lambda c, p: (_set(c, "theta_rad", -0.6), p)[1],
    "theta_max": lambda c, p: (_set(c, "theta_rad", 3.7), p)[1],
    "beta_min": lambda c, p: (_set(c, "beta_rad", c["beta_rad"][0] - 0.9), p)[1],
    "beta_max": lambda c, p: (_set(c, "beta_rad", c["beta_rad"][0] + 0.9), p)[1],
    "pole_moment_max": lambda c, p: (_set(c, "max_bending_Nm", 3100.0), p)[1],
    "pole_force_max": lambda c, p: (_set(c, "Rn_N", 4100.0), p)[1],
    "Rn_min": lambda c, p: (_set(c, "Rn_N", 40.0), p)[1],
    "ground_clearance": lambda c, p: (_set(c, "lowest_y_m", 0.19), p)[1],
    "release_pole_angle_max": lambda c, p: (_set(c, "pole_angle_rad", math.pi / 2 - 0.4, -1),
                                            p)[1],
    "release_phi_max": lambda c, p: (_set(c, "phi_rad", 0.7, -1), p)[1],
    "release_body_min": lambda c, p: (_set(c, "body_angle_rad", 2.3, -1), p)[1],
    "bar_x_min": lambda c, p: (_set(c, "com_x_m", -0.9, -1), p)[1],     # peak at -1.00 m
    "bar_x_max": lambda c, p: (_set(c, "com_x_m", 0.2, -1), p)[1],      # peak at +0.10 m
    "work_fraction_max": lambda c, p: (_set(c, "W2_pos_J", 700.0, -1), p)[1],   # 800 J
    "takeoff_pole_energy_max": lambda c, p: (_set(c, "E_pole_J", 410.0, 0), p)[1],
}


def test_a_clean_vault_breaks_no_limit(problem):
    assert check_limits(problem, sim_of(clean_columns()), PROFILE) == []


def test_every_limit_is_checked():
    """Each key of LIMITS (for joints 1 and 2) has its broken case below."""
    assert set(BROKEN) == set(limit_keys(2))
    assert len(limit_keys(2)) == len(LIMITS) + len([s for s in LIMITS if s.kind == "per_joint"])


@pytest.mark.parametrize("key", list(BROKEN))
def test_one_broken_limit_is_reported_alone(problem, key):
    """Break one limit at one instant: that limit, and only it, is reported, at that instant."""
    c = clean_columns()
    prof = BROKEN[key](c, PROFILE)
    found = check_limits(problem, sim_of(c), prof)
    assert [v.key for v in found] == [key], [v.words for v in found]
    v = found[0]
    assert v.excess > 0
    assert v.words.startswith("positive joint work" if key == "work_fraction_max" else v.quantity)
    if key.startswith(("release", "bar", "work")):
        assert v.time == pytest.approx(T[-1])
    elif key == "takeoff_pole_energy_max":
        assert v.time == 0.0 and v.value == pytest.approx(410.0)
    elif key == "dM1_max":
        assert v.time == pytest.approx(0.30) and v.value == pytest.approx(6000.0)
    elif key == "dM2_max":
        assert v.time == pytest.approx(0.60) and v.value == pytest.approx(7000.0)
    else:
        assert v.time == pytest.approx(T[200])


def test_words_name_the_joint_the_limit_and_the_instant(problem):
    c = clean_columns()
    _set(c, "dbeta_radps", 3.66, 0)
    _set(c, "M1_Nm", 493.0, 0)
    v, = check_limits(problem, sim_of(c), PROFILE)
    assert (v.key, v.unit) == ("M1_omega0", "N m")
    assert v.bound == pytest.approx(500 * (1 - 3.66 / 20))
    assert v.words == ("wrist torque 493 N m above its torque-velocity limit 408 N m "
                       "at t = 0.000 s")
    c = clean_columns()
    _set(c, "dtheta_radps", -10.06, 163)      # lengthening: no torque-velocity limit
    v, = check_limits(problem, sim_of(c), PROFILE)
    assert v.words == "shoulder angular velocity -10.06 rad/s below the limit -10 rad/s at " \
                      f"t = {T[163]:.3f} s"
    assert str(Violation("Rn_min", "pole normal force", 40.0, 50.0, 0.5, "N")) == \
        "pole normal force 40 N below the limit 50 N at t = 0.500 s"


def test_within_the_tolerance_is_not_a_violation(problem):
    """A value beyond its bound by less than 1e-6 relative plus ABS_TOL[unit] is accepted."""
    for over, expected in ((1e-3, []), (0.1, ["pole_force_max"])):
        c = clean_columns()
        _set(c, "Rn_N", 4000.0 + over)
        assert [v.key for v in check_limits(problem, sim_of(c), PROFILE)] == expected
    assert ABS_TOL["N"] < 1e-3 < 4000.0 * 1e-6 + ABS_TOL["N"]


def test_release_conditions_only_for_a_released_vault(problem):
    c = clean_columns()
    _set(c, "phi_rad", 0.7, -1)
    _set(c, "W2_pos_J", 700.0, -1)
    assert check_limits(problem, sim_of(c, released=False), PROFILE) == []


def test_a_simulated_vault(problem):
    """On the reference problem's own hand-tuned vault (IDAS, 500 Hz) the check names what
    that vault exceeds in words; the hand-tuned profile was not optimised under the limits."""
    sim = wf.simulate_problem(problem)
    found = check_limits(problem, sim)
    assert all(isinstance(v, Violation) and v.words for v in found)
    assert {v.key for v in found} <= set(limit_keys(problem.n_joints))


def test_a_simulation_carries_the_limits_it_breaks(problem):
    """Every workflow simulation carries the limits its vault breaks (summary
    ``limits_broken``): the reference's hand-tuned vault is "valid" (towards the mat, over the
    bar zone) yet its wrist turns faster than the 10 rad/s limit, read here straight off its
    trajectory, not through check_limits; a new user saw it called "valid" everywhere."""
    sim = wf.simulate_problem(problem)
    assert sim.outcome == "valid"
    words = sim.summary["limits_broken"]
    assert words == [v.words for v in check_limits(problem, sim, problem.torques, VERIFY_REL)]
    fastest = float(np.max(np.abs(sim.columns["dbeta_radps"])))
    assert fastest > problem.limits.omega_max * (1 + VERIFY_REL)         # 14.9 rad/s
    assert any(w.startswith("wrist angular velocity") for w in words)


# ------------------------------------------------------------------ the shipped results
ALL_SHIPPED = sorted(p.parent.name for p in (ROOT / "results").glob("*/optimal_problem.toml"))


def _claims_valid(name) -> bool:
    sol = json.loads((ROOT / "results" / name / "solution.json").read_text())
    return bool(sol["converged"] and sol["solver"].get("verified") and sol["outcome"] == "valid")


#: the shipped optima that claim a valid, verified vault (some spring runs have none, and say so)
SHIPPED = [n for n in ALL_SHIPPED if _claims_valid(n)]


def shipped_problem(name):
    """results/<name>/optimal_problem.toml. Limit keys that the problem format no longer knows
    (chord_margin, release_chord_min: never imposed, removed in 07531d3) are left out."""
    d = tomllib.loads((ROOT / "results" / name / "optimal_problem.toml").read_text())
    n = len(d["athlete"]["segments"])
    d["limits"] = {k: v for k, v in d.get("limits", {}).items() if k in limit_keys(n)}
    return problem_from_dict(d, path=str(ROOT / "results" / name / "optimal_problem.toml"))


@pytest.fixture(scope="module")
def shipped():
    """name -> (problem, re-simulated vault released at the solution's release time, solution)"""
    out = {}
    for name in SHIPPED:
        prob = shipped_problem(name)
        sol = json.loads((ROOT / "results" / name / "solution.json").read_text())
        sim = wf.simulate_problem(prob, release_time=sol["release_time_s"])
        out[name] = (prob, sim, sol)
    return out


def test_the_shipped_results_are_found():
    assert {"reijne2016", "reijne2016-pole"} <= set(SHIPPED)


def test_shipped_results_without_a_valid_vault_say_so():
    """A shipped result that is not a verified valid optimum is marked so in solution.json
    (converged false or verified false, with the reason in its message)."""
    for name in set(ALL_SHIPPED) - set(SHIPPED):
        sol = json.loads((ROOT / "results" / name / "solution.json").read_text())
        assert not (sol["converged"] and sol["solver"].get("verified")) or \
            sol["outcome"] != "valid", name
        assert sol["message"], name


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_result_replays_its_height(shipped, name):
    prob, sim, sol = shipped[name]
    assert sim.outcome == "valid"
    assert sim.summary["peak_height_m"] == pytest.approx(sol["resimulated_peak_height_m"],
                                                         abs=1e-6)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_result_holds_its_limits_at_take_off(shipped, name):
    prob, sim, _ = shipped[name]
    at0 = [v.words for v in check_limits(prob, sim) if v.time == sim.columns["time_s"][0]]
    assert at0 == []


#: shipped optima the optimiser itself reports as not verified (solution.json verified: false),
#: with the reason; the test still runs and must fail for them (strict)
#: (empty: reijne2016-4seg, which broke hip, knee and wrist limits near release on degree 3, now
#: verifies on degree 5; docs/benchmarks.md, "Four segments")
NOT_VERIFIED: dict = {}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(
    reason=NOT_VERIFIED[n], strict=True)) if n in NOT_VERIFIED else n for n in SHIPPED])
def test_shipped_result_holds_every_limit_at_every_instant(shipped, name):
    """Every limit of the problem at every output sample of the re-simulated shipped optimum,
    within the verification's stated tolerance (1 % of the bound: limits_check.VERIFY_REL;
    the NLP imposes its limits at the mesh and collocation points)."""
    prob, sim, _ = shipped[name]
    assert [v.words for v in check_limits(prob, sim, rel=VERIFY_REL)] == []


def test_a_violation_reads_in_degrees_and_ms_and_survives_its_file():
    """What people read (reports) is in degrees, degrees per second and ms; the stored numbers
    give back the same violation (summary.json ``limit_violations``)."""
    v = Violation("omega_max", "wrist angular velocity", -14.9, -10.0, 0.871, "rad/s")
    assert v.words == "wrist angular velocity -14.9 rad/s below the limit -10 rad/s at t = 0.871 s"
    assert v.readable_words == ("wrist angular velocity -854°/s below the limit -573°/s "
                                "at 871 ms")
    r = Violation("beta_min", "wrist angle change", -0.976, -0.8, 0.5, "rad", "the limit")
    assert r.readable_words == "wrist angle change -55.9° below the limit -45.8° at 500 ms"
    assert Violation.from_dict(r.to_dict()) == r
    # a lost value (NaN: null in the result's JSON) still reads back, and reads
    lost = Violation("omega_max", "wrist angular velocity", math.nan, -10.0, 0.9, "rad/s")
    back = Violation.from_dict(json.loads(dumps_json(lost.to_dict())))
    assert math.isnan(back.value) and back.readable_words.startswith("wrist angular velocity nan")
    fast = Violation("omega_max", "wrist angular velocity", -28.0, -10.0, 0.886, "rad/s")
    assert fast.readable_words == ("wrist angular velocity -1604°/s below the limit -573°/s "
                                   "at 886 ms")                  # not "-1.6e+03°/s"
    short = Violation("bar_x_max", "peak position (bar zone)", 0.0449, 0.0, 0.92, "m")
    assert short.readable_words == ("peak position (bar zone): the flight's peak at x = 0.0449 "
                                    "m, short of the zone (on the box's side), whose edge is at "
                                    "x = 0 m (the flight from the release at 920 ms)")
    none_left = Violation("M2_omega0", "shoulder torque", 434.0, 0.0, 0.878, "N m",
                          "its torque-velocity limit")
    assert none_left.readable_words == ("shoulder torque 434 N m at 878 ms, the joint turning "
                                        "faster than the speed at which the torque-velocity "
                                        "limit leaves it no torque")   # not "above ... 0 N m"
    m = Violation("M2_max", "shoulder torque", 315.0, 310.0, 0.6, "N m")
    assert m.readable_words == "shoulder torque 315 N m above the limit 310 N m at 600 ms"
