"""Verdicts you can trust and a tool that is safe to use: a finer mesh before any "infeasible",
the least-work diagnosis, the caps (time, iterations) reported like a verdict, no headline
height of an invalid vault, no raw solver lines, Ctrl-C stops at once with nothing written, one
BLAS/OpenMP thread by default."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vaultopt.problem import load_problem, problem_from_dict
from vaultopt.solve.optimise import optimise

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def reference(**sections):
    d = load_problem(REF).to_dict()
    for sec, kv in sections.items():
        d.setdefault(sec, {}).update(kv)
    return problem_from_dict(d, path=str(REF))


def problem_file(tmp_path, name, **optimisation):
    """The reference problem with changed [optimisation] settings / pole, as a TOML file."""
    text = REF.read_text()
    if "stiffness" in optimisation:
        text = text.replace("stiffness = 2522.0", f"stiffness = {optimisation.pop('stiffness')}")
    if optimisation:
        text += "\n[optimisation]\n" + "".join(f"{k} = {v}\n" for k, v in optimisation.items())
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def test_a_finer_mesh_before_an_infeasible_verdict():
    """A target height that 3 intervals cannot reach (6.549 m at most) but 6 can (6.569 m;
    measured 2026-12-24 with the wrist torque at take-off fixed, max_height without
    refinement): the first solve and the feasibility phase fail on 3 intervals; the verdict
    solves the elastic problem again on 6, warm started, meets every limit there and solves the
    problem."""
    p = reference(optimisation={"mesh_intervals": 3, "objective": "min_work",
                                "target_height": 6.56, "verdict_max_mesh": 6})
    r = optimise(p)
    v = r.stats["verdict"]
    assert v["meshes"] == [3, 6], v
    assert v["least_violation"][0] > 1e-3 and v["least_violation"][1] < 1e-5
    assert r.converged and r.stats["solved"] == "recovered", r.message
    assert r.stats["mesh_intervals"] >= 6
    assert r.sim.outcome == "valid" and r.resimulated_peak_height_m >= 6.56 - 0.005


def test_least_work_diagnosis_gives_the_threshold():
    """The reference athlete with 12 % work allowed: the least-work solve (work limit removed,
    every other limit kept) gives the work a valid vault needs, in words; an independent check:
    with a limit just above that threshold the problem converges."""
    p = reference(optimisation={"mesh_intervals": 6, "verdict_max_mesh": 6},
                  limits={"work_fraction_max": 0.12})
    r = optimise(p)
    assert not r.converged and r.stats["solved"] == "infeasible", r.message
    lw = r.stats["verdict"]["least_work"]
    assert 0.125 < lw["fraction"] < 0.2, lw
    assert "a valid vault needs at least" in r.message and "the limit is 12 %" in r.message
    assert "not proven infeasible" in r.message      # the mesh cap stopped a shrinking search
    # ... and the terminal's headline does not claim that no vault exists
    from vaultopt.cli.optimise import summary_lines
    head = summary_lines(p, r)[0]
    assert head.startswith("NO VALID VAULT (none found, NOT PROVEN") and "finest mesh" in head, \
        head
    assert "no vault meets every limit" not in head
    above = reference(optimisation={"mesh_intervals": 6, "max_refinements": 0},
                      limits={"work_fraction_max": lw["fraction"] + 0.005})
    ok = optimise(above)
    assert ok.converged, ok.message


def test_headline_says_no_vault_exists_only_for_a_conclusive_verdict():
    """"no vault meets every limit" in the terminal's headline only when the least violation
    stopped shrinking; a search stopped by the time limit or the mesh cap says NOT PROVEN and
    why (it said "no vault meets every limit" for both before)."""
    from vaultopt.cli.optimise import infeasible_words
    from vaultopt.solve.optimise import NOT_SHRINKING

    assert infeasible_words(dict(verdict=dict(stopped=NOT_SHRINKING))) == \
        "no vault meets every limit"
    timed = infeasible_words(dict(verdict=dict(stopped="time limit"), time_limit_s=60.0))
    assert timed == ("none found, NOT PROVEN that none exists: stopped by the time limit "
                     "of 60 s"), timed
    capped = infeasible_words(dict(verdict=dict(stopped="mesh cap (48 intervals)")))
    assert "NOT PROVEN" in capped and "verdict_max_mesh" in capped, capped
    assert "meets every limit" not in infeasible_words(dict(verdict=None))


def test_too_stiff_pole_stops_at_the_time_limit_without_raw_lines(tmp_path):
    """B = 9000 N m^2 is hopeless (the pole straightens 0.28 s after take-off). With
    --time-limit 8 the command ends soon after, prints NO VALID VAULT and the closest vault's
    numbers labelled as such, no headline height, no SUNDIALS or Ipopt lines; the files say
    converged false and which cap stopped it."""
    prob = problem_file(tmp_path, "stiff", stiffness=9000.0)
    out = tmp_path / "out"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "vaultopt", "optimise", str(prob), "--out",
                        str(out), "--quiet", "--time-limit", "8"], capture_output=True,
                       text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    assert r.returncode == 1, r.stderr
    assert wall < 45, wall
    assert "NO VALID VAULT" in r.stdout and "closest vault found (not valid" in r.stdout
    assert "optimal peak" not in r.stdout and "converged (" not in r.stdout
    for raw in ("At t =", "IDAS", "mxstep", "corrector", "EXIT:", "Ipopt version", "******"):
        assert raw not in r.stdout + r.stderr, raw
    assert r.stderr == ""
    sol = json.loads((out / "solution.json").read_text())
    assert sol["converged"] is False and sol["solver"]["cap"] == "time"
    assert "no valid vault" in sol["message"]


def test_sigint_stops_at_once_and_writes_nothing(tmp_path):
    """Ctrl-C during the NLP build and during Ipopt: exit status 130 within ~2 s, the earlier
    result directory left byte-identical, no temporary directory left beside it."""
    prob = problem_file(tmp_path, "mesh24", mesh_intervals=24)
    out = tmp_path / "earlier"
    subprocess.run([sys.executable, "-m", "vaultopt", "simulate", str(REF), "--out", str(out)],
                   check=True, capture_output=True, cwd=ROOT)

    def snapshot():
        return {p.relative_to(tmp_path).as_posix(): p.read_bytes() if p.is_file() else None
                for p in sorted(tmp_path.rglob("*"))}

    before = snapshot()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for moment in ("initial guess", "  iteration"):
        proc = subprocess.Popen([sys.executable, "-m", "vaultopt", "optimise", str(prob),
                                 "--out", str(out), "--force"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith(moment):
                break
        else:
            pytest.fail(f"no line starting {moment!r}: {seen} {proc.stderr.read()}")
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        try:
            rest, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"still running 10 s after SIGINT ({moment})")
        dt = time.perf_counter() - t0
        assert proc.returncode == 130, (moment, proc.returncode, err)
        assert dt < 2.5, (moment, dt)
        assert "wrote" not in rest and "Traceback" not in err, err
        assert snapshot() == before, moment


def test_one_thread_by_default_and_the_users_choice_kept():
    """vaultopt sets OMP/OpenBLAS/MKL threads to 1 before numpy and CasADi load, unless set."""
    code = ("import os, vaultopt, numpy, casadi; "
            f"print(' '.join(os.environ[k] for k in {THREADS!r}))")
    env = {k: v for k, v in os.environ.items() if k not in THREADS}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.stdout.split() == ["1", "1", "1"], r.stderr
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=dict(env, OMP_NUM_THREADS="2"))
    assert r.stdout.split() == ["2", "1", "1"], r.stderr


def _robustness():
    """bench/robustness.py as a module (its SUITE and run_one)."""
    if str(ROOT / "bench") not in sys.path:
        sys.path.insert(0, str(ROOT / "bench"))
    import robustness
    return robustness


def _suite_case(name):
    R = _robustness()
    base = load_problem(REF).to_dict()
    changes = {n: ch for n, _, ch in R.SUITE}[name]
    return R.run_one(name, changes, base, print)


@pytest.mark.parametrize("name", ["heavy_slow_flat", "mass_arms-15"])
def test_robustness_subset_solves(name):
    """A fast subset of bench/robustness.py: these converge, verify and are valid. (The light
    athlete, "light", was here until the wrist torque at take-off became part of the take-off:
    without the free pole energy it needs 21.7 % work against the 20 % limit.)"""
    r = _suite_case(name)
    assert r["verdict"] == "solved" and r["verified"] and r["outcome"] == "valid", r["message"]


@pytest.mark.slow
def test_robustness_stiff_pole_is_infeasible_in_words():
    """The pole 20 % stiffer: the least violation stops shrinking (12 -> 24 intervals), a
    conclusive verdict, the closest vault thrown back (~20-40 s)."""
    r = _suite_case("stiffness+20")
    assert r["verdict"] == "infeasible", r["message"]
    assert r["verdict_meshes"] == "12 24"
    assert "no vault meets every limit" in r["message"] and "threw the athlete back" in r["message"]


@pytest.mark.slow
def test_robustness_light_slow_athlete_verdict_follows_the_rule():
    """The light, slow athlete of issue 10 (~60 s): its verdict is the rule's, read off its own
    least violations: "no vault meets every limit" only when the last finer mesh shrank it by
    less than 30 % (optimise.SHRINK), else "not proven infeasible". With M1(0) free it was
    undecided (0.068 -> 0.035 -> 0.012, still shrinking); with the wrist torque at take-off
    fixed it is decided (0.63 -> 0.47 on 12 -> 24 intervals, -25 %, 2026-12-24)."""
    from vaultopt.solve.optimise import SHRINK
    r = _suite_case("light_slow")
    lv = [float(x) for x in r["least_violation"].split()]
    if r["verdict"] == "infeasible":
        assert "no vault meets every limit" in r["message"]
        assert lv[-1] >= SHRINK * lv[-2], lv
    else:
        assert r["verdict"] == "undecided", r["message"]
        assert "not proven infeasible" in r["message"]
        assert all(b < SHRINK * a for a, b in zip(lv, lv[1:])), lv


def test_first_solve_expects_an_infeasible_problem(monkeypatch):
    """The first solve uses Ipopt's heuristic for an expected infeasible problem
    (``FIRST_SOLVE_OPTIONS``): on a problem with no valid vault (shoulder torque capped at 40 N m,
    4 intervals only) Ipopt gives up in fewer iterations than without it (47 against 72), and the
    verdict, which rests on the feasibility phase, is the same: the same least violation and
    closest vault."""
    import vaultopt.solve.optimise as opt

    p = reference(limits={"M2_max": 40.0},
                  optimisation={"mesh_intervals": 4, "verdict_max_mesh": 4})
    runs = {}
    for name, options in (("heuristic", opt.FIRST_SOLVE_OPTIONS), ("plain", {})):
        monkeypatch.setattr(opt, "FIRST_SOLVE_OPTIONS", options)
        runs[name] = optimise(p, diagnose=False)
    first = {k: r.stats["solves"][0] for k, r in runs.items()}
    assert all(f["what"] == "first solve" and f["status"] == "Infeasible_Problem_Detected"
               for f in first.values()), first
    assert first["heuristic"]["iterations"] < first["plain"]["iterations"], first
    va, vb = (runs[k].stats["verdict"] for k in ("heuristic", "plain"))
    assert va["meshes"] == vb["meshes"] == [4]
    assert abs(va["least_violation"][0] - vb["least_violation"][0]) < 1e-6, (va, vb)
    assert abs(runs["heuristic"].peak_height_m - runs["plain"].peak_height_m) < 1e-4


def test_feasibility_first_gives_the_same_verdict_without_the_first_solve():
    """``optimise(feasibility_first=True)`` (a sweep's own-guess start away from the seed) goes
    straight to the verdict's feasibility phase: on a problem with no valid vault (M2 <= 40 N m,
    4 intervals) no "first solve" runs and the verdict, least violation and closest vault are
    those of the ordinary path; on the solvable reference (4 intervals) the feasibility phase
    meets every limit, the problem is solved again from there ("recovered") and reaches the
    ordinary path's optimum."""
    opt = dict(mesh_intervals=4, verdict_max_mesh=4)
    p = reference(limits={"M2_max": 40.0}, optimisation=opt)
    plain, first = optimise(p, diagnose=False), optimise(p, diagnose=False, feasibility_first=True)
    assert [s["what"] for s in first.stats["solves"]] == [
        "feasibility phase (least violation of the limits)"], first.stats["solves"]
    assert plain.stats["solves"][0]["what"] == "first solve"
    assert first.stats["solved"] == plain.stats["solved"] == "infeasible"
    assert first.message == plain.message
    va, vb = first.stats["verdict"], plain.stats["verdict"]
    assert va["least_violation"] == vb["least_violation"]
    assert first.peak_height_m == plain.peak_height_m
    q = reference(optimisation=opt)
    a, b = optimise(q, diagnose=False), optimise(q, diagnose=False, feasibility_first=True)
    assert a.converged and b.converged and a.stats["solved"] == "direct"
    assert b.stats["solved"] == "recovered", b.stats["solves"]
    assert abs(a.peak_height_m - b.peak_height_m) < 1e-5, (a.peak_height_m, b.peak_height_m)


def test_finer_feasibility_phases_get_their_own_ipopt_options(monkeypatch):
    """The feasibility phases on finer meshes (warm started from the coarser least-violation
    vault) are solved with ``FINER_ELASTIC_OPTIONS`` (the monotone barrier from a small mu),
    the first one with the ordinary options: capped at 2 iterations through that constant, the
    8-interval phase stops there and the 4-interval one does not."""
    import vaultopt.solve.optimise as opt

    assert opt.FINER_ELASTIC_OPTIONS["mu_strategy"] == "monotone"
    p = reference(limits={"M2_max": 40.0},
                  optimisation={"mesh_intervals": 4, "verdict_max_mesh": 8})
    monkeypatch.setattr(opt, "FINER_ELASTIC_OPTIONS", {"max_iter": 2})
    r = optimise(p, diagnose=False)
    phases = [s for s in r.stats["solves"] if s["what"].startswith("feasibility phase")]
    assert [s["mesh_intervals"] for s in phases] == [4, 8], r.stats["solves"]
    assert phases[0]["status"] == "Solve_Succeeded" and phases[0]["iterations"] > 2
    assert phases[1]["status"] == "Maximum_Iterations_Exceeded" and phases[1]["iterations"] == 2


def test_a_retry_no_closer_on_the_first_mesh_is_not_refined():
    """``optimise(refine_below=v)`` (a sweep point's retry from another start, v the least
    violation an earlier start reached on the first mesh): a verdict whose first-mesh least
    violation is not below v stops there (``NOT_CLOSER``, said in the message, not as "still
    shrinking"), nor one below v by round-off only (``NOT_CLOSER_RTOL``); one 1 % below v goes
    on to the finer mesh as the plain verdict does."""
    import vaultopt.solve.optimise as opt

    p = reference(limits={"M2_max": 40.0},
                  optimisation={"mesh_intervals": 4, "verdict_max_mesh": 8})
    plain = optimise(p, diagnose=False, feasibility_first=True)
    v = plain.stats["verdict"]
    assert v["meshes"] == [4, 8] and v["stopped"] != opt.NOT_CLOSER, v
    lv4 = v["least_violation"][0]
    same = optimise(p, diagnose=False, feasibility_first=True, refine_below=lv4)
    vs = same.stats["verdict"]
    assert vs["meshes"] == [4] and vs["stopped"] == opt.NOT_CLOSER, vs
    assert not opt.conclusive(vs) and "earlier start" in same.message
    assert "still shrinking" not in same.message
    closer = optimise(p, diagnose=False, feasibility_first=True, refine_below=1.01 * lv4)
    assert closer.stats["verdict"]["meshes"] == [4, 8]
    assert closer.stats["verdict"]["least_violation"] == v["least_violation"]
    # the same least violation but for round-off (an earlier start's a few ulps larger, as
    # measured at the pole grid's border points) is no closer: its refinement would repeat
    for above in (1e-12, 0.5 * opt.NOT_CLOSER_RTOL):
        again = optimise(p, diagnose=False, feasibility_first=True,
                         refine_below=(1.0 + above) * lv4)
        assert again.stats["verdict"]["meshes"] == [4], (above, again.stats["verdict"])
        assert again.stats["verdict"]["stopped"] == opt.NOT_CLOSER


def test_the_first_feasibility_phase_from_the_hand_tuned_vault_on_a_long_stiff_pole_converges():
    """From the hand-tuned vault on B 2700 N m^2, L 5.0 m, the feasibility phase on the first
    mesh (``FIRST_ELASTIC_OPTIONS``, the monotone barrier) converges in 112 iterations; with
    the adaptive barrier it ran into a nearly singular KKT system (0.3-0.6 s per iteration in
    MUMPS) and, capped at 150 iterations here, fails (measured: 99 iterations in 57 s, the
    time limit)."""
    import vaultopt.solve.optimise as opt

    assert opt.FIRST_ELASTIC_OPTIONS["mu_strategy"] == "monotone"
    from vaultopt.problem.keys import set_keys

    p = set_keys(reference(optimisation={"verdict_max_mesh": 12, "max_iter": 150}),
                 {"pole.stiffness": 2700.0, "pole.length": 5.0})   # as a sweep point
    r = optimise(p, diagnose=False, feasibility_first=True)
    first = r.stats["solves"][0]
    assert first["what"].startswith("feasibility phase") and first["mesh_intervals"] == 12
    assert first["status"] == "Solve_Succeeded", r.stats["solves"]
    assert r.stats["solved"] == "infeasible" and r.stats["verdict"]["meshes"] == [12]
