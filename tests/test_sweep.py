"""Sweeps (issue 11): the key setter, the grid and its walk, the sweep directory (resume,
Ctrl-C, --force), infeasible points as rows, figures, the CLI and the Dask path.

One re-optimised point of the reference problem takes ~2 s; the tests keep to a few points and
run the expensive sweep once per module.
"""
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import vaultopt
from vaultopt.model.takeoff import arms_x_for_length
from vaultopt.problem.keys import get_key, parse_key, set_keys

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"


@pytest.fixture(scope="module")
def ref():
    return vaultopt.load_problem(REF)


# ============================================================================ the key setter
def test_parse_key():
    assert parse_key("athlete.segments[1].mass") == ["athlete", "segments", 1, "mass"]
    assert parse_key("torques.M1[2]") == ["torques", "M1", 2]
    for bad in ("", "pole..x", "pole.", "a[b]", "pole stiffness"):
        with pytest.raises(ValueError):
            parse_key(bad)


def test_get_and_set_numeric_keys(ref):
    assert get_key(ref, "pole.stiffness") == 2522.0
    assert get_key(ref, "athlete.segments[1].mass") == 50.0
    assert get_key(ref, "limits.work_fraction_max") == 0.2
    assert get_key(ref, "optimisation.max_iter") == 500
    assert get_key(ref, "pole.axial_stiffness") is None         # optional, not set
    p = set_keys(ref, {"pole.stiffness": 2600, "athlete.segments[1].mass": 55.0,
                       "limits.work_fraction_max": 0.25, "optimisation.max_iter": 50.0,
                       "pole.axial_stiffness": 2e5})
    assert p.pole.stiffness == 2600.0 and p.athlete.segments[1].mass == 55.0
    assert p.limits.work_fraction_max == 0.25 and p.optimisation.max_iter == 50
    assert p.pole.axial_stiffness == 2e5
    assert ref.pole.stiffness == 2522.0                          # the original is unchanged


@pytest.mark.parametrize("key,value,fragment", [
    ("pole.stifness", 1.0, "pole.stifness: unknown key (did you mean 'stiffness'?)"),
    ("polee.stiffness", 1.0, "polee: unknown key (did you mean 'pole'?)"),
    ("athlete.segments[4].mass", 1.0, "athlete.segments[4].mass: index 4 out of range"),
    ("optimisation.scheme", 1.0, "optimisation.scheme: does not hold a number (it is string"),
    ("name", 1.0, "name: does not hold a number"),
    ("limits.nothing", 1.0, "limits.nothing: unknown key"),
    ("pole.stiffness", -5.0, "pole.stiffness: must be > 0 (got -5.0)"),
    ("optimisation.max_iter", 2.5, "optimisation.max_iter: must be an integer"),
    ("pole.stiffness", float("nan"), "pole.stiffness: must be a finite number"),
])
def test_set_key_errors_name_the_key(ref, key, value, fragment):
    with pytest.raises(vaultopt.ProblemError) as e:
        set_keys(ref, {key: value})
    msg = str(e.value)
    assert fragment in msg and msg.startswith(str(REF)) and "\n" not in msg


def test_get_key_errors(ref):
    with pytest.raises(vaultopt.ProblemError, match="pole.lenght: unknown key"):
        get_key(ref, "pole.lenght")
    with pytest.raises(vaultopt.ProblemError, match="does not hold a number"):
        get_key(ref, "optimisation.objective")


def test_pole_length_moves_the_takeoff(ref):
    p = set_keys(ref, {"pole.length": 4.8})
    seg = ref.athlete.segments[0]
    x = arms_x_for_length(ref.takeoff.x, ref.takeoff.y, ref.takeoff.phi, seg.com, 4.57, 4.8)
    assert p.takeoff.x == pytest.approx(float(x), abs=1e-12)
    assert p.takeoff.x > ref.takeoff.x
    assert p.takeoff_chord_ratio == pytest.approx(ref.takeoff_chord_ratio, abs=1e-12)
    assert p.takeoff_hands[1] == pytest.approx(ref.takeoff_hands[1], abs=1e-12)
    assert p.takeoff.y == ref.takeoff.y and p.takeoff.vx == ref.takeoff.vx
    # an explicit takeoff.x wins over the move
    q = set_keys(ref, {"takeoff.x": 3.9, "pole.length": 4.8})
    assert q.takeoff.x == 3.9


# ============================================================================ the grid and its walk
from vaultopt.reporting import sweep_report as rep  # noqa: E402
from vaultopt.reporting.figures import figure_files  # noqa: E402
from vaultopt.results.sweep_store import load_sweep, read_rows  # noqa: E402
from vaultopt.solve import sweep as sw  # noqa: E402


def test_parse_vary():
    a = sw.parse_vary("pole.stiffness=2400:2650:3")
    assert a.key == "pole.stiffness" and a.values == (2400.0, 2525.0, 2650.0)
    assert sw.parse_vary("takeoff.vx=-9,-8.5").values == (-9.0, -8.5)
    assert sw.parse_vary("pole.length=4.5:4.5:1").values == (4.5,)
    # in increasing order: a descending range is the same grid (it was another sweep directory)
    assert sw.parse_vary("pole.stiffness=2650:2400:3").values == a.values
    assert sw.parse_vary("takeoff.vx=-8.5,-9").values == (-9.0, -8.5)
    for bad, frag in [("pole.stiffness", "expected KEY=START:STOP:N"),
                      ("pole.stiffness=1:2", "expected START:STOP:N"),
                      ("pole.stiffness=1:2:x", "N must be a whole number"),
                      ("pole.stiffness=1:2:0", "N must be >= 1"),
                      ("pole.stiffness=1:2:1", "START = STOP"),
                      ("pole.stiffness=1,1", "distinct"),
                      ("pole.stiffness=1:inf:2", "finite")]:
        with pytest.raises(sw.SweepError, match=frag):
            sw.parse_vary(bad)
    with pytest.raises(sw.SweepError, match="varied more than once"):
        sw.as_axes(["pole.stiffness=1:2:2", "pole.stiffness=3:4:2"])


def test_walk_seed_and_parents(ref):
    g = sw.Grid(sw.as_axes({"pole.stiffness": "2200:3200:11", "pole.length": "4.3:5.0:8"}))
    seed = g.seed(ref)
    assert g.values(seed) == {"pole.stiffness": 2500.0, "pole.length": 4.6}   # nearest to 2522, 4.57
    assert g.parents(seed, seed) == []
    assert g.dirname((3, 5)) == "03_5"
    # every other point has a parent one step nearer to the seed, so the walk reaches it
    for idx in g.points:
        if idx != seed:
            ps = g.parents(idx, seed)
            assert ps and all(sum(abs(a - b) for a, b in zip(p, idx)) == 1 for p in ps)


def test_check_vary_validates_every_point(ref):
    with pytest.raises(vaultopt.ProblemError, match="pole.stiffness: must be > 0") as e:
        sw.check_vary(ref, {"pole.stiffness": [2500.0, -1.0]})
    # the bad value came from the sweep, not from the file: the point is named
    assert str(e.value).startswith(f"{ref.path} at the sweep point pole.stiffness = -1: ")
    with pytest.raises(vaultopt.ProblemError, match="pole.stifness: unknown key") as e:
        sw.check_vary(ref, {"pole.stifness": [2500.0]})
    assert str(e.value).startswith(f"{ref.path} (a key to vary): pole.stifness")


# ============================================================================ infeasible points
def test_infeasible_points_are_rows_with_reasons(ref):
    """Kept: a slow take-off (vx = -7 m/s) is simulated, not a crash. Re-optimised: a point
    whose solve cannot converge (max_iter 1) is tried from its converged neighbour and from the
    problem's guess, then reported with the reason in words (in this process: workers=0)."""
    t = vaultopt.sweep(ref, vary={"takeoff.vx": [-7.0]}, technique="kept", workers=0)
    (row,) = t.rows
    assert row["converged"] is False and row["outcome"] != "valid"
    assert row["missed"] and row["missed"].split(":")[0] in rep.reason_of(row)
    assert any(w in row["missed"] for w in ("throws the athlete back", "bar zone", "straighten",
                                            "vertical", "below ground", "pull on the box"))
    assert t.best() is None

    # the default mesh 12, no refinement: the reference optimum verifies on it (every limit at
    # every instant of its re-simulation; on mesh 6 it no longer does)
    base = set_keys(ref, {"optimisation.max_refinements": 0})
    # the walk starts from the value nearest the problem's own (max_iter 500, the default)
    t = sw.run(base, {"optimisation.max_iter": [500, 1]}, technique="reoptimise", workers=0)
    bad, good = t.rows                          # the values in increasing order
    assert good["converged"] and good["verified"] and good["start"] == sw.OWN_GUESS
    assert bad["converged"] is False and bad["attempts"] == 2       # neighbour, own guess
    assert bad["missed"].startswith("no valid vault")
    assert not sw.feasible(bad) and rep.reason_of(bad)
    assert t.best()["optimisation.max_iter"] == 500


def _never_converging(calls, flag):
    """A stand-in for optimise that records the keyword ``flag`` of every call and converges
    never."""
    from types import SimpleNamespace

    def fake_optimise(problem, init=None, diagnose=True, feasibility_first=False,
                      refine_below=None):
        calls.append(dict(diagnose=diagnose, feasibility_first=feasibility_first,
                          refine_below=refine_below)[flag])
        return SimpleNamespace(converged=False, status="Infeasible", stats=dict(
            iterations=3, solved="infeasible", constraint_violation=1.0))
    return fake_optimise


def test_least_work_diagnosis_only_when_asked(monkeypatch, ref):
    """A point without a valid vault: optimise's least-work diagnosis (which explains a verdict,
    at about the cost of the verdict itself) is off in sweeps unless asked for, and then runs on
    the last start only; the flag reaches the workers (Task) and the CLI has --diagnose."""
    calls = []
    monkeypatch.setattr(sw, "optimise", _never_converging(calls, "diagnose"))
    starts = [("a neighbour", None), (sw.OWN_GUESS, None)]
    sw.solve_point(ref, "reoptimised", starts)
    assert calls == [False, False] and sw.SWEEP_DIAGNOSE is False
    calls.clear()
    sw.solve_point(ref, "reoptimised", starts, diagnose=True)
    assert calls == [False, True]
    assert sw.Task("reoptimised", (0,), {}, "", []).diagnose is False
    from vaultopt.cli import build_parser
    a = build_parser("sweep").parse_args(["sweep", "p.toml", "--vary", "pole.length=4.4:4.6:2",
                                          "--diagnose"])
    assert a.diagnose is True


def test_a_retry_gets_the_closest_first_mesh_violation_and_loses_to_a_refined_verdict(
        monkeypatch, ref):
    """A point's later starts get ``refine_below`` = the least first-mesh violation of the
    starts before (None for the first, and from a start without a verdict nothing); a retry
    stopped as no closer (``NOT_CLOSER``) is not reported over a refined verdict, even with
    a smaller constraint violation on its coarser mesh."""
    from types import SimpleNamespace
    calls = []
    outcomes = iter([(None, 2.0, None), ([0.5, 0.45], 1.0, "no longer shrinking"),
                     ([0.7], 0.1, sw.NOT_CLOSER), ([0.6], 0.2, sw.NOT_CLOSER)])

    def fake_optimise(problem, init=None, diagnose=True, feasibility_first=False,
                      refine_below=None):
        calls.append(refine_below)
        lv, cv, stopped = next(outcomes)
        verdict = None if lv is None else dict(least_violation=lv, stopped=stopped)
        return SimpleNamespace(converged=False, status="Infeasible", stats=dict(
            iterations=3, solved="failed" if lv is None else "infeasible",
            constraint_violation=cv, verdict=verdict))
    monkeypatch.setattr(sw, "optimise", fake_optimise)
    starts = [("a", None), ("b", None), ("c", None), (sw.OWN_GUESS, None)]
    pr = sw.solve_point(ref, "reoptimised", starts, own_guess_verdict=True)
    assert calls == [None, None, 0.5, 0.5]
    assert pr.start == "b" and pr.result.stats["verdict"]["stopped"] == "no longer shrinking"


def test_own_guess_goes_straight_to_the_verdict_away_from_the_seed(monkeypatch, ref):
    """The walk: every point but the seed starts the problem's own guess with the verdict's
    feasibility phase (optimise's ``feasibility_first``), a neighbour's optimum with the
    ordinary first solve; the seed, whose only start is the own guess, with the first solve."""
    calls = []
    monkeypatch.setattr(sw, "optimise", _never_converging(calls, "feasibility_first"))
    starts = [("a neighbour", None), (sw.OWN_GUESS, None)]
    sw.solve_point(ref, "reoptimised", starts, own_guess_verdict=True)
    assert calls == [False, True]
    calls.clear()
    sw.solve_point(ref, "reoptimised", starts)
    assert calls == [False, False]

    class Capture(sw._Inline):
        def __init__(self):
            self.tasks = []

        def submit(self, task):
            self.tasks.append(task)
            f = sw.cf.Future()
            f.set_result(sw.PointResult(task.technique, task.idx, None, 0.0, error="not run"))
            return f

    eng = Capture()
    sw.run(ref, {"pole.stiffness": [2422.0, 2522.0, 2622.0]}, technique="reoptimise",
           engine=eng)
    flags = {t.idx: t.own_guess_verdict for t in eng.tasks}
    assert flags == {(1,): False, (0,): True, (2,): True}, flags


# ============================================================================ the CLI sweep
def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "vaultopt", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, **kw)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One 3-point stiffness sweep, both techniques, through the CLI (2 worker processes)."""
    out = tmp_path_factory.mktemp("sweep") / "stiffness"
    t0 = time.perf_counter()
    r = cli("sweep", REF, "--vary", "pole.stiffness=2400:2650:3", "--technique", "both",
            "--workers", 2, "--out", out)
    return out, r, time.perf_counter() - t0


def test_cli_sweep_both(swept, ref):
    out, r, _ = swept
    assert r.returncode == 0, r.stderr
    assert "%|" in r.stderr and "sweep" in r.stderr        # the tqdm bar, on stderr
    assert "best (reoptimised): pole.stiffness = " in r.stdout
    near = next(ln for ln in r.stdout.splitlines() if ln.startswith("within 5 cm of the best: "))
    assert not re.search(r"\[([^,]+), \1\]", near), near      # one value: "= X only"
    head = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert head[:15] == ["pole.stiffness", "technique", "converged", "verified", "outcome",
                         "peak_height_m", "peak_x_m", "release_time_s", "work_fraction",
                         "min_chord_ratio", "max_bending_moment_Nm", "status", "missed",
                         "wall_s", "result_dir"]
    t = load_sweep(out)
    assert [(r["pole.stiffness"], r["technique"]) for r in t.rows] == [
        (v, tech) for v in (2400.0, 2525.0, 2650.0) for tech in ("reoptimised", "kept")]
    for row in t.rows:
        res = vaultopt.load_result(out / row["result_dir"])
        assert res.kind == ("optimise" if row["technique"] == "reoptimised" else "simulate")
        assert vaultopt.load_problem(res.path / "problem.toml").pole.stiffness == row["pole.stiffness"]
    reo = t.of("reoptimised")
    assert all(r["converged"] and r["verified"] for r in reo)
    # the walk: the seed (2525, nearest to 2522) from the problem's guess, its neighbours from it
    assert [r["start"] for r in reo] == ["pole.stiffness=2525", sw.OWN_GUESS,
                                         "pole.stiffness=2525"]
    for a, b in zip(reo, t.of("kept")):       # re-optimising never loses height
        assert a["peak_height_m"] >= b["peak_height_m"] - 1e-3
    # the share of the take-off energy above ground, within the 20 % limit (its stated 1 %)
    assert 0.19 < reo[1]["work_fraction"] <= 0.20 * 1.01
    js = json.loads((out / "sweep.json").read_text())
    assert js["complete"] and js["best"]["peak_height_m"] == max(r["peak_height_m"] for r in reo)
    assert js["counts"]["reoptimised"]["points"] == 3
    assert json.loads((out / "result.json").read_text())["kind"] == "sweep"
    md = (out / "summary.md").read_text()
    assert "**Best pole for this athlete: B = " in md and "Within 5 cm of the best" in md
    assert "B in [" in md
    assert "Re-optimised, step by step in B (N m²): 2400 → 2525: " in md
    # the figure is byte-reproducible: rendered again from the table, the same bytes
    png = (out / "figures" / "height.png").read_bytes()
    again = figure_files(rep.sweep_figures(load_sweep(out), vaultopt.load_problem(out / "problem.toml")))
    assert again["figures/height.png"] == png


def test_resume_recomputes_only_the_missing_points(swept, tmp_path):
    src, r, _ = swept
    assert r.returncode == 0
    out = tmp_path / "resumed"
    shutil.copytree(src, out)
    keys = ["pole.stiffness"]
    before = {(r["pole.stiffness"], r["technique"]): r for r in read_rows(out / "sweep.csv", keys)}
    # drop one re-optimised point (row and result directory) and one kept row (its directory
    # stays, as if the run had stopped between the two writes)
    lines = (out / "sweep.csv").read_text().splitlines(keepends=True)
    keep = [ln for ln in lines if not ln.startswith(("2650.0,reoptimised", "2400.0,kept"))]
    assert len(keep) == len(lines) - 2
    (out / "sweep.csv").write_text("".join(keep))
    shutil.rmtree(out / before[(2650.0, "reoptimised")]["result_dir"])
    r2 = cli("sweep", REF, "--vary", "pole.stiffness=2400:2650:3", "--workers", 1, "--out", out,
             "--quiet")
    assert r2.returncode == 0, r2.stderr
    assert r2.stderr == ""                                    # --quiet: no bar
    after = {(r["pole.stiffness"], r["technique"]): r for r in read_rows(out / "sweep.csv", keys)}
    assert set(after) == set(before)
    redone = {k for k in after if after[k]["wall_s"] != before[k]["wall_s"]}
    assert redone == {(2650.0, "reoptimised"), (2400.0, "kept")}
    # warm-started from its neighbour's optimum, read back from its result directory
    assert after[(2650.0, "reoptimised")]["start"] == "pole.stiffness=2525"
    assert after[(2650.0, "reoptimised")]["peak_height_m"] == pytest.approx(
        before[(2650.0, "reoptimised")]["peak_height_m"], abs=1e-6)


def _lowered(src, dst, value=2525.0, by=0.05):
    """A copy of a sweep directory with one re-optimised row's height lowered by ``by`` m (a
    poorer local optimum, as the walk can leave one); returns its rows before."""
    shutil.copytree(src, dst)
    keys = ["pole.stiffness"]
    rows = read_rows(dst / "sweep.csv", keys)
    for r in rows:
        if r["pole.stiffness"] == value and r["technique"] == "reoptimised":
            r["peak_height_m"] -= by
    from vaultopt.results.sweep_store import rows_csv
    (dst / "sweep.csv").write_text(rows_csv(keys, rows))
    return {(r["pole.stiffness"], r["technique"]): r for r in rows}


def _higher_neighbour(rows) -> float:
    """The stiffness of the higher re-optimised neighbour of the 2525 point (the second pass
    starts from it first)."""
    return max((2400.0, 2650.0), key=lambda b: rows[(b, "reoptimised")]["peak_height_m"])


def test_dips_are_found_by_the_mean_of_the_two_neighbours_along_an_axis():
    """dips(): a valid point more than DIP_M (1 cm) below the mean of its two valid neighbours
    along an axis, with the higher neighbour that is not its start nor tried; no test along an
    axis with an invalid or missing neighbour; a natural slope is no dip."""
    g = sw.Grid(sw.as_axes({"pole.stiffness": [1.0, 2.0, 3.0, 4.0, 5.0],
                            "pole.length": [4.4, 4.5]}))

    def row(h, start="", ok=True):
        return dict(technique="reoptimised", converged=ok, verified=ok,
                    outcome="valid" if ok else "thrown_back", peak_height_m=h, start=start)

    # stiffness rows: a slope (6.50 -> 6.58, no dip), then a dip at index 2 of the second column
    h0 = [6.50, 6.52, 6.54, 6.56, 6.58]
    h1 = [6.50, 6.52, 6.40, 6.55, 6.56]
    rows = {("reoptimised", (i, 0)): row(h) for i, h in enumerate(h0)}
    rows.update({("reoptimised", (i, 1)): row(h) for i, h in enumerate(h1)})
    rows[("reoptimised", (2, 1))]["start"] = g.label((3, 1))
    # along length, (2, 1) is 14 cm below (2, 0), but an axis of two points has no mean; its
    # start (3, 1) is the highest stiffness neighbour: the other one is taken
    assert sw.dips(g, rows) == {(2, 1): (1, 1)}
    assert sw.dips(g, rows, tried={((2, 1), (1, 1))}) == {}
    # ... unless that start was itself improved by the second pass
    assert sw.dips(g, rows, tried={((2, 1), (1, 1))}, improved={(3, 1)}) == {(2, 1): (3, 1)}
    # a start of the second pass (a resumed sweep) counts as that neighbour
    rows[("reoptimised", (2, 1))]["start"] = g.label((3, 1)) + sw.SECOND_PASS
    assert sw.dips(g, rows) == {(2, 1): (1, 1)}
    rows[("reoptimised", (2, 1))]["start"] = ""
    assert sw.dips(g, rows) == {(2, 1): (3, 1)}
    # an invalid neighbour: no mean along that axis
    rows[("reoptimised", (1, 1))] = row(6.3, ok=False)
    assert sw.dips(g, rows) == {}
    # within 1 cm of the mean: no dip
    rows[("reoptimised", (1, 1))] = row(6.52)
    rows[("reoptimised", (2, 1))]["peak_height_m"] = 6.53
    assert sw.dips(g, rows) == {}


def test_second_pass_solves_a_dip_again_from_its_higher_neighbour(swept, tmp_path):
    """A point 5 cm below its neighbours (the middle one of the swept three, lowered in
    sweep.csv) is solved again from the higher neighbour when the sweep is resumed: the higher
    vault replaces it (row, start label and result directory), the time and attempts of both
    solves in its row, the progress line says so; the other points are kept."""
    src, r, _ = swept
    assert r.returncode == 0
    out = tmp_path / "dip"
    before = _lowered(src, out)
    low = before[(2525.0, "reoptimised")]
    higher = _higher_neighbour(before)
    assert sw.dips(sw.Grid(sw.as_axes({"pole.stiffness": [2400.0, 2525.0, 2650.0]})),
                   {("reoptimised", (i,)): before[(v, "reoptimised")]
                    for i, v in enumerate((2400.0, 2525.0, 2650.0))}) == {
        (1,): ((0,) if higher == 2400.0 else (2,))}
    r2 = cli("sweep", REF, "--vary", "pole.stiffness=2400:2650:3", "--workers", 1, "--out", out)
    assert r2.returncode == 0, r2.stderr
    assert "second pass: " in r2.stderr and f"from pole.stiffness={higher:g}" in r2.stderr, (
        r2.stderr)
    after = {(r["pole.stiffness"], r["technique"]): r
             for r in read_rows(out / "sweep.csv", ["pole.stiffness"])}
    mid = after[(2525.0, "reoptimised")]
    assert mid["start"] == f"pole.stiffness={higher:g}" + sw.SECOND_PASS
    assert sw.feasible(mid) and mid["peak_height_m"] > low["peak_height_m"] + 0.04
    assert mid["wall_s"] > low["wall_s"] and mid["attempts"] == low["attempts"] + 1
    sol = json.loads((out / mid["result_dir"] / "solution.json").read_text())
    assert sol["resimulated_peak_height_m"] == pytest.approx(mid["peak_height_m"], abs=1e-9)
    for k, row in after.items():
        if k != (2525.0, "reoptimised"):
            assert row == before[k], k


def test_second_pass_keeps_the_optimum_when_no_higher_vault_is_found(swept, tmp_path,
                                                                    monkeypatch):
    """When the second pass's solve finds no higher valid vault, the point keeps its row and
    result directory; only its time and attempts grow. After DIP_ROUNDS rounds it stops: a
    neighbour is tried once per point."""
    src, r, _ = swept
    assert r.returncode == 0
    out = tmp_path / "kept"
    before = _lowered(src, out)
    calls = []

    def failing(problem, technique, starts=(), idx=(), diagnose=False, own_guess_verdict=False):
        calls.append([lab for lab, _ in starts])
        return sw.PointResult(technique, tuple(idx), None, 0.25, start=starts[0][0],
                              attempts=[dict(start=starts[0][0])], error="no vault")

    monkeypatch.setattr(sw, "solve_point", failing)
    t = rep.sweep(REF, {"pole.stiffness": "2400:2650:3"}, workers=0, out=out)
    higher = _higher_neighbour(before)
    lower = 2400.0 if higher == 2650.0 else 2650.0
    assert calls == [[f"pole.stiffness={higher:g}" + sw.SECOND_PASS],
                     [f"pole.stiffness={lower:g}" + sw.SECOND_PASS]], calls
    mid = [r for r in t.of("reoptimised") if r["pole.stiffness"] == 2525.0][0]
    low = before[(2525.0, "reoptimised")]
    assert mid["peak_height_m"] == low["peak_height_m"] and mid["start"] == low["start"]
    assert mid["result_dir"] == low["result_dir"]
    assert mid["wall_s"] == pytest.approx(low["wall_s"] + 0.5)
    assert mid["attempts"] == low["attempts"] + 2


def test_out_dir_rules(swept, tmp_path, capsys):
    src, _, _ = swept
    from vaultopt.cli import main
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    # never deletes a directory it did not write, not even with --force
    assert main(["sweep", str(REF), "--vary", "pole.stiffness=2400:2650:3", "--out", str(other),
                 "--force", "--quiet"]) == 2
    assert "not a vaultopt sweep directory" in capsys.readouterr().err
    assert (other / "keep.txt").read_text() == "mine"
    # another sweep in the same directory: refused without --force, nothing changed
    mtime = (src / "sweep.csv").stat().st_mtime_ns
    assert main(["sweep", str(REF), "--vary", "pole.stiffness=2400:2700:3", "--out", str(src),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "holds another sweep (other values of pole.stiffness)" in err and "--force" in err
    assert (src / "sweep.csv").stat().st_mtime_ns == mtime
    # a typo in --vary: one line naming the key, nothing written
    new = tmp_path / "never"
    assert main(["sweep", str(REF), "--vary", "pole.stifness=2400:2650:3", "--out", str(new)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pole.stifness: unknown key (did you mean 'stiffness'?)" in err[0]
    assert not new.exists()


def test_force_never_deletes_a_users_files_in_a_sweep_directory(swept, ref, tmp_path):
    """--force starts a sweep over only if the directory holds nothing but what vaultopt wrote
    (the marker's ``files``, the points' result directories, leftovers of an interrupted
    atomic write): before, a user's notes beside the rows were deleted with it."""
    from vaultopt.results.store import ResultError
    from vaultopt.results.sweep_store import SweepStore
    src, r, _ = swept
    assert r.returncode == 0
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    listed = json.loads((out / "result.json").read_text())["files"]
    assert {"sweep.csv", "sweep.json", "summary.md", "figures/height.png"} <= set(listed)
    grid = sw.Grid(sw.as_axes({"pole.stiffness": [2400.0, 2600.0]}))
    point = next((out / "points" / "kept").iterdir())
    for mine in (out / "coach_notes.txt", out / "figures" / "mine.png", point / "notes.txt"):
        mine.write_text("mine")
        with pytest.raises(ResultError) as e:
            SweepStore(out, ref, grid, force=True)
        shown = mine.relative_to(out).as_posix()
        assert f"holds files vaultopt did not write ({shown})" in str(e.value), str(e.value)
        assert mine.read_text() == "mine" and (out / "sweep.csv").is_file()
        mine.unlink()
    (out / ".sweep.csv.tmp-ab12_x").write_text("")      # a killed atomic write's leftover
    SweepStore(out, ref, grid, force=True)               # started over
    assert sorted(p.name for p in out.iterdir()) == ["problem.toml", "result.json", "sweep.csv"]


def test_ctrl_c_keeps_finished_points_and_rerun_completes(tmp_path):
    out = tmp_path / "interrupted"
    # three points walked in a chain (2500 the seed, then 2550, then 2600): the signal after the
    # seed's row leaves at least the last point to do, even if the machine is slow to send it
    # (a loaded machine once let the second point finish first, when there were two)
    args = ["sweep", REF, "--vary", "pole.stiffness=2500:2600:3", "--technique", "reoptimise",
            "--set", "optimisation.mesh_intervals=6", "--workers", 1, "--out", out, "--quiet"]
    p = subprocess.Popen([sys.executable, "-m", "vaultopt", *map(str, args)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and p.poll() is None:
            csv_ = out / "sweep.csv"
            if csv_.is_file() and len(csv_.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()
        p.send_signal(signal.SIGINT)
        t0 = time.perf_counter()
        _, err = p.communicate(timeout=60)
        stopped_in = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    rows = read_rows(out / "sweep.csv", ["pole.stiffness"])
    n = len(rows)
    assert f"interrupted; {n} finished point{'s' if n > 1 else ''} kept in" in err, err
    assert "Traceback" not in err
    assert stopped_in < 15.0          # stopped, not waiting for the running point (~2-5 s)
    kept = [r["pole.stiffness"] for r in rows]
    assert kept in ([2500.0], [2500.0, 2550.0]), kept              # the seed first, finished
    assert vaultopt.load_result(out / rows[0]["result_dir"]).kind == "optimise"
    assert not json.loads((out / "sweep.json").read_text())["complete"]
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    rows2 = read_rows(out / "sweep.csv", ["pole.stiffness"])
    assert [r["pole.stiffness"] for r in rows2] == [2500.0, 2550.0, 2600.0]
    assert [r["wall_s"] for r in rows2[:n]] == [r["wall_s"] for r in rows]  # kept, not redone
    assert rows2[1]["start"] == "pole.stiffness=2500"
    assert rows2[2]["start"] == "pole.stiffness=2550"
    assert json.loads((out / "sweep.json").read_text())["complete"]


def test_interrupt_while_drawing_still_writes_sweep_json(ref, tmp_path, monkeypatch, capsys):
    """A signal after the last point, while the figures are drawn, still leaves sweep.json
    (every point finished: "complete": true; before, there was none), and the command's line
    counts the points kept; one before any point finished says so."""
    from vaultopt._interrupt import Interrupted
    from vaultopt.cli import main

    def stopped(*a, **k):
        raise Interrupted()

    monkeypatch.setattr(rep, "sweep_figures", stopped)
    out = tmp_path / "late"
    args = ["sweep", str(REF), "--vary", "pole.stiffness=2400:2650:2", "--technique", "kept",
            "--workers", "0", "--out", str(out), "--quiet"]
    assert main(args) == 130
    assert "interrupted; 2 finished points kept in" in capsys.readouterr().err
    js = json.loads((out / "sweep.json").read_text())
    assert js["complete"] and not (out / "summary.md").exists()
    monkeypatch.setattr(sw, "run", stopped)           # before any point finished
    early = tmp_path / "early"
    assert main(args[:-2] + [str(early), "--quiet"]) == 130
    assert "interrupted; no point had finished" in capsys.readouterr().err
    assert not json.loads((early / "sweep.json").read_text())["complete"]


def test_local_workers_build_their_nlps_without_the_compiled_cache(monkeypatch):
    """A local worker has the compiled-NLP disk cache off (``sweep.WORKER_ENV``): it builds each
    NLP structure once and reuses it, which measured faster on the pole grid than the cache's
    libraries (docs/benchmarks.md, "The grid, eleventh round"), and starts no compiler beside
    the sweep; this process's setting is as before afterwards."""
    from vaultopt.solve import nlp_cache
    monkeypatch.setenv("VAULTOPT_NLP_CACHE", "1")
    eng = sw.open_engine(workers=1)
    try:
        assert eng.ex.submit(os.getenv, "VAULTOPT_NLP_CACHE").result(timeout=120) == "0"
        assert eng.ex.submit(nlp_cache.enabled).result(timeout=60) is False
        assert eng.ex.submit(os.getenv, "OMP_NUM_THREADS").result(timeout=60) == "1"
    finally:
        eng.close()
    assert os.environ["VAULTOPT_NLP_CACHE"] == "1" and nlp_cache.enabled()


def test_interrupt_stops_running_points(ref):
    """Closing the local engine on an interrupt terminates a point that is running (a mesh of 40
    intervals: well over 5 s), it does not wait for it."""
    p = set_keys(ref, {"optimisation.mesh_intervals": 40})
    env = os.environ.get("OMP_NUM_THREADS")
    eng = sw.open_engine(workers=1)
    assert os.environ["OMP_NUM_THREADS"] == "1"                # what the workers inherit
    fut = eng.submit(sw.Task("reoptimised", (0,), p.to_dict(), p.path, [(sw.OWN_GUESS, None)]))
    deadline = time.time() + 60
    while not fut.running() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    procs = list(eng.ex._processes.values())
    assert procs and not fut.done()
    t0 = time.perf_counter()
    eng.close(cancel=True)
    assert time.perf_counter() - t0 < 5.0
    assert all(pr.exitcode is not None for pr in procs)       # the worker is gone
    assert not fut.done() or fut.exception() is not None       # and its point never finished
    assert os.environ.get("OMP_NUM_THREADS") == env            # this process's as before


# ============================================================================ Dask
def test_dask_local_cluster(tmp_path, ref):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  env={"OMP_NUM_THREADS": "1"}) as cluster:
        t = vaultopt.sweep(set_keys(ref, {"optimisation.mesh_intervals": 6}),
                           vary={"pole.stiffness": [2500.0, 2550.0]}, technique="both",
                           scheduler=cluster.scheduler_address, out=tmp_path / "dask")
    assert [(r["pole.stiffness"], r["technique"]) for r in t.rows] == [
        (2500.0, "reoptimised"), (2500.0, "kept"), (2550.0, "reoptimised"), (2550.0, "kept")]
    reo = t.of("reoptimised")
    assert all(r["converged"] for r in reo)
    assert reo[1]["start"] == "pole.stiffness=2500"          # warm start through the cluster
    for r in t.rows:
        assert vaultopt.load_result(tmp_path / "dask" / r["result_dir"])


# ============================================================================ figures
def _fake_table():
    axes = sw.as_axes({"pole.stiffness": [2400.0, 2600.0, 2800.0], "pole.length": [4.4, 4.6]})
    rows = []
    for i, b in enumerate(axes[0].values):
        for j, length in enumerate(axes[1].values):
            ok = b < 2800.0
            for tech in ("reoptimised", "kept"):
                good = ok and (tech == "reoptimised" or (i, j) == (0, 0))
                rows.append({"pole.stiffness": b, "pole.length": length, "technique": tech,
                             "converged": good, "verified": good if tech == "reoptimised" else None,
                             "outcome": "valid" if good else "thrown_back",
                             "peak_height_m": 6.5 + 0.06 * i + 0.02 * j - (0.3 if tech == "kept" else 0),
                             "peak_x_m": -0.01, "release_time_s": 0.9, "work_fraction": 0.2,
                             "min_chord_ratio": 0.55, "max_bending_moment_Nm": 2600.0,
                             "status": "Solve_Succeeded", "missed": "" if good else
                             "throws the athlete back: at release the CoM moves back"
                             + ("; no valid vault: no vault meets every limit (...)"
                                if tech == "reoptimised" else ""),
                             "wall_s": 1.0, "result_dir": f"points/{tech}/{i}_{j}",
                             "start": "", "attempts": 1, "iterations": 10})
    return sw.SweepTable(axes=axes, rows=sw.sort_rows(sw.Grid(axes), rows))


def test_another_problem_in_the_sweep_directory_is_named_by_its_keys(ref, tmp_path):
    """Resuming into a directory of the same problem name swept with other values refuses and
    names the keys that differ (it said only "a different problem", also when the only
    difference was a key added by a newer vaultopt, absent from the directory's problem.toml)."""
    from vaultopt.results.store import ResultError
    from vaultopt.results.sweep_store import SweepStore

    grid = sw.Grid(sw.as_axes({"pole.stiffness": [2400.0, 2600.0]}))
    out = tmp_path / "s"
    SweepStore(out, ref, grid)                     # the directory: marker and problem.toml
    changed = set_keys(ref, {"optimisation.tol": 1e-7})
    with pytest.raises(ResultError) as e:
        SweepStore(out, changed, grid)
    assert "differs in optimisation.tol" in str(e.value) and "--force" in str(e.value)
    # a key the directory's problem.toml lacks, as an older vaultopt wrote it
    text = (out / "problem.toml").read_text()
    (out / "problem.toml").write_text("\n".join(
        ln for ln in text.splitlines() if not ln.startswith("torque_smoothing")))
    with pytest.raises(ResultError) as e:
        SweepStore(out, changed, grid)
    assert "optimisation.tol, optimisation.torque_smoothing" in str(e.value)
    assert "added by a newer vaultopt" in str(e.value)


def test_height_figure_joins_no_reoptimised_point_without_a_valid_vault(ref):
    """1-D: a re-optimised point without a valid vault is marked at its closest vault's height
    but no line leads to it (a coach would read the line as a height the technique reaches);
    the kept technique's vaults, valid or not, stay joined (thesis figs 6.8, 6.9)."""
    t = _fake_table()
    axes = (t.axes[0],)
    rows = [dict(r) for r in t.rows if r["pole.length"] == 4.4]
    for r in rows:
        del r["pole.length"]
    t1 = sw.SweepTable(axes=axes, rows=sw.sort_rows(sw.Grid(axes), rows))
    closest = next(r["peak_height_m"] for r in rows
                   if r["technique"] == "reoptimised" and not r["converged"])
    kept = sorted(r["peak_height_m"] for r in rows if r["technique"] == "kept")
    ax = rep.height_figure(t1, ref).axes[0]
    joined = [np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()
              if np.isfinite(np.asarray(ln.get_ydata(), float)).sum() >= 2]
    assert not any(np.any(np.isclose(y, closest)) for y in joined)
    assert any(sorted(y[np.isfinite(y)]) == kept for y in joined)     # kept: one line
    marked = [ln for ln in ax.get_lines() if len(ln.get_ydata()) == 1
              and np.isclose(ln.get_ydata()[0], closest)]
    assert marked                                                     # but it is marked
    (leg,) = ax.figure.legends
    labels = [h.get_text() for h in leg.get_texts()]
    assert any("closest vault found" in x for x in labels)
    # below the axes, not over points near the grid's ends (it was inside, "best" placed)
    fig = ax.figure
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    assert leg.get_window_extent(r).y1 <= ax.get_tightbbox(r).y0 + 1.0


def test_height_map_and_summary(ref):
    t = _fake_table()
    a = figure_files(rep.sweep_figures(t, ref))
    b = figure_files(rep.sweep_figures(t, ref))
    assert set(a) == {"figures/height_map.png", "figures/height_map.svg"}
    assert a == b                                               # byte-reproducible
    fig = rep.height_map_figure(t, ref)
    assert fig.get_suptitle().endswith("(white contours every 5 cm)")   # 6.50 ... 6.58 m
    lo, hi = fig.axes[0].collections[0].get_clim()
    assert hi - lo >= rep.MAP_MIN_SPAN_M - 1e-12       # a few cm are not the whole colour range
    # a valid kept vault that breaks limits is ringed on the map too, with a legend entry
    kept00 = next(r for r in t.rows if r["technique"] == "kept" and r["converged"])
    kept00["missed"] = sw.BREAKS_LIMITS + "wrist torque rate x; shoulder angle y"
    labels = [x.get_text() for x in rep.height_map_figure(t, ref).legends[0].get_texts()]
    assert any(x.startswith("ringed: valid vault, breaks limits") for x in labels), labels
    kept00["missed"] = ""
    md = rep.summary_md(t, ref)
    assert "**Best pole for this athlete: B = 2600 N m², L = 4.6 m -> 6.580 m**" in md
    # the release time as people read it (it read "release at 0.930 s")
    best = t.best()
    assert f"release at {best['release_time_s'] * 1e3:.0f} ms after take-off" in md
    assert f"release at {best['release_time_s']:.3f} s" not in md
    # the peak at -0.010 m is where the bar-zone limit holds it, said in words
    assert ("peak at x = -0.010 m (held there by the bar-zone limit, 1 cm inside its end "
            "towards the box)") in md
    assert "B = 2600 only, L in [4.4, 4.6]" in md
    assert ("The range reaches the edge of the grid in L (at 4.4 and 4.6): points beyond it "
            "may be within 5 cm too.") in md
    # how much lower the next best is, and that one step stiffer gives no valid vault
    assert "Next best: B = 2600 N m², L = 4.4 m, 2.0 cm lower." in md
    assert ("One grid step from the best there is no valid vault: B = 2800 N m² (throws the "
            "athlete back).") in md
    # a verdict that is not conclusive is shaded lighter than a proven one on the map
    assert rep._shade("peak short of the bar zone (not proven)") != rep._shade(
        "peak short of the bar zone")
    assert "| kept | 6 | 1 | 5 | 5 throws the athlete back |" in md
    assert "| re-optimised | 6 | 4 | 2 | 2 throws the athlete back |" in md
    # the points without a valid vault, each reason in full (it was cut at 300 characters,
    # before the words that say whether the verdict is proven)
    long = ("no valid vault found, not proven infeasible: " + "x" * 400
            + "; still shrinking when the search was stopped")
    t.rows[-1]["missed"] = long
    md = rep.summary_md(t, ref)
    assert "## Points without a valid vault" in md and long in md
    # a conclusive verdict is the tool's rule, said as such (it was called "proven")
    assert "shrank by less than 30 % with a finer mesh, the verdict's rule, not a proof" in md


def test_reason_of_a_conclusive_verdict_names_the_limit_its_closest_vault_misses():
    """A re-optimised point proven to have no valid vault whose closest vault re-simulates as a
    valid vault has no outcome words: its reason is the first limit that vault misses, not the
    bare "no valid vault" (B 2800 N m², L 4.5 m of the shipped pole map). Other verdicts keep
    their own leading words."""
    base = dict(technique="reoptimised", converged=False, verified=False, outcome="valid")
    proven = dict(base, missed=(
        "no valid vault: no vault meets every limit (least violation 0.18 on 12 -> 0.12 on 24 "
        "intervals: no longer shrinking with a finer mesh); the closest vault found on 24 "
        "intervals (least weighted violation of the limits, the model's equations exact) "
        "misses; body angle at release (inverted) 2.291 rad < 2.4 rad at t = 0.849 s; "
        "work 21 % > 20 %"))
    assert rep.reason_of(proven) == (
        "the closest vault misses: body angle at release (inverted)")
    capped = dict(base, missed=(
        "no valid vault: stopped by the time limit of 60 s before a verdict (x); the solver's "
        "last iterate (not a solution of the model's equations either) misses; work 30 % > 20 %"))
    assert rep.reason_of(capped) == "no valid vault (not proven)"
    open_ = dict(base, missed="no valid vault found, not proven infeasible: least violation ...")
    assert rep.reason_of(open_) == "no valid vault found, not proven infeasible"
    back = dict(base, outcome="thrown_back", missed="throws the athlete back; " + proven["missed"])
    assert rep.reason_of(back) == "throws the athlete back"
    # the outcome of a closest vault whose search was not conclusive is not a settled reason
    # (B 2700 N m², L 4.5 m of the pole map: still shrinking on 48 intervals)
    short = dict(base, outcome="peak_outside_bar_zone", missed=(
        "peak short of the bar zone; " + open_["missed"]))
    assert rep.reason_of(short) == "peak short of the bar zone (not proven)"
    assert rep.reason_of(dict(short, technique="kept", missed="peak short of the bar zone: x")) \
        == "peak short of the bar zone"          # a simulated vault: its outcome is a fact


def test_summary_gives_each_step_not_a_line_through_a_peak(ref):
    """The 1-D summary gives the height change between neighbouring grid values and where the
    highest valid vault lies. A straight line through a peaked curve read as "the stiffness
    hardly matters" (its slope near zero), and one through the points before an infeasible one
    as "stiffer is better" (a new user's reading of the shipped stiffness sweep)."""
    t = _fake_table()
    axes = (t.axes[0],)
    rows = []
    for r in t.rows:
        if r["pole.length"] == 4.4:
            r = {k: v for k, v in r.items() if k != "pole.length"}
            if r["technique"] == "reoptimised" and r["pole.stiffness"] == 2600.0:
                r["peak_height_m"] = 6.62              # a peak: 6.500 -> 6.620, then not valid
            rows.append(r)
    md = rep.summary_md(sw.SweepTable(axes=axes, rows=sw.sort_rows(sw.Grid(axes), rows)), ref)
    assert ("Re-optimised, step by step in B (N m²): 2400 → 2600: +0.120 m; "
            "2600 → 2800: no valid vault at 2800.") in md
    assert "B = 2600 only (1 of 3 points)" in md        # not "B in [2600, 2600]"
    assert "straight line" not in md
    # rising to the last value: the edge of the grid is said
    for r in rows:
        if r["pole.stiffness"] == 2800.0 and r["technique"] == "reoptimised":
            r.update(converged=True, verified=True, outcome="valid", missed="",
                     peak_height_m=6.70)
    md = rep.summary_md(sw.SweepTable(axes=axes, rows=sw.sort_rows(sw.Grid(axes), rows)), ref)
    assert "2600 → 2800: +0.080 m. Heights between grid values were not computed." in md
    assert "The best point lies on the edge of the grid in B: the optimum may lie beyond it" in md


def test_a_kept_vault_beyond_the_limits_says_so(ref, capsys):
    """The problem's own (hand-tuned) torques give a valid vault at the reference point, but
    break four limits of the problem: the kept row says so in ``missed`` (it was empty: "valid"
    read as a vault within the athlete's limits), and the summary lists it."""
    t = vaultopt.sweep(ref, vary={"takeoff.vx": [-8.7, -8.6]}, technique="kept", workers=0)
    row = next(r for r in t.rows if r["takeoff.vx"] == -8.7)
    assert row["converged"] is True and row["outcome"] == "valid"
    assert row["missed"].startswith("valid vault, breaks limits of the problem: wrist torque rate")
    assert rep.n_limits_broken(row) == 4        # the CLI's progress line: "valid, breaks 4 limits"
    md = rep.summary_md(t, ref)
    assert "## Valid vaults that break limits of the problem" in md
    assert "| -8.7 | 6.472 | kept: valid, breaks limits (below) |" in md
    assert "a valid vault that breaks 4 limits of the problem (below)." in md   # the best
    ax = rep.height_figure(t, ref).axes[0]       # and the figure rings it, with a legend entry
    labels = [x.get_text() for x in ax.figure.legends[0].get_texts()]
    assert "valid vault, breaks limits of the problem (summary.md)" in labels
    from vaultopt.cli.sweep import _report
    _report(t, ref, "DIR")                       # the command's line counts it apart
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("kept: 2 points, 1 valid vault (it breaks limits of the problem: "
                           "summary.md), 1 without one"), line
    # a kept vault that is not valid names the limits it breaks too (B 2222: 35 % work)
    t = vaultopt.sweep(ref, vary={"pole.stiffness": [2222.0]}, technique="kept", workers=0)
    (row,) = t.rows
    assert row["missed"].startswith("peak beyond the bar zone: ")
    assert "; it also breaks limits of the problem: " in row["missed"]
    assert "positive joint work" in row["missed"]
    assert rep.reason_of(row) == "peak beyond the bar zone"


def test_a_point_whose_worker_dies_is_not_computed_and_said_so(ref, capsys):
    """A worker process killed under a running point (SIGKILL, as the out-of-memory killer does):
    the point is a row "not computed" with the reason in words, the sweep goes on with new
    workers, and neither the command's line nor summary.md counts it among the points without
    a valid vault."""
    from vaultopt.cli.sweep import _report
    from vaultopt.reporting.sweep_report import summary_md

    p = set_keys(ref, {"optimisation.mesh_intervals": 6})
    eng = sw.open_engine(workers=1)
    submit = eng.submit

    def killing(task):
        fut = submit(task)
        if task.idx == (1,):
            deadline = time.time() + 60
            while not fut.running() and time.time() < deadline:
                time.sleep(0.02)
            for proc in list(eng.ex._processes.values()):
                os.kill(proc.pid, signal.SIGKILL)
        return fut

    eng.submit = killing
    table = sw.run(p, {"pole.stiffness": "2500:2600:3"}, technique="reoptimise", engine=eng,
                   second_pass=False)
    rows = {r["pole.stiffness"]: r for r in table.rows}
    dead = rows[2550.0]
    assert dead["outcome"] == "error" and sw.WORKER_DIED in dead["missed"], dead["missed"]
    assert "BrokenProcessPool" not in dead["missed"]
    assert rows[2500.0]["outcome"] != "error" and rows[2600.0]["outcome"] != "error"
    n = table.counts()["reoptimised"]
    assert n["errors"] == 1
    _report(table, p, "DIR")
    line = capsys.readouterr().out.splitlines()[0]
    assert f"{n['infeasible'] - 1} without one" in line and "1 not computed" in line, line
    assert "rerun into the same --out to compute it" in line
    md = summary_md(table, p)
    assert "## Points not computed" in md and sw.WORKER_DIED in md
    without = md.split("## Points without a valid vault")[-1] if "without a valid" in md else ""
    assert "2550" not in without
    assert re.search(r"\| re-optimised \| 3 \| \d \| \d \| [^|]* \| 1 \|", md), md


def test_an_unguarded_script_stops_with_the_reason_and_no_rows(tmp_path):
    """A script calling vaultopt.sweep with worker processes but without the ``__main__``
    guard: every worker's import of the script stops at the call (UNGUARDED), and the sweep
    stops with a SweepError that says why (NO_POINT_FINISHED), writing no row -- before, it
    wrote every point as killed by a signal and a headline "no point gives a valid vault"."""
    script = tmp_path / "unguarded.py"
    out = tmp_path / "out"
    script.write_text(
        "import vaultopt\n"
        f"vaultopt.sweep({str(REF)!r}, vary={{'pole.stiffness': '2500:2600:2'}}, "
        f"technique='reoptimise', workers=1, out={str(out)!r})\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=180)
    assert r.returncode == 1
    assert sw.UNGUARDED in r.stderr                              # what the worker said
    last = r.stderr.strip().splitlines()[-1]
    assert last == f"vaultopt.solve.sweep.SweepError: {sw.NO_POINT_FINISHED}", last
    assert "if __name__ == \"__main__\":" in sw.NO_POINT_FINISHED
    assert (out / "sweep.csv").read_text().strip().count("\n") == 0     # the header only
    assert not json.loads((out / "sweep.json").read_text())["complete"]
    assert not (out / "summary.md").exists()


def test_technique_names_and_one_line_cli_errors():
    """"reoptimised" (the row value) also names the choice; any other name is a SweepError that
    names the choices, without a CLI flag in the API's words, and a table asked for an unknown
    technique says so instead of returning no rows. The CLI's argparse errors are one line."""
    assert sw.techniques_of("reoptimised") == sw.techniques_of("reoptimise") == ("reoptimised",)
    assert sw.techniques_of("both") == ("reoptimised", "kept")
    with pytest.raises(sw.SweepError, match=r"^technique: must be one of reoptimise, kept, "
                                            r"both \(got 'bogus'\)"):
        sw.techniques_of("bogus")
    t = _fake_table()
    assert t.of("reoptimise") == t.of("reoptimised") and len(t.of("kept")) == 6
    with pytest.raises(sw.SweepError, match="must be one of reoptimised, kept"):
        t.of("bogus")
    r = cli("sweep", REF, "--vary", "pole.stiffness=2400:2500:2", "--technique", "bogus")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [
        "vaultopt sweep: error: argument --technique: invalid choice: 'bogus' (choose from "
        "'reoptimise', 'kept', 'both') (vaultopt sweep -h lists the options)"], r.stderr
    from vaultopt.cli import build_parser
    a = build_parser("sweep").parse_args(["sweep", str(REF), "--vary", "pole.stiffness=1:2:2",
                                          "--technique", "reoptimised"])
    assert a.technique == "reoptimise"
