"""The directory of a sweep: its marker, the rows (sweep.csv), one result directory per point,
and resuming.

::

    DIR/result.json        kind "sweep": the definition (problem, varied keys and values)
    DIR/problem.toml       the problem as swept (after any --set)
    DIR/sweep.csv          one row per point and technique (solve.sweep.COLUMNS)
    DIR/points/reoptimised/<i>_<j>/   a result directory of `vaultopt optimise`
    DIR/points/kept/<i>_<j>/          a result directory of `vaultopt simulate`
    DIR/sweep.json, summary.md, figures/   written by vaultopt.reporting.sweep_report

Every point's directory is written atomically (``store.write_result_dir``) and then its row,
by replacing sweep.csv atomically; a point counts as finished when it has both. Rerunning the
same sweep into the directory resumes: finished points are kept, the rest are done. ``force``
starts over, deleting the directory only if its marker says it is a vaultopt sweep.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from vaultopt.problem.types import Problem
from vaultopt.results import store
from vaultopt.results.writing import init_from_result, write_optimisation, write_simulation
from vaultopt.solve.sweep import (COLUMNS, TECHNIQUES, Axis, Done, Grid, SweepTable, point_index,
                                 sort_rows)

KIND = "sweep"
CSV_NAME = "sweep.csv"
#: the result kind of each technique's point directories
POINT_KIND = {"reoptimised": "optimise", "kept": "simulate"}
_BOOL = ("converged", "verified")
_INT = ("attempts", "iterations")
_TEXT = ("technique", "outcome", "status", "missed", "result_dir", "start")


def definition(base: Problem, grid: Grid) -> dict:
    """What makes two sweeps the same sweep: the problem (as swept) and the varied values."""
    text = base.to_toml()
    return {"problem": base.name,
            "problem_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "vary": {a.key: list(a.values) for a in grid.axes}}


def write_file_atomic(path, content) -> None:
    """Write one file by a temporary sibling renamed into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if isinstance(content, bytes) else "w") as fh:
            fh.write(content)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _marker(path: Path) -> dict | None:
    try:
        return json.loads((path / store.MARKER).read_text())
    except (OSError, ValueError):
        return None


def rows_csv(keys, rows) -> str:
    """sweep.csv text: the varied keys, then solve.sweep.COLUMNS; floats exact (repr),
    booleans true/false, an empty cell for not a number / not applicable."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(keys) + list(COLUMNS)
    w.writerow(names)
    for r in rows:
        w.writerow([_cell(r.get(n)) for n in names])
    return buf.getvalue()


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def read_rows(path, keys) -> list:
    """The rows of a sweep.csv, typed as written (the inverse of :func:`rows_csv`)."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        out = []
        for raw in reader:
            r = {}
            for n in list(keys) + list(COLUMNS):
                c = raw.get(n)
                if c is None:
                    c = ""
                if n in _TEXT:
                    r[n] = c
                elif n in _BOOL:
                    r[n] = None if c == "" else c == "true"
                elif n in _INT:
                    r[n] = int(c) if c else 0
                else:
                    r[n] = float(c) if c else math.nan
            out.append(r)
    return out


class SweepStore:
    """A sweep directory opened for writing: new, resumed, or (``force``) started over.

    Raises
    ------
    ResultError
        ``out`` exists and is not a sweep directory (never deleted, even with ``force``), or
        holds another sweep (without ``force``).
    """

    def __init__(self, out, base: Problem, grid: Grid, force: bool = False, argv=None):
        self.out, self.base, self.grid = Path(out), base, grid
        self.argv = list(sys.argv if argv is None else argv)
        self.defn = definition(base, grid)
        self.resumed = False
        marker = _marker(self.out) if self.out.is_dir() else None
        if self.out.exists():
            if not self.out.is_dir():
                raise store.ResultError(f"{self.out}: exists and is not a directory; "
                                        "not overwritten")
            if marker is None or marker.get("kind") != KIND:
                if any(self.out.iterdir()):
                    raise store.ResultError(
                        f"{self.out}: exists and is not a vaultopt sweep directory (no "
                        f"{store.MARKER} of kind '{KIND}'); not overwritten, not even with "
                        "--force: choose another --out")
            elif force:
                foreign = _foreign(self.out, marker)
                if foreign:       # a user's notes beside the sweep: never deleted
                    more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
                    raise store.ResultError(
                        f"{self.out}: not started over: it holds files vaultopt did not write ("
                        + ", ".join(foreign[:3]) + more + "); move them, or choose another "
                        "--out")
                shutil.rmtree(self.out)
            elif marker.get("definition") != self.defn:
                raise store.ResultError(
                    f"{self.out}: holds another sweep "
                    f"({_differs(marker.get('definition'), self.defn, self.out, base)}"
                    "); use --force to start it over, or another --out")
            else:
                self.resumed = True
        self.rows = {}
        if self.resumed and (self.out / CSV_NAME).is_file():
            for r in read_rows(self.out / CSV_NAME, grid.keys):
                idx = point_index(grid, r)
                if idx is not None and r["technique"] in POINT_KIND:
                    self.rows[(r["technique"], idx)] = r
        if not self.resumed:
            self.out.mkdir(parents=True, exist_ok=True)
            self.meta = {"kind": KIND, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                         "command": self.argv, "cwd": os.getcwd(), "versions": store.versions(),
                         "definition": self.defn, "files": sorted(BASE_FILES)}
            write_file_atomic(self.out / "problem.toml", self.base.to_toml())
            write_file_atomic(self.out / store.MARKER, store.dumps_json(self.meta))
            write_file_atomic(self.out / CSV_NAME, rows_csv(grid.keys, []))
        else:
            self.meta = marker

    # ------------------------------------------------------------------ points
    def point_dir(self, technique: str, idx) -> Path:
        return self.out / "points" / technique / self.grid.dirname(idx)

    def done(self) -> dict:
        """``{(technique, idx): Done}`` of the finished points: a row (not an error) and its
        result directory present."""
        out = {}
        for (t, idx), r in self.rows.items():
            d = self.out / r["result_dir"] if r["result_dir"] else None
            if r["outcome"] == "error" or d is None or not d.is_dir():
                continue
            m = _marker(d)
            if m is None or m.get("kind") != POINT_KIND[t]:
                continue
            init = None
            if t == "reoptimised" and r["converged"]:
                init = (lambda p=d: init_from_result(p, self.base))
            out[(t, idx)] = Done(row=r, init=init)
        return out

    def on_result(self, pr, problem: Problem, row: dict) -> dict:
        """Write a finished point: its result directory, then its row in sweep.csv."""
        row = dict(row)
        if pr.result is not None:
            d = self.point_dir(pr.technique, pr.idx)
            force = False
            if d.exists():   # left by an unfinished earlier run: replace it only if ours
                m = _marker(d)
                if m is None or m.get("kind") != POINT_KIND[pr.technique]:
                    raise store.ResultError(f"{d}: exists and is not a vaultopt result "
                                            "directory; not overwritten")
                force = True
            if pr.technique == "kept":
                write_simulation(problem, pr.result, d, force=force, argv=self.argv)
            else:
                write_optimisation(problem, pr.result, d, force=force, argv=self.argv)
            row["result_dir"] = d.relative_to(self.out).as_posix()
        self.rows[(pr.technique, pr.idx)] = row
        self.write_rows()
        return row

    def write_rows(self) -> None:
        rows = sort_rows(self.grid, self.rows.values())
        write_file_atomic(self.out / CSV_NAME, rows_csv(self.grid.keys, rows))

    def all_rows(self, techniques=None) -> list:
        rows = [r for (t, _), r in self.rows.items() if techniques is None or t in techniques]
        return sort_rows(self.grid, rows)

    def write_files(self, files: dict) -> None:
        """Further files of the sweep (name -> str or bytes), each written atomically, their
        names first added to the marker's ``files`` (what ``force`` may delete)."""
        listed = set(self.meta.get("files") or BASE_FILES)
        if not set(files) <= listed:
            self.meta = dict(self.meta, files=sorted(listed | set(files)))
            write_file_atomic(self.out / store.MARKER, store.dumps_json(self.meta))
        for name, content in files.items():
            write_file_atomic(self.out / name, content)


#: the files of every sweep directory (the points are under POINTS_DIR)
BASE_FILES = (store.MARKER, "problem.toml", CSV_NAME)
POINTS_DIR = "points"
#: the files the sweep report writes, for a directory whose marker predates its ``files`` list
_REPORT_FILES = ("sweep.json", "summary.md")
#: what an interrupted atomic write leaves beside its target (write_file_atomic, store)
_LEFTOVER = re.compile(r"^\..+\.(tmp|old)-[A-Za-z0-9_]+$")


def _foreign(out: Path, marker: dict) -> list[str]:
    """Entries of the sweep directory ``out`` that vaultopt did not write (relative paths): not
    in its marker's ``files`` (for an older marker: the base files, sweep.json, summary.md and
    figures/*.png|svg|pdf), not a leftover of an interrupted atomic write, and under points/
    anything but result directories of the points' kinds that hold only their own files."""
    listed = marker.get("files")
    if listed is None:
        listed = set(BASE_FILES) | set(_REPORT_FILES) | {
            f"figures/{p.name}" for p in (out / "figures").glob("*")
            if p.is_file() and p.suffix in (".png", ".svg", ".pdf")}
    listed = set(listed)
    dirs = {Path(f).parent.as_posix() for f in listed} - {"."}
    out_list = []
    for root, subdirs, names in os.walk(out):
        rel = Path(root).relative_to(out)
        if rel.parts[:1] == (POINTS_DIR,):
            here = rel.as_posix() + "/"
            if len(rel.parts) == 1:                   # points/: one folder per technique
                out_list += [here + n + "/" for n in subdirs if n not in POINT_KIND]
                out_list += [here + n for n in names]
                subdirs[:] = [n for n in subdirs if n in POINT_KIND]
                continue
            kind = POINT_KIND[rel.parts[1]]           # points/<technique>/: result dirs
            out_list += [here + n for n in names if not _LEFTOVER.match(n)]
            for n in subdirs:
                d = Path(root) / n
                if _LEFTOVER.match(n):
                    continue
                m = _marker(d)
                listed_d, why = (store._listed_files((d / store.MARKER).read_text())
                                 if m is not None and m.get("kind") == kind else (None, "no"))
                if why or d.is_symlink():
                    out_list.append(here + n + "/")
                else:
                    out_list += [here + n + "/" + x for x in store._foreign(d, listed_d)]
            subdirs[:] = []
            continue
        for n in list(subdirs):
            r = (rel / n).as_posix()
            if (Path(root) / n).is_symlink() or not (
                    (r == POINTS_DIR and rel == Path(".")) or r in dirs or _LEFTOVER.match(n)):
                out_list.append(r + "/")
                subdirs.remove(n)
            elif _LEFTOVER.match(n):
                subdirs.remove(n)
        for n in names:
            r = (rel / n).as_posix()
            if r not in listed and not _LEFTOVER.match(n):
                out_list.append(r)
    return sorted(out_list)


def finished_points(out) -> int | None:
    """How many rows (point and technique) the sweep directory ``out`` holds, or None when it
    is no sweep directory (nothing written)."""
    out = Path(out)
    m = _marker(out) if out.is_dir() else None
    if m is None or m.get("kind") != KIND:
        return None
    try:
        with open(out / CSV_NAME, newline="") as fh:
            return max(sum(1 for _ in csv.reader(fh)) - 1, 0)
    except OSError:
        return 0


def _differs(old, new, out, base: Problem) -> str:
    """In words, how the sweep recorded in ``out`` differs from the one asked for."""
    if not isinstance(old, dict):
        return "no definition recorded"
    if old.get("problem_sha256") != new["problem_sha256"]:
        if old.get("problem") != new["problem"]:
            return f"a different problem ({old.get('problem')})"
        keys = _changed_keys(out, base)
        if keys:
            shown = ", ".join(keys[:4]) + (f" and {len(keys) - 4} more" if len(keys) > 4 else "")
            return (f"the problem as swept differs in {shown}; a key the directory's "
                    "problem.toml does not have may have been added by a newer vaultopt")
        return "a different problem"
    ov, nv = old.get("vary", {}), new["vary"]
    if list(ov) != list(nv):
        return f"varies {', '.join(ov)}, not {', '.join(nv)}"
    return "other values of " + ", ".join(k for k in nv if ov.get(k) != nv[k])


def _changed_keys(out, base: Problem) -> list:
    """The dotted keys whose values differ between ``out``/problem.toml and ``base`` (as
    written: to_toml), or [] if that file cannot be read."""
    def flat(d, prefix=""):
        items = {}
        for k, v in d.items():
            if isinstance(v, dict):
                items.update(flat(v, f"{prefix}{k}."))
            else:
                items[f"{prefix}{k}"] = v
        return items

    try:
        a = flat(tomllib.loads((Path(out) / "problem.toml").read_text()))
    except (OSError, ValueError):
        return []
    b = flat(tomllib.loads(base.to_toml()))
    missing = object()
    return sorted(k for k in set(a) | set(b) if a.get(k, missing) != b.get(k, missing))


def load_sweep(path) -> SweepTable:
    """The table of a sweep directory (its sweep.csv, the grid from its marker)."""
    p = Path(path)
    m = _marker(p) if p.is_dir() else None
    if m is None or m.get("kind") != KIND:
        raise store.ResultError(f"{p}: not a vaultopt sweep directory (no {store.MARKER} of "
                                f"kind '{KIND}')")
    axes = tuple(Axis(k, v) for k, v in m["definition"]["vary"].items())
    grid = Grid(axes)
    rows = read_rows(p / CSV_NAME, grid.keys) if (p / CSV_NAME).is_file() else []
    rows = sort_rows(grid, [r for r in rows if point_index(grid, r) is not None
                            and r["technique"] in POINT_KIND])
    techs = tuple(t for t in TECHNIQUES if any(r["technique"] == t for r in rows))
    complete = False
    with contextlib.suppress(OSError, ValueError):
        complete = bool(json.loads((p / "sweep.json").read_text()).get("complete"))
    return SweepTable(axes=axes, rows=rows, techniques=techs or TECHNIQUES, complete=complete)
