"""Fast repeated solves (issue 11): the NLP takes the problem's numbers as parameters, is built
once per structure and process, and a sweep builds its NLP once per worker (the compiled cache
of its derivative functions: tests/test_nlp_compiled.py). The reference optimum is the same as
with the numbers built in."""
import time

import numpy as np
import pytest

from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.problem.keys import set_keys
from vaultopt.solve import sweep as sw
from vaultopt.solve import workflows as wf
from vaultopt.solve.collocation import STRUCTURES, Transcription, structure_key
from vaultopt.solve.optimise import _spec, guess_from_trajectory, optimise

from test_optimise import REF

#: the reference optimum (problems/reijne2016.toml, mesh 12), the wrist torque at take-off
#: fixed to the profile's -11 N m (2026-12-24; 35 Ipopt iterations). With M1(0) free, the
#: parametrised NLP had reproduced the NLP with every number built in as a constant (branch
#: wt-fourseg, commit 3d5a8cc) to 1e-9 m: 6.609287992038806 m
REFERENCE_PEAK_M = 6.572534011709771


def tiny(**changes):
    """The reference problem on 3 intervals, with changes {section: {key: value}}."""
    d = load_problem(REF).to_dict()
    d["optimisation"]["mesh_intervals"] = 3
    for sec, kv in changes.items():
        d.setdefault(sec, {}).update(kv)
    return problem_from_dict(d, path=str(REF))


def _guess(tr, p):
    sim0 = wf.simulate_problem(p)
    return guess_from_trajectory(tr, sim0.columns, p.torques, float(sim0.release_time))


# every kind of number of parameter_values changed at once (an extensible pole: EA given)
CHANGED = dict(pole={"stiffness": 2700.0, "length": 4.45, "axial_stiffness": 4e6},
               takeoff={"vx": -8.4, "vy": 1.4, "x": 3.5, "dphi": 0.3},
               limits={"M1_max": 450.0, "M2_omega0": 30.0, "dM2_max": 9000.0,
                       "pole_force_max": 2500.0, "omega_max": 11.0, "beta_min": -0.6,
                       "work_fraction_max": 0.25, "release_body_min": 2.3, "bar_x_max": 0.4,
                       "theta_max": 3.0, "ground_clearance": 0.05},
               optimisation={"T_max": 1.4},
               simulation={"release_chord_ratio": 0.985},
               # the wrist torque at take-off (the profile's first M1)
               torques={"M1": [30.0] + list(load_problem(REF).torques.M[1:, 0])})


@pytest.mark.parametrize("free", [(), ("stiffness", "length", "speed", "angle")])
def test_reused_nlp_equals_one_built_with_the_numbers(free):
    """An NLP built for one problem and given another's numbers as parameters is the NLP built
    for the other: the same bounds, scales, constraint values and words at the same point, and
    the same key. (Free designs: their bounds and scales are parameters too.)"""
    opt = {"free": list(free), "stiffness_bounds": [2000.0, 3000.0],
           "length_bounds": [4.3, 5.0], "speed_bounds": [8.0, 9.5],
           "angle_bounds": [0.05, 0.25]} if free else {}
    a = tiny(pole={"axial_stiffness": 5e6}, optimisation=dict(opt))
    b = tiny(**{**CHANGED, "optimisation": {**CHANGED["optimisation"], **opt}})
    assert structure_key(_spec(a)) == structure_key(_spec(b))
    STRUCTURES.clear()
    n0 = STRUCTURES.builds
    tra = Transcription(_spec(a))
    reused = Transcription(_spec(b))
    assert STRUCTURES.builds == n0 + 1 and reused.nlp_source == "memory"
    fresh = Transcription(_spec(b), reuse=False)
    assert fresh.nlp_source == "built" and STRUCTURES.builds == n0 + 2
    for name in ("p", "lbw", "ubw", "lbg", "ubg", "_scale_w"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name), name)
    assert not np.array_equal(tra.lbg, reused.lbg) or not np.array_equal(tra.ubg, reused.ubg)
    w = _guess(fresh, b)
    w = w + np.random.default_rng(3).normal(scale=1e-3, size=w.size)
    np.testing.assert_allclose(np.asarray(reused.g_f(w)).ravel(),
                               np.asarray(fresh.g_f(w)).ravel(), rtol=1e-12, atol=1e-12)
    for x, y in zip(reused.report_f(w), fresh.report_f(w)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12)
    np.testing.assert_allclose(reused.x0_f(w), fresh.x0_f(w), rtol=1e-14)
    assert [bl.words for bl in reused._blocks] == [bl.words for bl in fresh._blocks]
    assert any("25%" in bl.words for bl in reused._blocks if bl.name == "work")
    # the other problem's numbers, not the first one's, are the parameters
    assert reused.p[0] == 2700.0 and tra.p[0] == 2522.0
    # the wrist torque at take-off is a parameter, and U[0, 0]'s bounds hold it
    i = fresh._offsets()["U"][0]
    for tr, prob, m1 in ((fresh, b, 30.0), (tra, a, -11.0)):
        assert prob.takeoff_wrist_torque == m1
        assert tr.lbw[i] == tr.ubw[i] == pytest.approx(m1 / prob.limits.M1_max, rel=1e-12)
        assert tr.lbw[i + 1] < tr.ubw[i + 1]                 # the shoulder's is free


def test_structure_key_names_the_shape():
    """Mesh, degree, objective, free designs and the athlete change the key; numbers do not."""
    k = structure_key(_spec(tiny(pole={"axial_stiffness": 5e6})))
    assert structure_key(_spec(tiny(**CHANGED))) == k
    # an inextensible pole (1/EA = 0) is another structure: its NLP has no axial terms
    assert structure_key(_spec(tiny())) != k
    k = structure_key(_spec(tiny()))
    for other in (tiny(optimisation={"mesh_intervals": 4}), tiny(optimisation={"degree": 2}),
                  tiny(optimisation={"free": ["stiffness"], "stiffness_bounds": [2e3, 3e3]}),
                  tiny(optimisation={"objective": "min_work", "target_height": 6.0})):
        assert structure_key(_spec(other)) != k
    d = tiny().to_dict()
    d["athlete"]["segments"][1]["mass"] = 55.0
    assert structure_key(_spec(problem_from_dict(d))) != k
    assert structure_key(_spec(tiny(), elastic=True)) != k
    # a uniform mesh given as fractions is the same structure as its interval count
    assert structure_key(_spec(tiny(), mesh=np.full(3, 1 / 3))) == k


def test_reference_optimum_unchanged_and_reused():
    """The parametrised NLP reproduces the reference optimum (6.573 m; see REFERENCE_PEAK_M)
    to 1e-6 m; a second optimise of the same structure with another pole reuses
    the built NLP and solver, and gives what a freshly built NLP gives from the same start."""
    p = load_problem(REF)
    STRUCTURES.clear()
    r = optimise(p)
    assert r.converged and r.stats["verified"], r.message
    assert abs(r.peak_height_m - REFERENCE_PEAK_M) < 1e-6, r.peak_height_m
    assert r.stats["solves"][0]["nlp"] == "built"
    n = STRUCTURES.builds
    q = set_keys(p, {"pole.stiffness": 2600.0})
    init = (r.sim.columns, r.profile, float(r.T))
    r2 = optimise(q, init=init)
    assert r2.converged and r2.stats["solves"][0]["nlp"] == "memory"
    assert STRUCTURES.builds == n
    # the same solve on an NLP built for q from scratch
    tr = Transcription(_spec(q), reuse=False)
    w0 = guess_from_trajectory(tr, *init)
    out = tr.solve(w0, max_iter=500, tol=q.optimisation.tol)
    assert out["success"]
    assert float(tr.report_f(out["w"])[0]) == pytest.approx(r2.stats["history"][0]
                                                            ["peak_height_m"], abs=1e-6)


def test_sweep_builds_its_nlp_once_per_worker(tmp_path):
    """Three re-optimised points in one worker process: the first mesh's NLP is built by the
    first point and reused by the others (counted from each solve's record)."""
    base = set_keys(load_problem(REF), {"optimisation.max_refinements": 0})
    solves = []

    def keep(pr, problem, row):
        solves.append(pr.result.stats["solves"])
        return row

    t = sw.run(base, {"pole.stiffness": [2472.0, 2522.0, 2572.0]}, technique="reoptimise",
               workers=1, on_result=keep)
    assert all(r["converged"] for r in t.rows), [r["missed"] for r in t.rows]
    first = [s[0]["nlp"] for s in solves]
    assert first.count("built") == 1 and first.count("memory") == 2, first
    builds = [x for s in solves for x in s if x["nlp"] == "built"]
    assert len(builds) == 1, solves


def test_deadline_stops_a_reused_solver():
    """The deadline (time limit) is kept by the iteration callback of the reused solver and
    reported as Ipopt's wall-time status; the next solve with the same solver runs again."""
    p = tiny()
    tr = Transcription(_spec(p))
    w0 = _guess(tr, p)
    out = tr.solve(w0, max_iter=20, deadline=time.perf_counter() - 1.0)
    assert not out["success"] and out["status"] == "Maximum_WallTime_Exceeded"
    assert out["iterations"] <= 1
    out = tr.solve(w0, max_iter=20)
    assert out["status"] != "Maximum_WallTime_Exceeded" and out["iterations"] > 1
    assert len(tr._solvers) == 1              # the same solver both times


def test_a_refined_mesh_reuses_the_nlp_of_its_interval_count():
    """The mesh's interval fractions are parameters: a refined (non-uniform) mesh of N
    intervals reuses the NLP built for N uniform intervals, and is the NLP built for it: the
    same bounds and constraint values, its interval lengths T times its fractions, its
    collocation points and the blocks' times on its own mesh (checked against the times
    computed here from the Radau points), and the same optimum from the same start."""
    STRUCTURES.clear()
    p = tiny()
    frac = np.array([0.2, 0.3, 0.5])
    Transcription(_spec(p))
    n = STRUCTURES.builds
    reused = Transcription(_spec(p, mesh=frac))
    assert reused.nlp_source == "memory" and STRUCTURES.builds == n
    fresh = Transcription(_spec(p, mesh=frac), reuse=False)
    for name in ("p", "lbw", "ubw", "lbg", "ubg", "_scale_w", "frac", "mesh_t", "t_col"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name), name)
    mesh_t = np.array([0.0, 0.2, 0.5, 1.0])
    np.testing.assert_allclose(reused.mesh_t, mesh_t, rtol=0, atol=1e-15)
    t_col = np.concatenate([mesh_t[i] + reused.tau[1:] * frac[i] for i in range(3)])
    np.testing.assert_allclose(reused.t_col, t_col, rtol=0, atol=1e-15)
    blocks = {b.name: b for b in reused._blocks}
    nx = reused.m.nx
    np.testing.assert_allclose(blocks["continuity"].times, np.repeat(mesh_t[1:], nx),
                               atol=1e-15)
    np.testing.assert_allclose(blocks["dynamics"].times, np.repeat(t_col, 2 * reused.m.nq),
                               atol=1e-15)
    w = _guess(reused, p)
    g = np.asarray(reused.g_f(w)).ravel()
    mesh = blocks["mesh"]
    np.testing.assert_allclose(g[mesh.start:mesh.start + mesh.size], 0.0, atol=1e-12)
    x = reused.unpack(w)
    np.testing.assert_allclose(x["H"], x["T"][0] * frac, rtol=1e-12)
    np.testing.assert_allclose(g, np.asarray(fresh.g_f(w)).ravel(), rtol=1e-12, atol=1e-12)
    a = reused.solve(w, max_iter=500, tol=p.optimisation.tol)
    b = fresh.solve(w, max_iter=500, tol=p.optimisation.tol)
    assert a["success"] and b["success"]
    assert (a["iterations"], a["f"]) == (b["iterations"], b["f"])
    # the uniform NLP it reuses is left as it was bound
    uni = Transcription(_spec(p))
    np.testing.assert_allclose(uni.mesh_t, np.linspace(0.0, 1.0, 4), atol=1e-15)


def test_every_limit_is_a_parameter_or_structure(monkeypatch):
    """Each Limits field named a parameter is in parameter_values; a field not named (one added
    later, say) is part of the structure key, so a changed value never reuses a stale NLP."""
    from dataclasses import fields
    from vaultopt.problem.types import Limits
    from vaultopt.solve import collocation as co
    names = {f.name for f in fields(Limits)}
    assert co.PARAMETER_FIELDS["limits"] <= names
    pv = co.parameter_values(_spec(tiny()))
    for n in co.PARAMETER_FIELDS["limits"] - {"theta_min", "theta_max"}:
        assert n in pv, n
    a, b = _spec(tiny()), _spec(tiny(limits={"omega_max": 11.0}))
    assert structure_key(a) == structure_key(b)
    monkeypatch.setitem(co.PARAMETER_FIELDS, "limits",
                        co.PARAMETER_FIELDS["limits"] - {"omega_max"})
    assert structure_key(a) != structure_key(b)
