"""Choosing the pole (issue 11): a pole described as bought (catalogue length, grip, flex test)
converted to the model's B and L against hand-computed numbers and an independent beam
solution, clear errors for inconsistent [pole] keys, and, when the given pole gives no valid
vault, the pole near it that does — suggested only when its own vault re-simulates valid with
every limit met at every instant (checked here again, independently of the optimiser)."""
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import vaultopt.solve.pole_choice as pc
from vaultopt.model.pole import PoleProperties
from vaultopt.model.pole_catalogue import (FLEX_LOAD_DEFAULT, LBF, PoleCatalogue, flex_stiffness,
                                           flex_stiffness_uncertainty, grip_length)
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.problem.validate import ProblemError
from vaultopt.solve.limits_check import VERIFY_REL, check_limits
from vaultopt.solve.pole_choice import (LENGTH_WINDOW, STIFFNESS_WINDOW, free_pole_problem,
                                        pole_window, wants_pole_choice)
from vaultopt.solve.workflows import simulate_problem

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"

# A 16 ft (4.88 m) pole held 0.31 m below its top (L = 4.57 m, the reference grip), flex 14.0 cm
# on a 4.40 m span under 50 lbf: B = 222.41 * 4.4^3 / (48 * 0.14) = 2819.3 N m^2, about 12 %
# stiffer than the reference pole; by hand: 4.4^3 = 85.184, 50 lbf = 222.411 N,
# 222.411 * 85.184 = 18945.9 N m^3, / (48 * 0.140 = 6.72 m) = 2819.3 N m^2.
CATALOGUE_POLE = """[pole]
catalogue_length = 4.88   # m (16 ft)
grip_below_top = 0.31     # m: top hand below the top of the pole
flex = 0.140              # m: flex number 14.0 (cm)
flex_span = 4.40          # m: between the supports of the flex test
weight_rating = 79.4      # kg (175 lb)
"""


def _ref_with_pole(pole: dict) -> dict:
    d = load_problem(REF).to_dict()
    d["pole"] = pole
    return d


# ---------------------------------------------------------------- the conversion, by hand
def test_flex_formula_against_hand_computed_numbers():
    assert FLEX_LOAD_DEFAULT == pytest.approx(222.411, abs=1e-3)
    assert 50 * LBF == FLEX_LOAD_DEFAULT
    assert flex_stiffness(222.411, 4.40, 0.140) == pytest.approx(2819.3, abs=0.1)
    assert flex_stiffness(222.411, 4.40, 0.175) == pytest.approx(2255.46, abs=0.05)
    # 100 N on a 2 m span deflecting 1 cm: 100 * 8 / (48 * 0.01) = 1666.67 N m^2
    assert flex_stiffness(100.0, 2.0, 0.01) == pytest.approx(1666.667, abs=1e-3)
    assert grip_length(4.88, 0.31) == pytest.approx(4.57, abs=1e-12)
    # sqrt((0.2 cm / 14 cm)^2 + (3 * 0.5 cm / 440 cm)^2) = sqrt(2.0408e-4 + 1.1622e-5) = 1.469 %
    assert flex_stiffness_uncertainty(4.40, 0.140) == pytest.approx(0.014687, abs=1e-5)


def test_flex_formula_against_an_independent_beam_solution():
    """The simply supported beam with a central load, integrated numerically (EI w'' = M(x),
    w(0) = w(S) = 0, by a finite-difference solve of the ODE) gives the same mid-span
    deflection as F S^3 / (48 EI)."""
    F, S, EI = 222.411, 4.40, 2600.0
    n = 2001
    x = np.linspace(0.0, S, n)
    h = x[1] - x[0]
    M = np.where(x <= S / 2, F * x / 2, F * (S - x) / 2)        # sagging moment
    A = (np.diag(-2.0 * np.ones(n - 2)) + np.diag(np.ones(n - 3), 1)
         + np.diag(np.ones(n - 3), -1)) / h ** 2
    w = np.linalg.solve(A, -M[1:-1] / EI)                        # w'' = -M/EI, w down positive
    delta = float(w[(n - 2) // 2])
    assert flex_stiffness(F, S, delta) == pytest.approx(EI, rel=1e-5)


def test_catalogue_pole_is_parsed_and_shown():
    p = problem_from_dict(_ref_with_pole(dict(catalogue_length=4.88, grip_below_top=0.31,
                                              flex=0.140, flex_span=4.40, weight_rating=79.4)))
    assert p.pole.length == pytest.approx(4.57, abs=1e-12)
    assert p.pole.stiffness == pytest.approx(2819.3, abs=0.1)
    c = p.pole_catalogue
    assert c.length_from == "catalogue" and c.stiffness_from == "flex test"
    assert c.flex_load == FLEX_LOAD_DEFAULT
    w = c.words()
    assert "4.88 m (16'0\") pole, top hand 0.31 m below its top -> grip length L = 4.570 m" in w
    assert "flex 14.0 cm over a 4.400 m span under 222.4 N -> B = F S³/(48 flex) = 2819 N m²" \
        in w and "± 1.5 %" in w and "weight rating 79.4 kg (175 lb; not used by the model)" in w
    assert PoleCatalogue.from_dict(c.to_dict()) == c
    # the converted pole round-trips as the model's pole (to_dict writes B and L)
    again = problem_from_dict(p.to_dict())
    assert again == p and again.pole_catalogue is None
    # a pole given directly has no catalogue entry
    assert load_problem(REF).pole_catalogue is None


@pytest.mark.parametrize("pole, key, words", [
    (dict(length=4.57, stiffness=2522.0, flex=0.14, flex_span=4.4), "pole.flex",
     "not allowed together with pole.stiffness"),
    (dict(length=4.57, flex=14.0, flex_span=4.4), "pole.flex", "the flex is in metres"),
    (dict(length=4.57, flex=0.14), "pole.flex_span", "required with pole.flex"),
    (dict(length=4.57, flex=0.0, flex_span=4.4), "pole.flex", "must be > 0"),
    (dict(length=4.57, flex=0.14, flex_span=-4.4), "pole.flex_span", "must be > 0"),
    (dict(length=4.57, flex=0.14, flex_span=4.4, flex_load=0), "pole.flex_load", "must be > 0"),
    (dict(length=4.57, stiffness=2522.0, flex_span=4.4), "pole.flex_span", "only with pole.flex"),
    (dict(length=4.57, weight_rating=70.0), "pole.stiffness",
     "a weight rating alone does not give the stiffness"),
    (dict(length=4.57), "pole.stiffness", "required key missing"),
    (dict(grip_below_top=0.3, stiffness=2522.0), "pole.grip_below_top",
     "needs pole.catalogue_length"),
    (dict(catalogue_length=4.88, stiffness=2522.0), "pole.grip_below_top", "required with"),
    (dict(catalogue_length=4.88, grip_below_top=0.3, length=4.5, stiffness=2522.0),
     "pole.grip_below_top", "not allowed together with pole.length"),
    (dict(catalogue_length=4.40, length=4.57, stiffness=2522.0), "pole.length",
     "longer than the pole"),
    (dict(catalogue_length=4.88, grip_below_top=4.88, stiffness=2522.0), "pole.grip_below_top",
     "not shorter than the pole"),
    (dict(catalogue_length=-4.88, grip_below_top=0.3, stiffness=2522.0),
     "pole.catalogue_length", "must be > 0"),
    (dict(catalogue_length=4.2, length=4.2, flex=0.14, flex_span=4.4), "pole.flex_span",
     "longer than the pole"),
])
def test_inconsistent_pole_keys_are_clear_errors(pole, key, words):
    with pytest.raises(ProblemError) as e:
        problem_from_dict(_ref_with_pole(pole), "x.toml")
    assert str(e.value).startswith(f"x.toml: {key}: "), str(e.value)
    assert words in str(e.value), str(e.value)


def test_window_and_free_problem():
    p = load_problem(REF)
    (b0, b1), (l0, l1) = pole_window(p)
    assert (b0, b1) == pytest.approx(((1 - STIFFNESS_WINDOW) * 2522, (1 + STIFFNESS_WINDOW) * 2522))
    assert l1 == pytest.approx(4.57 + LENGTH_WINDOW)
    assert l0 == pytest.approx(max(4.57 - LENGTH_WINDOW, p.takeoff_chord + 0.01))
    f = free_pole_problem(p)
    assert set(f.optimisation.free) == {"stiffness", "length"}
    assert f.optimisation.stiffness_bounds == pytest.approx((b0, b1))
    # the problem's own bounds are the window when it sets them
    d = p.to_dict()
    d.setdefault("optimisation", {}).update(stiffness_bounds=[2400.0, 2700.0],
                                            length_bounds=[4.4, 4.6])
    assert pole_window(problem_from_dict(d)) == ((2400.0, 2700.0), (4.4, 4.6))
    # a free pole is never searched again
    free = load_problem(ROOT / "problems" / "reijne2016-pole.toml")

    class Result:
        def __init__(self, valid=False, **stats):
            self.valid, self.stats = valid, stats
    assert not wants_pole_choice(free, Result()) and wants_pole_choice(p, Result())
    assert not wants_pole_choice(p, Result(True, verified=True))
    assert wants_pole_choice(p, Result(True, verified=False))       # a valid but unverified
    assert not wants_pole_choice(p, Result(cap="time"))              # a capped run: no second
    # ... unless the cap only cut the least-work diagnosis after a conclusive verdict
    proven = dict(stopped="no longer shrinking", meshes=[12, 24])
    assert wants_pole_choice(p, Result(cap="time", solved="infeasible", verdict=proven))
    assert not wants_pole_choice(p, Result(cap="time", solved="infeasible",
                                           verdict=dict(proven, stopped="time limit")))


# ------------------------------------------------- the whole command on a pole that fails
@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    """`vaultopt optimise` of the reference athlete on the catalogue pole above (B = 2819 N m^2,
    no valid vault: the athlete is not inverted at release, the peak beyond the bar) on a
    coarse mesh so that the verdict is quick (~25 s under load), then `vaultopt export`."""
    d = tmp_path_factory.mktemp("stiff")
    text = REF.read_text()
    i, j = text.index("[pole]"), text.index("[takeoff]")
    text = (text[:i] + CATALOGUE_POLE + "\n" + text[j:]
            + "\n[optimisation]\nmesh_intervals = 6\nverdict_max_mesh = 6\n")
    prob = d / "stiff.toml"
    prob.write_text(text)
    r = subprocess.run([sys.executable, "-m", "vaultopt", "optimise", str(prob), "--out",
                        str(d / "out"), "--quiet"], capture_output=True, text=True, cwd=ROOT)
    e = subprocess.run([sys.executable, "-m", "vaultopt", "export", str(d / "out"), "--out",
                        str(d / "export"), "--quiet", "--no-robustness", "--no-animation",
                        "--vector", "none"], capture_output=True, text=True, cwd=ROOT)
    return dict(dir=d, problem=load_problem(prob), run=r, export=e,
                sol=json.loads((d / "out" / "solution.json").read_text()))


def test_no_valid_vault_with_this_pole_says_which_pole_works(stiff):
    r, sol = stiff["run"], stiff["sol"]
    assert r.returncode == 1, r.stderr
    assert "NO VALID VAULT" in r.stdout and sol["converged"] is False
    s = sol["pole_suggestion"]
    assert s["found"] and s["verified"] and s["outcome"] == "valid", s["text"]
    (b0, b1), (l0, l1) = s["stiffness_bounds_Nm2"], s["length_bounds_m"]
    tol = 1e-7                       # Ipopt's bound_relax_factor (1e-8): on a bound is in
    assert b0 * (1 - tol) <= s["stiffness_Nm2"] <= b1 * (1 + tol)
    assert l0 * (1 - tol) <= s["length_m"] <= l1 * (1 + tol)
    assert s["stiffness_Nm2"] < 0.97 * s["given_stiffness_Nm2"]       # a softer pole works
    line = next(x for x in r.stdout.splitlines() if x.startswith("pole choice"))
    m = re.search(r"a pole of B ≈ (\d+) N m² \([+-]\d+ %\), L ≈ (\d\.\d\d) m \([+-]\d+ cm\) "
                  r"\(flex (\d+\.\d) cm on the same 4.40 m span, top hand (\d\.\d\d) m below "
                  r"the top of the 4.88 m pole\) gives a valid vault of (\d\.\d\d) m", line)
    assert m, line
    assert float(m[1]) == pytest.approx(s["stiffness_Nm2"], abs=0.5)
    assert float(m[2]) == pytest.approx(s["length_m"], abs=0.005)
    # the pole found in catalogue terms, by hand: same span and load, same catalogue length
    assert float(m[3]) == pytest.approx(100 * 222.411 * 4.4 ** 3 / (48 * s["stiffness_Nm2"]),
                                        abs=0.05)
    assert float(m[4]) == pytest.approx(4.88 - s["length_m"], abs=0.005)
    assert float(m[5]) == pytest.approx(s["peak_height_m"], abs=0.005)
    # the conversion of the given pole in the summary and in solution.json
    assert ("pole as bought: 4.88 m (16'0\") pole, top hand 0.31 m below its top -> grip length "
            "L = 4.570 m; flex 14.0 cm") in r.stdout
    assert sol["pole_catalogue"]["stiffness_Nm2"] == pytest.approx(2819.3, abs=0.1)
    assert sol["pole_catalogue"]["flex_m"] == 0.14


def test_the_suggested_pole_re_simulates_valid_with_every_limit_met(stiff):
    """Independently of the optimiser's own check: the suggested pole, take-off and torques
    simulated again, released at the suggested release time, every limit checked at every
    instant (limits_check) — and the height is the one stated."""
    s, p = stiff["sol"]["pole_suggestion"], stiff["problem"]
    d = p.to_dict()
    d["pole"] = {"stiffness": s["stiffness_Nm2"], "length": s["length_m"]}
    x0 = s["takeoff_state"]
    nq = len(x0) // 2
    d["takeoff"].update(x=x0[0], y=x0[1], vx=x0[nq], vy=x0[nq + 1])
    assert d["takeoff"]["y"] == pytest.approx(p.takeoff.y)      # the hands keep their height
    tq = s["torques"]
    d["torques"] = {"time": tq["time_s"], "M1": tq["M1_Nm"], "M2": tq["M2_Nm"]}
    T = s["release_time_s"]
    d.setdefault("simulation", {}).update(release_time=T, t_max=max(2.5, 1.5 * T))
    q = problem_from_dict(d)
    sim = simulate_problem(q)
    assert sim.outcome == "valid", sim.reason
    prof = TorqueProfile(np.asarray(tq["time_s"]), np.column_stack([tq["M1_Nm"], tq["M2_Nm"]]))
    assert check_limits(q, sim, torques=prof, rel=VERIFY_REL) == []
    assert sim.summary["peak_height_m"] == pytest.approx(s["peak_height_m"], abs=1e-3)
    assert math.isfinite(sim.summary["peak_height_m"])


def test_suggestion_and_catalogue_keys_are_documented_and_in_the_report(stiff):
    doc = (ROOT / "docs" / "results-format.md").read_text()
    sol = stiff["sol"]
    keys = {"pole_suggestion", "pole_catalogue", *sol["pole_suggestion"],
            *sol["pole_catalogue"]}
    assert sorted(k for k in keys if f"`{k}`" not in doc) == []
    e = stiff["export"]
    assert e.returncode == 0, e.stderr
    html = (stiff["dir"] / "export" / "report.html").read_text()
    assert "Which pole would work:" in html and "gives a valid vault of" in html
    assert "Pole as bought:" in html and "B = F S³/(48 flex) = 2819 N m²" in html


def test_simulate_shows_the_conversion(tmp_path):
    text = REF.read_text()
    i, j = text.index("[pole]"), text.index("[takeoff]")
    prob = tmp_path / "cat.toml"
    prob.write_text(text[:i] + CATALOGUE_POLE + "\n" + text[j:])
    r = subprocess.run([sys.executable, "-m", "vaultopt", "simulate", str(prob), "--out",
                        str(tmp_path / "sim")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("pole as bought: 4.88 m (16'0\") pole"), r.stdout
    summ = json.loads((tmp_path / "sim" / "summary.json").read_text())
    c = summ["pole_catalogue"]
    assert c["stiffness_Nm2"] == summ["pole"]["stiffness_Nm2"] == pytest.approx(2819.3, abs=0.1)
    assert c["length_m"] == summ["pole"]["length_m"] == pytest.approx(4.57)
    assert c["flex_load_N"] == pytest.approx(222.411, abs=1e-3) and c["weight_rating_kg"] == 79.4


def _fake_result(valid, verified, solved="direct", B=2600.0, L=4.40, h=6.6):
    """What suggest_pole reads of an OptimiseResult (the free-pole solve replaced)."""
    sim = SimpleNamespace(outcome="valid" if valid else "thrown_back", summary={"peak_x_m": -0.1})
    return SimpleNamespace(valid=valid, stats={"verified": verified, "solved": solved},
                           pole=PoleProperties(B, L), resimulated_peak_height_m=h, sim=sim,
                           x0=np.zeros(8), status="x", T=0.9, message="m",
                           profile=TorqueProfile(np.array([0.0, 1.0]), np.zeros((2, 2))))


@pytest.mark.parametrize("valid, verified, solved, found, words", [
    (True, True, "direct", True, "a pole of B ≈ 2600 N m² (+3 %), L ≈ 4.40 m (-17 cm)"),
    (True, False, "direct", False, "(not verified by the re-simulation"),
    (False, False, "infeasible", False, "(no vault meets every limit"),
])
def test_a_pole_is_suggested_only_when_its_vault_is_verified(monkeypatch, valid, verified,
                                                             solved, found, words):
    seen = {}

    def fake(problem, **kw):
        seen["problem"] = problem
        return _fake_result(valid, verified, solved)
    monkeypatch.setattr(pc, "optimise", fake)
    s = pc.suggest_pole(load_problem(REF))
    assert s["found"] is found and words in s["text"], s["text"]
    if not found:
        assert s["text"].startswith("no pole within B 2018-3026 N m², L 4.28-4.87 m gives a "
                                    "verified valid vault either"), s["text"]
    assert set(seen["problem"].optimisation.free) == {"stiffness", "length"}


def test_a_pole_on_the_edge_of_the_window_is_said_to_be(monkeypatch):
    monkeypatch.setattr(pc, "optimise", lambda p, **kw: _fake_result(True, True, B=3026.4))
    s = pc.suggest_pole(load_problem(REF))
    assert s["at_edge"] == ["stiffness"] and "a pole beyond it may do better" in s["text"]


def test_a_grip_above_the_catalogue_pole_top_is_said_so(monkeypatch):
    d = _ref_with_pole(dict(catalogue_length=4.60, length=4.57, flex=0.140, flex_span=4.40))
    monkeypatch.setattr(pc, "optimise", lambda p, **kw: _fake_result(True, True, L=4.70))
    s = pc.suggest_pole(problem_from_dict(d))
    assert s["grip_below_top_m"] is None
    assert "a pole longer than the 4.60 m one: the grip lies 0.10 m above its top" in s["text"]
    assert "flex " in s["text"] and s["flex_m"] == pytest.approx(222.411 * 4.4 ** 3 / (48 * 2600))
