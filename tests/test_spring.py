"""The pole with a spring at the bottom (thesis ch. 7, eq. 7.1-7.9), verified independently.

The reference is the shooting solution of the elastica ODE in tests/reference_elastica.py (no
code shared with vaultopt) for the bending part alone, combined with the spring's force balance
solved here by bracketing (scipy brentq): the elastica chord l_e is the one at which

    l = l_e + l0 - Rn(l_e) / K  (- Rn L_b / EA with an axial compliance)     (eq. 7.1, 7.6, 7.9)

Then vaultopt's closed-form solve (the implicit residuals of the NLP and the simulator) must give
the same normal force, energy (bending + Rn^2 / 2K), top tangent and spring length to 1e-8.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

from vaultopt.model.pole import PoleProperties, PoleSolver, Spring

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import reference_elastica as ref  # noqa: E402

B, L, K, L0 = 2522.0, 4.57, 2100.0, 1.0
TOL = 1e-8


def _reference(chord, M, Lb, l0, K_, EA=None, near=None):
    """(l_e, reference solution) from the force balance of the spring, by brentq in l_e on a
    bracket with a sign change (around ``near`` if given: only where to look, the root and
    the bracket's sign change are the reference's own)."""
    def f(le):
        r = ref.solve(le, M, B, Lb)
        if not r.compressive:
            return float("nan")
        return le + l0 - r.normal_force / K_ - (r.normal_force * Lb / EA if EA else 0.0) - chord

    a, b = (0.5 * Lb, 0.9995 * Lb) if near is None else (near * (1 - 2e-3),
                                                         min(near * (1 + 2e-3), 0.9999 * Lb))
    fa, fb = f(a), f(b)
    assert np.isfinite(fa) and np.isfinite(fb) and fa < 0.0 < fb, (a, b, fa, fb)
    le = brentq(f, a, b, xtol=1e-14, rtol=1e-15)
    return le, ref.solve(le, M, B, Lb)


CASES = [("inserted", 3.8, 100.0), ("inserted", 3.5, 300.0), ("inserted", 3.2, 0.0),
         ("inserted", 3.0, -100.0), ("added", 4.17, 0.0), ("added", 3.8, 300.0),
         ("added", 3.5, -100.0)]


@pytest.mark.parametrize("placement,chord,M", CASES)
def test_spring_against_independent_solution(placement, chord, M):
    pole = PoleProperties(B, L, None, Spring(K, L0, placement))
    Lb = pole.bending_length
    assert Lb == pytest.approx(L - L0 if placement == "inserted" else L)
    s = PoleSolver(pole).solve(chord, M)
    assert s.ok, s.message
    le, r = _reference(chord, M, Lb, L0, K, near=s.chord_elastica)
    assert r.compressive
    assert abs(s.chord_elastica / le - 1.0) < TOL
    assert abs(s.normal_force / r.normal_force - 1.0) < TOL
    U_ref = r.strain_energy + r.normal_force ** 2 / (2.0 * K)
    assert abs(s.strain_energy / U_ref - 1.0) < TOL
    assert abs(s.spring_energy / (r.normal_force ** 2 / (2 * K)) - 1.0) < TOL
    assert s.spring_length == pytest.approx(L0 - r.normal_force / K, abs=TOL)
    assert s.top_tangent == pytest.approx(r.top_tangent, abs=TOL)
    assert s.max_bending_moment == pytest.approx(r.max_bending_moment, rel=TOL)
    # the shape: the bending part starts at the top of the spring and ends at the hands
    pr = PoleSolver(pole).profile(s)
    assert pr["xi"][0] == pytest.approx(s.spring_length, abs=1e-12)
    assert pr["xi"][-1] == pytest.approx(chord, abs=1e-9)
    assert pr["s"][-1] == pytest.approx(Lb)


def test_spring_with_axial_compliance():
    """Spring and EA in series: l = l_e - Rn L_b/EA + l0 - Rn/K."""
    EA = 2e5
    pole = PoleProperties(B, L, EA, Spring(K, L0, "added"))
    s = PoleSolver(pole).solve(3.8, 200.0)
    assert s.ok
    le, r = _reference(3.8, 200.0, L, L0, K, EA, near=s.chord_elastica)
    assert abs(s.normal_force / r.normal_force - 1.0) < TOL
    U_ref = r.strain_energy + r.normal_force ** 2 * (1 / (2 * K) + L / (2 * EA))
    assert abs(s.strain_energy / U_ref - 1.0) < TOL


@pytest.mark.parametrize("placement,chord,M", [("inserted", 3.5, 300.0), ("added", 3.8, -100.0)])
def test_spring_virtual_work(placement, chord, M):
    """The pole and spring together are conservative: at fixed M, dU = -Rn dl - M dpsi_top."""
    pole = PoleSolver(PoleProperties(B, L, None, Spring(K, L0, placement)))
    h = 1e-5
    a, b, s = pole.solve(chord + h, M), pole.solve(chord - h, M), pole.solve(chord, M)
    assert a.ok and b.ok and s.ok
    dU = (a.strain_energy - b.strain_energy) / (2 * h)
    dpsi = (a.top_tangent - b.top_tangent) / (2 * h)
    assert dU == pytest.approx(-s.normal_force - M * dpsi, rel=1e-7)


def test_stiff_short_spring_is_the_plain_pole():
    """Limit case: a very stiff added spring of tiny length is the plain pole."""
    plain = PoleSolver(PoleProperties(B, L)).solve(0.9 * L, 200.0)
    sp = PoleSolver(PoleProperties(B, L, None, Spring(1e12, 1e-9, "added"))).solve(0.9 * L,
                                                                                    200.0)
    assert sp.ok
    assert sp.normal_force == pytest.approx(plain.normal_force, rel=1e-8)
    assert sp.strain_energy == pytest.approx(plain.strain_energy, rel=1e-8)


def test_straight_pole_below_buckling_is_reported():
    """Inserted spring at the thesis's take-off chord with no end moment: the spring alone
    would shorten (Rn = K (L - l) = 840 N < the 3.57 m part's Euler load 1953 N), a straight
    pole the elastica cannot represent -- reported, not answered."""
    pole = PoleProperties(B, L, None, Spring(K, L0, "inserted"))
    assert pole.euler_load == pytest.approx(math.pi ** 2 * B / 3.57 ** 2)
    s = PoleSolver(pole).solve(4.17, 0.0)
    assert not s.ok and "straight" in s.message


# ----------------------------------------------------------------------------- problem files
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
INSERTED = os.path.join(ROOT, "problems", "reijne2016-spring-inserted.toml")
ADDED = os.path.join(ROOT, "problems", "reijne2016-spring-added.toml")


def _with_spring(**spring):
    import vaultopt
    d = vaultopt.load_problem(ADDED).to_dict()
    d["pole"]["spring"].update(spring)
    return d


@pytest.mark.parametrize("change,key,fragment", [
    (dict(stiffness=-5.0), "pole.spring.stiffness", "must be > 0"),
    (dict(length=0.0), "pole.spring.length", "must be > 0"),
    (dict(placement="middle"), "pole.spring.placement", "'inserted', 'added'"),
    (dict(min_length=1.5), "pole.spring.min_length", "must be < pole.spring.length"),
    (dict(min_length=-0.1), "pole.spring.min_length", "must be >= 0"),
    (dict(placement="inserted", length=5.0), "pole.spring.length", "shorter than the pole"),
    (dict(damping=3.0), "pole.spring.damping", "unknown key"),
])
def test_spring_validation_errors(change, key, fragment):
    import vaultopt
    from vaultopt.problem import ProblemError
    with pytest.raises(ProblemError) as e:
        vaultopt.problem_from_dict(_with_spring(**change), "p.toml")
    msg = str(e.value)
    assert msg.startswith(f"p.toml: {key}:") and fragment in msg, msg


def test_spring_stiffness_required_and_free_needs_a_spring():
    import vaultopt
    from vaultopt.problem import ProblemError
    d = _with_spring()
    del d["pole"]["spring"]["stiffness"]
    with pytest.raises(ProblemError, match=r"pole\.spring\.stiffness"):
        vaultopt.problem_from_dict(d, "p.toml")
    d = vaultopt.load_problem(os.path.join(ROOT, "problems", "reijne2016.toml")).to_dict()
    d["optimisation"].update(free=["spring.stiffness"], spring_stiffness_bounds=[1e3, 1e4])
    with pytest.raises(ProblemError, match="no spring"):
        vaultopt.problem_from_dict(d, "p.toml")
    d = _with_spring()
    d["optimisation"].update(free=["spring.length"])
    with pytest.raises(ProblemError, match=r"optimisation\.spring_length_bounds: required"):
        vaultopt.problem_from_dict(d, "p.toml")


def test_spring_problem_round_trip_and_sweep_keys():
    import tomllib

    import vaultopt
    from vaultopt.problem.keys import get_key, set_keys
    p = vaultopt.load_problem(ADDED)
    assert p.pole.spring == Spring(2100.0, 1.0, "added", 0.0)
    assert p.pole.total_length == pytest.approx(5.57) and p.pole.bending_length == 4.57
    assert vaultopt.problem_from_dict(tomllib.loads(p.to_toml())) == p
    assert get_key(p, "pole.spring.stiffness") == 2100.0
    q = set_keys(p, {"pole.spring.stiffness": 3000.0, "pole.spring.length": 0.5})
    assert q.pole.spring.stiffness == 3000.0 and q.pole.spring.length == 0.5


# ----------------------------------------------------------------------------- the CLI
class _Out:
    def __init__(self, rc, out, err):
        self.returncode, self.stdout, self.stderr = rc, out, err


@pytest.fixture
def _run(capsys):
    """The command line in-process (vaultopt.cli.main): return code, stdout, stderr."""
    from vaultopt.cli import main

    def run(*args):
        rc = main([str(a) for a in args])
        o = capsys.readouterr()
        return _Out(rc, o.out, o.err)
    return run


def test_pole_command_with_spring_json(_run):
    base = ("pole", "--stiffness", B, "--length", L, "--chord", 3.8, "--moment", 300, "--json")
    plain = _run(*base)
    r = _run(*base, "--spring-stiffness", K, "--spring-length", L0, "--spring-placement",
             "added")
    assert r.returncode == 0, r.stderr
    import json
    d, d0 = json.loads(r.stdout), json.loads(plain.stdout)
    assert set(d0) <= set(d)                      # today's keys kept
    s = PoleSolver(PoleProperties(B, L, None, Spring(K, L0, "added"))).solve(3.8, 300.0)
    assert d["spring_length_m"] == pytest.approx(s.spring_length, rel=1e-12)
    assert d["strain_energy_J"] == pytest.approx(s.strain_energy, rel=1e-12)  # pole + spring
    assert d["spring_energy_J"] == pytest.approx(d["normal_force_N"] ** 2 / (2 * K))
    assert d["chord_ratio"] == pytest.approx(3.8 / (L + L0))
    r = _run("pole", "--stiffness", B, "--length", L, "--chord", 3.8, "--moment", 100,
             "--spring-stiffness", K, "--spring-length", L0)      # inserted by default
    assert r.returncode == 0 and "inserted (bending part 3.57 m" in r.stdout, r.stdout


@pytest.mark.parametrize("extra,fragment", [
    (("--spring-length", 1.0), "give both"),
    (("--spring-stiffness", -1, "--spring-length", 1.0), "--spring-stiffness: must be > 0"),
    (("--spring-stiffness", 2100, "--spring-length", 5.0), "shorter than the pole"),
    (("--spring-placement", "added"), "needs --spring-stiffness"),
])
def test_pole_command_spring_errors(_run, extra, fragment):
    r = _run("pole", "--stiffness", B, "--length", L, "--chord", 3.8, *extra)
    assert r.returncode == 2 and fragment in r.stderr and "Traceback" not in r.stderr, r.stderr


# ----------------------------------------------------------------------------- the vault
@pytest.fixture(scope="module")
def added_vault():
    import vaultopt
    return vaultopt.simulate(vaultopt.load_problem(ADDED))


def test_spring_vault_energy_balance(added_vault):
    """Kinetic + potential + pole + spring energy minus the joints' work is conserved along a
    vault with the spring (IDAS at 1e-10): the spring's forces derive from its energy."""
    sim = added_vault
    c, s = sim.columns, sim.summary
    assert sim.released or sim.outcome == "pole_past_vertical"
    assert c["time_s"][-1] > 0.5
    assert s["energy_balance_max_abs_J"] < 1e-4
    # the spring really works: compressed by 0.3-0.7 m, and its energy is in E_pole
    assert 0.3 < s["max_spring_compression_m"] < 0.8
    np.testing.assert_allclose(c["spring_energy_J"], c["Rn_N"] ** 2 / (2 * K), rtol=1e-12)
    np.testing.assert_allclose(c["spring_length_m"], L0 - c["Rn_N"] / K, rtol=1e-12)
    np.testing.assert_allclose(c["chord_ratio"], c["chord_m"] / (L + L0), rtol=1e-12)
    # every row is the pole solver's solution at the row's chord and moment
    pole = PoleSolver(PoleProperties(B, L, None, Spring(K, L0, "added")))
    for i in range(0, len(c["time_s"]), 40):
        sol = pole.solve(c["chord_m"][i], c["M1_Nm"][i])
        assert sol.ok and sol.normal_force == pytest.approx(c["Rn_N"][i], rel=1e-7)


def test_inserted_vault_bottoms_out_and_the_limit_says_so():
    """The thesis's inserted spring on the hand-tuned technique is compressed beyond its length
    (as the thesis saw, 7.3.1: "the spring completely compresses"); limits_check names it."""
    import vaultopt
    from vaultopt.solve.limits_check import check_limits
    p = vaultopt.load_problem(INSERTED)
    sim = vaultopt.simulate(p)
    assert sim.released
    assert sim.summary["energy_balance_max_abs_J"] < 1e-4
    assert sim.summary["min_spring_length_m"] < 0.0
    v = [x for x in check_limits(p, sim) if x.key == "spring.min_length"]
    assert len(v) == 1 and "spring length" in v[0].words and "below" in v[0].words


# ----------------------------------------------------------------------------- optimisation
def test_fast_optimise_with_a_free_spring():
    """A coarse optimisation with the spring's stiffness and length free: the optimum keeps
    them in their bounds, its re-simulation (with the chosen spring) agrees with the NLP, and
    the spring never shortens below its bottoming-out length at any instant."""
    import vaultopt
    from vaultopt.solve.limits_check import check_limits
    d = vaultopt.load_problem(os.path.join(ROOT, "problems",
                                           "reijne2016-spring-free.toml")).to_dict()
    d["optimisation"].update(mesh_intervals=8, max_refinements=0, time_limit=120.0,
                             spring_stiffness_bounds=[5000.0, 50000.0])
    p = vaultopt.problem_from_dict(d, "spring-free.toml")
    r = vaultopt.optimise(p)
    assert r.status == "Solve_Succeeded", r.message
    sp = r.pole.spring
    assert 5000.0 * (1 - 1e-6) <= sp.stiffness <= 50000.0 * (1 + 1e-6)   # Ipopt bound push
    assert 0.05 * (1 - 1e-6) <= sp.length <= 1.0 * (1 + 1e-6)
    assert sp.placement == "inserted"
    # 8 intervals, no refinement: measured 0.74 cm (17.8 cm on 12 intervals before the elastica
    # was held on its stable branch, docs/pole.md "The stable branch")
    assert abs(r.peak_height_m - r.resimulated_peak_height_m) < 0.02
    c = r.sim.columns
    assert np.min(c["spring_length_m"]) >= -1e-3
    np.testing.assert_allclose(c["spring_length_m"], sp.length - c["Rn_N"] / sp.stiffness,
                               rtol=1e-10, atol=1e-12)
    assert not [v for v in check_limits(p, r.sim, torques=r.profile, rel=0.01)
                if v.key in ("spring.min_length", "takeoff_pole_energy_max")]
    # the take-off energy limit of the problem file (the plain pole's 362.1 J) holds at t = 0
    assert p.limits.takeoff_pole_energy_max == 362.2
    assert c["E_pole_J"][0] <= 362.2 + 1e-4   # Ipopt's tolerance (block scale 1000 J)


def test_straight_bending_part_above_buckling_is_the_unstable_branch():
    """With a spring in series the elastica's equations also hold for the straight bending part
    above its buckling load (k = 0, p > pi: the spring alone sets the force), an unstable
    equilibrium. The state the NLP of reijne2016-spring-free jumped to in its last interval
    (mesh 12, before the branch condition; docs/pole.md "The stable branch"): its residuals
    vanish as the physical state's do at the same chord and moment, with 2.5 times the force,
    but det(dr/dz) is positive, where the physical branch (the solver's continuation) has it
    negative, as every state of the shipped vaults."""
    import casadi as ca
    from vaultopt.model import pole as P
    from vaultopt.solve.collocation import POLE_STABLE_MARGIN
    props = PoleProperties(2522.0, 4.57, None, Spring(70057.204277398, 0.06944267576602128,
                                                      "inserted", 0.0))
    chord, M = 4.524300000000173, -1.781692980527072
    ps = PoleSolver(props)
    par = ps.par(chord, M)
    z = ca.SX.sym("z", 3)
    det = ca.Function("det", [z], [ca.det(ca.jacobian(P.RESIDUAL_F(z, par), z))])
    straight = np.array([5.070796494488463, 0.0003347805494001453, 3.500000034816646])
    phys = ps.solve(chord, M)
    assert phys.ok and phys.z[1] > 0.05
    for zz in (straight, phys.z):
        assert np.max(np.abs(np.asarray(P.RESIDUAL_F(zz, par)))) < 1e-6
    rn = lambda zz: float(np.asarray(P.OUTPUTS_F(zz, par)).ravel()[P.OUTPUT_NAMES.index("Rn")])
    assert rn(straight) > 2.4 * rn(phys.z)
    assert float(det(straight)) > 0.05
    assert float(det(phys.z)) < -POLE_STABLE_MARGIN


def test_free_spring_optimum_is_reproduced_by_its_resimulation():
    """reijne2016-spring-free on its own mesh (12 intervals), first solve only: with the
    elastica held on its stable branch the NLP's height is the re-simulated one to the
    verification tolerance (before: 6.85 m against 6.63 m re-simulated on the shipped mesh,
    a spring force of 3200 N where the bent pole carries 1240 N)."""
    import vaultopt
    d = vaultopt.load_problem(os.path.join(ROOT, "problems",
                                           "reijne2016-spring-free.toml")).to_dict()
    d["optimisation"].update(max_refinements=0)
    p = vaultopt.problem_from_dict(d, "spring-free.toml")
    r = vaultopt.optimise(p)
    assert r.status == "Solve_Succeeded", r.message
    assert abs(r.peak_height_m - r.resimulated_peak_height_m) < 0.01


def test_the_branch_condition_is_a_spring_pole_block_only():
    """The NLP of a pole with a spring has the block det(dr/dz) <= -POLE_STABLE_MARGIN at every
    mesh and collocation point, kept in the feasibility phase; the plain pole's NLP has none
    (it cannot reach its straight state below chord 0.99 L: the reference NLP is unchanged)."""
    import vaultopt
    from vaultopt.solve.collocation import POLE_STABLE_MARGIN
    from vaultopt.solve.optimise import _Run
    sp = vaultopt.load_problem(os.path.join(ROOT, "problems", "reijne2016-spring-free.toml"))
    plain = vaultopt.load_problem(os.path.join(ROOT, "problems", "reijne2016.toml"))
    for elastic in (False, True):
        tr = _Run(sp, None, None, None).transcription(None, elastic=elastic)
        b = [x for x in tr._blocks if x.name == "pole_stable"]
        assert len(b) == 1 and b[0].size == tr.N * (tr.d + 1) + 1
        assert np.all(b[0].ub == -POLE_STABLE_MARGIN) and np.all(np.isneginf(b[0].lb))
        assert "slack_pole_stable" not in {n for n, _ in tr._slacks}
    tr = _Run(plain, None, None, None).transcription(None)
    assert not [x for x in tr._blocks if x.name == "pole_stable"]


def test_vault_without_a_pole_solution_at_takeoff_is_checked_and_worded():
    """The inserted spring with the plain pole's first wrist knot (-11 N m): no pole solution
    at t = 0 (straight pole). The every-instant check and its words handle the one-row vault
    (lost values break the limits, worded without a crash)."""
    import vaultopt
    from vaultopt.problem.keys import set_keys
    from vaultopt.solve.limits_check import check_limits
    p = set_keys(vaultopt.load_problem(INSERTED), {"torques.M1[0]": -11.0})
    sim = vaultopt.simulate(p)
    assert sim.outcome == "no_pole_solution" and "straight" in sim.reason
    words = [v.words for v in check_limits(p, sim, torques=p.torques)]
    assert any("nan" in w for w in words), words
