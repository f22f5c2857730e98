"""The package's layers: imports run one way only (docs/architecture.md).

Parses every module of vaultopt (no import executed) and fails when a module imports a module of
a higher layer, imports inside a function body, or uses another module's private name.
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vaultopt"
#: lowest first; a module may import its own layer and the layers below
LAYERS = ["_version", "_runtime", "_interrupt", "model", "problem", "solve", "results", "reporting", "cli"]
TOP = {"vaultopt/__init__.py", "vaultopt/__main__.py"}   # the facade: may import any layer


def _layer(dotted: str) -> int:
    parts = dotted.split(".")
    assert parts[0] == "vaultopt"
    return LAYERS.index(parts[1]) if len(parts) > 1 else len(LAYERS)


def _modules():
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).as_posix()
        yield rel, ast.parse(p.read_text(), rel)


def _imports(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"relative import at line {node.lineno}"
            if node.module and node.module.split(".")[0] == "vaultopt":
                yield node, node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "vaultopt":
                    yield node, a.name, []


@pytest.mark.parametrize("rel,tree", list(_modules()), ids=lambda x: x if isinstance(x, str) else "")
def test_imports_run_one_way(rel, tree):
    if rel in TOP:
        return
    own = _layer(rel[:-3].replace("/", "."))
    for node, mod, names in _imports(tree):
        target = _layer(mod)
        if mod == "vaultopt":    # "from vaultopt import x": x is a layer or _version
            target = max(_layer(f"vaultopt.{n}") for n in names)
        assert target <= own, (f"{rel}:{node.lineno} imports {mod} ({LAYERS[target]}), "
                               f"above its layer {LAYERS[own]}")


@pytest.mark.parametrize("rel,tree", list(_modules()), ids=lambda x: x if isinstance(x, str) else "")
def test_no_hidden_imports_or_private_names(rel, tree):
    """Imports at module level only (none hidden inside functions), and no private name of
    another module imported."""
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    what = getattr(node, "module", None) or node.names[0].name
                    if what.split(".")[0] == "vaultopt":
                        raise AssertionError(f"{rel}:{node.lineno}: import of {what} inside "
                                             f"{fn.name}()")
    for node, mod, names in _imports(tree):
        bad = [n for n in names if n.startswith("_") and n != "__version__"]
        assert not bad, f"{rel}:{node.lineno} imports private {bad} from {mod}"


def test_layer_test_catches_an_upward_import(tmp_path):
    """The checker itself: a model module importing the solving layer is caught."""
    tree = ast.parse("from vaultopt.solve.simulate import Simulator\n")
    with pytest.raises(AssertionError, match="above its layer model"):
        test_imports_run_one_way("vaultopt/model/fake.py", tree)


#: the only modules that may import on first use (importlib), and why: building the parser of
#: one command, and ``import vaultopt``, must not load matplotlib (~0.5 s of a 4 s optimise;
#: docs/architecture.md, docs/benchmarks.md)
LAZY_IMPORTERS = {"vaultopt/__init__.py", "vaultopt/cli/__init__.py"}


@pytest.mark.parametrize("rel,tree", list(_modules()), ids=lambda x: x if isinstance(x, str) else "")
def test_imports_on_first_use_only_in_the_facade_and_the_dispatcher(rel, tree):
    """``importlib.import_module`` / ``__import__`` only in LAZY_IMPORTERS."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in ("import_module", "__import__"):
                assert rel in LAZY_IMPORTERS, f"{rel}:{node.lineno}: import on first use"


def test_lazy_tables_name_real_modules_of_allowed_layers():
    """cli.COMMANDS names a module of the cli layer for every command; vaultopt.LAZY names
    modules (and attributes) that exist."""
    import importlib

    import vaultopt
    from vaultopt import cli
    for command, mod in cli.COMMANDS.items():
        assert (PKG / "cli" / f"{mod}.py").exists(), command
    for name, (mod, attr) in vaultopt.LAZY.items():
        m = importlib.import_module(mod)
        assert attr is None or hasattr(m, attr), name
        assert getattr(vaultopt, name) is (getattr(m, attr) if attr else m)


def test_optimise_path_does_not_load_matplotlib():
    """``import vaultopt`` and the parser of ``optimise`` leave matplotlib unloaded; the
    commands that draw and ``vaultopt.sweep`` load it when used."""
    import subprocess
    import sys
    code = ("import sys, vaultopt, vaultopt.cli as c; c.build_parser('optimise'); "
            "a = 'matplotlib' in sys.modules; vaultopt.sweep; c.build_parser('export'); "
            "print(a, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "True"]


def test_a_run_that_draws_nothing_loads_neither_scipy_nor_numpy_ma(tmp_path):
    """``vaultopt simulate`` (the optimise path's simulation, bar clearance, pole envelope and
    result files) imports neither scipy (result.json still records its version) nor numpy.ma
    (``np.unique`` imports it: 10 ms of every run)."""
    import json
    import subprocess
    import sys
    out = tmp_path / "sim"
    code = ("import sys; from vaultopt.cli import main; "
            f"sys.argv = ['vaultopt', 'simulate', {str(PKG.parent / 'problems' / 'reijne2016.toml')!r}, "
            f"'--out', {str(out)!r}]\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print([m for m in ('scipy', 'numpy.ma', 'matplotlib') if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.splitlines()[-1] == "[]", r.stdout + r.stderr
    import scipy
    assert json.loads((out / "result.json").read_text())["versions"]["scipy"] == scipy.__version__
