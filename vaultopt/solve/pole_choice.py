"""Which pole would work: when ``optimise`` finds no valid vault with the given pole, the same
problem is solved again with the pole free near the given one (docs/optimisation.md, "Choosing
the pole").

The window searched (``pole_window``): the problem's own ``optimisation.stiffness_bounds`` /
``length_bounds`` where it sets them (the poles the athlete has), otherwise

* bending stiffness B within +/- ``STIFFNESS_WINDOW`` (20 %) of the given B: about four
  5-lb weight ratings of a catalogue line either way (one rating ~ 5 % in B, docs/pole.md);
* grip length L within +/- ``LENGTH_WINDOW`` (0.30 m) of the given L: two catalogue lengths
  (6 in steps) either way, or a grip moved by a foot; never below the take-off chord.

With the length free, the take-off moves as for any free length (the hands keep their height,
the chord its ratio to L: ``model.takeoff.arms_x_for_length``). Everything else (athlete, speed,
limits, objective, caps) is the problem's. A pole is suggested only when its vault is verified
like any optimum: converged, re-simulated as a valid vault within ``verify_tolerance`` of the
optimiser's height, and every limit met at every instant of the re-simulation
(``solve.limits_check``). Otherwise the suggestion says that no pole in the window works.
"""
from __future__ import annotations

import logging
import math
import time

from vaultopt.model.pole_catalogue import stiffness_flex
from vaultopt.problem.parse import problem_from_dict
from vaultopt.problem.types import Problem
from vaultopt.solve.optimise import FLIES_VALID, OptimiseResult, conclusive, optimise

log = logging.getLogger(__name__)

#: the stiffness window (fraction of the given B either way) when the problem sets no bounds
STIFFNESS_WINDOW = 0.20
#: the grip-length window (m either way) when the problem sets no bounds
LENGTH_WINDOW = 0.30
#: shortest grip length searched, above the take-off chord (m)
CHORD_MARGIN = 0.01
#: an optimum within this fraction of the window's width from a bound is "at the edge"
EDGE = 0.01


def wants_pole_choice(problem: Problem, res: OptimiseResult) -> bool:
    """True when ``res`` is no verified valid vault, the pole was not already free and no cap
    (time limit, iterations) stopped the run before its verdict: a capped run is not followed
    by a second one. A cap that only cut the least-work diagnosis after a conclusive verdict
    ("no vault meets every limit") does not count: measured on B = 3200 N m², whose verdict
    took 12 and 24 intervals and whose diagnosis then ran into the 60 s limit, so that no pole
    was suggested where the suggestion is what the coach needs."""
    free = problem.optimisation.free
    if "stiffness" in free and "length" in free:
        return False
    if res.stats.get("cap") and not conclusive(res.stats.get("verdict")):
        return False
    return not (res.valid and res.stats.get("verified"))


def pole_window(problem: Problem) -> tuple[tuple[float, float], tuple[float, float]]:
    """((B_min, B_max) in N m^2, (L_min, L_max) in m) searched for a pole that works."""
    o, p = problem.optimisation, problem.pole
    sb = o.stiffness_bounds or ((1 - STIFFNESS_WINDOW) * p.stiffness,
                                (1 + STIFFNESS_WINDOW) * p.stiffness)
    lb = o.length_bounds or (max(p.length - LENGTH_WINDOW, problem.takeoff_chord + CHORD_MARGIN),
                             p.length + LENGTH_WINDOW)
    return (float(sb[0]), float(sb[1])), (float(lb[0]), float(lb[1]))


def free_pole_problem(problem: Problem) -> Problem:
    """The problem with the stiffness and the grip length free within :func:`pole_window`."""
    sb, lb = pole_window(problem)
    d = problem.to_dict()
    o = d.setdefault("optimisation", {})
    o["free"] = list(dict.fromkeys([*problem.optimisation.free, "stiffness", "length"]))
    o["stiffness_bounds"], o["length_bounds"] = list(sb), list(lb)
    return problem_from_dict(d, problem.path)


def _at_edge(v, lo, hi) -> bool:
    return min(v - lo, hi - v) <= EDGE * (hi - lo)


def suggest_pole(problem: Problem, init=None, progress=None, time_limit=None,
                 max_iter=None) -> dict:
    """Solve ``problem`` with the pole free in :func:`pole_window` and say which pole works.

    Returns
    -------
    dict
        The ``pole_suggestion`` entry of solution.json (docs/results-format.md): ``found``
        (a verified valid vault), ``stiffness_Nm2``, ``length_m``, ``peak_height_m`` (the
        re-simulated height), ``peak_x_m``, ``takeoff_x_m``, ``verified``, ``outcome``,
        ``status``, ``at_edge`` (the pole on a bound of the window), the window
        ``stiffness_bounds_Nm2`` / ``length_bounds_m``, ``release_time_s``, ``takeoff_state``
        (x0 = (q, qd) of that vault), ``torques`` (its knots, the columns of torques.csv: with
        the pole, take-off and release time they reproduce the vault), ``flex_m`` /
        ``grip_below_top_m``
        (the pole in the terms of the problem's catalogue description, when it has one),
        ``message`` (the free solve's), ``wall_time_s`` and ``text`` (one sentence).
    """
    t0 = time.perf_counter()
    sb, lb = pole_window(problem)
    free = free_pole_problem(problem)
    log.info(f"no valid vault with this pole: solving with the pole free, B {sb[0]:.0f}-"
             f"{sb[1]:.0f} N m^2, L {lb[0]:.2f}-{lb[1]:.2f} m")
    r = optimise(free, init=init, progress=progress, diagnose=False, time_limit=time_limit,
                 max_iter=max_iter)
    verified = bool(r.stats.get("verified"))
    found = bool(r.valid and verified)
    B, L = float(r.pole.stiffness), float(r.pole.length)
    h = float(r.resimulated_peak_height_m)
    edge = [w for w, v, (lo, hi) in (("stiffness", B, sb), ("length", L, lb))
            if _at_edge(v, lo, hi)]
    window = f"B {sb[0]:.0f}-{sb[1]:.0f} N m², L {lb[0]:.2f}-{lb[1]:.2f} m"
    out = dict(found=found, stiffness_Nm2=B, length_m=L,
               peak_height_m=h if math.isfinite(h) else None,
               peak_x_m=float(r.sim.summary["peak_x_m"]), takeoff_x_m=float(r.x0[0]),
               verified=verified, outcome=r.sim.outcome, status=r.status, at_edge=edge,
               stiffness_bounds_Nm2=list(sb), length_bounds_m=list(lb),
               given_stiffness_Nm2=problem.pole.stiffness, given_length_m=problem.pole.length,
               release_time_s=float(r.T), takeoff_state=[float(v) for v in r.x0],
               torques={k: [float(v) for v in c] for k, c in r.profile.columns().items()})
    cat = problem.pole_catalogue
    in_terms = ""
    if cat is not None and cat.flex is not None:
        out["flex_m"] = stiffness_flex(cat.flex_load, cat.flex_span, B)
        in_terms += f"flex {out['flex_m'] * 100:.1f} cm on the same {cat.flex_span:.2f} m span"
    if cat is not None and cat.catalogue_length is not None:
        below = cat.catalogue_length - L
        out["grip_below_top_m"] = below if below >= 0 else None
        in_terms += (", " if in_terms else "") + (
            f"top hand {below:.2f} m below the top of the {cat.catalogue_length:.2f} m pole"
            if below >= 0 else
            f"a pole longer than the {cat.catalogue_length:.2f} m one: the grip lies "
            f"{-below:.2f} m above its top")
    dB = (B / problem.pole.stiffness - 1) * 100
    dL = L - problem.pole.length
    if found:
        text = (f"a pole of B ≈ {B:.0f} N m² ({dB:+.0f} %), L ≈ {L:.2f} m ({dL * 100:+.0f} cm)"
                + (f" ({in_terms})" if in_terms else "")
                + f" gives a valid vault of {h:.2f} m (re-simulated, every limit met at every "
                  f"instant; searched {window})")
        if edge:
            text += (f"; the {' and '.join(edge)} lies at the edge of the window searched, a "
                     "pole beyond it may do better")
    else:
        why = ("not verified by the re-simulation" if r.valid else
               "no vault meets every limit" if r.stats.get("solved") == "infeasible" else
               f"stopped by the {r.stats['cap']} limit" if r.stats.get("cap") else
               f"the solve failed ({r.status})")
        flew = r.sim.outcome.replace("_", " ")
        if r.sim.outcome == "valid":   # released and peaked over the zone, a limit missed
            flew = "it " + FLIES_VALID
        text = (f"no pole within {window} gives a verified valid vault either ({why}; the "
                f"closest: B {B:.0f} N m², L {L:.2f} m: {flew})")
    out["message"] = r.message
    out["wall_time_s"] = time.perf_counter() - t0
    out["text"] = text
    log.info(f"pole choice: {text}")
    return out


def optimise_choosing_pole(problem: Problem, init=None, progress=None, diagnose=True,
                           time_limit=None, max_iter=None) -> OptimiseResult:
    """:func:`vaultopt.solve.optimise.optimise`, and when it finds no verified valid vault
    with the given pole, :func:`suggest_pole` (in ``result.pole_suggestion``). The caps apply
    to each of the two runs: the whole may take twice ``time_limit``."""
    res = optimise(problem, init=init, progress=progress, diagnose=diagnose,
                   time_limit=time_limit, max_iter=max_iter)
    if wants_pole_choice(problem, res):
        res.pole_suggestion = suggest_pole(problem, init=init, progress=progress,
                                           time_limit=time_limit, max_iter=max_iter)
    return res
