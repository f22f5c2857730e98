"""Reading problem files: TOML -> a validated :class:`~vaultopt.problem.types.Problem`.

Every problem in a file raises :class:`~vaultopt.problem.validate.ProblemError` with one line
naming the file, the dotted key and what is wrong, e.g.
``problems/x.toml: pole.stiffness: must be > 0 (got -5.0)``. List indices in keys are 0-based
(``athlete.segments[1]`` is the second segment). The optional sections are read from the
settings tables of ``tables.py``.
"""
from __future__ import annotations

import math
import os
import sys
from typing import Mapping

import numpy as np

from vaultopt.model.anthropometry import MODELS, segments_from_anthropometry
from vaultopt.model.athlete import Chain, Segment
from vaultopt.model.constants import GROUND_Y, MAX_TAKEOFF_SPEED, MIN_POLE_STIFFNESS
from vaultopt.model.pole import SPRING_PLACEMENTS, PoleProperties, Spring
from vaultopt.model.pole_catalogue import (MAX_FLEX_RATIO, PoleCatalogue, flex_stiffness,
                                           grip_length)
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.tables import (LIMITS, OBJECTIVE_TABLE, OPTIMISATION, POLE_CATALOGUE,
                                     ROBUST, SIMULATION, TAKEOFF, TAKEOFF_KEYS, Setting,
                                     limit_keys)
from vaultopt.problem.torques_csv import check_times, load_torques_csv
from vaultopt.problem.types import (Athlete, Limits, Optimisation, Problem, Robust, Simulation,
                                    Takeoff, hand_position, takeoff_wrist_torque)
from vaultopt.problem.validate import Bad, ProblemError, Table, describe

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


TOP_KEYS = ("name", "description", "athlete", "pole", "takeoff", "torques", "simulation",
             "limits", "optimisation")
_SEGMENT_KEYS = ("name", "mass", "inertia", "length", "com")
_POLE_KEYS = ("length", "stiffness", "axial_stiffness", "spring")
_SPRING_KEYS = ("stiffness", "length", "placement", "min_length")


def _section(top: Table, name: str, required: bool):
    if name not in top:
        if required:
            raise Bad(name, "required section missing")
        return None
    v = top.data[name]
    if not isinstance(v, Mapping):
        raise Bad(name, f"must be a table [{name}] (got {describe(v)})")
    return v


def _parse_athlete(d) -> Athlete:
    t = Table(d, "athlete", ("segments", "mass", "height", "model"))
    if "segments" not in t:
        return _athlete_from_anthropometry(t)
    for k in ("mass", "height", "model"):
        if k in t:
            raise Bad(t.k(k), "not used together with athlete.segments (explicit segments "
                              "define the athlete): give either segments or mass and height")
    segs = t.array("segments")
    if len(segs) < 2:
        raise Bad("athlete.segments", f"must have at least 2 segments (got {len(segs)})")
    out, seen = [], set()
    for i, sd in enumerate(segs):
        key = f"athlete.segments[{i}]"
        s = Table(sd, key, _SEGMENT_KEYS)
        name = s.string("name", nonempty=True)
        if name in seen:
            raise Bad(s.k("name"), f"duplicate segment name {name!r}")
        seen.add(name)
        mass = s.number("mass", gt=0)
        inertia = s.number("inertia", gt=0)
        length = s.number("length", gt=0)
        com = s.number("com", gt=0)
        if not com < length:
            raise Bad(s.k("com"), f"must be < the segment length {length!r} (got {com!r})")
        out.append(Segment(name, mass, inertia, length, com))
    return Athlete(tuple(out))


def _athlete_from_anthropometry(t: Table) -> Athlete:
    """[athlete] mass, height, model (no segments): de Leva (1996) segments
    (``model.anthropometry``)."""
    if "mass" not in t and "height" not in t:
        raise Bad("athlete", "needs either segments or mass and height (with model = "
                             f"{' or '.join(repr(m) for m in MODELS)})")
    mass = t.number("mass", gt=0)
    height = t.number("height", gt=0)
    model = t.choice("model", MODELS, MODELS[0])
    if not 1.0 <= height <= 2.5:
        raise Bad(t.k("height"), f"must be a stature in m, between 1.0 and 2.5 (got {height!r})")
    segs = segments_from_anthropometry(mass, height, model)
    return Athlete(segs, anthropometry=(mass, height, model))


def _parse_pole(d) -> tuple[PoleProperties, PoleCatalogue | None]:
    """[pole]: the model's pole, and the catalogue description it was converted from (None
    when only ``length`` and ``stiffness`` are given; docs/pole.md)."""
    t = Table(d, "pole", _POLE_KEYS + tuple(s.key for s in POLE_CATALOGUE))
    axial = t.number("axial_stiffness", None, gt=0)
    c = {s.key: read_setting(t, s) for s in POLE_CATALOGUE}
    given = {s.key for s in POLE_CATALOGUE if s.key in t}
    length, length_from = _pole_length(t, c)
    stiffness, stiffness_from = _pole_stiffness(t, c, given)
    if c["catalogue_length"] is not None and c["flex_span"] is not None \
            and c["flex_span"] > c["catalogue_length"]:
        raise Bad("pole.flex_span", f"{c['flex_span']!r} m is longer than the pole "
                                    f"(pole.catalogue_length = {c['catalogue_length']!r} m): "
                                    "the supports of the flex test are on the pole")
    spring = _parse_spring(t, length) if "spring" in t else None
    pole = PoleProperties(stiffness=stiffness, length=length, axial_stiffness=axial,
                          spring=spring)
    if not given:
        return pole, None
    if "flex" not in given:
        c["flex_load"] = None
    return pole, PoleCatalogue(length=length, stiffness=stiffness, length_from=length_from,
                               stiffness_from=stiffness_from, **c)


def _pole_length(t: Table, c: dict) -> tuple[float, str]:
    """pole.length, or catalogue_length - grip_below_top (model/pole_catalogue.py)."""
    cat, below = c["catalogue_length"], c["grip_below_top"]
    if below is not None:
        if "length" in t:
            raise Bad("pole.grip_below_top", "not allowed together with pole.length: give the "
                                             "grip length pole.length, or pole.catalogue_length "
                                             "and pole.grip_below_top")
        if cat is None:
            raise Bad("pole.grip_below_top", "needs pole.catalogue_length (the grip length is "
                                             "the catalogue length less the part above the top "
                                             "hand)")
        length = grip_length(cat, below)
        if not length > 0:
            raise Bad("pole.grip_below_top", f"{below!r} m is not shorter than the pole "
                                             f"(pole.catalogue_length = {cat!r} m)")
        return length, "catalogue"
    if "length" not in t and cat is not None:
        raise Bad("pole.grip_below_top", "required with pole.catalogue_length when pole.length "
                                         "is not given: how far below the top of the pole the "
                                         "top hand is (m)")
    length = t.number("length", gt=0)
    if cat is not None and length > cat:
        raise Bad("pole.length", f"the grip length {length!r} m is longer than the pole "
                                 f"(pole.catalogue_length = {cat!r} m)")
    return length, "given"


def _pole_stiffness(t: Table, c: dict, given: set) -> tuple[float, str]:
    """pole.stiffness, or the three-point flex test F S^3 / (48 flex)."""
    flex, span, load = c["flex"], c["flex_span"], c["flex_load"]
    if flex is None:
        for k in ("flex_span", "flex_load"):
            if k in given:
                raise Bad(f"pole.{k}", "only with pole.flex (the flex test's deflection)")
        if "stiffness" not in t:
            hint = (" (a weight rating alone does not give the stiffness: brands rate poles of "
                    "the same flex differently, docs/pole.md)" if "weight_rating" in given
                    else "")
            raise Bad("pole.stiffness", "required key missing: the bending stiffness B = EI "
                                        "(N m^2), or instead the flex test pole.flex and "
                                        "pole.flex_span (pole.flex_load: 50 lbf by default)"
                      + hint)
        B = t.number("stiffness", gt=0)
        if B < MIN_POLE_STIFFNESS:
            raise Bad("pole.stiffness", f"{B!r} N m^2 is far below any vaulting pole's "
                                        f"(about 1000-6000 N m^2; at least "
                                        f"{MIN_POLE_STIFFNESS:g} here): the stiffness is in "
                                        f"N m^2 (for {B!r} kN m^2 write {B * 1000:g})")
        return B, "given"
    if "stiffness" in t:
        raise Bad("pole.flex", "not allowed together with pole.stiffness: give the bending "
                               "stiffness, or the flex test it is computed from, not both")
    if span is None:
        raise Bad("pole.flex_span", "required with pole.flex: the distance (m) between the "
                                    "supports of the manufacturer's flex test")
    if not flex < MAX_FLEX_RATIO * span:
        raise Bad("pole.flex", f"{flex!r} m over a span of {span!r} m is not a small deflection "
                               f"(must be < {MAX_FLEX_RATIO:g} x pole.flex_span): the flex is in "
                               f"metres (a flex number of {flex!r} cm is {flex / 100:g} m)")
    return flex_stiffness(load, span, flex), "flex test"


def _parse_spring(pole: Table, length: float) -> Spring:
    """[pole.spring] (thesis ch. 7): stiffness K (N/m), length l0 (m), placement, min_length."""
    d = pole.data["spring"]
    if not isinstance(d, Mapping):
        raise Bad("pole.spring", f"must be a table [pole.spring] (got {describe(d)})")
    t = Table(d, "pole.spring", _SPRING_KEYS)
    K = t.number("stiffness", gt=0)
    l0 = t.number("length", gt=0)
    placement = t.choice("placement", SPRING_PLACEMENTS, "inserted")
    lmin = t.number("min_length", 0.0, ge=0)
    if placement == "inserted" and not l0 < length:
        raise Bad("pole.spring.length", f"an inserted spring must be shorter than the pole "
                                        f"(pole.length = {length!r} m, got {l0!r} m); to put "
                                        f"it below the pole use placement = \"added\"")
    if not lmin < l0:
        raise Bad("pole.spring.min_length", f"must be < pole.spring.length = {l0!r} m (the "
                                            f"length where it bottoms out; got {lmin!r} m)")
    return Spring(stiffness=K, length=l0, placement=placement, min_length=lmin)


def _parse_takeoff(d, n_segments: int) -> Takeoff:
    t = Table(d, "takeoff", TAKEOFF_KEYS + tuple(s.key for s in TAKEOFF))
    x, y, phi = t.number("x"), t.number("y"), t.number("phi")
    theta = t.per_joint("theta", n_segments - 1)
    vx, vy, dphi = t.number("vx"), t.number("vy"), t.number("dphi")
    dtheta = t.per_joint("dtheta", n_segments - 1)
    for key, v in [("phi", phi)] + _indexed("theta", theta):
        if abs(v) > 2 * math.pi:
            raise Bad(t.k(key), f"{v!r} rad is more than a full turn: angles are in radians "
                                f"(for {v!r} degrees write {math.radians(v):.4f})")
    if not vx < 0:
        raise Bad(t.k("vx"), f"must be < 0 (got {vx!r}): the athlete runs towards the mat, "
                             f"along -x (docs/model.md)"
                  + (f"; for a run-up of {vx!r} m/s write {-vx!r}" if vx > 0 else ""))
    speed = math.hypot(vx, vy)
    if speed > MAX_TAKEOFF_SPEED:
        kmh = (f" (for {vx!r} km/h write {vx / 3.6:.2f})"
               if 5.0 <= speed / 3.6 <= MAX_TAKEOFF_SPEED else "")
        raise Bad(t.k("vx"), f"a take-off speed of {speed:.1f} m/s (takeoff.vx = {vx!r}, "
                             f"takeoff.vy = {vy!r}) is beyond any human: the best vaulters "
                             f"take off at about 10 m/s, sprinters peak near 12.4 m/s. "
                             f"Velocities are in m/s{kmh}; the limit is "
                             f"{MAX_TAKEOFF_SPEED:g} m/s")
    return Takeoff(x, y, phi, theta, vx, vy, dphi, dtheta,
                   **{row.key: read_setting(t, row) for row in TAKEOFF})


def _indexed(key: str, v) -> list:
    """[(key, value)] of a per-joint value: one pair for a float, key[i] for a tuple."""
    return [(f"{key}[{i}]", x) for i, x in enumerate(v)] if isinstance(v, tuple) else [(key, v)]


def _check_release_chord(chord: float, pole: PoleProperties, sim: Simulation, given: bool):
    """The pole must bend first: the take-off chord below the release chord (else the
    simulation 'releases' at t = 0 with a straight pole)."""
    ratio = sim.release_chord_ratio
    L = pole.total_length
    what = "pole.length" if pole.total_length == pole.length else "(pole.length + spring)"
    if not chord < ratio * L:
        raise Bad("simulation.release_chord_ratio" if given else "takeoff",
                  f"the take-off chord {chord:.4f} m ({chord / L:.4f} L) must be "
                  f"below the release chord simulation.release_chord_ratio x {what} = "
                  f"{ratio:g} x {L:g} m = {ratio * L:.4f} m (the pole "
                  f"would be released straight at take-off)")


def _check_above_ground(athlete: Athlete, takeoff: Takeoff):
    """Every segment end and centre of mass, and the whole-body CoM, at or above ground at
    take-off (the model's geometry, ``model.athlete.Chain``); the lowest point is reported."""
    chain = Chain(athlete.segments)
    q = [float(v) for v in takeoff.q]
    pts = chain.points(q)
    where = [("the hands", pts["hands"]),
             ("the whole-body centre of mass", chain.com(q))]
    for j, seg in enumerate(athlete.segments):
        what = f"segment '{seg.name}' (athlete.segments[{j}])"
        where += [(f"the centre of mass of {what}", pts["cm"][j]),
                  (f"the distal end of {what}", pts["distal"][j])]
    y, what = min((float(p[1]), what) for what, p in where)
    if y < GROUND_Y - 1e-9:
        raise Bad("takeoff", f"the athlete is below ground at take-off: {what} is at "
                             f"y = {y:.3f} m, below ground level y = {GROUND_Y:.2f} m (from "
                             f"takeoff.x, takeoff.y, takeoff.phi, takeoff.theta and the segment "
                             f"lengths)")


def _parse_torques(d, n_joints: int, base_dir: str) -> tuple[TorqueProfile, str | None]:
    """The profile of [torques] and the CSV file it was read from (None: inline)."""
    mk = [f"M{k}" for k in range(1, n_joints + 1)]
    t = Table(d, "torques", ["time", *mk, "file"])
    if "file" in t:
        for k in t.data:
            if k != "file":
                raise Bad(t.k(k), "not allowed together with torques.file")
        fname = t.string("file", nonempty=True)
        path = fname if os.path.isabs(fname) else os.path.join(base_dir, fname)
        try:
            return load_torques_csv(path, n_joints=n_joints), path
        except ProblemError as e:
            raise Bad("torques.file", str(e)) from None
    time = t.numbers("time", min_len=1)
    check_times(time, t.k("time"))
    cols = []
    for name in mk:
        m = t.numbers(name)
        if len(m) != len(time):
            raise Bad(t.k(name), f"must have the same length as torques.time ({len(time)}) "
                                  f"(got {len(m)})")
        cols.append(m)
    return TorqueProfile(np.array(time), np.column_stack(cols)), None


def read_setting(t: Table, s: Setting, n_joints: int = 2):
    """The value of one settings-table row from a section being read (validated)."""
    if s.kind == "number":
        return t.number(s.key, s.default, **s.rng)
    if s.kind == "integer":
        return t.integer(s.key, s.default, **s.rng)
    if s.kind == "bool":
        return t.boolean(s.key, s.default)
    if s.kind == "choice":
        return t.choice(s.key, s.choices, s.default)
    if s.kind == "bounds":
        return t.bounds(s.key, s.default, **s.rng)
    if s.kind == "joint_range":
        return t.per_joint(s.key, n_joints - 1, s.default, broadcast=True)
    if s.kind == "per_joint":
        return tuple(t.number(s.key.format(k=k), s.default[min(k, 2) - 1], **s.rng)
                     for k in range(1, n_joints + 1))
    if s.kind == "list":
        return _free_list(t, s)
    raise AssertionError(s.kind)  # pragma: no cover - the tables use the kinds above


def _free_list(t: Table, s: Setting) -> tuple:
    raw = t.array(s.key, list(s.default))
    out = []
    for i, f in enumerate(raw):
        key = f"{t.k(s.key)}[{i}]"
        if not isinstance(f, str):
            raise Bad(key, f"must be a string (got {describe(f)})")
        if f not in s.choices:
            opts = ", ".join(f"'{o}'" for o in s.choices)
            raise Bad(key, f"must be one of {opts} (got {f!r})")
        if f in out:
            raise Bad(key, f"duplicate entry {f!r}")
        out.append(f)
    return tuple(out)


def _parse_simulation(d) -> Simulation:
    t = Table(d if d is not None else {}, "simulation", [s.key for s in SIMULATION])
    s = Simulation(**{row.key: read_setting(t, row) for row in SIMULATION})
    if s.release_time is not None and s.release_time > s.t_max:
        raise Bad("simulation.release_time",
                  f"must be <= simulation.t_max ({s.t_max!r}) (got {s.release_time!r})")
    if s.rk4_step > s.t_max:
        raise Bad("simulation.rk4_step",
                  f"must be <= simulation.t_max ({s.t_max!r}) (got {s.rk4_step!r})")
    return s


def parse_limits(d, n_joints: int) -> Limits:
    """[limits] (None: all defaults) for an athlete with ``n_joints`` joints."""
    t = Table(d if d is not None else {}, "limits", limit_keys(n_joints))
    lim = Limits(**{row.key.replace("{k}", ""): read_setting(t, row, n_joints)
                    for row in LIMITS})
    for j in range(n_joints - 1):
        lo, hi = lim.theta_range(j)
        if lo > hi:
            sfx = f"[{j}]" if isinstance(lim.theta_min, tuple) or isinstance(lim.theta_max,
                                                                             tuple) else ""
            raise Bad(f"limits.theta_min{sfx}",
                      f"must be <= limits.theta_max{sfx} (got {lo!r} > {hi!r})")
    for a, b in (("beta_min", "beta_max"), ("bar_x_min", "bar_x_max")):
        lo, hi = getattr(lim, a), getattr(lim, b)
        if lo > hi:
            raise Bad(f"limits.{a}", f"must be <= limits.{b} (got {lo!r} > {hi!r})")
    return lim


def parse_robust(d) -> Robust:
    """[optimisation.robust] (an empty table: the defaults)."""
    if not isinstance(d, Mapping):
        raise Bad("optimisation.robust", f"must be a table [optimisation.robust] (got "
                                         f"{describe(d)})")
    t = Table(d, "optimisation.robust", [s.key for s in ROBUST])
    r = Robust(**{row.key: read_setting(t, row) for row in ROBUST})
    if 0 < r.time_shift < 1e-3:
        raise Bad("optimisation.robust.time_shift",
                  f"must be 0 or at least 0.001 s (got {r.time_shift!r})")
    if not (r.torque_scale or r.time_shift or r.stiffness_scale or r.speed_shift):
        raise Bad("optimisation.robust", "every perturbation (torque_scale, time_shift, "
                                         "stiffness_scale, speed_shift) is 0: no scenario "
                                         "besides the nominal vault")
    return r


def _parse_optimisation(d, limits: Limits, chord: float) -> Optimisation:
    d = dict(d) if d is not None else {}
    robust = parse_robust(d.pop("robust")) if "robust" in d else None
    t = Table(d, "optimisation", [s.key for s in OPTIMISATION] + ["robust"])
    o = Optimisation(**{row.key: read_setting(t, row) for row in OPTIMISATION}, robust=robust)
    if o.T_min > o.T_max:
        raise Bad("optimisation.T_min",
                  f"must be <= optimisation.T_max (got {o.T_min!r} > {o.T_max!r})")
    objective = next(ob for ob in OBJECTIVE_TABLE if ob.name == o.objective)
    for need in objective.requires:
        if getattr(o, need) is None:
            raise Bad(f"optimisation.{need}", f"required when optimisation.objective is "
                                              f"'{o.objective}'")
    if o.bar_x is not None and not limits.bar_x_min <= o.bar_x <= limits.bar_x_max:
        raise Bad("optimisation.bar_x", f"must lie in [limits.bar_x_min, limits.bar_x_max] = "
                                        f"[{limits.bar_x_min!r}, {limits.bar_x_max!r}] "
                                        f"(got {o.bar_x!r})")
    for f in o.free:
        b = f.replace(".", "_") + "_bounds"
        if getattr(o, b) is None:
            raise Bad(f"optimisation.{b}", f"required when '{f}' is in optimisation.free")
    if o.length_bounds is not None and o.length_bounds[0] < chord:
        raise Bad("optimisation.length_bounds",
                  f"lower bound {o.length_bounds[0]!r} m is shorter than the take-off chord "
                  f"{chord:.4f} m")
    return o


def _check_spring_free(pole: PoleProperties, o: Optimisation):
    """spring.stiffness / spring.length free only with a [pole.spring]; an inserted spring's
    length bounds below the pole length, and above its min_length."""
    sp = pole.spring
    for f in ("spring.stiffness", "spring.length"):
        if f in o.free and sp is None:
            raise Bad("optimisation.free", f"'{f}' is free but the pole has no spring "
                                           "(add a [pole.spring] table)")
    if sp is not None and "spring.length" in o.free:
        lo, hi = o.spring_length_bounds
        if sp.placement == "inserted" and not hi < pole.length:
            raise Bad("optimisation.spring_length_bounds", f"upper bound {hi!r} m must be "
                      f"shorter than pole.length = {pole.length!r} m (an inserted spring)")
        if not lo > sp.min_length:
            raise Bad("optimisation.spring_length_bounds", f"lower bound {lo!r} m must exceed "
                      f"pole.spring.min_length = {sp.min_length!r} m")


def _build(d, file: str, source_text: str | None) -> Problem:
    top = Table(d, "", TOP_KEYS, what="table (the whole file)")
    name = top.string("name", nonempty=True)
    description = top.string("description", "")
    athlete = _parse_athlete(_section(top, "athlete", True))
    pole, pole_catalogue = _parse_pole(_section(top, "pole", True))
    takeoff = _parse_takeoff(_section(top, "takeoff", True), athlete.n_segments)
    hx, hy = hand_position(athlete, takeoff)
    chord = math.hypot(hx, hy)
    if pole.total_length < chord:
        raise Bad("pole.length", f"{pole.total_length!r} m is shorter than the take-off chord "
                                  f"{chord:.4f} m (hands at ({hx:.4f}, {hy:.4f}) from "
                                  f"takeoff.x, takeoff.y, takeoff.phi, athlete.segments[0].com)")
    sd = _section(top, "simulation", False)
    simulation = _parse_simulation(sd)
    _check_release_chord(chord, pole, simulation, sd is not None and "release_chord_ratio" in sd)
    _check_above_ground(athlete, takeoff)
    td = _section(top, "torques", False)
    base_dir = os.path.dirname(file) if not file.startswith("<") else ""
    torques, torques_file = (None, None) if td is None else _parse_torques(td, athlete.n_joints,
                                                                           base_dir)
    _check_wrist_torque(takeoff, torques)
    limits = parse_limits(_section(top, "limits", False), athlete.n_joints)
    _check_wrist_torque_bound(takeoff, torques, limits)
    optimisation = _parse_optimisation(_section(top, "optimisation", False), limits, chord)
    _check_spring_free(pole, optimisation)
    return Problem(name=name, description=description, athlete=athlete, pole=pole,
                   takeoff=takeoff, torques=torques, simulation=simulation, limits=limits,
                   optimisation=optimisation, path=file, source_text=source_text,
                   torques_file=torques_file, pole_catalogue=pole_catalogue)


def _check_wrist_torque(takeoff: Takeoff, torques: TorqueProfile | None):
    """``[takeoff] wrist_torque`` and the [torques] profile's M1 at t = 0 are the same state:
    they must agree, or the simulated vault and the optimum would start from different
    take-offs (a different bend and strain energy of the pole)."""
    given = takeoff.wrist_torque
    if given is None or torques is None:
        return
    m0 = float(torques.value(0.0)[0])
    if abs(given - m0) > 1e-9 * max(1.0, abs(m0)):
        raise Bad("takeoff.wrist_torque",
                  f"{given!r} N m, but [torques] starts at M1 = {m0!r} N m: both are the wrist "
                  f"torque at take-off, which with the chord sets the pole's bend and energy; "
                  f"give one, or make them equal")


def _check_wrist_torque_bound(takeoff: Takeoff, torques: TorqueProfile | None, limits: Limits):
    """The wrist torque at take-off that every optimum starts with within the wrist's torque
    bound ``limits.M1_max``: an optimum cannot start beyond it."""
    m0 = takeoff_wrist_torque(takeoff, torques)
    if abs(m0) > limits.M1_max:
        key = "takeoff.wrist_torque" if takeoff.wrist_torque is not None else "torques.M1"
        raise Bad(key, f"the wrist torque at take-off, {m0!r} N m, is beyond the wrist's torque "
                       f"bound limits.M1_max = {limits.M1_max!r} N m: every optimum starts with "
                       f"it (docs/problem-format.md, [takeoff] wrist_torque)")


def problem_from_dict(d: Mapping, path: str | os.PathLike = "<dict>", *,
                      source_text: str | None = None) -> Problem:
    """Validate a TOML-shaped dict (as from ``tomllib``, or ``Problem.to_dict()``) into a
    Problem.

    Parameters
    ----------
    d : mapping
        The sections of a problem file (docs/problem-format.md). Arrays may be lists, tuples or
        numpy arrays; numbers may be Python or numpy scalars (never bool).
    path : path
        Names the source in error messages; its directory is the base of a relative
        ``torques.file``.
    source_text : str, optional
        The TOML text the dict came from (written to result directories as problem.toml).

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        The first problem found, in one line naming the file, the key and the reason.

    Examples
    --------
    >>> d = vaultopt.load_problem("problems/reijne2016.toml").to_dict()
    >>> d["pole"]["stiffness"] = 2800.0
    >>> vaultopt.problem_from_dict(d).pole.stiffness
    2800.0
    """
    file = os.fspath(path)
    try:
        return _build(d, file, source_text)
    except Bad as e:
        raise ProblemError(file, e.key, e.reason) from None


def load_problem(path: str | os.PathLike) -> Problem:
    """Read and validate a problem file (TOML, docs/problem-format.md).

    Parameters
    ----------
    path : path
        The problem file.

    Returns
    -------
    Problem
        The validated problem (frozen dataclasses, SI units and radians); ``source_text`` is
        the file's text, ``input_files`` the files read.

    Raises
    ------
    ProblemError
        A missing or unreadable file, a TOML syntax error or an invalid value, in one line
        ``<file>: <key>: <reason>``.
    """
    file = os.fspath(path)
    try:
        with open(file, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ProblemError(file, None, "file not found") from None
    except OSError as e:
        raise ProblemError(file, None, f"cannot read file ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProblemError(file, None, f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProblemError(file, None, f"TOML syntax error: {e}") from None
    return problem_from_dict(d, file, source_text=text)
