"""The files of result directories: one schema for summary.json and solution.json (unit-suffixed
pole keys, every key documented in docs/results-format.md), and replays of a result with its own
pole, take-off and release time (issue 9)."""
import json
import re
import subprocess
from pathlib import Path

import pytest

import vaultopt
from vaultopt.cli import main
from vaultopt.reporting.runs import load_run

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
FREE_POLE = ROOT / "problems" / "reijne2016-pole.toml"
POLE_KEYS = {"stiffness_Nm2", "length_m", "axial_stiffness_N"}


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    """A simulation of the reference problem and a free-pole optimisation (the optimum's pole
    differs from the file's)."""
    d = tmp_path_factory.mktemp("results")
    problem = vaultopt.load_problem(FREE_POLE)
    res = vaultopt.optimise(problem)
    assert res.converged
    vaultopt.write_optimisation(problem, res, d / "opt", argv=["test"])
    vaultopt.write_simulation(vaultopt.load_problem(REF),
                              vaultopt.simulate(vaultopt.load_problem(REF)), d / "sim",
                              argv=["test"])
    return d


def test_pole_keys_carry_their_units(dirs):
    """summary.json and solution.json name the pole the same way, with units; the readers
    (the reporting's Run) read both."""
    sol = json.loads((dirs / "opt" / "solution.json").read_text())
    summ = json.loads((dirs / "sim" / "summary.json").read_text())
    assert set(sol["pole"]) == POLE_KEYS == set(summ["pole"])
    opt = vaultopt.load_problem(dirs / "opt" / "optimal_problem.toml")
    assert sol["pole"]["stiffness_Nm2"] == opt.pole.stiffness != 2522.0
    assert load_run(dirs / "opt").pole_properties == opt.pole
    assert load_run(dirs / "sim").pole_properties == vaultopt.load_problem(REF).pole


def _documented(key: str, doc: str) -> bool:
    pattern = re.sub(r"^([WPM])[0-9]+_", r"\1<k>_", key)
    return f"`{pattern}`" in doc


def test_every_key_is_documented(dirs):
    """docs/results-format.md names every key of summary.json, solution.json and result.json
    (per-joint keys as W<k>_net_J, ...)."""
    doc = (ROOT / "docs" / "results-format.md").read_text()
    summ = json.loads((dirs / "sim" / "summary.json").read_text())
    sol = json.loads((dirs / "opt" / "solution.json").read_text())
    meta = json.loads((dirs / "opt" / "result.json").read_text())
    keys = set(summ) | set(sol) | set(meta) | set(summ["pole"]) | set(sol["takeoff"])
    keys |= set(sol["solver"]) | set(sol["solver"]["history"][0]) | set(meta["code"])
    keys |= set(meta["versions"])
    missing = sorted(k for k in keys if not _documented(k, doc))
    assert missing == []


def test_load_result_gives_the_problem(dirs, tmp_path):
    """Result.problem is the Problem of problem.toml; None, with a note, when unreadable."""
    r = vaultopt.load_result(dirs / "sim")
    assert isinstance(r.problem, vaultopt.Problem) and r.notes == []
    assert r.problem == vaultopt.load_problem(REF)
    assert vaultopt.load_result(dirs / "opt").problem == vaultopt.load_problem(FREE_POLE)
    broken = tmp_path / "broken"
    vaultopt.write_simulation(r.problem, vaultopt.simulate(r.problem), broken, argv=["test"])
    text = (broken / "problem.toml").read_text()
    (broken / "problem.toml").write_text(text.replace("stiffness = 2522.0", "stiffness = -1.0"))
    b = vaultopt.load_result(broken)
    assert b.problem is None and "pole.stiffness: must be > 0" in b.notes[0]
    # a torques file that was not copied along: the problem without its [torques], noted
    i = text.index("[torques]")
    j = text.index("\n[", i + 1) if "\n[" in text[i + 1:] else len(text)
    (broken / "problem.toml").write_text(text[:i] + '[torques]\nfile = "gone.csv"\n' + text[j:])
    b = vaultopt.load_result(broken)
    assert b.problem is not None and b.problem.torques is None
    assert "torques.file" in b.notes[0] and "ignored" in b.notes[0]


def test_result_json_records_the_code_version(dirs):
    """The exact code: the git commit of the source tree (and whether it had changes) when
    vaultopt runs from a git checkout, else "unknown"."""
    code = json.loads((dirs / "sim" / "result.json").read_text())["code"]
    assert code["vaultopt"] == vaultopt.__version__
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT / "vaultopt",
                          capture_output=True, text=True)
    if head.returncode != 0:   # an installed copy, not a checkout
        assert code["git_commit"] == "unknown" and code["git_dirty"] is None
        return
    assert code["git_commit"] == head.stdout.strip()
    status = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=ROOT / "vaultopt",
                            capture_output=True, text=True).stdout
    assert code["git_dirty"] == bool(status.strip())


# ============================================================================ replays
def test_simulate_a_result_dir_replays_its_own_vault(dirs, capsys):
    """`vaultopt simulate RESULT_DIR` of a free-pole optimisation: the optimal pole, take-off
    and torques, released at the optimal time, give solution.json's re-simulated height."""
    sol = json.loads((dirs / "opt" / "solution.json").read_text())
    out = dirs / "replay"
    assert main(["simulate", str(dirs / "opt"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "replaying" in printed and "optimal_problem.toml" in printed
    s = json.loads((out / "summary.json").read_text())
    assert s["peak_height_m"] == pytest.approx(sol["resimulated_peak_height_m"], abs=1e-3)
    assert s["release_time_s"] == pytest.approx(sol["release_time_s"], abs=1e-9)
    assert s["pole"] == sol["pole"]
    # a simulate result replays too (its problem.toml and torques.csv)
    assert main(["simulate", str(dirs / "sim"), "--out", str(dirs / "replay-sim")]) == 0
    again = json.loads((dirs / "replay-sim" / "summary.json").read_text())
    first = json.loads((dirs / "sim" / "summary.json").read_text())
    assert again["peak_height_m"] == pytest.approx(first["peak_height_m"], abs=1e-9)


def test_torques_of_a_result_refused_on_another_pole(dirs, capsys):
    """The optimum's torques.csv with the problem file's pole (B 2522 N m^2, L 4.57 m instead of
    the optimised ones) is another vault: refused in one line, exit 2, nothing written."""
    out = dirs / "wrong"
    rc = main(["simulate", str(FREE_POLE), "--torques", str(dirs / "opt" / "torques.csv"),
               "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and not out.exists()
    assert "torques.csv: torques of the result" in err[0] and "pole.stiffness" in err[0]
    assert "pole.length" in err[0] and f"vaultopt simulate {dirs / 'opt'}" in err[0]
    # with the result's own optimal problem the same torques are fine
    assert main(["simulate", str(dirs / "opt" / "optimal_problem.toml"), "--torques",
                 str(dirs / "opt" / "torques.csv"), "--out", str(out)]) == 0
    # a torques CSV outside any result directory is not checked
    plain = dirs / "plain.csv"
    plain.write_text((dirs / "opt" / "torques.csv").read_text())
    assert main(["simulate", str(FREE_POLE), "--torques", str(plain), "--out",
                 str(dirs / "plain")]) == 0
