"""Result directories: written atomically, never silently overwritten, self-describing.

A result directory holds ``result.json`` (kind, command line, versions, timestamps), the problem
file as used (``problem.toml``), and the kind's files: ``summary.json`` + ``trajectory.csv`` for
``simulate``; ``solution.json`` + ``trajectory.csv`` + ``torques.csv`` for ``optimise``.
It is built in a temporary directory beside the target and renamed into place, so an interrupted
run leaves nothing half-written.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vaultopt._version import __version__

MARKER = "result.json"


class ResultError(Exception):
    """A result directory that cannot be written or read; the message says why."""


def versions() -> dict:
    import casadi
    import scipy
    out = {"vaultopt": __version__, "casadi": casadi.__version__, "numpy": np.__version__,
           "scipy": scipy.__version__, "python": platform.python_version()}
    try:
        out["ipopt"] = _ipopt_version()
    except Exception:  # pragma: no cover - informational only
        out["ipopt"] = "unknown"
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
        return f if math.isfinite(f) else None
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v


def dumps_json(obj) -> str:
    return json.dumps(_jsonable(obj), indent=2, sort_keys=False) + "\n"


def csv_text(columns: dict, names=None) -> str:
    """CSV text of equal-length columns (header = names, SI units in each name)."""
    names = list(columns.keys()) if names is None else list(names)
    arrs = [np.asarray(columns[n]) for n in names]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for row in zip(*arrs):
        w.writerow([_fmt(v) for v in row])
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    f = float(v)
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


def write_result_dir(out_dir, files: dict, force: bool = False, kind: str = "result",
                     argv=None, extra_meta=None) -> Path:
    """Write ``files`` (name -> str or bytes) into ``out_dir`` atomically.

    Raises ResultError if ``out_dir`` exists and ``force`` is false. The directory is built in
    a temporary sibling and renamed into place; with ``force`` the old one is replaced only once
    the new one is complete.
    """
    out = Path(out_dir)
    if out.exists() and not force:
        raise ResultError(f"{out}: already exists; not overwritten (use --force to replace it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        meta = {"kind": kind, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": list(sys.argv if argv is None else argv), "cwd": os.getcwd(),
                "versions": versions(), "files": sorted(files)}
        if extra_meta:
            meta.update(extra_meta)
        all_files = dict(files)
        all_files[MARKER] = dumps_json(meta)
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
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            old.rmdir()
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


@dataclass
class Result:
    """A result directory read back: ``kind`` is "simulate" or "optimise"."""

    path: Path
    kind: str
    meta: dict
    summary: dict
    trajectory: dict
    torques: dict | None = None
    problem_text: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.summary.get("name") or self.path.name

    @property
    def peak_height_m(self) -> float:
        s = self.summary
        v = s.get("resimulated_peak_height_m", s.get("peak_height_m"))
        return float("nan") if v is None else float(v)


def load_result(path) -> Result:
    """Read a result directory written by ``vaultopt simulate`` or ``vaultopt optimise``."""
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
    kind = meta.get("kind")
    summary_file = {"simulate": "summary.json", "optimise": "solution.json"}.get(kind)
    if summary_file is None:
        raise ResultError(f"{marker}: unknown result kind {kind!r}")
    for need in (summary_file, "trajectory.csv"):
        if not (p / need).is_file():
            raise ResultError(f"{p}: incomplete result directory (missing {need})")
    summary = json.loads((p / summary_file).read_text())
    traj = read_csv(p / "trajectory.csv")
    torques = read_csv(p / "torques.csv") if (p / "torques.csv").is_file() else None
    prob = (p / "problem.toml").read_text() if (p / "problem.toml").is_file() else None
    return Result(path=p, kind=kind, meta=meta, summary=summary, trajectory=traj,
                  torques=torques, problem_text=prob)
