"""Torque profiles as CSV: ``time_s,M1_Nm,M2_Nm[,M3_Nm ...]`` (SI units in the header).

Read here with the problem files' validation; written by ``vaultopt.results`` (the same
layout, from :meth:`vaultopt.model.torques.TorqueProfile.columns`).
"""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.validate import Bad, ProblemError, short


def csv_header(n_joints: int) -> list[str]:
    """Column names of a torques CSV for ``n_joints`` joints."""
    return ["time_s"] + [f"M{k}_Nm" for k in range(1, n_joints + 1)]


def check_times(time, key):
    time = [float(t) for t in time]
    if time[0] < 0:
        raise Bad(key, f"must start at >= 0 (got {time[0]!r})")
    for i in range(1, len(time)):
        if not time[i] > time[i - 1]:
            raise Bad(key, f"must be strictly increasing (element {i} = {time[i]!r} follows "
                            f"{time[i - 1]!r})")


def load_torques_csv(path: str | os.PathLike, n_joints: int | None = None) -> TorqueProfile:
    """Read a torque profile CSV with header ``time_s,M1_Nm,M2_Nm`` (``...,M<n>_Nm`` for n
    joints; exactly n_joints torque columns when n_joints is given). Blank lines and lines
    starting with '#' are ignored. Same validation as [torques]; errors name the file, the
    column (and line) and the problem."""
    file = os.fspath(path)
    try:
        with open(file, encoding="utf-8-sig", newline="") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise ProblemError(file, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ProblemError(file, None, f"cannot read file ({e})") from None
    rows = [(i, next(csv.reader([ln]))) for i, ln in enumerate(lines, 1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    expected = csv_header(n_joints if n_joints is not None else 2)
    if not rows:
        raise ProblemError(file, "header", f"missing (expected {','.join(expected)!r})")
    _, header = rows[0]
    header = [h.strip() for h in header]
    nj = len(header) - 1
    ok = header == expected if n_joints is not None else nj >= 1 and header == csv_header(nj)
    if not ok:
        raise ProblemError(file, "header", f"expected {','.join(expected)!r} "
                                           f"(got {short(','.join(header))!r})")
    if len(rows) < 2:
        raise ProblemError(file, None, "no data rows")
    data = []
    try:
        for lineno, row in rows[1:]:
            if len(row) != len(header):
                raise Bad(f"line {lineno}", f"expected {len(header)} values (got {len(row)})")
            vals = []
            for col, cell in zip(header, row):
                try:
                    x = float(cell)
                except ValueError:
                    raise Bad(f"{col} (line {lineno})",
                               f"must be a number (got {short(cell.strip())!r})") from None
                if not math.isfinite(x):
                    raise Bad(f"{col} (line {lineno})", f"must be finite (got {x})")
                vals.append(x)
            data.append(vals)
        arr = np.array(data, dtype=float)
        check_times(arr[:, 0], "time_s")
    except Bad as e:
        raise ProblemError(file, e.key, e.reason) from None
    return TorqueProfile(arr[:, 0], arr[:, 1:])
