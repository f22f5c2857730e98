"""Result directories: written atomically, never silently overwritten, self-describing.

A result directory holds ``result.json`` (kind, command line, versions, timestamps), the problem
file as used (``problem.toml``), and the kind's files: ``summary.json`` + ``trajectory.csv`` for
``simulate``; ``solution.json`` + ``trajectory.csv`` + ``torques.csv`` for ``optimise``.
It is built in a temporary directory beside the target and renamed into place, so an interrupted
run leaves nothing half-written. :func:`check_out_dir` is the one rule of what may be written
and what ``--force`` may replace (only a directory vaultopt wrote, never an input, a plain file
or the current directory); every command checks it before working. The files are described key
by key in docs/results-format.md.
"""
from __future__ import annotations

import contextlib
import csv
import functools
import importlib.util
import io
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vaultopt._interrupt import Interrupted
from vaultopt._interrupt import check as check_interrupt
from vaultopt._version import __version__
from vaultopt.problem.parse import problem_from_dict
from vaultopt.problem.types import Problem
from vaultopt.problem.validate import ProblemError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

MARKER = "result.json"


class ResultError(Exception):
    """A result directory that cannot be written or read; the message says why."""


def versions() -> dict:
    import casadi
    out = {"vaultopt": __version__, "casadi": casadi.__version__, "numpy": np.__version__,
           "scipy": _scipy_version(), "python": platform.python_version()}
    try:
        out["ipopt"] = _ipopt_version()
    except Exception:  # pragma: no cover - informational only
        out["ipopt"] = "unknown"
    return out


def _scipy_version() -> str:
    """SciPy's version without importing it when it is not loaded (10 ms of a CLI run that does
    not use it): from its dist-info directory beside the package, else by importing it."""
    if "scipy" in sys.modules:
        return str(sys.modules["scipy"].__version__)
    spec = importlib.util.find_spec("scipy")
    if spec is not None and spec.origin:
        found = list(Path(spec.origin).resolve().parents[1].glob("scipy-*.dist-info"))
        if len(found) == 1:
            return found[0].name[len("scipy-"):-len(".dist-info")]
    import scipy
    return str(scipy.__version__)


@functools.lru_cache(maxsize=1)
def code_version() -> dict:
    """The exact code that runs: ``{"vaultopt": version, "git_commit": ..., "git_dirty": ...}``.

    When the package is imported from a git checkout, ``git_commit`` is ``git rev-parse HEAD``
    and ``git_dirty`` whether ``git status --porcelain`` lists changes in the package's source
    tree (``git_changes``: the first 20 of them); otherwise ``git_commit`` is "unknown" and
    ``git_dirty`` None. Read once per process.
    """
    out = {"vaultopt": __version__, "git_commit": "unknown", "git_dirty": None}
    pkg = Path(__file__).resolve().parents[1]

    def git(*args):
        return subprocess.run(["git", *args], cwd=pkg, capture_output=True, text=True,
                              timeout=10, check=True).stdout

    try:
        git("ls-files", "--error-unmatch", "__init__.py")   # the package is tracked here
        commit = git("rev-parse", "HEAD").strip()
        changes = [line for line in git("status", "--porcelain", "--", ".").splitlines()
                   if line.strip()]
    except (OSError, subprocess.SubprocessError):
        return out
    out.update(git_commit=commit, git_dirty=bool(changes), git_changes=changes[:20])
    return out


def _ipopt_version() -> str:
    import casadi
    # CasADi ships its own Ipopt build; its version is recorded in the plugin metadata
    meta = casadi.CasadiMeta
    for attr in ("ipopt_version",):
        if hasattr(meta, attr):
            return str(getattr(meta, attr)())
    return "bundled with casadi " + casadi.__version__


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return (f + 0.0) if math.isfinite(f) else None   # + 0.0: no negative zero
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v


def dumps_json(obj) -> str:
    """JSON text of results: numpy types as Python ones, NaN and inf as null, -0.0 as 0.0."""
    return json.dumps(_jsonable(obj), indent=2, sort_keys=False) + "\n"


def csv_text(columns: dict, names=None) -> str:
    """CSV text of equal-length columns (header = names, SI units in each name); floats exact
    (``repr``), NaN and inf as empty cells, no negative zero, booleans as 1 / 0."""
    names = list(columns.keys()) if names is None else list(names)
    cells = [_cells(np.asarray(columns[n])) for n in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    w.writerows(zip(*cells))
    return buf.getvalue()


def _cells(a: np.ndarray) -> list:
    """One column's cells as text (``csv_text``): a numeric column at once, others per value."""
    if a.dtype.kind in "fiu" and a.ndim == 1:
        f = a.astype(float) + 0.0          # + 0.0 turns -0.0 into 0.0
        cells = list(map(repr, f.tolist()))
        for i in np.flatnonzero(~np.isfinite(f)):
            cells[i] = ""
        return cells
    return [_fmt(v) for v in a.ravel()] if a.ndim else [_fmt(a)]


def _fmt(v):
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    f = float(v) + 0.0   # + 0.0 turns -0.0 into 0.0
    return repr(f) if math.isfinite(f) else ""


def read_csv(path) -> dict:
    """Read a CSV written by ``csv_text`` into a dict of numpy arrays (strings kept as str)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ResultError(f"{path}: empty CSV file")
    head, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(head):
        col = [r[j] if j < len(r) else "" for r in body]
        try:
            out[name] = np.array([float(c) if c != "" else np.nan for c in col])
        except ValueError:
            out[name] = np.array(col, dtype=object)
    return out


#: the kinds of directory vaultopt writes (``kind`` in result.json); only these are replaced
KINDS = ("simulate", "optimise", "compare", "export", "pole-curves", "sweep")
_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_written: list[Path] = []
#: held while a result directory is built and swapped in; abandon_writes() takes it for good
_writing = threading.RLock()
_building: set[Path] = set()


def written() -> list[Path]:
    """The result directories this process has put in place so far, in order (the command line
    uses it to say what an interrupted run did write)."""
    return list(_written)


def abandon_writes() -> None:
    """Give up writing, for a process about to end without unwinding (the command line's last
    resort when an interrupt is not honoured in time): waits for a directory being swapped in,
    removes this process's temporary directories and blocks every later write. Call it from
    another thread than the one writing; it does not return the lock."""
    _writing.acquire()
    for tmp in list(_building):
        shutil.rmtree(tmp, ignore_errors=True)
    _building.clear()


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is ``folder`` or lies inside it (both resolved)."""
    return path == folder or folder in path.parents


def _listed_files(marker_text: str):
    """(files, None): the files a result.json says vaultopt wrote (relative POSIX paths), or
    (None, the reason why its directory is not one vaultopt wrote)."""
    try:
        meta = json.loads(marker_text)
    except json.JSONDecodeError:
        return None, f"its {MARKER} is not vaultopt's (not JSON)"
    kind = meta.get("kind") if isinstance(meta, dict) else None
    if kind not in KINDS:
        return None, f"its {MARKER} is not vaultopt's (kind {kind!r})"
    files = meta.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None, f"its {MARKER} does not list the files vaultopt wrote"
    return set(files) | {MARKER}, None


def _foreign(d: Path, listed: set) -> list[str]:
    """Entries of ``d`` that are not among the files vaultopt wrote (relative paths)."""
    dirs = {str(Path(f).parent.as_posix()) for f in listed}
    dirs = {p for f in dirs for p in [f] + [q.as_posix() for q in Path(f).parents]}
    out = []
    for root, subdirs, names in os.walk(d):
        rel = Path(root).relative_to(d)
        for n in subdirs:
            r = (rel / n).as_posix()
            if r not in dirs or (Path(root) / n).is_symlink():
                out.append(r + "/")
        subdirs[:] = [n for n in subdirs if (rel / n).as_posix() in dirs]
        for n in names:
            r = (rel / n).as_posix()
            if r not in listed:
                out.append(r)
    return sorted(out)


def check_out_dir(out_dir, force: bool = False, inputs=()) -> Path:
    """The one rule for an output directory; raises :class:`ResultError` if ``out_dir`` may not
    be written, with a one-line message naming the path and the reason.

    Every command calls it before doing any work (a refusal costs nothing) and
    :func:`write_result_dir` again before writing. An output directory may be

    * a path that does not exist yet (its nearest existing parent must be a directory), or
    * with ``force``, a directory that vaultopt wrote: its ``result.json`` has a kind vaultopt
      writes (simulate, optimise, compare, export) and lists every file in it.

    Never replaced, with or without ``force``: a plain file or a symbolic link, the current
    directory or a parent of it, a directory that holds any of ``inputs`` (the problem file,
    torques CSV, ``--init`` directory, compare / export inputs of the command), a directory
    without vaultopt's ``result.json``, or one that holds anything vaultopt did not write.

    Parameters
    ----------
    out_dir : path
        The output directory.
    force : bool
        Whether an existing directory written by vaultopt may be replaced.
    inputs : iterable of paths
        The files and directories the command reads.

    Returns
    -------
    Path
        ``out_dir`` as a Path.
    """
    out = Path(out_dir)
    here = Path.cwd().resolve()
    try:
        real = out.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise ResultError(f"{out}: cannot be used as an output directory ({exc})") from None
    refuse = f"{out}: not replaced: "
    if out.is_symlink():
        raise ResultError(refuse + "it is a symbolic link (give the directory itself)")
    if _inside(here, real):
        what = "the current directory" if real == here else "a parent of the current directory"
        raise ResultError(refuse + f"it is {what}")
    for i in inputs:
        if i is None or str(i).startswith("<"):
            continue
        if _inside(Path(i).resolve(), real):
            same = Path(i).resolve() == real
            raise ResultError(refuse + ("it is an input of this command" if same else
                                        f"it holds an input of this command ({i})"))
    if not os.path.lexists(out):
        parent = out.absolute().parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise ResultError(f"{out}: cannot be created: {parent} is a file")
        return out
    if not out.is_dir():
        raise ResultError(refuse + "it is a file, not a result directory vaultopt wrote")
    marker = out / MARKER
    try:
        marker_text = marker.read_text() if marker.is_file() else None
    except OSError as exc:
        raise ResultError(refuse + f"its {MARKER} cannot be read ({exc.strerror})") from None
    if marker_text is None:
        raise ResultError(refuse + f"it is not a result directory vaultopt wrote (no {MARKER})")
    listed, why = _listed_files(marker_text)
    if why:
        raise ResultError(refuse + why)
    foreign = _foreign(out, listed)
    if foreign:
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise ResultError(refuse + "it holds files vaultopt did not write ("
                          + ", ".join(foreign[:3]) + more + ")")
    if not force:
        raise ResultError(f"{out}: already exists; not overwritten (use --force to replace it)")
    return out


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM held back inside: recorded in the list this yields, and handed to the
    previous handlers on leaving (which raise ``Interrupted`` under the command line), so that
    renames and clean-ups are not cut in half.

    Python runs signal handlers in the main thread only, so in other threads nothing needs
    holding back. (Blocking the signals with ``pthread_sigmask`` would not do: the process's
    other threads, e.g. the BLAS threads, still receive them.)
    """
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return

    def hold(signum, frame):
        held.append(signum)

    old = {}
    try:
        for s in _SIGNALS:
            old[s] = signal.signal(s, hold)
        yield held
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if held:
            _deliver(held[0], old.get(held[0]))


def _deliver(signum: int, handler) -> None:
    """Hand a held-back signal to the handler it would have reached."""
    if callable(handler):
        handler(signum, None)
    elif handler == signal.SIG_DFL:
        signal.raise_signal(signum)   # the default: end the process (SIGTERM) as it would


def _put_in_place(tmp: Path, out: Path) -> None:
    """Rename the complete ``tmp`` to ``out``, replacing an old ``out`` (checked by
    :func:`check_out_dir`). With the signals held back: a signal that came in during the swap
    undoes it (the old directory back in place, ``tmp`` left for the caller to remove) before
    it is delivered."""
    undone = None
    with _signals_held() as held:
        check_interrupt()  # a signal recorded while CasADi swallowed its exception
        old = None
        if os.path.lexists(out):
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            old.rmdir()
            os.rename(out, old)
        try:
            os.rename(tmp, out)
        except OSError:
            if old is not None:
                os.rename(old, out)
            raise
        if held:                   # undo: nothing written, the old directory intact
            undone = held[0]
            os.rename(out, tmp)
            if old is not None:
                os.rename(old, out)
        else:
            _written.append(out)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    # leaving the block delivered the signal; if its handler did not raise, say so here
    if undone:
        raise Interrupted(undone)


def _remove_empty(dirs) -> None:
    """Remove the directories made for a result that was not written (deepest first)."""
    for d in dirs:
        try:
            d.rmdir()
        except OSError:
            break


def write_result_dir(out_dir, files: dict, force: bool = False, kind: str | None = None,
                     argv=None, extra_meta=None, inputs=()) -> Path:
    """Write ``files`` (name -> str or bytes) into ``out_dir`` atomically.

    ``out_dir`` must pass :func:`check_out_dir` (``force``, ``inputs``); otherwise
    :class:`ResultError` and nothing is touched. The directory is built in a temporary sibling
    and renamed into place; with ``force`` the old one is replaced only once the new one is
    complete. An interrupt (SIGINT, SIGTERM) at any moment leaves either the old directory or
    the new one, never a mixture, and no temporary directory.

    Parameters
    ----------
    out_dir : path
    files : dict
        Relative file name (POSIX, may contain "/") -> text or bytes.
    force : bool
        Replace an existing result directory vaultopt wrote.
    kind : str
        One of :data:`KINDS`; recorded in result.json.
    argv : list of str, optional
        The command line recorded in result.json (default ``sys.argv``).
    extra_meta : dict, optional
        Further entries of result.json.
    inputs : iterable of paths
        Files and directories the result was made from (never replaced).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS} (got {kind!r})")
    out = check_out_dir(out_dir, force=force, inputs=inputs)
    made = [d for d in [out.parent, *out.parent.parents] if not d.exists()]  # deepest first
    meta = {"kind": kind, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": list(sys.argv if argv is None else argv), "cwd": os.getcwd(),
            "versions": versions(), "code": code_version(), "files": sorted(files)}
    if extra_meta:
        meta.update(extra_meta)
    all_files = dict(files)
    all_files[MARKER] = dumps_json(meta)
    with _writing:
        with _signals_held():
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
                tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
            except OSError as exc:
                _remove_empty(made)
                raise ResultError(f"{out}: cannot be created ({exc.strerror or exc})") from None
            _building.add(tmp)
        try:
            for name, content in all_files.items():
                p = tmp / name
                p.parent.mkdir(parents=True, exist_ok=True)
                mode = "wb" if isinstance(content, bytes) else "w"
                with open(p, mode) as fh:
                    fh.write(content)
                    fh.flush()
                    os.fsync(fh.fileno())
            # mkdtemp makes the directory owner-only; give it the usual permissions
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o777 & ~umask)
            _put_in_place(tmp, out)
        except BaseException:
            with _signals_held():
                shutil.rmtree(tmp, ignore_errors=True)
                _remove_empty(made)
            raise
        finally:
            _building.discard(tmp)
    return out


@dataclass
class Result:
    """A result directory read back (:func:`load_result`).

    Attributes
    ----------
    path : Path
        The directory.
    kind : str
        "simulate" or "optimise".
    meta : dict
        result.json: command line, versions, the code version (``meta["code"]``), files.
    summary : dict
        summary.json (simulate) or solution.json (optimise); keys in docs/results-format.md.
    trajectory : dict
        trajectory.csv as column name -> numpy array (SI units in every name).
    torques : dict or None
        torques.csv as columns, when present.
    problem_text : str or None
        problem.toml as written.
    problem : Problem or None
        problem.toml parsed and validated; None (and a line in ``notes``) when it is missing
        or cannot be read. A ``[torques] file`` that was not copied along is dropped (noted).
    notes : list of str
        What could not be read.
    """

    path: Path
    kind: str
    meta: dict
    summary: dict
    trajectory: dict
    torques: dict | None = None
    problem_text: str | None = None
    extra: dict = field(default_factory=dict)
    problem: Problem | None = None
    notes: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.summary.get("name") or self.path.name

    @property
    def peak_height_m(self) -> float:
        """Peak CoM height above ground (m): an optimiser's re-simulated value when present."""
        s = self.summary
        v = s.get("resimulated_peak_height_m", s.get("peak_height_m"))
        return float("nan") if v is None else float(v)


def _parse_problem(path: Path, text: str | None) -> tuple[Problem | None, list]:
    """problem.toml of a result directory as a Problem, and notes on what could not be read."""
    if text is None:
        return None, [f"{path}: no problem.toml"]
    file = str(path / "problem.toml")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return None, [f"{file}: unreadable ({exc})"]
    try:
        return problem_from_dict(d, file, source_text=text), []
    except ProblemError as exc:
        if "torques" not in d:
            return None, [str(exc)]
        try:
            p = problem_from_dict({k: v for k, v in d.items() if k != "torques"}, file,
                                  source_text=text)
        except ProblemError:
            return None, [str(exc)]
        return p, [f"{exc}; its [torques] are ignored"]


def load_result(path) -> Result:
    """Read a result directory written by ``vaultopt simulate`` or ``vaultopt optimise``.

    Parameters
    ----------
    path : path
        The result directory.

    Returns
    -------
    Result
        With ``problem`` parsed from problem.toml (None with a note if unreadable).

    Raises
    ------
    ResultError
        Not a result directory of simulate or optimise, or incomplete.
    """
    p = Path(path)
    if not p.is_dir():
        raise ResultError(f"{p}: not a directory (expected a vaultopt result directory)")
    marker = p / MARKER
    if not marker.is_file():
        raise ResultError(f"{p}: not a vaultopt result directory (no {MARKER})")
    try:
        meta = json.loads(marker.read_text())
    except json.JSONDecodeError as exc:
        raise ResultError(f"{marker}: unreadable ({exc})") from None
    kind = meta.get("kind") if isinstance(meta, dict) else None
    summary_file = {"simulate": "summary.json", "optimise": "solution.json"}.get(kind)
    if summary_file is None:
        what = (f"the output of 'vaultopt {kind}', not a result of 'vaultopt simulate' or "
                f"'vaultopt optimise'" if kind in KINDS else f"unknown result kind {kind!r}")
        raise ResultError(f"{marker}: {what}")
    for need in (summary_file, "trajectory.csv"):
        if not (p / need).is_file():
            raise ResultError(f"{p}: incomplete result directory (missing {need})")
    try:
        summary = json.loads((p / summary_file).read_text())
    except json.JSONDecodeError as exc:
        raise ResultError(f"{p / summary_file}: unreadable ({exc})") from None
    traj = read_csv(p / "trajectory.csv")
    torques = read_csv(p / "torques.csv") if (p / "torques.csv").is_file() else None
    text = (p / "problem.toml").read_text() if (p / "problem.toml").is_file() else None
    problem, notes = _parse_problem(p, text)
    return Result(path=p, kind=kind, meta=meta, summary=summary, trajectory=traj,
                  torques=torques, problem_text=text, problem=problem, notes=notes)
