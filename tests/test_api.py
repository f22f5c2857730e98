"""The Python API: what `dir(vaultopt)` shows, its docstrings, and docs/api.md, whose worked
example is run here block by block (issue 9)."""
import inspect
import re
import shutil
from pathlib import Path

import pytest

import vaultopt

ROOT = Path(__file__).resolve().parents[1]
API_DOC = ROOT / "docs" / "api.md"
FUNCTIONS = ["load_problem", "problem_from_dict", "simulate", "optimise", "replay",
             "write_simulation", "write_optimisation", "load_result", "compare", "export"]
TYPES = ["Problem", "TorqueProfile", "PoleProperties", "SimResult", "OptimiseResult", "Result",
         "Comparison", "Run", "ProblemError", "ResultError"]


def test_dir_shows_the_api():
    names = dir(vaultopt)
    for n in FUNCTIONS + TYPES + ["__version__"]:
        assert n in names and n in vaultopt.__all__, n
        assert getattr(vaultopt, n) is not None
    assert not [n for n in names if n.startswith("_") and n != "__version__"]


@pytest.mark.parametrize("name", FUNCTIONS)
def test_entry_points_have_numpydoc_docstrings(name):
    doc = inspect.getdoc(getattr(vaultopt, name))
    assert doc and "Parameters\n----------" in doc and "Returns\n-------" in doc, name


def test_every_entry_point_is_in_docs_api():
    text = API_DOC.read_text()
    for n in FUNCTIONS + TYPES:
        assert f"`{n}" in text, n


def test_docs_api_example_runs(tmp_path, monkeypatch, capsys):
    """Every ```python block of docs/api.md, in order, in one namespace, in a directory that
    holds a copy of problems/."""
    blocks = re.findall(r"```python\n(.*?)```", API_DOC.read_text(), re.S)
    assert len(blocks) >= 4
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "docs_api"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"docs/api.md block {i + 1}", "exec"), ns)
    out = capsys.readouterr().out
    assert "angles are in radians" in out and "optimal" in out
    assert (tmp_path / "out" / "reijne2016-export" / "report.html").is_file()
    with pytest.raises(vaultopt.ResultError, match="already exists"):
        vaultopt.write_optimisation(ns["problem"], ns["res"], "out/reijne2016")
    vaultopt.write_optimisation(ns["problem"], ns["res"], "out/reijne2016", force=True)
