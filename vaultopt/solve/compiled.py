"""IDAS integrators with their CasADi functions compiled to machine code, cached on disk.

CasADi's ``jit`` option makes an integrator generate C for the functions IDAS calls (the DAE
residual, its Jacobian, the quadratures) and compile them with the system C compiler (gcc
-O1: measured as fast as -O2 here, and quicker to compile). On the reference vault this halves
the time per integrator call (2.86 -> 1.39 ms for 0.08 s of vault) and takes a vault from 42-46
to 27-28 ms. Compiling takes about 0.5 s per integrator (2.7 s for the reference vault's first
run, which needs five), so a compiled integrator is serialized with its binary embedded
(``jit_serialize = "embed"``) into a cache directory and loaded from there next time (about
7 ms). The cache key is a hash of the CasADi version, the DAE
itself (the athlete's data are constants in it), the output grid and the options, so a changed
model never loads a stale integrator.

Cache directory: ``$VAULTOPT_CACHE``, else ``$XDG_CACHE_HOME/vaultopt``, else
``~/.cache/vaultopt``. Files are written to a temporary name and renamed, so concurrent runs
never read a partial file. Anything that goes wrong (no compiler, unwritable cache) makes
``integrator`` return (None, the reason): the caller falls back to the
interpreted integrator, which gives the same results.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

JIT_OPTIONS = {"jit": True, "compiler": "shell", "jit_cleanup": False,
               "jit_options": {"flags": ["-O1"], "cleanup": False}, "jit_serialize": "embed"}
# CasADi writes its jit files (also an empty one on every load) into the working directory and,
# with cleanup, removes them only when the function is destroyed: ``integrator`` builds and
# loads inside a private temporary directory and removes it itself (the loaded library stays
# mapped), so nothing is left in the user's directory.


def cache_dir() -> Path:
    env = os.environ.get("VAULTOPT_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "vaultopt"


def _key(dae: dict, grid: np.ndarray, opts: dict) -> str:
    f = ca.Function("dae", [dae["x"], dae["z"], dae["p"], dae["t"]],
                    [dae["ode"], dae["alg"], dae["quad"]])
    h = hashlib.sha256()
    for part in (ca.__version__, f.serialize(), np.asarray(grid, float).tobytes(),
                 repr(sorted(opts.items())), repr(sorted(JIT_OPTIONS.items()))):
        h.update(part if isinstance(part, bytes) else str(part).encode())
    return h.hexdigest()[:32]


@contextlib.contextmanager
def _in_temp_dir():
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="vaultopt-jit-") as d:
        os.chdir(d)
        try:
            yield d
        finally:
            os.chdir(cwd)


def integrator(name: str, dae: dict, grid, opts: dict):
    """(integrator, "") with a compiled IDAS integrator over ``grid`` (loaded from the cache,
    or built and cached), or (None, the reason in words) if it cannot be had."""
    try:
        path = cache_dir() / f"idas-{_key(dae, grid, opts)}.casadi"
        if path.exists():
            try:
                with _in_temp_dir():
                    return ca.Function.load(str(path)), ""
            except RuntimeError:
                pass                       # unreadable (other CasADi build?): rebuild
        path.parent.mkdir(parents=True, exist_ok=True)
        with _in_temp_dir():
            f = ca.integrator(name, "idas", dae, 0.0, grid, {**opts, **JIT_OPTIONS})
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            os.close(fd)
            try:
                f.save(tmp)                # embeds the compiled library
                os.replace(tmp, path)
            finally:
                if os.path.exists(tmp):
                    os.remove(tmp)
        return f, ""
    except (RuntimeError, OSError) as e:
        return None, (str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__)
