"""compare and export on real small results (vaultopt/compare.py, export.py, report.py,
cli_report.py): the table and the differences in words, the coach CSV's sampling and columns,
the report's numbers, the robustness re-simulations, refusing to overwrite, and atomic writes
when the process is killed mid-write."""
from __future__ import annotations

import csv
import io
import json
import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vaultopt.reporting import compare as cmp
from vaultopt.reporting import runs as rn
from vaultopt.reporting import export as ex
from vaultopt.reporting import report as rp
from vaultopt.cli import main
from vaultopt.problem import TorqueProfile, load_problem, problem_from_dict
from vaultopt.results.store import ResultError, load_result, write_result_dir
from vaultopt.results.writing import write_simulation
from vaultopt.solve.workflows import simulate_problem

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "reijne2016.toml"
#: a hand-made profile that gives a valid ~6.0 m vault on the reference problem
ALT = TorqueProfile([0.0, 0.3, 0.6, 1.0], [[0, 0], [100, 200], [100, 300], [0, 100]])


def _read_csv(text):
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def res(tmp_path_factory):
    """Three real results: the shipped problem with zero torques ("hand"), with the ALT torques ("alt",
    kind simulate) and the same vault stored as an optimiser result ("opt")."""
    d = tmp_path_factory.mktemp("results")
    # the shipped problem with a zero "hand-tuned" profile (which throws the athlete back)
    raw = load_problem(SHIPPED).to_dict()
    raw["torques"] = {"time": [0.0, 0.5, 1.0], "M1": [0.0, 0.0, 0.0], "M2": [0.0, 0.0, 0.0]}
    prob = problem_from_dict(raw, path=str(SHIPPED))
    (d / "reijne2016.toml").write_text(prob.to_toml())
    write_simulation(prob, simulate_problem(prob), d / "hand", argv=["test"])
    write_simulation(prob, simulate_problem(prob, ALT), d / "alt", argv=["test"], torques=ALT)
    alt = d / "alt"
    s = json.loads((alt / "summary.json").read_text())
    sol = {k: v for k, v in s.items()
           if k not in ("outcome", "outcome_reason", "decathlon_points", "released")}
    sol.update(converged=True, status="Solve_Succeeded",
               resimulated_peak_height_m=s["peak_height_m"] - 0.002,
               pole={"stiffness": prob.pole.stiffness, "length": prob.pole.length})
    files = {"solution.json": json.dumps(sol),
             "trajectory.csv": (alt / "trajectory.csv").read_text(),
             "torques.csv": (alt / "torques.csv").read_text(),
             "problem.toml": (alt / "problem.toml").read_text()}
    write_result_dir(d / "opt", files, kind="optimise", argv=["test"])
    return d


@pytest.fixture(scope="module")
def runs(res):
    return {n: rn.load_run(res / n) for n in ("hand", "alt", "opt")}


# ============================================================================ loading
def test_load_runs_of_both_kinds(res, runs):
    hand, alt, opt = runs["hand"], runs["alt"], runs["opt"]
    assert (hand.kind, alt.kind, opt.kind) == ("simulate", "simulate", "optimise")
    s = json.loads((res / "alt" / "summary.json").read_text())
    assert alt.peak_height_m == pytest.approx(s["peak_height_m"])
    assert alt.decathlon_points == s["decathlon_points"]
    assert 5.9 < alt.peak_height_m < 6.1 and alt.valid
    assert not hand.valid and hand.outcome == "thrown_back"
    # optimiser results: the re-simulated height is the one quoted; points follow from it
    assert opt.peak_height_m == pytest.approx(s["peak_height_m"] - 0.002)
    assert opt.outcome == "valid" and opt.released
    assert opt.torques == ALT and alt.torques == ALT
    assert opt.pole_properties.stiffness == 2522.0
    assert opt.problem.name == "reijne2016"
    np.testing.assert_allclose(opt.initial_state()[:4], [3.57, 1.72, 0.4, 0.0])


def test_refuses_what_is_not_a_result(res, tmp_path):
    with pytest.raises(ResultError, match="not a vaultopt result directory"):
        rn.load_run(tmp_path)
    with pytest.raises(ResultError, match="not a directory"):
        rn.load_run(tmp_path / "missing")
    (tmp_path / "x.csv").write_text("a,b\n")
    with pytest.raises(ResultError, match="not a result directory or a problem file"):
        rn.load_run(tmp_path / "x.csv")


def test_problem_file_is_simulated_on_the_fly(res, runs):
    r = rn.load_run(res / "reijne2016.toml")
    assert r.kind == "problem" and r.label == "reijne2016"
    assert r.peak_height_m == pytest.approx(runs["hand"].peak_height_m, abs=1e-9)


# ============================================================================ table and words
def test_table_holds_the_numbers_of_each_run(runs):
    alt, hand = runs["alt"], runs["hand"]
    t = cmp.comparison_table([alt, hand])
    assert t["header"][2:] == ["alt", "hand", "alt − hand"]
    rows = {r[0]: r for r in t["rows"]}
    ph = rows["peak CoM height above ground"]
    assert ph[2:] == [f"{alt.peak_height_m:.3f}", f"{hand.peak_height_m:.3f}",
                      f"{alt.peak_height_m - hand.peak_height_m:+.3f}"]
    # the hand result is thrown back: no decathlon points (not 0)
    assert hand.decathlon_points is None
    assert rows["decathlon points"][2:] == [str(alt.decathlon_points), "—", "—"]
    assert rows["peak in the bar zone"][2:4] == ["yes", "no"]
    for key in ("release time", "minimum chord / L", "largest pole bending moment",
                "shoulder net work W2", "shoulder positive work", "shoulder peak power",
                "wrist peak torque M1", "kinetic energy at release",
                "potential energy at release (from the box)"):
        assert key in rows, key
    assert rows["shoulder net work W2"][2] == f"{alt.get('W2_net_J'):.0f}"
    md = cmp.table_markdown(t)
    assert md.count("\n") == len(t["rows"]) + 2 and "| alt − hand |" in md.splitlines()[0]
    head, body = _read_csv(cmp.table_csv(t))
    assert head == t["header"] and len(body) == len(t["rows"])


def test_differences_are_stated_in_words(runs):
    alt, hand = runs["alt"], runs["hand"]
    words = cmp.differences(alt, hand)
    dt_ms = round((alt.release_time_s - hand.release_time_s) * 1000)
    assert dt_ms > 0
    assert any(f"alt releases {dt_ms} ms later" in s for s in words), words
    dh = round((alt.peak_height_m - hand.peak_height_m) * 100)
    assert any(f"alt peaks {dh} cm higher than hand" in s for s in words)
    assert ("peak shoulder torque 300 N m swinging the body up at 600 ms (hand: none)"
            in words), words
    assert any("hand is not a valid vault" in s for s in words)
    back = cmp.differences(hand, alt)
    assert any(f"hand releases {dt_ms} ms earlier" in s for s in back)


# ============================================================================ compare command
def test_compare_command_writes_table_and_figures(res, tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", str(res / "alt"), str(res / "hand"), str(res / "reijne2016.toml"),
               "--labels",
               "optimal,hand-tuned,problem", "--out", str(out), "--vector", "none"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "optimal against hand-tuned:" in text and "ms later" in text
    assert "optimal − problem" in text
    head, body = _read_csv((out / "comparison.csv").read_text())
    assert head[2:5] == ["optimal", "hand-tuned", "problem"]
    peak = next(r for r in body if r[0] == "peak CoM height above ground")
    assert float(peak[2]) == pytest.approx(load_result(res / "alt").summary["peak_height_m"],
                                           abs=5e-4)
    assert peak[3] == peak[4]  # the problem file simulated on the fly = the "hand" result
    md = (out / "comparison.md").read_text()
    assert "![torques](figures/torques.png)" in md and "## optimal against hand-tuned" in md
    for name in cmp.FIGURES:
        assert (out / "figures" / f"{name}.png").stat().st_size > 20_000
    assert not list((out / "figures").glob("*.svg"))
    meta = json.loads((out / "result.json").read_text())
    assert meta["kind"] == "compare" and len(meta["inputs"]) == 3
    # a compare output is not an input
    with pytest.raises(ResultError, match="output of 'vaultopt compare'"):
        rn.load_run(out)


def test_compare_refuses_to_overwrite(res, tmp_path, capsys):
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["compare", str(res / "alt"), str(res / "hand"), "--out", str(out)])
    assert rc == 2
    # not a directory vaultopt wrote: refused even with --force (tests/test_safety.py)
    assert "not replaced: it is not a result directory vaultopt wrote" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    assert main(["compare", "--labels", "a,b", str(res / "alt")]) == 2
    assert "at least two" in capsys.readouterr().err
    assert main(["compare", str(res / "alt"), str(tmp_path / "nothing")]) == 2
    assert "not a directory" in capsys.readouterr().err


# ============================================================================ export
@pytest.fixture(scope="module")
def exported(res, tmp_path_factory):
    """`vaultopt export` of the optimiser result (hand-tuned baseline, robustness, no GIF)."""
    out = tmp_path_factory.mktemp("exp") / "opt-export"
    t0 = time.perf_counter()
    rc = main(["export", str(res / "opt"), "--out", str(out), "--vector", "none", "--quiet",
               "--no-animation"])
    assert rc == 0
    return out, time.perf_counter() - t0


def test_export_technique_csv_sampling_and_columns(exported, runs):
    out, _ = exported
    opt = runs["opt"]
    head, body = _read_csv((out / "opt_technique.csv").read_text())
    assert head[:5] == ["time_ms", "phase", "technique", "M1_Nm", "M2_Nm"]
    for c in ("phi_deg", "theta_deg", "beta_deg", "dphi_degps", "dtheta_degps", "dbeta_degps",
              "chord_ratio", "com_height_m"):
        assert c in head, c
    t = np.array([float(r[0]) for r in body])
    np.testing.assert_allclose(np.diff(t), 10.0, atol=1e-9)
    T_ms = opt.release_time_s * 1000
    assert t[0] == 0.0 and t[-1] <= T_ms < t[-1] + 10.0
    cols = {h: [r[i] for r in body] for i, h in enumerate(head)}
    # values: degrees and N m of the trajectory at those times
    tr = opt.trajectory
    k = 30  # 300 ms
    assert float(cols["M2_Nm"][k]) == pytest.approx(200.0, abs=0.05)
    assert float(cols["phi_deg"][k]) == pytest.approx(
        math.degrees(np.interp(0.3, tr["time_s"], tr["phi_rad"])), abs=0.006)
    assert float(cols["dtheta_degps"][k]) == pytest.approx(
        math.degrees(np.interp(0.3, tr["time_s"], tr["dtheta_radps"])), abs=0.06)
    # phases in order, changing at the events
    phases = cols["phase"]
    order = ["bend", "recoil", "past_vertical"]
    idx = [order.index(p) for p in phases]
    assert idx == sorted(idx) and phases[0] == "bend"
    ev = {r[0]: r for r in _read_csv((out / "opt_events.csv").read_text())[1]}
    assert list(ev) == ["take-off", "max_bend", "pole_vertical", "release", "peak"]
    t_bend = float(ev["max_bend"][1])
    assert all(p == "bend" for p, tt in zip(phases, t) if tt < t_bend)
    assert all(p != "bend" for p, tt in zip(phases, t) if tt >= t_bend)
    assert float(ev["release"][1]) == pytest.approx(T_ms, abs=0.05)
    assert float(ev["max_bend"][4]) == pytest.approx(opt.get("min_chord_ratio"), abs=1e-4)
    assert float(ev["peak"][2]) == pytest.approx(opt.peak_height_m, abs=5e-4)


def test_export_rate_option(runs):
    alt = runs["alt"]
    cols = ex.coach_columns(alt, rate=250.0)
    t = cols["time_ms"]
    assert len(t) == math.floor(alt.release_time_s * 250 + 1e-9) + 1
    np.testing.assert_allclose(np.diff(t), 4.0)
    with pytest.raises(ValueError):
        ex.coach_columns(alt, rate=0.0)


def test_report_contains_the_numbers_of_its_solution(exported, runs):
    out, _seconds = exported
    opt, hand = runs["opt"], runs["hand"]
    html = (out / "report.html").read_text()
    assert f"{opt.peak_height_m:.2f} m" in html
    assert f">{opt.decathlon_points}<" in html
    assert f"release {opt.release_time_s * 1e3:.0f} ms after take-off" in html
    assert "converged" in html and "Solve_Succeeded" in html
    # compared with the hand-tuned profile of its problem, in words
    assert "What changes against hand-tuned" in html
    dh = round((opt.peak_height_m - hand.peak_height_m) * 100)
    assert f"{dh} cm higher</b> than hand-tuned" in html
    assert f"{round((opt.release_time_s - hand.release_time_s) * 1000)} ms later" in html
    assert "Shoulders" in html and "while the pole bends" in html
    # simplifications in plain language, figures embedded
    for words in ("No energy is lost", "two rigid parts", "no mass"):
        assert words in html
    assert html.count("data:image/png;base64,") == 3   # vault, torques, pole load envelope
    # robustness: re-simulated numbers in the report and the CSV agree
    head, body = _read_csv((out / "robustness.csv").read_text())
    assert len(body) == 9 and body[0][0] == "nominal"
    for r in body[1:]:
        assert f"<td>{float(r[2]):.2f} m</td>" in html
    meta = json.loads((out / "export.json").read_text())
    assert meta["compared_against"][0]["label"] == "hand-tuned"
    # (no timing assertion: timings are measured in bench/, not asserted)


def test_robustness_is_resimulated(exported, runs):
    out, _ = exported
    rob = json.loads((out / "export.json").read_text())["robustness"]
    nominal = rob["nominal"]
    # the re-simulation reproduces the stored trajectory's vault
    assert nominal["peak_height_m"] == pytest.approx(runs["alt"].peak_height_m, abs=1e-6)
    cases = {c["case"]: c for c in rob["cases"]}
    assert set(cases) == {"M1 -5%", "M1 +5%", "M2 -5%", "M2 +5%", "all -5%", "all +5%",
                          "shift -20 ms", "shift +20 ms"}
    for c in cases.values():
        assert c["loss_m"] == pytest.approx(nominal["peak_height_m"] - c["peak_height_m"])
    # the shoulder torque matters: 5 % of it moves the peak by centimetres, in opposite senses
    assert cases["M2 -5%"]["loss_m"] > 0.01 and cases["M2 +5%"]["loss_m"] < -0.01
    assert len({round(c["peak_height_m"], 6) for c in cases.values()}) == 8


def test_robustness_cases_are_the_perturbed_profiles():
    cases = rp.robustness_cases(ALT)
    assert len(cases) == 8
    by = {c["case"]: c["profile"] for c in cases}
    np.testing.assert_allclose(by["M2 +5%"].M[:, 1], ALT.M[:, 1] * 1.05)
    np.testing.assert_allclose(by["M2 +5%"].M[:, 0], ALT.M[:, 0])
    np.testing.assert_allclose(by["shift +20 ms"].value(0.32), ALT.value(0.30))
    np.testing.assert_allclose(by["shift -20 ms"].value(0.28), ALT.value(0.30))


def test_export_of_the_hand_tuned_result_itself(res, tmp_path, capsys, runs):
    out = tmp_path / "e"
    assert main(["export", str(res / "hand"), "--out", str(out), "--vector", "none",
                 "--quiet", "--no-animation", "--no-robustness", "--rate", "50"]) == 0
    pts = runs["hand"].decathlon_points
    assert f"{'no' if pts is None else pts} decathlon points" in capsys.readouterr().out
    html = (out / "report.html").read_text()
    assert "hand-tuned technique itself" in html
    assert f"{runs['hand'].peak_height_m:.2f} m" in html
    _, body = _read_csv((out / "hand_technique.csv").read_text())
    assert float(body[1][0]) == pytest.approx(20.0)
    # refuses to overwrite; --force replaces
    assert main(["export", str(res / "hand"), "--out", str(out), "--quiet"]) == 2
    assert "use --force" in capsys.readouterr().err
    assert main(["export", str(res / "hand"), "--out", str(out), "--vector", "none", "--quiet",
                 "--no-animation", "--no-robustness", "--force"]) == 0
    _, body = _read_csv((out / "hand_technique.csv").read_text())
    assert float(body[1][0]) == pytest.approx(10.0)
    assert main(["export", str(res / "hand"), "--rate", "-1"]) == 2


# ============================================================================ atomic writes
SLOW_WRITER = r"""
import os, sys, time
import vaultopt.results.store as R
real = os.fsync
def slow_fsync(fd):
    real(fd)
    print("FSYNC", flush=True)
    time.sleep(60)
R.os.fsync = slow_fsync
from vaultopt.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _start_and_interrupt(args, sig, tmp_path):
    """Run ``vaultopt ARGS`` with a writer that stalls after the first file; send ``sig`` once
    the writing has begun; return the exit code."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-c", SLOW_WRITER, *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + 90
        buf = ""
        while "FSYNC" not in buf:
            if time.monotonic() > deadline or p.poll() is not None:
                raise AssertionError(f"writer never started: {buf}\n{p.stderr.read()}")
            r, _, _ = select.select([p.stdout], [], [], 1.0)
            if r:
                buf += p.stdout.readline()
        p.send_signal(sig)
        return p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def _debris(parent: Path, name: str):
    return [q.name for q in parent.iterdir() if q.name.startswith(f".{name}.")]


def test_killed_export_leaves_no_result(res, tmp_path):
    out = tmp_path / "killed"
    rc = _start_and_interrupt(["export", str(res / "alt"), "--out", str(out), "--quiet",
                               "--vector", "none", "--no-robustness", "--no-animation"],
                              signal.SIGKILL, tmp_path)
    assert rc == -signal.SIGKILL
    assert not out.exists()
    # what the killed run leaves is a hidden temporary sibling, never a result
    for name in _debris(tmp_path, "killed"):
        with pytest.raises(ResultError):
            load_result(tmp_path / name)


def test_killed_forced_rewrite_keeps_the_old_result(res, tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", str(res / "alt"), str(res / "hand"), "--out", str(out),
                 "--vector", "none"]) == 0
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    rc = _start_and_interrupt(["compare", str(res / "hand"), str(res / "alt"), "--out",
                               str(out), "--force", "--vector", "none"], signal.SIGKILL,
                              tmp_path)
    assert rc == -signal.SIGKILL
    after = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before


def test_interrupted_compare_cleans_up(res, tmp_path):
    out = tmp_path / "cmp"
    rc = _start_and_interrupt(["compare", str(res / "alt"), str(res / "hand"), "--out",
                               str(out), "--vector", "none"], signal.SIGINT, tmp_path)
    assert rc == 130
    assert not out.exists() and _debris(tmp_path, "cmp") == []


def test_the_hand_tuned_result_given_is_not_drawn_twice(runs):
    """Exporting an optimum against the -handtuned result of its problem (a simulation of the
    problem's own [torques], labelled by its directory name) compares with it once: before, the
    problem's hand-tuned technique was simulated on the fly as well, and both curves, legends and
    sentences appeared ("hand-tuned" and "hand")."""
    opt, hand = runs["opt"], runs["hand"]
    assert rp.is_hand_tuned_of(hand, opt.problem) and not rp.is_hand_tuned_of(runs["alt"],
                                                                               opt.problem)
    files = ex.export_files([opt, hand], robustness=False, animation=False, vector=None)
    against = [o["label"] for o in json.loads(files["export.json"])["compared_against"]]
    assert against == ["hand"]
    files = ex.export_files([opt, runs["alt"]], robustness=False, animation=False, vector=None)
    against = [o["label"] for o in json.loads(files["export.json"])["compared_against"]]
    assert against == ["hand-tuned", "alt"]          # another technique: the baseline too
