"""Data safety: what an output directory may be and what --force may replace (issue 9).

--force replaces only a directory vaultopt wrote (its result.json, a kind vaultopt writes, and
nothing else in it); never a plain file, a symbolic link, the current directory or a parent of
it, or a directory holding an input of the command. A refusal is one line, exit 2, nothing
touched, and it comes before any work. Also: no negative zero in CSV and JSON text.
"""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vaultopt.cli import main
from vaultopt.cli import optimise as cli_optimise
from vaultopt.cli import simulate as cli_simulate
from vaultopt.results.store import (ResultError, check_out_dir, csv_text, dumps_json,
                                    read_csv, write_result_dir)

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"


def snapshot(path: Path) -> dict:
    """Every file under path (or the file itself) with its bytes."""
    if path.is_file():
        return {".": path.read_bytes()}
    return {p.relative_to(path).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(path.rglob("*"))}


@pytest.fixture
def no_work(monkeypatch):
    """The commands' work replaced by a failure: a refusal must come before it."""
    def work(*a, **k):
        raise AssertionError("the work started before the output directory was checked")
    monkeypatch.setattr(cli_simulate, "simulate_problem", work)
    monkeypatch.setattr(cli_optimise, "optimise", work)


def refused(capsys, args, path_text, reason):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert path_text in err[0] and reason in err[0], err[0]
    assert "Traceback" not in err[0]
    return err[0]


@pytest.fixture
def earlier(tmp_path):
    """A result directory of `vaultopt simulate`, written once per test."""
    out = tmp_path / "earlier"
    assert main(["simulate", str(REF), "--out", str(out)]) == 0
    return out


def test_force_never_deletes_the_input_directory(tmp_path, monkeypatch, capsys, no_work):
    """`simulate victim/athlete.toml --out victim --force` wiped the problem and a notes file."""
    monkeypatch.chdir(tmp_path)
    victim = tmp_path / "victim"
    victim.mkdir()
    shutil.copy(REF, victim / "athlete.toml")
    (victim / "notes.txt").write_text("my notes\n")
    before = snapshot(victim)
    refused(capsys, ["simulate", "victim/athlete.toml", "--out", "victim", "--force"],
            "victim", "holds an input of this command (victim/athlete.toml)")
    assert snapshot(victim) == before


def test_force_never_replaces_a_plain_file(tmp_path, monkeypatch, capsys, no_work):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "somefile").write_text("precious\n")
    for force in (["--force"], []):
        refused(capsys, ["simulate", str(REF), "--out", "somefile", *force], "somefile",
                "it is a file, not a result directory vaultopt wrote")
    assert (tmp_path / "somefile").read_text() == "precious\n"
    refused(capsys, ["simulate", str(REF), "--out", "somefile/sub"], "somefile/sub",
            "cannot be created")


@pytest.mark.parametrize("out, reason", [(".", "it is the current directory"),
                                         ("..", "it is a parent of the current directory"),
                                         ("sub/..", "it is the current directory")])
def test_force_never_replaces_the_current_directory(tmp_path, monkeypatch, capsys, no_work,
                                                    out, reason):
    """`--out . --force` crashed with a traceback."""
    here = tmp_path / "work"
    (here / "sub").mkdir(parents=True)
    (here / "data.txt").write_text("x")
    monkeypatch.chdir(here)
    before = snapshot(tmp_path)
    refused(capsys, ["simulate", str(REF), "--out", out, "--force"], out, reason)
    assert snapshot(tmp_path) == before


def test_force_needs_a_directory_vaultopt_wrote(tmp_path, monkeypatch, capsys, no_work):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    refused(capsys, ["simulate", str(REF), "--out", "empty", "--force"], "empty",
            "it is not a result directory vaultopt wrote (no result.json)")
    other = tmp_path / "other"
    other.mkdir()
    (other / "result.json").write_text(json.dumps({"kind": "thesis", "files": []}))
    refused(capsys, ["simulate", str(REF), "--out", "other", "--force"], "other",
            "its result.json is not vaultopt's (kind 'thesis')")
    (other / "result.json").write_text("{not json")
    refused(capsys, ["simulate", str(REF), "--out", "other", "--force"], "other",
            "not vaultopt's (not JSON)")
    assert (tmp_path / "empty").is_dir() and (other / "result.json").read_text() == "{not json"


def test_force_keeps_what_vaultopt_did_not_write(earlier, capsys, no_work):
    (earlier / "notes.txt").write_text("added by hand\n")
    (earlier / "plots").mkdir()
    before = snapshot(earlier)
    refused(capsys, ["simulate", str(REF), "--out", str(earlier), "--force"], str(earlier),
            "it holds files vaultopt did not write (notes.txt, plots/)")
    assert snapshot(earlier) == before


def test_force_refuses_a_symbolic_link(earlier, capsys, no_work):
    link = earlier.parent / "link"
    link.symlink_to(earlier)
    before = snapshot(earlier)
    refused(capsys, ["simulate", str(REF), "--out", str(link), "--force"], str(link),
            "it is a symbolic link")
    assert snapshot(earlier) == before and link.is_symlink()


def test_force_replaces_a_result_vaultopt_wrote(earlier, capsys):
    """The one thing --force replaces; without it, 'already exists'. No temporary directory
    is left beside the result."""
    capsys.readouterr()
    refused(capsys, ["simulate", str(REF), "--out", str(earlier)], str(earlier),
            "already exists; not overwritten (use --force to replace it)")
    old = json.loads((earlier / "result.json").read_text())["created"]
    (earlier / "summary.json").write_text("{}")   # tampered: replaced by a fresh one
    assert main(["simulate", str(REF), "--out", str(earlier), "--force"]) == 0
    assert json.loads((earlier / "summary.json").read_text())["outcome"] == "valid"
    assert json.loads((earlier / "result.json").read_text())["created"] >= old
    assert sorted(p.name for p in earlier.parent.iterdir()) == ["earlier"]


def test_force_never_replaces_an_input_of_optimise(earlier, capsys, no_work):
    """--init DIR and the problem file are inputs of optimise."""
    before = snapshot(earlier)
    refused(capsys, ["optimise", str(REF), "--init", str(earlier), "--out", str(earlier),
                     "--force"], str(earlier), "it is an input of this command")
    refused(capsys, ["optimise", str(earlier / "problem.toml"), "--out", str(earlier),
                     "--force"], str(earlier), "holds an input of this command")
    refused(capsys, ["simulate", str(REF), "--torques", str(earlier / "torques.csv"),
                     "--out", str(earlier), "--force"], str(earlier), "holds an input")
    assert snapshot(earlier) == before


def test_force_never_replaces_an_input_of_compare_or_export(earlier, tmp_path, capsys):
    second = tmp_path / "second"
    assert main(["simulate", str(REF), "--out", str(second)]) == 0
    capsys.readouterr()
    before = snapshot(earlier)
    refused(capsys, ["compare", str(earlier), str(second), "--out", str(earlier), "--force"],
            str(earlier), "it is an input of this command")
    refused(capsys, ["export", str(second), str(earlier), "--out", str(earlier), "--force",
                     "--no-robustness", "--no-animation"], str(earlier), "it is an input")
    # a problem file's [torques] file is an input too
    d = tmp_path / "case"
    d.mkdir()
    shutil.copy(earlier / "torques.csv", d / "fig.csv")
    text = REF.read_text()
    text = text[:text.index("[torques]")] + '[torques]\nfile = "case/fig.csv"\n'
    (tmp_path / "p.toml").write_text(text)
    refused(capsys, ["compare", str(tmp_path / "p.toml"), str(earlier), "--out", str(d),
                     "--force"], str(d), "holds an input of this command")
    assert snapshot(earlier) == before and (d / "fig.csv").is_file()


def test_write_result_dir_applies_the_same_rule(tmp_path, monkeypatch):
    """The library call (vaultopt.write_simulation and the reporting writers go through it)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("keep")
    for out, why in (("f", "it is a file"), (".", "current directory")):
        with pytest.raises(ResultError, match=why):
            write_result_dir(out, {"a.txt": "x"}, force=True, kind="simulate")
    assert (tmp_path / "f").read_text() == "keep"
    write_result_dir("r", {"a.txt": "x", "sub/b.txt": "y"}, kind="compare")
    write_result_dir("r", {"a.txt": "z"}, force=True, kind="export")   # a vaultopt directory
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["a.txt", "result.json"]
    with pytest.raises(ResultError, match="holds an input"):
        check_out_dir("r", force=True, inputs=["r/a.txt"])
    with pytest.raises(ValueError, match="kind"):
        write_result_dir("s", {"a.txt": "x"}, kind="notes")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "r"]


def test_csv_cells_exact_empty_for_nan_and_booleans_as_digits(tmp_path):
    """csv_text: floats as repr (exact round trip through read_csv), NaN and inf as empty
    cells, integers as floats, booleans as 1 / 0, strings quoted where they hold a comma."""
    x = np.random.default_rng(3).normal(size=50) * 10.0 ** np.arange(-25, 25)
    cols = {"x_m": x, "f_N": [np.nan, np.inf, -np.inf, 2.0] + [1.0] * 46,
            "ok": np.array([True, False] * 25), "n": np.arange(50),
            "words": ["a,b", "c"] + ["d"] * 48}
    text = csv_text(cols)
    lines = text.splitlines()
    assert lines[0] == "x_m,f_N,ok,n,words"
    assert lines[1].split(",", 1)[1] == ",1,0.0,\"a,b\""
    assert lines[2].split(",", 1)[1] == ",0,1.0,c" and lines[3].split(",")[1:3] == ["", "1"]
    (tmp_path / "t.csv").write_text(text)
    back = read_csv(tmp_path / "t.csv")
    assert np.array_equal(back["x_m"], x)


def test_no_negative_zero_in_csv_or_json():
    cols = {"a_m": np.array([-0.0, 0.0, -1e-300 * 0, 1.5]), "b_s": [-0.0, np.float32(-0.0),
                                                                   np.float64(-0.0), -2.0]}
    text = csv_text(cols)
    cells = [c for line in text.splitlines()[1:] for c in line.split(",")]
    assert cells == ["0.0", "0.0", "0.0", "0.0", "0.0", "0.0", "1.5", "-2.0"]
    js = dumps_json({"x": -0.0, "y": [np.float64(-0.0), -0.5], "z": {"w": np.float32(-0.0)}})
    assert "-0" not in js.replace("-0.5", "")
    assert json.loads(js) == {"x": 0.0, "y": [0.0, -0.5], "z": {"w": 0.0}}
