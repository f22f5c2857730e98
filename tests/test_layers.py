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
