"""The energy lost at the plant ([takeoff] energy_loss): the bookkeeping against a kinetic
energy written out here by hand (not the model's TMT code), validation, the simulator and the
optimiser (fixed and free take-off speed) with a loss, and the outputs that show it."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from vaultopt.problem import ProblemError, load_problem, problem_from_dict
from vaultopt.results import write_optimisation, write_simulation
from vaultopt.results.writing import replay
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import optimise

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"


def with_loss(loss, **changes):
    d = load_problem(REF).to_dict()
    d["takeoff"]["energy_loss"] = loss
    for sec, kv in changes.items():
        d.setdefault(sec, {}).update(kv)
    return problem_from_dict(d, path=str(REF))


def kinetic_by_hand(problem, x):
    """Kinetic energy (J) of the two-segment athlete, written out from the geometry of the
    README errata (1, 5): arms' CoM at (x, y), shoulder = cm1 - l2 (sin phi, cos phi), body CoM
    = shoulder - l3 (sin(phi + theta), cos(phi + theta)); each segment with its own CoM
    velocity, the body turning at phi' + theta'."""
    a, b = problem.athlete.segments
    l2 = a.length - a.com          # arms' CoM -> shoulder
    l3 = b.com                      # shoulder -> body CoM
    _, _, phi, th, vx, vy, dphi, dth = (float(v) for v in x)
    v2x = vx - l2 * math.cos(phi) * dphi - l3 * math.cos(phi + th) * (dphi + dth)
    v2y = vy + l2 * math.sin(phi) * dphi + l3 * math.sin(phi + th) * (dphi + dth)
    return (0.5 * a.mass * (vx * vx + vy * vy) + 0.5 * a.inertia * dphi ** 2
            + 0.5 * b.mass * (v2x * v2x + v2y * v2y) + 0.5 * b.inertia * (dphi + dth) ** 2)


@pytest.mark.parametrize("loss", [0.0, 0.05, 0.1, 0.3])
def test_kinetic_energy_after_is_one_minus_loss_of_before(loss):
    p = with_loss(loss, takeoff={"dtheta": 0.7})   # a non-zero body rate too
    before, after = p.takeoff_state_before_plant, p.takeoff_state
    assert np.array_equal(before[:4], after[:4])          # positions do not jump
    ek0, ek1 = kinetic_by_hand(p, before), kinetic_by_hand(p, after)
    assert ek1 == pytest.approx((1.0 - loss) * ek0, rel=1e-12)
    # speed scaled, direction (take-off angle) kept
    assert math.hypot(*after[4:6]) == pytest.approx(math.sqrt(1 - loss) * p.takeoff.speed,
                                                    rel=1e-12)
    assert math.atan2(after[5], -after[4]) == pytest.approx(p.takeoff.angle, abs=1e-12)
    # the summary the result files carry agrees with the hand-written energies
    from vaultopt.results.writing import plant_dict
    d = plant_dict(p, after)
    assert d["kinetic_energy_before_J"] == pytest.approx(ek0, rel=1e-10)
    assert d["kinetic_energy_after_J"] == pytest.approx(ek1, rel=1e-10)
    assert d["energy_lost_J"] == pytest.approx(loss * ek0, rel=1e-9, abs=1e-9)
    assert d["speed_before_mps"] == pytest.approx(p.takeoff.speed, rel=1e-12)


@pytest.mark.parametrize("value, words", [
    (1.0, "must be < 1"), (-0.1, "must be >= 0"), ("0.1", "must be a number")])
def test_bad_energy_loss_names_the_key(value, words):
    with pytest.raises(ProblemError) as e:
        with_loss(value)
    assert "takeoff.energy_loss" in str(e.value) and words in str(e.value)


def test_energy_loss_round_trips_and_defaults_to_the_thesis():
    assert load_problem(REF).takeoff.energy_loss == 0.0
    p = with_loss(0.1)
    assert p.takeoff.energy_loss == 0.1
    assert problem_from_dict(p.to_dict()) == p
    q = load_problem_text(p.to_toml())
    assert q == p


def load_problem_text(text):
    import tomllib
    return problem_from_dict(tomllib.loads(text))


def test_simulation_starts_with_the_energy_after_the_plant(tmp_path):
    """The simulator starts from the state after the plant: its total energy at t = 0 is the
    lossless one less the kinetic energy lost, its energy balance still holds, and summary.json
    and the terminal say what the plant took."""
    p0, p1 = with_loss(0.0), with_loss(0.1)
    s0, s1 = wf.simulate_problem(p0), wf.simulate_problem(p1)
    E0, E1 = s0.columns["E_total_J"][0], s1.columns["E_total_J"][0]
    lost = 0.1 * kinetic_by_hand(p0, p0.takeoff_state)
    assert E0 - E1 == pytest.approx(lost, rel=1e-9)
    assert s1.columns["E_kin_J"][0] == pytest.approx(0.9 * s0.columns["E_kin_J"][0], rel=1e-9)
    assert s1.summary["energy_balance_max_abs_J"] < 1e-3
    out = tmp_path / "sim"
    write_simulation(p1, s1, out)
    plant = json.loads((out / "summary.json").read_text())["plant"]
    assert plant["energy_loss"] == 0.1 and plant["energy_lost_J"] == pytest.approx(lost)
    from vaultopt.cli.simulate import _fmt_summary
    text = _fmt_summary(json.loads((out / "summary.json").read_text()))
    assert "the plant takes 10 % of the kinetic energy" in text, text


def test_optimise_with_a_loss_and_a_free_speed_agrees_with_the_simulator(tmp_path):
    """Free take-off speed (before the plant) with a loss: the NLP's take-off is the simulator's
    (the re-simulation verifies), the pole phase starts at sqrt(1 - loss) times the chosen
    speed, and optimal_problem.toml (speed before the plant, the loss kept) replays the vault."""
    loss = 0.03
    p = with_loss(loss, optimisation={"mesh_intervals": 12, "free": ["speed"],
                                      "speed_bounds": [8.0, 8.9]})
    r = optimise(p)
    assert r.converged and r.stats["verified"], r.message
    out = tmp_path / "opt"
    write_optimisation(p, r, out)
    sol = json.loads((out / "solution.json").read_text())
    speed = sol["plant"]["speed_before_mps"]
    assert 8.0 - 1e-6 <= speed <= 8.9 + 1e-6
    nq = len(r.x0) // 2
    assert math.hypot(r.x0[nq], r.x0[nq + 1]) == pytest.approx(math.sqrt(1 - loss) * speed,
                                                               rel=1e-9)
    assert math.atan2(r.x0[nq + 1], -r.x0[nq]) == pytest.approx(p.takeoff.angle, abs=1e-9)
    rp, prof = replay(out)
    assert rp.takeoff.energy_loss == loss
    assert rp.takeoff.speed == pytest.approx(speed, rel=1e-9)
    again = wf.simulate_problem(rp, torques=prof)
    assert again.summary["peak_height_m"] == pytest.approx(
        sol["resimulated_peak_height_m"], abs=1e-6)
    # the terminal says what the plant took
    from vaultopt.cli.optimise import summary_lines
    assert any("the plant takes 3 % of the kinetic energy" in line
               for line in summary_lines(p, r))


def test_a_loss_lowers_the_optimum():
    """Same limits, 3 % of the kinetic energy lost at the plant: a lower optimal vault; the work
    limit is measured against the energy after the plant."""
    mesh = {"mesh_intervals": 12}
    r0 = optimise(with_loss(0.0, optimisation=mesh))
    r1 = optimise(with_loss(0.03, optimisation=mesh))
    assert r0.valid and r1.valid, (r0.message, r1.message)
    assert r1.resimulated_peak_height_m < r0.resimulated_peak_height_m - 0.02
    s1 = r1.sim.summary
    assert s1["W1_pos_J"] + s1["W2_pos_J"] <= 0.2 * s1["energy_takeoff_J"] * 1.01
