"""Robust optimal control (solve/robust.py, [optimisation.robust], `optimise --robust`).

A small fast case (coarse mesh, small perturbations): the robust NLP converges, every scenario
re-simulated by the forward integrator with its perturbed profile (the time shift included)
reproduces its scenario's height and keeps every limit; the combined derivatives assembled from
the scenarios' SX derivatives agree with CasADi's own MX derivatives of the same NLP; the
solution.json block and the CLI flag; the validation errors.
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from matplotlib.figure import Figure

import vaultopt
from vaultopt.cli import main
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem import ProblemError, load_problem, problem_from_dict
from vaultopt.problem.types import Robust
from vaultopt.reporting.compare import compare_markdown, compare_text, comparison_table
from vaultopt.reporting.report import report_html, robustness_cases
from vaultopt.reporting.runs import load_run, load_runs
from vaultopt.solve import robust as rb
from vaultopt.solve import workflows as wf
from vaultopt.solve.optimise import Run, optimise

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
#: the small fast case: the nominal vault and the profile 5 ms earlier and later (3 scenarios)
SMALL = {"torque_scale": 0.0, "time_shift": 0.005}
#: the 9 scenarios of two joints, small perturbations (slow)
NINE = {"torque_scale": 0.01, "time_shift": 0.005}


def _small(robust=SMALL, mesh=8, refinements=0):
    d = load_problem(REF).to_dict()
    d["optimisation"].update(mesh_intervals=mesh, max_refinements=refinements,
                             time_limit=900.0)
    d["optimisation"]["robust"] = dict(robust)
    return problem_from_dict(d)


@pytest.fixture(scope="module")
def small():
    """The small case (solved straight from the plain optimum; one continuation step, x 1/2,
    instead of three should that fail: test time)."""
    p = _small()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rb, "CONTINUATION", (0.5,))
        return p, rb.optimise_robust(p)


# ============================================================================ settings
@pytest.mark.parametrize("bad, words", [
    ({"torque_scale": -0.1}, "optimisation.robust.torque_scale: must be >= 0"),
    ({"torque_scale": 0.6}, "optimisation.robust.torque_scale: must be < 0.5"),
    ({"time_shift": 0.3}, "optimisation.robust.time_shift: must be <= 0.2"),
    ({"time_shift": 0.0005}, "optimisation.robust.time_shift: must be 0 or at least 0.001 s"),
    ({"objective": "best"}, "optimisation.robust.objective: must be one of 'worst', 'mean'"),
    ({"torque_scale": 0, "time_shift": 0}, "optimisation.robust: every perturbation"),
    ({"torque_scal": 0.05}, "optimisation.robust.torque_scal: unknown key (did you mean "
                            "'torque_scale'?)"),
    ({"speed_shift": "fast"}, "optimisation.robust.speed_shift: must be a number"),
])
def test_robust_settings_are_validated(bad, words):
    d = load_problem(REF).to_dict()
    d["optimisation"]["robust"] = bad
    with pytest.raises(ProblemError) as e:
        problem_from_dict(d, "x.toml")
    assert str(e.value).startswith("x.toml: ") and words in str(e.value)


def test_robust_settings_round_trip():
    d = load_problem(REF).to_dict()
    d["optimisation"]["robust"] = {"torque_scale": 0.03, "objective": "mean"}
    p = problem_from_dict(d)
    assert p.optimisation.robust == Robust(torque_scale=0.03, objective="mean")
    assert problem_from_dict(p.to_dict()) == p
    assert "[optimisation.robust]" in p.to_toml()
    assert load_problem(REF).optimisation.robust is None


def test_shipped_robust_problem_has_the_defaults():
    p = load_problem(ROOT / "problems" / "reijne2016-robust.toml")
    assert p.optimisation.robust == Robust()


# ============================================================================ scenarios
def test_default_scenarios_are_the_reports_robustness_cases():
    """1 + 6 + 2 = 9 scenarios for two joints, the same cases (names and perturbed profiles)
    as the report's robustness table."""
    p = load_problem(REF)
    scs = rb.scenarios(Robust(), wf.model_for(p).joint_names)
    assert len(scs) == 9 and scs[0].case == "nominal"
    cases = robustness_cases(p.torques)
    assert [s.case for s in scs[1:]] == [c["case"] for c in cases]
    for s, c in zip(scs[1:], cases):
        assert rb.perturbed_profile(p.torques, s) == c["profile"]
    more = rb.scenarios(Robust(stiffness_scale=0.1, speed_shift=0.2), ["wrist", "shoulder"])
    assert len(more) == 13 and more[-1].case == "speed +0.2 m/s"


def test_perturbed_takeoff_and_pole():
    p = load_problem(REF)
    sc = rb.Scenario("s", "", (1.0, 1.0), stiffness_factor=1.1, speed_shift=-0.3)
    x0 = p.takeoff_state
    nq = len(x0) // 2
    x1 = rb.perturbed_takeoff(x0, nq, sc)
    assert np.hypot(x1[nq], x1[nq + 1]) == pytest.approx(np.hypot(x0[nq], x0[nq + 1]) - 0.3)
    assert np.arctan2(x1[nq + 1], -x1[nq]) == pytest.approx(np.arctan2(x0[nq + 1], -x0[nq]))
    assert rb.perturbed_pole(p.pole, sc).stiffness == pytest.approx(1.1 * p.pole.stiffness)


def test_layout_puts_the_mesh_on_the_shifted_knots():
    """The scenario's mesh points are the shifted knots in (0, T) and its release; the torque
    of the shifted profile is linear between them (no knot inside an interval)."""
    h = 0.08
    for shift in (-0.05, -0.02, 0.0, 0.02):
        lay = rb._layout(h, shift, 0.93)
        pts = lay.points(h, shift, 0.93)
        knots = np.arange(20) * h + shift
        inside = knots[(knots > 1e-9) & (knots < 0.93)]
        assert np.allclose(np.sort(pts[1:-1]), inside)
        assert np.all(np.diff(pts) >= rb.EPS)


# ============================================================================ the NLP
def test_combined_derivatives_match_casadi():
    """The Jacobian and the Hessian of the Lagrangian assembled from each signature's SX
    derivatives (block diagonal) and the links' agree with CasADi's MX derivatives of the
    whole NLP, at a start point and random multipliers (4 scenarios: every kind of link and
    both signatures)."""
    p = _small(NINE, mesh=3, refinements=0)
    run = Run(p, None, 300, 200)
    scs = rb.scenarios(p.optimisation.robust, wf.model_for(p).joint_names)
    # every kind of link: the nominal, a scaled joint, the earlier and the later profile
    scs = [scs[0], scs[1], scs[-2], scs[-1]]
    plain = optimise(p, diagnose=False)
    h = plain.T / 2.5
    prof = TorqueProfile(np.arange(5) * h, rb._resample(plain.profile, h, 5))
    g = rb._guesses(run, p, scs, prof, plain.T, plain.sim.columns)
    nlp, w0 = rb._build(run, p, scs, prof, h, g)
    _, d = nlp.derivatives()
    rng = np.random.default_rng(1)
    lam = rng.normal(size=nlp._ng)
    J = np.asarray(d["jac_g"](w0, [])[1].full())
    Jref = ca.Function("j", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])(w0).full()
    assert np.max(np.abs(J - Jref)) <= 1e-8 * max(1.0, np.max(np.abs(Jref)))
    H = np.asarray(d["hess_lag"](w0, [], 0.7, lam).full())
    L = 0.7 * nlp.J + ca.dot(ca.DM(lam), nlp.g)
    Href = np.triu(ca.Function("h", [nlp.w], [ca.hessian(L, nlp.w)[0]])(w0).full())
    assert np.max(np.abs(H - Href)) <= 1e-7 * max(1.0, np.max(np.abs(Href)))
    # a second NLP of the same problem with other torque scales (a continuation step) reuses
    # the signatures (their derivatives are generated once); another pole does not
    assert len(nlp.sigs) == 2
    half = rb.scenarios(rb.scaled_robust(p.optimisation.robust, 0.5),
                        wf.model_for(p).joint_names)
    half = [half[0], half[1], half[-2], half[-1]]
    nlp2, _ = rb._build(run, p, half, prof, h, g)
    assert {k: v for k, v in nlp2.sigs.items()} == nlp.sigs
    assert all(a is b for a, b in zip(nlp2.trs, nlp.trs))
    stiff = rb.Scenario("B -5%", "", (1.0, 1.0), stiffness_factor=0.95)
    assert rb._signature(p, 4, stiff, False) is not rb._signature(p, 4, scs[0], False)
    assert rb._signature(p, 4, scs[1], False) is rb._signature(p, 4, scs[0], False)


def _check_scenarios(res, n):
    """Every scenario of a converged robust optimum, re-simulated with its perturbed profile
    (the time shift included), releasing at its own T_k, reproduces its height within 1 cm;
    verified means valid within every limit and that agreement."""
    b = res.robust
    assert res.stats["solved"] in ("direct", "recovered") and b["n_scenarios"] == n
    assert b["history"][-1]["status"] == "Solve_Succeeded"
    for e in b["scenarios"]:
        assert abs(e["peak_height_m"] - e["resimulated_peak_height_m"]) <= 0.01, e["case"]
        assert e["verified"] == bool(e["valid"] and e["difference_m"] <= 0.01)
        assert e["valid"] == (e["outcome"] == "valid" and e["limits_broken"] == [])
    hs = [e["resimulated_peak_height_m"] for e in b["scenarios"]]
    assert b["worst_height_m"] == min(hs) and b["nominal_height_m"] == hs[0]
    assert b["worst_case"] == b["scenarios"][int(np.argmin(hs))]["case"]
    # the NLP's worst case is the epigraph variable's: no scenario lower than the worst
    assert b["nlp_worst_height_m"] == pytest.approx(min(e["peak_height_m"]
                                                        for e in b["scenarios"]), abs=1e-6)
    # the nominal scenario is the result: the shared profile, re-simulated
    assert res.resimulated_peak_height_m == pytest.approx(hs[0])
    assert len(b["plain"]["scenarios"]) == n
    # the plain optimum's nominal scenario is its verified vault: released at its own T
    pn = b["plain"]["scenarios"][0]
    assert pn["case"] == "nominal" and pn["release_time_s"] == b["plain"]["release_time_s"]
    assert pn["resimulated_peak_height_m"] == b["plain"]["resimulated_peak_height_m"]
    assert b["verified"] == (all(e["verified"] for e in b["scenarios"]))


def test_small_robust_optimum_scenario_by_scenario(small):
    p, res = small
    _check_scenarios(res, 3)
    # measured (mesh 8, one knot-grid solve of 51 iterations, 24 s in all under load): every
    # scenario valid and verified
    assert res.converged and res.stats["verified"] and res.robust["all_valid"], res.message
    assert [e["case"] for e in res.robust["scenarios"]] == ["nominal", "shift -5 ms",
                                                            "shift +5 ms"]
    # solved straight from the plain optimum's scenario re-simulations: no continuation
    d = res.robust["direct"]
    assert d["converged"] and d["status"] == "Solve_Succeeded" and d["iterations"] > 0
    assert res.robust["continuation"] == []
    assert res.stats["solves"][1]["what"] == "robust, straight from the plain optimum"


def test_continuation_when_the_direct_solve_fails(monkeypatch):
    """When the full set straight from the plain optimum does not converge (here: one
    iteration allowed), the continuation runs from the same start (x 1/2, its solution
    re-simulated) and the full set from its solution; the attempt is recorded and its
    iteration cap is no cap of the run. (Mesh 5 for test time: the mechanism, not the
    verification, which the mesh-8 case checks; on mesh 5 the re-simulations differ by
    5-10 mm and break a limit.)"""
    p = _small(mesh=5)
    monkeypatch.setattr(rb, "CONTINUATION", (0.5,))
    monkeypatch.setattr(rb, "DIRECT_ITER", 1)
    res = rb.optimise_robust(p)
    b = res.robust
    assert b["direct"] == {"status": "Maximum_Iterations_Exceeded", "iterations": 1,
                           "converged": False}
    (c,) = b["continuation"]
    assert c["fraction"] == 0.5 and c["status"] == "Solve_Succeeded"
    assert c["worst_case"] in ("shift -2.5 ms", "shift +2.5 ms", "nominal")
    assert c["worst_resimulated_m"] >= b["worst_height_m"] - 0.01
    whats = [s["what"] for s in res.stats["solves"]]
    assert whats[1:4] == ["robust, straight from the plain optimum",
                          "robust, perturbations x 0.5", "robust"]
    assert res.stats["cap"] is None and res.stats["max_iter"] == p.optimisation.max_iter
    assert b["history"][0]["status"] == "Solve_Succeeded" and len(b["scenarios"]) == 3


def test_scaled_robust_and_words():
    r = rb.scaled_robust(Robust(), 0.5)
    assert r.torque_scale == pytest.approx(0.025) and r.time_shift == pytest.approx(0.01)
    assert rb._settings_words(r) == "torques -/+2.5 %, the profile -/+10 ms"
    names = ["wrist", "shoulder"]
    assert [s.case for s in rb.scenarios(r, names)][-1] == "shift +10 ms"


@pytest.mark.slow
def test_nine_scenarios_small_perturbations():
    """The 9 scenarios of two joints (torques -/+1 %, the profile -/+5 ms), mesh 6."""
    res = rb.optimise_robust(_small(NINE))
    _check_scenarios(res, 9)


def test_time_shifted_scenario_uses_exactly_the_shifted_profile(small):
    """The "later" scenario's collocation torques are the shared profile 5 ms later, held at
    its first value before: the same TorqueProfile the simulator gets."""
    p, res = small
    b = res.robust
    later = next(e for e in b["scenarios"] if e["case"] == "shift +5 ms")
    assert later["time_shift_s"] == 0.005
    prof = rb.perturbed_profile(res.profile, rb.Scenario("x", "", (1.0, 1.0), shift=0.005))
    t = np.linspace(0, 0.2, 41)
    assert np.allclose(prof.value(t[t <= 0.005]), res.profile.M[0])
    assert np.allclose(prof.value(t + 0.005), res.profile.value(t))


def test_solution_json_and_cli(tmp_path, small, capsys):
    """`vaultopt optimise --robust` writes the robust block (keys documented in
    docs/results-format.md) and prints the scenarios beside the plain optimum's."""
    p, res = small
    out = tmp_path / "r"
    vaultopt.write_optimisation(p, res, out, argv=["test"])
    sol = json.loads((out / "solution.json").read_text())
    blk = sol["robust"]
    doc = (ROOT / "docs" / "results-format.md").read_text()
    keys = set(blk) | set(blk["scenarios"][0]) | set(blk["plain"]) | set(blk["knots"])
    keys |= set(blk["settings"]) | set(blk["history"][0])
    missing = sorted(k for k in keys if f"`{k}`" not in doc)
    assert missing == []
    # compare shows the robust optimum beside the plain one, scenario by scenario
    runs = load_runs([str(out)], labels=["robust"])
    text = compare_text(runs)
    assert "robust optimum (worst over 3 scenarios) against the plain optimum" in text
    for e in blk["scenarios"]:
        assert f"{e['resimulated_peak_height_m']:.3f}" in text and e["case"] in text
    md = compare_markdown(runs, comparison_table(runs))
    assert "## robust: robust against plain optimum" in md
    # the CLI flag: a problem without [optimisation.robust] and --robust gets the defaults (a
    # tiny mesh and a short time limit: the result may be the closest profile found so far)
    d = load_problem(REF).to_dict()
    d["optimisation"].update(mesh_intervals=3, max_refinements=0)
    prob = tmp_path / "tiny.toml"
    prob.write_text(problem_from_dict(d).to_toml())
    code = main(["optimise", str(prob), "--robust", "--quiet", "--time-limit", "15",
                 "--out", str(tmp_path / "c")])
    text = capsys.readouterr().out
    assert "robust optimum (worst over 9 scenarios)" in text and "plain optimum:" in text
    assert "shift +20 ms" in text
    sol = json.loads((tmp_path / "c" / "solution.json").read_text())
    assert sol["robust"]["n_scenarios"] == 9 and sol["solver"]["robust"] is True
    assert sol["robust"]["settings"] == {"torque_scale": 0.05, "time_shift_s": 0.02,
                                         "stiffness_scale": 0.0, "speed_shift_mps": 0.0}
    assert code == (0 if sol["converged"] else 1)


def test_no_power_split_variable_is_free():
    """Every split variable of the joint powers (P+ and P- at the collocation, mesh and
    between points) carries the small split cost, so none is a free direction of the NLP (a
    split at the last mesh point of a Radau mesh, unused by the work rule, was one: Ipopt
    stepped along it to 1e8 W and the robust NLP took 1176 iterations)."""
    from vaultopt.solve.collocation import Transcription
    p = _small(mesh=4)
    for scheme in ("radau", "legendre"):
        d = p.to_dict()
        d["optimisation"]["scheme"] = scheme
        q = problem_from_dict(d)
        tr = Transcription(rb._spec(q, None))
        w = ca.DM.ones(tr.w.shape[0])
        grad = ca.Function("g", [tr.w, tr.p_sym], [ca.gradient(tr.J, tr.w)])(w, tr.p)
        grad = np.asarray(grad).ravel()
        off = 0
        for v in tr._vars:
            n = int(np.prod(v["shape"]))
            if v["name"].startswith(("P_pos", "P_neg")):
                assert np.all(np.abs(grad[off:off + n]) > 0), (scheme, v["name"])
            off += n
        assert off == tr.w.shape[0]


def test_report_headline_says_whether_the_profile_is_robust():
    """The report's verdict is the vault as planned; for a robust result the headline also says
    whether every scenario is valid, so that the closest profile of a failed robust solve
    (whose planned vault is valid) is not read as a robust technique."""
    seen = set()
    for name in ("reijne2016-robust", "reijne2016-robust-half", "reijne2016"):
        run = load_run(ROOT / "results" / name)
        html = report_html(run, [], None, [], defaultdict(Figure))
        rb_ = run.summary.get("robust")
        if rb_ is None:
            assert "robust:" not in html and "NOT robust" not in html
            continue
        n, ok = rb_["n_scenarios"], rb_["n_scenarios"] - len(rb_["invalid"])
        if rb_["all_valid"]:
            assert f"robust: all {n} scenarios valid" in html
        else:
            assert f"NOT robust: {ok} of {n} scenarios valid" in html
        seen.add(rb_["all_valid"])
    assert seen == {True, False}       # the shipped results have one of each
