"""Numbers that do not mislead (project issue 9): no negative zero in anything the reporting layer
writes, decathlon points only for valid vaults, torque changes worded by size and direction,
robustness cases that break a limit flagged, the pole and the take-off in the comparison, the
pole's energy at take-off stated."""
from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vaultopt.cli.simulate import _fmt_summary
from vaultopt.problem import TorqueProfile, load_problem
from vaultopt.reporting import compare as cmp
from vaultopt.reporting import export as ex
from vaultopt.reporting import figures as fg
from vaultopt.reporting import report as rp
from vaultopt.reporting import runs as rn
from vaultopt.reporting.phases import phase_events, phase_intervals
from vaultopt.reporting.text import dominant_sense, limits_words, num, torque_sense, torque_words
from vaultopt.reporting import text as txt
from vaultopt.results.writing import simulation_summary
from vaultopt.solve.workflows import simulate_problem

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "reijne2016.toml"
ALT = TorqueProfile([0.0, 0.3, 0.6, 1.0], [[0, 0], [100, 200], [100, 300], [0, 100]])
#: a stand-alone "-0", "-0.0", "-0.000", ... (not part of "-0.05", "2026-01-05" or "x-0")
NEG_ZERO = re.compile(r"(?<![\w.])-0(?:\.0+)?(?![\d.])")


@pytest.fixture(scope="module")
def problem():
    return load_problem(SHIPPED)


@pytest.fixture(scope="module")
def alt(problem):
    return rn.run_from_problem(problem, label="alt", torques=ALT)


@pytest.fixture(scope="module")
def hand(problem):
    return rn.run_from_problem(problem, label="hand")


def _tiny_negative(run, label="tiny"):
    """The run with quantities that are negative but round to zero."""
    tr = dict(run.trajectory)
    n = len(tr["time_s"])
    tr["M1_Nm"] = np.full(n, -1e-7)
    tr["com_x_m"] = np.asarray(tr["com_x_m"], float) * 0.0 - 1e-7
    s = dict(run.summary, com_vx_release_mps=-1e-6, E_pole_release_J=-1e-9, M1_peak_Nm=-1e-7,
             peak_x_m=-1e-6)
    return replace(run, label=label, trajectory=tr, summary=s)


# ============================================================================ negative zero
def test_num_never_writes_negative_zero():
    assert num(-0.0004, ".3f") == "0.000"
    assert num(-0.0, ".1f") == "0.0"
    assert num(-0.2, "+.0f") == "+0"
    assert num(-0.2, ".0f") == "0"
    assert num(-0.6, ".0f") == "-1"
    assert num(-0.05, ".2f") == "-0.05"
    assert num(-1e-9, "+.1%") == "+0.0%"
    assert num(None, ".2f") == "—" and num(float("nan"), ".2f", dash="") == ""


def test_no_negative_zero_in_csv_and_tables(alt):
    tiny = _tiny_negative(alt)
    # a copy that differs by less than the rounding: its differences are -0.000...
    same = replace(alt, label="same", summary={k: (v * (1 + 1e-12) if isinstance(v, float)
                                                   else v) for k, v in alt.summary.items()})
    texts = {"technique": ex.coach_csv(tiny, 100.0), "events": ex.events_csv(tiny)}
    table = cmp.comparison_table([tiny, same])
    texts.update(csv=cmp.table_csv(table), md=cmp.table_markdown(table),
                 txt=cmp.table_text(table))
    rob = {"nominal": dict(peak_height_m=6.0, outcome="valid", release_time_s=0.9),
           "cases": [dict(case="x", description="x", peak_height_m=6.0, loss_m=-1e-9,
                          release_time_s=0.9, outcome="valid")]}
    texts["robustness"] = rp.robustness_csv(rob)
    texts["words"] = "\n".join(cmp.differences(tiny, same) + cmp.differences(same, tiny))
    f = fg.torques_figure([tiny])
    texts["html"] = rp.report_html(tiny, [same], rob, phase_events(tiny),
                                   {"vault": f, "torques": f})
    for name, text in texts.items():
        assert not NEG_ZERO.search(text), (name, NEG_ZERO.findall(text)[:5])
    # and the numbers are there
    rows = list(csv.reader(io.StringIO(texts["technique"])))
    assert rows[1][rows[0].index("M1_Nm")] == "0.0"


# ============================================================================ decathlon points
@pytest.fixture(scope="module")
def back(problem):
    """No torques at all: the athlete is thrown back towards the runway (not a valid vault)."""
    return rn.run_from_problem(problem, label="back", torques=TorqueProfile.zeros(2))


def _cheap_figs(runs):
    f = fg.torques_figure(runs)
    return {"vault": f, "torques": f}


def test_decathlon_points_only_for_valid_vaults(alt, back):
    assert back.outcome == "thrown_back" and np.isfinite(back.peak_height_m)
    assert back.decathlon_points is None
    assert back.decathlon_points_reason.startswith("not a valid vault: at release the CoM")
    assert alt.valid and alt.decathlon_points > 1000 and alt.decathlon_points_reason is None
    # the summary of a newer simulate (None and a reason) and a peak outside the bar zone
    new = replace(back, summary=dict(back.summary, decathlon_points=None,
                                     decathlon_points_reason="not a valid vault"))
    assert new.decathlon_points is None
    outside = replace(alt, summary=dict(alt.summary, outcome="peak_outside_bar_zone",
                                        in_bar_zone=False))
    assert outside.decathlon_points is None
    opt_old = replace(alt, kind="optimise",
                      summary={k: v for k, v in alt.summary.items() if k != "outcome"}
                      | {"in_bar_zone": False, "resimulated_peak_height_m": 6.0})
    assert opt_old.outcome == "peak_outside_bar_zone" and opt_old.decathlon_points is None
    # the table and the words show none, not a number
    rows = {r[0]: r for r in cmp.comparison_table([alt, back])["rows"]}
    assert rows["decathlon points"][2:] == [str(alt.decathlon_points), "—", "—"]
    words = cmp.differences(alt, back)
    assert not any(re.search(r"\d decathlon points", w) for w in words), words
    assert any(w.startswith("back is not a valid vault") and "no decathlon points" in w
               for w in words)


def test_report_and_export_show_no_points_for_an_invalid_vault(alt, back):
    html = rp.report_html(back, [alt], None, phase_events(back), _cheap_figs([back, alt]))
    assert "Decathlon points<br><span class='big'>—</span>" in html
    assert "none: not a valid vault: at release the CoM" in html
    assert "decathlon points more" not in html and "decathlon points fewer" not in html
    files = ex.export_files([back, alt], robustness=False, animation=False, vector=None,
                            baseline=False)
    meta = json.loads(files["export.json"])
    b, a = meta["inputs"]
    assert b["decathlon_points"] is None and b["decathlon_points_reason"].startswith("not a")
    assert a["decathlon_points"] == alt.decathlon_points


# ============================================================================ torque words
def _profile(m1, m2=(0, 200, 300, 100)):
    return TorqueProfile([0.0, 0.3, 0.6, 1.0], [[m1, m] for m in m2])


@pytest.fixture(scope="module")
def wrist_pair(problem):
    """Two vaults whose wrist torque works against the bend throughout: -100 N m ("soft")
    and -250 N m ("hard"); the shoulder torques are the same."""
    return (rn.run_from_problem(problem, label="soft", torques=_profile(-100.0)),
            rn.run_from_problem(problem, label="hard", torques=_profile(-250.0)))


def test_torque_words_follow_the_sign_conventions():
    assert torque_sense(1, +1) == "bending the pole further"
    assert torque_sense(1, -3) == "against the bend"
    assert torque_sense(2, +1) == "swinging the body up"      # M2 > 0 increases theta
    assert torque_sense(2, -1) == "holding the swing back"
    assert torque_words(1, -469.4) == "469 N m against the bend"
    assert torque_words(2, 0.2) == "no torque"
    assert dominant_sense(1, [100, -100, 100, -100]) == "changing sense"
    assert dominant_sense(2, [-300, -250, 20]) == "holding the swing back"


def test_less_negative_torque_is_less_torque(wrist_pair, problem):
    """A wrist torque of -100 N m against -250 N m is *less* torque (both against the bend), not
    "more torque, +150 N m"."""
    soft, hard = wrist_pair
    words = rp.coach_changes(soft, hard, phase_intervals(soft))
    wrist = next(w for w in words if w.startswith("<b>Wrists"))
    assert "less torque in every phase" in wrist and "more torque" not in wrist
    assert "100 against 250 N m on average (both against the bend)" in wrist
    assert "peak 100 N m against the bend at 0 ms (hard: 250 N m against the bend" in wrist
    assert "+150" not in wrist and "+" not in wrist
    diff = cmp.differences(soft, hard)
    peak = next(w for w in diff if w.startswith("peak wrist torque"))
    assert peak.startswith("peak wrist torque 150 N m smaller (100 N m against the bend")
    assert any(w.startswith("wrist torque smaller from 0 ms") and "both against the bend" in w
               for w in diff), diff
    assert not any("higher by" in w or "lower by" in w for w in diff)
    # the other way round: more torque, same direction words
    back = rp.coach_changes(hard, soft, phase_intervals(hard))
    assert "more torque in every phase" in next(w for w in back if w.startswith("<b>Wrists"))


def test_opposite_senses_are_said(problem, alt):
    """A shoulder torque that holds the swing back against one that swings the body up."""
    brake = rn.run_from_problem(problem, label="brake",
                                torques=_profile(0.0, m2=(-150, -150, -150, -150)))
    diff = cmp.differences(brake, alt)
    assert any(w.startswith("shoulder torques in opposite senses from 76 ms to 890 ms")
               and "brake: holding the swing back, alt: swinging the body up" in w
               for w in diff), diff
    assert "no wrist torque (alt: peak 100 N m bending the pole further at 300 ms)" in diff


# ============================================================================ robustness limits
@pytest.fixture(scope="module")
def tight(problem):
    """The ALT vault under limits it keeps as planned, but not with all torques +5 %: shoulder
    torque <= 310 N m (planned 300), positive work <= 55 % of the take-off energy (planned
    54 %); the other limits wide."""
    lim = replace(problem.limits, M_max=(500.0, 310.0), work_fraction_max=0.55,
                  M_omega0=(200.0, 200.0), omega_max=40.0, theta_max=9.0, beta_min=-1.2,
                  beta_max=1.2, release_phi_max=1.0)
    prob = replace(problem, limits=lim)
    run = rn.run_from_problem(prob, label="alt", torques=ALT)
    return run, rp.robustness(run)


def _broken(case):
    """The limits a case breaks, without the body angle at release: the synthetic ALT profile
    turns the body beyond pi + 0.6 rad (the NLP's upper bound) in every case."""
    return [w for w in case["limits_broken"] if not w.startswith("body angle at release")]


def test_robustness_flags_the_limits_a_case_breaks(tight):
    run, rob = tight
    assert rob["nominal"]["outcome"] == "valid" and _broken(rob["nominal"]) == []
    cases = {c["case"]: c for c in rob["cases"]}
    up = cases["all +5%"]
    assert up["outcome"] == "valid" and up["loss_m"] < 0          # higher than the plan ...
    broken = _broken(up)                                           # ... by breaking limits
    assert broken[0] == "shoulder torque 315 N m above the limit 310 N m at t = 0.600 s"
    assert any(re.fullmatch(r"positive joint work 5\d\.\d+ % of the take-off energy, above the "
                            r"limit 55 % at t = 0\.\d+ s", w) for w in broken), broken
    assert _broken(cases["all -5%"]) == []
    head, *body = list(csv.reader(io.StringIO(rp.robustness_csv(rob))))
    assert head[-1] == "limits_broken"
    rows = {r[0]: r for r in body}
    assert "shoulder torque 315 N m above the limit 310 N m" in rows["all +5%"][-1]
    assert "shoulder torque" not in rows["all -5%"][-1]
    words = rp.robustness_sentence(rob)
    assert "all torques +5 %" in words
    html = rp.report_html(run, [], rob, phase_events(run), _cheap_figs([run]))
    assert re.search(r"breaks: shoulder torque 315 N m above the limit 310 N m", html)


def test_robustness_nominal_is_the_verified_vault():
    """The "as planned" row of an optimiser's result is the vault its verification passed:
    released at the result's release time T, not by the chord criterion, which fires a fraction
    of a microsecond after T, past the profile's last knot, where the torque rate drops to zero
    and the wrist's angular velocity with it (the four-segment optimum: -10.0 -> -10.4 rad/s
    in 0.5 us, a wrist-rate limit "broken" by a verified vault)."""
    run = rn.load_run(ROOT / "results" / "reijne2016-4seg")
    assert run.kind == "optimise" and run.get("verified") is not False
    rob = rp.robustness(run)
    n = rob["nominal"]
    assert n["release_time_s"] == run.release_time_s
    assert n["peak_height_m"] == pytest.approx(run.peak_height_m, abs=1e-6)
    assert n["outcome"] == "valid" and n["limits_broken"] == []
    # the cases release as the pole straightens: their times are their own
    assert all(c["release_time_s"] != run.release_time_s for c in rob["cases"])


def test_a_valid_but_not_verified_optimum_says_so(alt):
    """A converged optimum whose re-simulation breaks a limit between the collocation points
    (solution.json ``verified: false``; reijne2016-spring-free-10.2) re-simulates as a valid vault,
    so its outcome is "valid": the report's verdict, the comparison's words and the export's
    line must still say that it is not verified, with the limit broken (before: "valid vault",
    "optimiser: converged", nothing else)."""
    run = rn.load_run(ROOT / "results" / "reijne2016")
    assert run.valid and run.not_verified is None
    words = "wrist angular velocity -10.77 rad/s below the limit -10 rad/s at t = 0.903 s"
    solver = dict(run.summary["solver"], verified=False, limits_broken=[words])
    bad = replace(run, summary=dict(run.summary, verified=False, solver=solver))
    assert bad.valid and bad.not_verified == "the re-simulated vault breaks " + words
    html = rp.report_html(bad, [alt], None, phase_events(bad), _cheap_figs([bad, alt]))
    assert "valid vault, not verified" in html and "NOT verified: the re-simulated" in html
    assert "valid vault</span>" not in html
    assert f"{bad.label} is not verified: the re-simulated vault breaks" in html
    assert any("is not verified" in w for w in cmp.differences(bad, alt))
    files = ex.export_files([bad, alt], rate=100.0, robustness=False, animation=False,
                            vector=None)
    inputs = json.loads(files["export.json"])["inputs"]
    assert inputs[0]["not_verified"] == bad.not_verified and inputs[1]["not_verified"] is None
    plain = rp.report_html(run, [alt], None, phase_events(run), _cheap_figs([run, alt]))
    assert "not verified" not in plain.lower()
    # a heights-disagree failure is named from the message
    msg = "the re-simulation does not verify the solution: its height differs by 2.0 cm"
    other = replace(run, summary=dict(run.summary, verified=False, message=msg))
    assert other.not_verified == msg


# ============================================================================ pole and take-off
def test_pole_and_takeoff_in_the_comparison(problem, alt):
    from vaultopt.model.pole import PoleProperties
    prob = replace(problem, pole=PoleProperties(2700.0, 4.45, None),
                   takeoff=replace(problem.takeoff, vx=-9.0))
    other = rn.run_from_problem(prob, label="other", torques=ALT)
    table = cmp.comparison_table([other, alt])
    rows = {r[0]: r for r in table["rows"]}
    assert rows["pole stiffness"][1:] == ["N m²", "2700", "2522", "+178"]
    assert rows["pole length"][1:] == ["m", "4.450", "4.570", "-0.120"]
    assert rows["take-off speed"][1:] == ["m/s", f"{np.hypot(9.0, 1.2):.2f}", "8.78",
                                          f"{np.hypot(9.0, 1.2) - np.hypot(8.7, 1.2):+.2f}"]
    assert rows["take-off angle"][1:3] == ["deg", f"{np.degrees(np.arctan2(1.2, 9.0)):.1f}"]
    text = cmp.table_text(table)
    for name in ("pole stiffness (N m²)", "pole length (m)", "take-off speed (m/s)",
                 "take-off angle (deg)"):
        assert name in text
    diff = cmp.differences(other, alt)
    assert ("other's pole is 12.0 cm shorter and 7.1 % stiffer: 4.450 m long, stiffness "
            "2700 N m² (alt: 4.570 m, 2522 N m²)") in diff
    assert "other takes off at 9.08 m/s, 7.6° above the horizontal (alt: 8.78 m/s, 7.9°)" in diff
    words = rp.coach_changes(other, alt, phase_intervals(other))
    assert any(w.startswith("Uses <b>another pole</b>, 12.0 cm shorter and 7.1 % stiffer: "
                            "4.45 m long, stiffness 2700 N m² (alt: 4.57 m, 2522 N m²)")
               for w in words), words
    assert any(w.startswith("Takes off <b>at 9.08 m/s</b>") for w in words)
    # nothing to say when pole and take-off are the same
    assert cmp.setup_differences(alt, alt) == [] and cmp.setup_change(alt, alt) == {}


@pytest.mark.parametrize("pole", [{"stiffness": 2600.0, "length": 4.5, "axial_stiffness": None},
                                  {"stiffness_Nm2": 2600.0, "length_m": 4.5,
                                   "axial_stiffness_N": None}])
def test_pole_keys_old_and_new(alt, pole):
    r = replace(alt, summary=dict(alt.summary, pole=pole))
    pp = r.pole_properties
    assert (pp.stiffness, pp.length, pp.axial_stiffness) == (2600.0, 4.5, None)


# ============================================================================ pole energy
def test_report_states_the_pole_energy_at_takeoff(alt):
    tr = alt.trajectory
    E_pole = float(tr["E_pole_J"][0])
    E0 = float(tr["E_total_J"][0]) - 70.0 * 9.81 * 0.20
    assert 300 < E_pole < 500
    html = rp.report_html(alt, [], None, phase_events(alt), _cheap_figs([alt]))
    assert (f"it stores {E_pole:.0f} J, {E_pole / E0 * 100:.0f} % of the take-off energy "
            f"({E0:.0f} J above the ground)") in html
    assert "already planted and bent (chord 0.935 of its length)" in html


def test_what_the_model_leaves_out_matches_the_run():
    """The report's list of simplifications says what this run did not model: the plant loss
    when the problem has one, and the frozen-posture flight when the run has a bar clearance
    (the report's "Over the bar" section), for a two-segment athlete too."""
    problem = load_problem(ROOT / "problems" / "reijne2016.toml")
    plain = rn.run_from_problem(problem, label="hand")
    items = rp.simplifications(plain)
    assert items[0].startswith("No energy is lost")
    assert plain.summary.get("bar_clearance"), "a released vault has a bar clearance"
    assert "posture frozen" in items[3] and "only the centre of mass" not in items[3]
    lossy = replace(problem, takeoff=replace(problem.takeoff, energy_loss=0.1))
    items = rp.simplifications(rn.run_from_problem(lossy, label="lossy"))
    assert "The plant takes 10 %" in items[0] and "No energy is lost" not in items[0]


@pytest.mark.parametrize("name", ["reijne2016", "reijne2016-robust-half"])
def test_the_headline_height_says_it_is_not_the_bar(alt, name):
    """Under the headline height (the CoM's peak) the report says which bar the whole body
    clears with the posture frozen: a new user read the 6.61 m and its decathlon points as the
    bar cleared, the "Over the bar" section being far below it. The reference optimum's frozen
    posture clears no bar in the bar zone (its feet and hips never cross the bar's plane after
    release); the robust one's clears one."""
    run = rn.load_run(ROOT / "results" / name)
    bar = run.summary["bar_clearance"]["bar_height_m"]
    html = rp.report_html(run, [alt], None, phase_events(run), _cheap_figs([run, alt]))
    head = html.split("<div class='headline'>", 1)[1].split("Decathlon points", 1)[0]
    points = html.split("Decathlon points", 1)[1].split("Verdict", 1)[0]
    # the decathlon points are of the CoM height (the thesis's measure, above the points of
    # the world record), and the box says so
    assert "the centre of mass's height (the thesis's measure), not a bar cleared" in points
    com_points = int(0.2797 * (run.peak_height_m * 100 - 100) ** 1.35)   # IAAF, independent
    assert f">{com_points}<" in points
    if name == "reijne2016":
        assert bar is None or not math.isfinite(bar)
        assert "the whole body clears no bar in the bar zone (Over the bar)" in head
        assert "for the bar every body point clears" not in points
        return
    assert math.isfinite(bar)
    cm = math.floor(bar * 100)                      # a bar is set in whole centimetres
    assert f"the whole body clears {cm / 100:.2f} m (Over the bar)" in head
    assert run.peak_height_m - bar > 0.5            # the two are far apart
    bar_points = int(0.2797 * (cm - 100) ** 1.35)   # 5.54 m: 1080 (1082 for 5.5443 m)
    assert f"for the bar every body point clears ({cm / 100:.2f} m): {bar_points} points" in points


def test_a_valid_hand_tuned_vault_that_breaks_limits_says_so(problem):
    """The reference's hand-tuned vault is valid (towards the mat, over the bar zone) but
    breaks four limits of the problem: the comparison and the report's verdict say so (they
    called it "valid vault", and "14 cm higher than hand-tuned" compared an optimum within the
    limits with a vault beyond them without a word)."""
    hand = rn.run_from_problem(problem, label="hand-tuned")
    assert hand.valid and len(hand.limits_broken) == 4
    assert hand.breaks_limits.startswith("breaks 4 limits of the problem: ")
    opt = rn.load_run(ROOT / "results" / "reijne2016", label="optimal")
    assert opt.breaks_limits is None                      # an optimum: verified instead
    assert any(w.startswith("hand-tuned is a valid vault but breaks 4 limits")
               for w in cmp.differences(opt, hand))
    html = rp.report_html(hand, [opt], None, phase_events(hand), _cheap_figs([hand, opt]))
    assert "valid vault, breaks limits" in html and "valid vault</span>" not in html
    # the limits it breaks can be looked up in its report's "Limits assumed"
    assert "no joint (nor the arms&#x27; rotation) turns faster than 573°/s" in html
    assert "changing by at most 5000 / 5000 N m per second" in html
    assert "wrists turning the pole top -46° to +46° from their take-off angle" in html
    assert "the body (feet to shoulder) 138° to 214° from upright" in html
    assert "Free design choices" not in html                 # a simulation chooses nothing
    # the side-by-side vault figure says it too (its title read "hand-tuned: 6.47 m")
    titles = [ax.get_title() for ax in fg.vault_diagrams([opt, hand]).axes[:2]]
    assert titles[0].splitlines()[0] == "optimal: 6.57 m", titles    # verified: nothing added
    assert titles[1].splitlines()[0] == "hand-tuned: 6.47 m (breaks limits)", titles
    html = rp.report_html(opt, [hand], None, phase_events(opt), _cheap_figs([opt, hand]))
    assert "hand-tuned is a valid vault but breaks 4 limits of the problem" in html
    # the release times in ms, as the difference (it read "3 ms later (0.92 s against 0.92 s)")
    assert "13 ms later</b> (932 ms after take-off against 918 ms)" in html
    # the broken limits as a coach reads them: degrees per second and ms (summary.json keeps SI)
    assert ("wrist torque rate -5347 N m/s below the limit -5000 N m/s at 176 ms"
            in hand.breaks_limits)
    assert "wrist torque rate -5347 N m/s below the limit -5000 N m/s at t = 0.176 s" in (
        hand.limits_broken)
    wrist = next(w for w in limits_words(hand.summary) if "wrist angular velocity" in w)
    assert re.fullmatch(r"wrist angular velocity -85\d°/s below the limit -573°/s at \d+ ms",
                        wrist), wrist
    assert "rad/s" not in html and "rad " not in html


def test_the_optimum_and_the_hand_tuned_vault_start_with_the_same_pole_energy():
    """The same take-off state and, since the wrist torque at take-off is part of it, the same
    bend: the shipped optimum starts with the hand-tuned vault's strain energy (it started with
    21 J more, 383 against 362 J, when M1(0) was free), and nothing is said about it. Another
    pole at the same take-off does store another energy, and the comparison says so."""
    opt = rn.load_run(ROOT / "results" / "reijne2016", label="optimal")
    hand = rn.load_run(ROOT / "results" / "reijne2016-handtuned", label="hand-tuned")
    assert float(opt.col("M1_Nm")[0]) == pytest.approx(float(hand.col("M1_Nm")[0]), abs=1e-6)
    assert float(opt.col("E_pole_J")[0]) == pytest.approx(float(hand.col("E_pole_J")[0]),
                                                          abs=1e-3)
    assert not any("strain energy in the planted pole" in w for w in cmp.differences(opt, hand))
    assert not any("energy in the bent pole" in w
                   for w in rp.coach_changes(opt, hand, phase_intervals(opt)))
    e = dict(a=472.4, b=362.1, M1_a=-11.0, M1_b=-11.0)     # a stiffer pole, the same M1(0)
    assert cmp.pole_energy_words(e) == (
        "110 J more", "472 J against 362 J at take-off: the same wrist torque at take-off bends "
        "another pole")
    e = dict(a=383.0, b=362.0, M1_a=406.0, M1_b=-11.0)
    assert cmp.pole_energy_words(e)[1] == ("383 J against 362 J at take-off: the wrists' torque "
                                           "at take-off, 406 against -11 N m, bends the planted "
                                           "pole further")


def test_the_simulate_command_says_which_limits_a_valid_vault_breaks(problem):
    """``vaultopt simulate`` printed "outcome: valid" alone for the hand-tuned vault that breaks
    four limits of the problem (optimise's guess line, the report and summary.md said so)."""
    text = _fmt_summary(simulation_summary(problem, simulate_problem(problem)))
    first, second = text.splitlines()[:2]
    assert first.startswith("outcome: valid")
    assert second.startswith("but it breaks 4 limits of the problem: wrist torque rate -5347 N m/s")


def test_the_report_gives_the_solver_status_in_words(alt):
    """The report's headline read "optimiser: converged — Solve_Succeeded" (Ipopt's word) to a
    coach; it now says what the status means, the solver's word after it."""
    run = rn.load_run(ROOT / "results" / "reijne2016")
    html = rp.report_html(run, [alt], None, phase_events(run), _cheap_figs([run, alt]))
    assert ("optimiser: converged — optimal to the solver&#x27;s tolerance (solver status: "
            "Solve_Succeeded)") in html
    assert "converged — Solve_Succeeded" not in html
    assert txt.status_words("Infeasible (least-violation vault)") == (
        "no vault meets every limit; the closest one found (solver status: Infeasible "
        "(least-violation vault))")
    assert txt.status_words("Some_New_Status") == "solver status: Some_New_Status"


def test_the_closest_vault_of_an_optimiser_that_found_none_is_not_called_valid():
    """An optimiser that found no valid vault writes its closest one; that vault may fly as a
    valid vault does (towards the mat, over the bar zone) and still miss a limit (here the
    pole's energy at take-off, 585 J against 469.9 J). The report's verdict read "valid vault"
    in green, with its decathlon points, under "optimiser: NOT converged"; `vaultopt export`
    printed "valid". Now it is no valid vault, in words, everywhere."""
    run = rn.load_run(ROOT / "results" / "reijne2016-10.2-free-stiffness", label="optimal")
    hand = rn.load_run(ROOT / "results" / "reijne2016-10.2-free-stiffness-handtuned",
                       label="hand-tuned")
    assert run.outcome == "valid" and run.summary["converged"] is False
    assert not run.valid and run.decathlon_points is None
    assert run.not_converged.startswith("no valid vault: no vault meets every limit")
    html = rp.report_html(run, [hand], None, phase_events(run), _cheap_figs([run, hand]))
    verdict = html.split("Verdict<br>", 1)[1].split("</span>", 1)[0]
    assert verdict == "<span class='big bad'>no valid vault (the closest found)", verdict
    assert "no vault meets every limit" in html.split("Verdict<br>", 1)[1].split("</div>")[0]
    assert any(w.startswith("optimal is not a valid vault: no vault meets every limit")
               for w in cmp.differences(run, hand))
    ttl = fg.vault_diagrams([run, hand]).axes[0].get_title().splitlines()[0]
    assert ttl.endswith("(closest found, not valid)"), ttl
    ttl = fg.vault_diagram(run).axes[0].get_title().splitlines()[0]   # it read "valid, closest..."
    assert ttl == "optimal — not a valid vault (closest found)", ttl
    # a converged, verified optimum is unchanged
    opt = rn.load_run(ROOT / "results" / "reijne2016", label="optimal")
    assert opt.valid and opt.not_converged is None and opt.decathlon_points == 1425


def test_readable_units_of_the_solvers_si_words():
    """summary.md gives a sweep row's SI words (rad, rad/s, t in s) in degrees and ms, a value
    and its limit with the digits that show their difference, and leaves other units alone."""
    from vaultopt.reporting.text import readable_units as r
    assert r("body angle at release (inverted) 1.961 rad < 2.4 rad at t = 0.904 s") == \
        "body angle at release (inverted) 112° < 138° at 904 ms"
    assert r("wrist angular velocity -18.6 rad/s below the limit -10 rad/s at t = 0.831 s") == \
        "wrist angular velocity -1066°/s below the limit -573°/s at 831 ms"
    assert r("2.399 rad < 2.4 rad") == "137.453° < 137.51°"      # the difference still shows
    assert r("peak position 0.007551 m > -0.01 m; B 2276.3 N m/rad") == \
        "peak position 0.007551 m > -0.01 m; B 2276.3 N m/rad"
    assert r("the flight from the release at t = 0.831 s)") == "the flight from the release at 831 ms)"
