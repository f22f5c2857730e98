"""The collocation NLP's four functions compiled to machine code, cached on disk between runs.

``Transcription.derivatives`` (collocation.py) expands the NLP into CasADi SX and generates its
gradient, its constraint Jacobian and the exact Hessian of the Lagrangian (~1.1 s at mesh 12).
Those four functions depend only on the NLP's structure (``collocation.structure_key``): every
number of a problem that may change between runs is an NLP parameter. This module keeps them
as one shared library per structure, C written by CasADi's ``CodeGenerator`` and compiled with
gcc, which the next run loads with ``casadi.external`` in milliseconds (and evaluates 2-3x
faster than CasADi's SX virtual machine; docs/benchmarks.md). In a sweep, whose workers build
each structure once, an Ipopt iteration was no faster at -O1 and slower at -O0, so the sweep's
workers do not use this cache (``sweep.WORKER_ENV``).

Compiling is slow (the reference NLP, mesh 12: 27 MB of C, gcc -O0 ~70 s CPU and ~3.2 GB of
memory, then -O1 ~340 s and 4.3 GB; mesh 2: 4 MB, -O0 ~6-14 s), so no run waits for it: a run
that does not find its library builds the SX functions as before, writes their C into the cache
directory (0.05 s) and starts a detached compiler process (``start_compile``: its own session,
nice 10, no terminal, stdout/stderr on /dev/null), which waits for that run to end (its stdin,
a pipe the run holds, closes; at most ``PARENT_WAIT_S``), so that it never slows the run, then
compiles at each level of ``STAGES`` (-O0, then -O1, the latter only for C of at most
``LATER_STAGE_MAX_BYTES``) to a temporary name and renames the library into place, so that a
later run finds the -O0 one within a minute or two and the faster -O1 one after that. One lock
file per cache directory (``lock_path``, its process id inside; a stale one -- its process
gone, or older than ``LOCK_STALE_S`` -- is replaced) keeps two runs
from compiling at once (the same structure, or two, each needing ~3 GB); a run that finds it
taken compiles nothing, a later one will. A failed compile leaves a ``.failed`` file with gcc's
last words: runs of that structure say so in ``solver.log`` and do not try again for
``RETRY_S``. No compiler, an unwritable or corrupt cache: never an error, the run goes on with
the SX functions and the reason is returned for ``solver.log``.

Where: the cache directory of ``solve/compiled.py`` (``$VAULTOPT_CACHE``, else
``$XDG_CACHE_HOME/vaultopt``, else ``~/.cache/vaultopt``), files ``nlp-<key>.so`` (26 MB at
mesh 12); nothing is written anywhere else. The key (``file_key``) is a hash of the structure,
the CasADi version, the vaultopt version and the source of the vaultopt package (a changed model
or transcription never loads a stale library). Only uniform meshes of at most ``MAX_INTERVALS``
intervals are compiled, and the ``KEEP`` most recently used libraries are kept (the others,
with their leftovers, are removed after each compile).

Switches (environment): ``VAULTOPT_NLP_CACHE=0`` turns the cache off (nothing read or
written; the test suite does so, tests/conftest.py); ``VAULTOPT_NLP_COMPILE`` is
``background`` (default), ``wait`` (compile in the run itself, e.g. to prepare a machine or in
tests) or ``off`` (load libraries that are there, never compile).

This replaces the earlier cache of the SX functions serialized with CasADi's
``StringSerializer``, which was measured to load as slowly as generating them (1.23-1.28 s
against 1.31-1.48 s at mesh 12) and was off by default.
"""
from __future__ import annotations

import hashlib
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import casadi as ca

from vaultopt._version import __version__
from vaultopt.solve.compiled import cache_dir

#: the cached functions: key in ``Transcription.derivatives`` -> the CasADi function's name
NAMES = {"nlp": "nlp", "grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}
#: meshes finer than this are not compiled (the C grows with the mesh: 24 MB at 12 intervals)
MAX_INTERVALS = 24
#: libraries kept in the cache directory (least recently used removed first)
KEEP = 4
#: the compiler's flags, besides the optimisation level of each stage (``STAGES``)
CFLAGS = ["-fPIC", "-shared"]
#: the optimisation levels compiled in turn, each library renamed over the one before: -O0 is
#: there soon (the reference NLP: ~70 s CPU, 3.2 GB), -O1 evaluates the Jacobian 2.7x and the
#: Hessian 2x faster (0.12 s less over the reference's 68 Ipopt iterations) but takes ~340 s
#: CPU and 4.3 GB (measured, docs/benchmarks.md "The CLI, fourth round"); a failed later stage
#: keeps the library of the stage before
STAGES = ("-O0", "-O1")
#: the stages after the first are compiled only for C of at most this size (bytes): the
#: elastic problem on 24 intervals (58 MB of C; -O0 ~4 min) had run -O1 for 15 min CPU with
#: 13 GB of memory, unfinished, when it was stopped; the reference's 27 MB take ~340 s and
#: 4.3 GB (docs/benchmarks.md, "The grid, sixth round"). Larger NLPs keep their -O0 library.
LATER_STAGE_MAX_BYTES = 32_000_000
#: a lock older than this is stale (its compiler killed without cleaning up), s
LOCK_STALE_S = 3600.0
#: a failed compile is tried again after this, s
RETRY_S = 86400.0
#: the compiler is stopped after this, s
COMPILE_TIMEOUT_S = 1800.0
#: the compiler waits for the end of the run that started it (a long Python session, a sweep:
#: at most this long), s
PARENT_WAIT_S = 600.0
PREFIX, SUFFIX, C_PREFIX = "nlp-", ".so", "nlp_"

#: compiler processes started by this process (``wait_background`` waits for them)
_BACKGROUND: list = []


def enabled() -> bool:
    """False when ``VAULTOPT_NLP_CACHE`` is 0, no, off or false (default: on)."""
    return os.environ.get("VAULTOPT_NLP_CACHE", "1").strip().lower() not in ("0", "no", "off",
                                                                             "false")


def compile_mode() -> str:
    """``VAULTOPT_NLP_COMPILE``: "background" (default), "wait" or "off"."""
    m = os.environ.get("VAULTOPT_NLP_COMPILE", "background").strip().lower()
    return m if m in ("background", "wait", "off") else "background"


@lru_cache(maxsize=1)
def source_hash() -> str:
    """A hash of every Python file of the vaultopt package (read once per process)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def file_key(structure_key: str) -> str:
    """The cache file's key: structure, CasADi and vaultopt versions, vaultopt's source, the
    compiler flags."""
    h = hashlib.sha256()
    for part in (structure_key, ca.__version__, __version__, source_hash(), " ".join(CFLAGS)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def path_for(structure_key: str) -> Path:
    """The library of a structure (which may not exist yet)."""
    return cache_dir() / f"{PREFIX}{file_key(structure_key)}{SUFFIX}"


def lock_path() -> Path:
    """The lock of the compiler: one at a time per cache directory (gcc takes ~3 GB at mesh 12;
    a developer editing and running would otherwise start one per source version)."""
    return cache_dir() / f"{PREFIX}compiling.lock"


def _side(path: Path, ext: str) -> Path:
    return path.with_suffix(ext)


def load(structure_key: str):
    """(dict of the functions of ``NAMES``, "") from the compiled library, or (None, why not)
    -- "" when there is simply no library yet (or the cache is off)."""
    if not enabled():
        return None, ""
    path = "(path unknown)"
    try:
        path = path_for(structure_key)
        if not path.exists():
            failed = _side(path, ".failed")
            if failed.exists():
                return None, (f"compiling the NLP into {path} failed earlier "
                              f"({failed.read_text().strip()[-300:]}); the NLP was built")
            return None, ""
        out = {k: ca.external(n, str(path)) for k, n in NAMES.items()}
        os.utime(path)          # recently used
        return out, ""
    except Exception as e:     # corrupt, truncated, another platform, unreadable ...
        return None, f"compiled NLP {path} not usable ({_words(e)}); the NLP was built instead"


def start_compile(structure_key: str, functions: dict) -> str:
    """Write the C of ``functions`` (keys of ``NAMES``) into the cache directory and compile it
    (``compile_mode``): in a detached process (default) or in this one. "" or the reason why
    not (for ``solver.log``); nothing happens when the cache is off, the library is there, or
    another process is compiling it."""
    if not enabled() or compile_mode() == "off":
        return ""
    where = "the cache directory"
    lock = None
    try:
        path = path_for(structure_key)
        where = str(path.parent)
        if path.exists():
            return ""
        failed = _side(path, ".failed")
        if failed.exists() and time.time() - failed.stat().st_mtime < RETRY_S:
            return ""                         # load() has said so
        cc = shutil.which(os.environ.get("CC", "gcc"))
        if cc is None:
            return ("no C compiler (gcc) found: the NLP is not compiled, and every run of it "
                    "generates its derivatives (~1 s)")
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = _take_lock(lock_path())
        if lock is None:
            return ""                         # another run is compiling (this or another NLP)
        # (the generator's name must be a C identifier)
        cg = ca.CodeGenerator(f"{C_PREFIX}{file_key(structure_key)}_{os.getpid()}.c",
                              {"with_header": False})
        for k in NAMES:
            cg.add(functions[k])
        # the reverse derivative of the NLP ("adj1_nlp", found by casadi.external by its name):
        # the Ipopt interface builds the gradient of the Lagrangian from it at creation
        cg.add(functions["nlp"].reverse(1))
        c_file = Path(cg.generate(str(path.parent) + os.sep))
        args = [cc, str(c_file), str(path), str(lock)]
        if compile_mode() == "wait":
            lock = None                       # compile_library removes it
            why = compile_library(*args)
            return f"compiling the NLP failed ({why})" if why else ""
        # this vaultopt, also when it runs from a source tree that is not installed
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            x for x in (root, os.environ.get("PYTHONPATH", "")) if x))
        try:
            # stdin a pipe that this process holds open: the compiler starts when it closes,
            # i.e. when this run ends (or ``wait_background``), so it never slows the run
            proc = subprocess.Popen(
                [sys.executable, "-m", "vaultopt.solve.nlp_cache", *args, *STAGES],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                cwd=str(path.parent), env=env, start_new_session=True, close_fds=True)
        except Exception:
            _remove(c_file)
            raise
        lock = None                           # the compiler process removes it
        _BACKGROUND.append(proc)
        return ""
    except Exception as e:
        return f"NLP not compiled into {where} ({_words(e)})"
    finally:
        if lock is not None:
            _remove(lock)


def _take_lock(lock: Path):
    """The lock file, created (with this process's id), or None if a live one is there."""
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            if _stale(lock):
                _remove(lock)
                continue
            return None
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return lock
    return None


def _stale(lock: Path) -> bool:
    try:
        if time.time() - lock.stat().st_mtime > LOCK_STALE_S:
            return True
        pid = int(lock.read_text().strip() or 0)
    except (OSError, ValueError):
        return True
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def compile_library(cc: str, c_file: str, target: str, lock: str, stages=None) -> str:
    """Compile ``c_file`` to ``target`` at each optimisation level of ``stages`` in turn (each
    through a temporary name in its directory, renamed into place: a run that starts meanwhile
    loads the stage before; the stages after the first only for C of at most
    ``LATER_STAGE_MAX_BYTES``), remove the C and the lock, prune the cache; "" or the reason why
    the first stage failed (also written to ``<target>.failed``; a later stage that fails
    leaves the library of the one before)."""
    target_p, c_p = Path(target), Path(c_file)
    stages = STAGES if stages is None else stages
    if lock:
        Path(lock).write_text(str(os.getpid()))      # the compiler's own id from now on
    why = ""
    tmp = None
    try:
        size = c_p.stat().st_size
        for k, level in enumerate(stages):
            if k > 0 and size > LATER_STAGE_MAX_BYTES:
                break
            fd, tmp = tempfile.mkstemp(dir=target_p.parent, prefix=PREFIX, suffix=".so.tmp")
            os.close(fd)
            try:
                code, err = _run_compiler([cc, level, *CFLAGS, str(c_p), "-o", tmp],
                                          str(target_p.parent))
                failed = "" if code == 0 else (
                    err.strip().splitlines() or [f"exit status {code}"])[-1][:300]
            except Exception as e:
                failed = _words(e)
            if failed:
                why = failed if k == 0 else ""
                break
            os.replace(tmp, target_p)
            tmp = None
    finally:
        for p in (tmp, c_p):
            if p is not None:
                _remove(Path(p))
        if why:
            try:
                _side(target_p, ".failed").write_text(why + "\n")
            except OSError:
                pass
        else:
            _remove(_side(target_p, ".failed"))
        if lock:
            _remove(Path(lock))
        _prune(target_p.parent)
    return why


def _run_compiler(args: list, cwd: str) -> tuple:
    """(exit status, stderr) of the compiler, in a process group of its own: stopped
    (``COMPILE_TIMEOUT_S``, or this process stopped), the whole group is stopped -- gcc's cc1
    and as too, which stopping gcc alone leaves running (measured: an orphaned cc1 went on for
    minutes and left its assembly in /tmp)."""
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, start_new_session=True)
    try:
        _, err = proc.communicate(timeout=COMPILE_TIMEOUT_S)
    except BaseException:
        # SIGTERM first: the gcc driver then removes its temporary files in /tmp
        for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, None)):
            try:
                os.killpg(proc.pid, sig)
            except OSError:
                break
            try:
                proc.wait(wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        raise
    return proc.returncode, err


def wait_background(timeout: float | None = None) -> None:
    """Let the compiler processes this process started begin (they wait for this process's
    end otherwise) and wait for them (tests, benchmarks)."""
    while _BACKGROUND:
        proc = _BACKGROUND.pop()
        proc.stdin.close()
        proc.wait(timeout)


def _wait_for_parent(limit_s: float) -> None:
    """Block until stdin (the starting process's pipe) closes, at most ``limit_s``."""
    fd = sys.stdin.fileno()
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], max(0.0, end - time.monotonic()))
        if ready and not os.read(fd, 4096):
            return                               # EOF: the run has ended


def _prune(folder: Path) -> None:
    """Keep the ``KEEP`` most recently used libraries; remove the others' side files and
    leftovers of compilers that no longer run (C and temporary files older than a lock may
    be)."""
    libs = sorted(folder.glob(f"{PREFIX}*{SUFFIX}"), key=lambda p: p.stat().st_mtime,
                  reverse=True)
    for p in libs[KEEP:]:
        _remove(p)
    now = time.time()
    for pat in (C_PREFIX + "*.c", PREFIX + "*.so.tmp", PREFIX + "*.failed"):
        for p in folder.glob(pat):
            try:
                old = now - p.stat().st_mtime > (RETRY_S if pat.endswith(".failed")
                                                 else LOCK_STALE_S)
            except OSError:
                continue
            if old:
                _remove(p)


def clear() -> int:
    """Remove every compiled NLP library and its side files; the number of libraries
    removed."""
    n = 0
    for p in [*cache_dir().glob(f"{PREFIX}*"), *cache_dir().glob(f"{C_PREFIX}*.c")]:
        if p.name.endswith(SUFFIX):
            n += 1
        _remove(p)
    return n


def _remove(p: Path) -> None:
    try:
        os.remove(p)
    except OSError:
        pass


def _words(e: Exception) -> str:
    t = str(e).strip()
    return t.splitlines()[-1][:200] if t else type(e).__name__


if __name__ == "__main__":    # the detached compiler process of start_compile
    try:
        os.nice(10)
    except OSError:
        pass
    # stopped (SIGTERM, SIGHUP): gcc stopped, the C, the temporary library and the lock removed
    # (compile_library's finally), the library of a finished stage kept
    for _sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(_sig, lambda signum, _frame: sys.exit(128 + signum))
    Path(sys.argv[4]).write_text(str(os.getpid()))   # the lock is this process's from now on
    try:
        _wait_for_parent(PARENT_WAIT_S)
    except SystemExit:
        for _p in (sys.argv[2], sys.argv[4]):    # the C and the lock
            _remove(Path(_p))
        raise
    compile_library(*sys.argv[1:5], stages=tuple(sys.argv[5:]) or None)
