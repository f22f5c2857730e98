"""Writing problems back to TOML: the inverse of the loader, exact in every float.

Python's standard library reads TOML (``tomllib``) but does not write it; problem files need
only scalars, arrays, tables and arrays of tables, which this module writes.
"""
from __future__ import annotations

import json
import numbers
from typing import Any

from vaultopt.problem.tables import (OPTIMISATION_DEFAULTS, PER_JOINT_LIMITS, ROBUST_DEFAULTS,
                                     SIMULATION_DEFAULTS, TAKEOFF_DEFAULTS, TAKEOFF_KEYS,
                                     limit_keys)


def problem_dict(p) -> dict:
    """A :class:`~vaultopt.problem.types.Problem` as a TOML-shaped dict: all sections, defaults
    filled in, unset optional keys omitted (``problem_from_dict(problem_dict(p)) == p``)."""
    def opt(d):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}

    out: dict[str, Any] = {"name": p.name}
    if p.description:
        out["description"] = p.description
    out["athlete"] = {"segments": [dict(name=s.name, mass=s.mass, inertia=s.inertia,
                                        length=s.length, com=s.com)
                                   for s in p.athlete.segments]}
    out["pole"] = opt({"length": p.pole.length, "stiffness": p.pole.stiffness,
                       "axial_stiffness": p.pole.axial_stiffness})
    sp = p.pole.spring
    if sp is not None:
        out["pole"]["spring"] = opt({"stiffness": sp.stiffness, "length": sp.length,
                                     "placement": sp.placement, "min_length": sp.min_length})
    tk = p.takeoff
    out["takeoff"] = opt({k: getattr(tk, k) for k in (*TAKEOFF_KEYS, *TAKEOFF_DEFAULTS)})
    if p.torques is not None:
        tq = {"time": p.torques.time.tolist()}
        for k in range(p.torques.n_joints):
            tq[f"M{k + 1}"] = p.torques.M[:, k].tolist()
        out["torques"] = tq
    s = p.simulation
    out["simulation"] = opt({k: getattr(s, k) for k in SIMULATION_DEFAULTS})
    lim = p.limits
    ld: dict[str, Any] = {}
    for pat, attr in zip(PER_JOINT_LIMITS, ("M_max", "dM_max", "M_omega0")):
        for j, v in enumerate(getattr(lim, attr)):
            ld[pat.format(k=j + 1)] = v
    for k in limit_keys(p.n_joints):
        ld.setdefault(k, getattr(lim, k, None))
    out["limits"] = opt(ld)
    o = p.optimisation
    out["optimisation"] = opt({k: getattr(o, k) for k in OPTIMISATION_DEFAULTS})
    if o.robust is not None:
        out["optimisation"]["robust"] = {k: getattr(o.robust, k) for k in ROBUST_DEFAULTS}
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(e) for e in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(d: dict) -> str:
    """TOML text of a dict of scalars, arrays, tables, sub-tables and arrays of tables,
    as problem files use them; floats are written exactly (``repr``)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for sec, body in d.items():
        if not isinstance(body, dict):
            continue
        scalars = {k: v for k, v in body.items()
                   if not (isinstance(v, list) and v and isinstance(v[0], dict))
                   and not isinstance(v, dict)}
        lines += ["", f"[{sec}]"] + [f"{k} = {_toml_value(v)}" for k, v in scalars.items()]
        for k, v in body.items():
            if isinstance(v, dict):   # a sub-table, e.g. [optimisation.robust]
                lines += ["", f"[{sec}.{k}]"] + [f"{ik} = {_toml_value(iv)}"
                                                  for ik, iv in v.items()]
            if k in scalars or isinstance(v, dict):
                continue
            if isinstance(v, dict):   # a sub-table such as [pole.spring]
                lines += ["", f"[{sec}.{k}]"] + [f"{ik} = {_toml_value(iv)}"
                                                 for ik, iv in v.items()]
                continue
            for item in v:
                lines += ["", f"[[{sec}.{k}]]"]
                lines += [f"{ik} = {_toml_value(iv)}" for ik, iv in item.items()]
    return "\n".join(lines) + "\n"
