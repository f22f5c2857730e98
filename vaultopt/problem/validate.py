"""The validation framework of problem files: one-line errors naming the file, key and reason.

:class:`Table` reads one TOML table: it rejects unknown keys up front (with "did you mean"),
then hands out checked values (numbers, integers, choices, bounds, per-joint values); a
problem raises :class:`Bad` with the dotted key, and the loader turns it into a
:class:`ProblemError` naming the file. Only the first error found is reported.
"""
from __future__ import annotations

import datetime
import difflib
import math
import numbers
from typing import Any, Mapping

import numpy as np


class ProblemError(ValueError):
    """An invalid or unreadable problem (or torque CSV) file.

    ``str(err)`` is one line ``"<file>: <key>: <reason>"`` (``"<file>: <reason>"`` for file-level
    errors such as a missing file or a TOML syntax error). The parts are kept as attributes
    ``file``, ``key`` (dotted path or None) and ``reason``.
    """

    def __init__(self, file: str, key: str | None, reason: str):
        self.file, self.key, self.reason = file, key, _one_line(reason)
        msg = f"{file}: {key}: {self.reason}" if key else f"{file}: {self.reason}"
        super().__init__(msg)


class Bad(Exception):
    """Internal: an error at a key, before the file name is known."""

    def __init__(self, key: str | None, reason: str):
        super().__init__(key, reason)
        self.key, self.reason = key, reason


def _one_line(s: str) -> str:
    return " ".join(str(s).split())


def short(s: str, n: int = 60) -> str:
    return s if len(s) <= n else s[: n - 3] + "..."


def describe(v: Any) -> str:
    """TOML-flavoured type and value of v for messages."""
    if isinstance(v, (bool, np.bool_)):
        return f"boolean {'true' if v else 'false'}"
    if isinstance(v, str):
        return f"string {short(repr(v))}"
    if isinstance(v, numbers.Integral):
        return f"integer {int(v)}"
    if isinstance(v, numbers.Real):
        return f"float {float(v)!r}"
    if isinstance(v, Mapping):
        return "table"
    if isinstance(v, (list, tuple, np.ndarray)):
        return f"array {short(repr(list(v)))}"
    if isinstance(v, (datetime.date, datetime.time)):
        return f"datetime {v.isoformat()}"
    return type(v).__name__


def fmt(x: float) -> str:
    return f"{x:g}"



REQUIRED = object()


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def is_array(v) -> bool:
    return isinstance(v, (list, tuple, np.ndarray))


def number(v, key: str) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise Bad(key, f"must be a number (got {describe(v)})")
    x = float(v)
    if not math.isfinite(x):
        raise Bad(key, f"must be finite (got {x})")
    return x


def integer(v, key: str) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise Bad(key, f"must be an integer (got {describe(v)})")
    return int(v)


def check_range(x, key, gt=None, ge=None, lt=None, le=None):
    if gt is not None and not x > gt:
        raise Bad(key, f"must be > {fmt(gt)} (got {x!r})")
    if ge is not None and not x >= ge:
        raise Bad(key, f"must be >= {fmt(ge)} (got {x!r})")
    if lt is not None and not x < lt:
        raise Bad(key, f"must be < {fmt(lt)} (got {x!r})")
    if le is not None and not x <= le:
        raise Bad(key, f"must be <= {fmt(le)} (got {x!r})")


class Table:
    """A table being read: rejects unknown keys up front, then hands out checked values."""

    def __init__(self, data, key: str, allowed, what="table"):
        if not isinstance(data, Mapping):
            raise Bad(key or None, f"must be a {what} (got {describe(data)})")
        self.data, self.key = data, key
        allowed = list(allowed)
        for k in data:
            if k not in allowed:
                hint = difflib.get_close_matches(str(k), allowed, n=1)
                raise Bad(_join(key, str(k)),
                           "unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else ""))

    def k(self, name: str) -> str:
        return _join(self.key, name)

    def __contains__(self, name):
        return name in self.data

    def _get(self, name, default):
        if name in self.data:
            return True, self.data[name]
        if default is REQUIRED:
            raise Bad(self.k(name), "required key missing")
        return False, default

    def number(self, name, default=REQUIRED, **rng):
        present, v = self._get(name, default)
        if not present:
            return v
        x = number(v, self.k(name))
        check_range(x, self.k(name), **rng)
        return x

    def integer(self, name, default=REQUIRED, **rng):
        present, v = self._get(name, default)
        if not present:
            return v
        x = integer(v, self.k(name))
        check_range(x, self.k(name), **rng)
        return x

    def string(self, name, default=REQUIRED, nonempty=False):
        present, v = self._get(name, default)
        if not present:
            return v
        if not isinstance(v, str):
            raise Bad(self.k(name), f"must be a string (got {describe(v)})")
        if nonempty and not v.strip():
            raise Bad(self.k(name), "must not be empty")
        return v

    def boolean(self, name, default=REQUIRED):
        present, v = self._get(name, default)
        if not present:
            return v
        if not isinstance(v, (bool, np.bool_)):
            raise Bad(self.k(name), f"must be true or false (got {describe(v)})")
        return bool(v)

    def choice(self, name, options, default=REQUIRED):
        v = self.string(name, default)
        if v not in options:
            opts = ", ".join(f"'{o}'" for o in options)
            raise Bad(self.k(name), f"must be one of {opts} (got {v!r})")
        return v

    def array(self, name, default=REQUIRED):
        present, v = self._get(name, default)
        if not present:
            return v
        if not is_array(v):
            raise Bad(self.k(name), f"must be an array (got {describe(v)})")
        return list(v)

    def numbers(self, name, default=REQUIRED, min_len=0, **rng) -> tuple[float, ...] | Any:
        present, v = self._get(name, default)
        if not present:
            return v
        if not is_array(v):
            raise Bad(self.k(name), f"must be an array of numbers (got {describe(v)})")
        out = []
        for i, e in enumerate(v):
            x = number(e, f"{self.k(name)}[{i}]")
            check_range(x, f"{self.k(name)}[{i}]", **rng)
            out.append(x)
        if len(out) < min_len:
            raise Bad(self.k(name), f"must have at least {min_len} element(s) (got {len(out)})"
                       if min_len > 1 else "must not be empty")
        return tuple(out)

    def bounds(self, name, default=REQUIRED, **rng):
        """[min, max] pair, min <= max, each within rng."""
        present, v = self._get(name, default)
        if not present:
            return v
        if not is_array(v) or len(v) != 2:
            raise Bad(self.k(name), f"must be an array [min, max] of 2 numbers "
                                     f"(got {describe(v)})")
        lo, hi = (number(e, f"{self.k(name)}[{i}]") for i, e in enumerate(v))
        check_range(lo, f"{self.k(name)}[0]", **rng)
        check_range(hi, f"{self.k(name)}[1]", **rng)
        if lo > hi:
            raise Bad(self.k(name), f"min must be <= max (got [{lo!r}, {hi!r}])")
        return (lo, hi)

    def per_joint(self, name, count, default=REQUIRED, broadcast=False):
        """A number (count == 1, or any count when broadcast) or a list of `count` numbers.
        Returns a float, or a tuple when count > 1 and a list was given."""
        present, v = self._get(name, default)
        if not present:
            return v
        if is_array(v):
            vals = tuple(number(e, f"{self.k(name)}[{i}]") for i, e in enumerate(v))
            if len(vals) != count:
                raise Bad(self.k(name), f"must have {count} element(s), one per joint "
                                         f"(got {len(vals)})")
            return vals[0] if count == 1 else vals
        if count == 1 or broadcast:
            return number(v, self.k(name))
        raise Bad(self.k(name), f"must be an array of {count} numbers, one per joint, for "
                                 f"{count + 1} segments (got {describe(v)})")

