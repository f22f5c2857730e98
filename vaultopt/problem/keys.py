"""Numeric keys of a problem in dotted form: read one, set some and re-validate.

A key is the dotted path of a number in the problem file, as in the error messages of the
loader: ``pole.stiffness``, ``takeoff.vx``, ``athlete.segments[1].mass``,
``limits.work_fraction_max``, ``optimisation.max_iter``, ``torques.M1[2]`` (list indices
0-based). :func:`set_keys` edits ``problem.to_dict()`` and validates the result with
:func:`~vaultopt.problem.parse.problem_from_dict`, so every rule of the problem format holds
for a changed problem; a key that does not exist or does not hold a number is a
:class:`~vaultopt.problem.validate.ProblemError` naming the key.

``pole.length`` moves the take-off as a free length does in the optimiser
(:func:`vaultopt.model.takeoff.arms_x_for_length`): the hands keep their height and the chord
its ratio to the pole length, so ``takeoff.x`` changes with it (unless ``takeoff.x`` is set
explicitly in the same call, which then wins).
"""
from __future__ import annotations

import copy
import difflib
import math
import numbers
import re
from typing import Mapping

from vaultopt.model.takeoff import arms_x_for_length
from vaultopt.problem.parse import problem_from_dict
from vaultopt.problem.tables import LIMITS, OPTIMISATION, SIMULATION
from vaultopt.problem.types import Problem
from vaultopt.problem.validate import ProblemError, describe

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")

#: what a swept key is called in figures and summaries: (symbol, unit, thing)
KEY_LABELS = {
    "pole.stiffness": ("B", "N m²", "pole"),
    "pole.length": ("L", "m", "pole"),
    "pole.axial_stiffness": ("EA", "N", "pole"),
    "pole.spring.stiffness": ("K", "N/m", "spring"),
    "pole.spring.length": ("l0", "m", "spring"),
    "pole.spring.min_length": ("l_min", "m", "spring"),
    "takeoff.x": ("x", "m", "take-off"),
    "takeoff.y": ("y", "m", "take-off"),
    "takeoff.phi": ("phi", "rad", "take-off"),
    "takeoff.theta": ("theta", "rad", "take-off"),
    "takeoff.vx": ("vx", "m/s", "take-off"),
    "takeoff.vy": ("vy", "m/s", "take-off"),
    "takeoff.dphi": ("dphi", "rad/s", "take-off"),
    "takeoff.dtheta": ("dtheta", "rad/s", "take-off"),
    "takeoff.energy_loss": ("plant loss", "", "take-off"),
    "takeoff.wrist_torque": ("M1(0)", "N m", "take-off"),
}
_TABLES = {"simulation": SIMULATION, "limits": LIMITS, "optimisation": OPTIMISATION}
_SEGMENT_UNITS = {"mass": "kg", "inertia": "kg m²", "length": "m", "com": "m"}


def parse_key(key: str) -> list:
    """The parts of a dotted key: ``"athlete.segments[1].mass"`` -> ``["athlete",
    "segments", 1, "mass"]``. Raises ValueError if ``key`` is not in dotted form."""
    if not isinstance(key, str) or not key:
        raise ValueError("empty key")
    parts: list = []
    for piece in key.split("."):
        m = _PART.fullmatch(piece)
        if not m:
            raise ValueError(f"{key!r} is not a key in dotted form (e.g. pole.stiffness, "
                             "athlete.segments[1].mass)")
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def _name(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and type(v).__name__ != "bool_"


def _locate(problem: Problem, d: dict, key: str, must_exist: bool):
    """(container, last part, parts) of ``key`` in the dict ``d``; errors name the key."""
    file = problem.path
    try:
        parts = parse_key(key)
    except ValueError as exc:
        raise ProblemError(file, key, str(exc)) from None
    node = d
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        here = _name(parts[:i + 1])
        if isinstance(p, int):
            if not isinstance(node, list):
                raise ProblemError(file, key, f"{_name(parts[:i]) or key} is not an array "
                                              f"(it is {describe(node)})")
            if p >= len(node):
                raise ProblemError(file, key, f"index {p} out of range ({_name(parts[:i])} has "
                                              f"{len(node)} elements, indices from 0)")
        else:
            if not isinstance(node, Mapping):
                raise ProblemError(file, key, f"{_name(parts[:i])} is not a table "
                                              f"(it is {describe(node)})")
            if p not in node and (must_exist or not last):
                hint = difflib.get_close_matches(p, [str(k) for k in node], n=1)
                raise ProblemError(file, here, "unknown key" + (
                    f" (did you mean '{hint[0]}'?)" if hint else "") + (
                    "" if here == key else f" (in {key})"))
        if last:
            return node, p, parts
        node = node[p]
    raise AssertionError("unreachable")  # pragma: no cover


def get_key(problem: Problem, key: str) -> float | None:
    """The number at ``key`` in ``problem`` (None for an optional key that is not set, such as
    ``pole.axial_stiffness`` of an inextensible pole).

    Raises
    ------
    ProblemError
        The key does not exist, or does not hold a number (a string, a table, an array).
    """
    d = problem.to_dict()
    node, p, _ = _locate(problem, d, key, must_exist=False)
    if isinstance(node, Mapping) and p not in node:
        # not set: an optional setting, or an unknown key? The validator knows.
        try:
            set_keys(problem, {key: 1.0})
        except ProblemError as exc:
            if exc.key == key and exc.reason.startswith("unknown key"):
                raise
        return None
    v = node[p]
    if not _is_number(v):
        raise ProblemError(problem.path, key, f"does not hold a number (it is {describe(v)}); "
                                              "only numeric keys can be read or swept")
    return float(v) if not isinstance(v, numbers.Integral) else int(v)


def set_keys(problem: Problem, values: Mapping[str, float]) -> Problem:
    """A copy of ``problem`` with numbers set at dotted keys, validated like a problem file.

    Parameters
    ----------
    problem : Problem
    values : mapping of str to float
        Dotted key -> new value (SI units, radians). ``pole.length`` is applied first and moves
        ``takeoff.x`` (the chord ratio kept, the hands at their height;
        :func:`vaultopt.model.takeoff.arms_x_for_length`); any other key afterwards, so an
        explicit ``takeoff.x`` wins. An integer key (``optimisation.max_iter``) takes an
        integral value.

    Returns
    -------
    Problem
        Validated by :func:`~vaultopt.problem.parse.problem_from_dict`; ``path`` as the
        problem's.

    Raises
    ------
    ProblemError
        A key that does not exist or does not hold a number, a value that is not a finite
        number, or a changed problem that breaks a rule of the format (the message names the
        key, e.g. ``pole.stiffness: must be > 0 (got -5.0)``).
    """
    file = problem.path
    d = copy.deepcopy(problem.to_dict())
    order = sorted(values, key=lambda k: 0 if k == "pole.length" else 1)
    for key in order:
        v = values[key]
        if not _is_number(v) or not math.isfinite(float(v)):
            raise ProblemError(file, key, f"must be a finite number (got {describe(v)})")
        node, p, parts = _locate(problem, d, key, must_exist=False)
        old = node[p] if (isinstance(node, list) or p in node) else None
        if old is not None and not _is_number(old):
            raise ProblemError(file, key, f"does not hold a number (it is {describe(old)}); "
                                          "only numeric keys can be set")
        new = float(v)
        if isinstance(old, numbers.Integral):
            if not new.is_integer():
                raise ProblemError(file, key, f"must be an integer (got {new!r})")
            new = int(new)
        if key == "pole.length":
            tk, seg0 = d["takeoff"], d["athlete"]["segments"][0]
            x = arms_x_for_length(tk["x"], tk["y"], tk["phi"], seg0["com"], d["pole"]["length"],
                                  new)
            tk["x"] = float(x)
        node[p] = new
    return problem_from_dict(d, path=file)


def key_label(key: str, problem: Problem | None = None) -> tuple[str, str, str]:
    """(symbol, unit, what) of a swept key for figures and summaries: ``pole.stiffness`` ->
    ("B", "N m²", "pole"); a key without a short name is its own symbol."""
    if key in KEY_LABELS:
        return KEY_LABELS[key]
    try:
        parts = parse_key(key)
    except ValueError:
        return key, "", "setting"
    if parts[0] == "athlete" and len(parts) == 4 and parts[-1] in _SEGMENT_UNITS:
        name = str(parts[2])
        if problem is not None and parts[2] < problem.athlete.n_segments:
            name = problem.athlete.segments[parts[2]].name
        return f"{name} {parts[-1]}", _SEGMENT_UNITS[parts[-1]], "athlete"
    unit = ""
    if parts[0] in ("simulation", "limits", "optimisation") and len(parts) == 2:
        unit = _setting_unit(parts[0], str(parts[1]))
    return key, unit, {"takeoff": "take-off", "pole": "pole"}.get(parts[0], "setting")


def _setting_unit(section: str, name: str) -> str:
    # from the settings tables (a per-joint key "M1_max" matches the pattern "M{k}_max")
    for s in _TABLES[section]:
        pat = "^" + re.escape(s.key).replace(r"\{k\}", r"\d+") + "$"
        if re.match(pat, name):
            return s.unit.replace("^2", "²")
    return ""
