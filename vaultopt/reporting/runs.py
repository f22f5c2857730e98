"""Runs: the vaults that compare, export and the report work on (the reporting data model).

A run is a result directory written by ``vaultopt simulate`` or ``vaultopt optimise`` (read with
:func:`vaultopt.results.load_result`), or a problem file simulated on the fly with its own
torque profile. No physics here: the numbers come from the result's summary
(``solve.simulate.summarise`` keys) and its trajectory.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vaultopt.model.constants import BAR_ZONE, G
from vaultopt.model.flight import decathlon_points
from vaultopt.model.athlete import REIJNE2016_SEGMENTS, Chain
from vaultopt.model.pole import PoleProperties, Spring
from vaultopt.model.torques import TorqueProfile
from vaultopt.problem.parse import load_problem, problem_from_dict
from vaultopt.problem.validate import ProblemError
from vaultopt.results import store as res_io
from vaultopt.results.writing import simulation_summary, trajectory_columns
from vaultopt.reporting.text import counted, limits_words
from vaultopt.solve.optimise import FLIES_VALID
from vaultopt.solve.workflows import simulate_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def joint_name(j: int, segments=REIJNE2016_SEGMENTS) -> str:
    """Name of joint j (1-based, the torque M<j>) of an athlete: "wrist", then from the
    segment names ("shoulder", "hip", "knee"; ``model.athlete.joint_name``)."""
    names = Chain(segments).joint_names
    return names[j - 1] if 1 <= j <= len(names) else f"joint {j}"


@dataclass
class Run:
    """One vault to compare or export: a result directory or a problem simulated on the fly.

    ``kind`` is "simulate", "optimise" or "problem" (simulated on the fly); ``summary`` and
    ``trajectory`` as in :class:`vaultopt.results.Result` (SI, unit in every column name);
    ``problem`` the validated problem (None if it could not be read); ``torques`` the profile that
    produced the trajectory (torques.csv, else the problem's). ``notes`` collects warnings.
    """

    label: str
    source: str
    kind: str
    summary: dict
    trajectory: dict
    problem: object | None = None
    torques: object | None = None
    result: object | None = None
    meta: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    # -- numbers -----------------------------------------------------------------------------
    def get(self, key, default=None):
        v = self.summary.get(key, default)
        if isinstance(v, float) and not math.isfinite(v):
            return default
        return v

    @property
    def peak_height_m(self) -> float:
        """Peak CoM height above ground (m); of an optimiser's result the re-simulated value
        only (nan when its re-simulation gave none: the optimiser's own number is not a vault)."""
        v = self.get("resimulated_peak_height_m")
        if v is None and self.kind != "optimise":
            v = self.get("peak_height_m")
        return float("nan") if v is None else float(v)

    @property
    def decathlon_points(self):
        """IAAF decathlon points of the peak height, or None when the vault is not valid
        (thrown back, peak outside the bar zone, not released, ...): a height that is not a
        clearance earns nothing, and 0 would read as a (poor) score. An optimiser's points
        follow from its re-simulated height."""
        if not self.valid:
            return None
        v = self.get("decathlon_points")
        if v is not None and self.get("resimulated_peak_height_m") is None:
            return int(v)
        h = self.peak_height_m
        if not math.isfinite(h):
            return None if v is None else int(v)
        return decathlon_points(h)

    @property
    def decathlon_points_reason(self) -> str | None:
        """Why there are no decathlon points (None when there are)."""
        if self.decathlon_points is not None:
            return None
        if not self.valid:
            return f"not a valid vault: {self.invalid_reason}"
        return self.summary.get("decathlon_points_reason") or "no peak height"

    @property
    def released(self) -> bool:
        r = self.summary.get("released")
        if r is None:
            return math.isfinite(self.peak_height_m)
        return bool(r)

    @property
    def outcome(self) -> str:
        o = self.summary.get("outcome")
        if o is None and self.kind == "optimise":
            o = "valid" if self.summary.get("in_bar_zone", True) else "peak_outside_bar_zone"
        return o or "unknown"

    @property
    def valid(self) -> bool:
        """A valid vault: the (re-simulated) vault releases towards the mat and peaks over the
        bar zone and, for an optimiser's result, the optimiser converged. The closest vault of
        an optimiser that found no valid one (``not_converged``) may fly so and still miss a
        limit (the take-off energy, a release angle): it is not valid."""
        return self.outcome == "valid" and self.not_converged is None

    @property
    def not_converged(self) -> str | None:
        """Why an optimiser's result is only the closest vault it found, in words (the first
        clause of its message: "no valid vault: no vault meets every limit (...)"), or None when
        it converged or the run is no optimiser result."""
        if self.kind != "optimise" or self.summary.get("converged", True) is not False:
            return None
        msg = str(self.summary.get("message") or "").split("; ")[0].strip()
        return msg or "the optimiser found no vault within every limit"

    @property
    def closest_only(self) -> bool:
        """The closest vault of an optimiser that found no valid one, flying as a valid vault
        would (towards the mat, over the bar zone) but missing a limit."""
        return bool(self.not_converged) and self.outcome == "valid"

    @property
    def invalid_reason(self) -> str:
        """Why the run is not a valid vault, in words ("" when it is)."""
        if self.valid:
            return ""
        if self.closest_only:
            why = self.not_converged.removeprefix("no valid vault: ")
            return f"{why} (the closest vault found, which {FLIES_VALID})"
        return str(self.summary.get("outcome_reason") or self.outcome.replace("_", " "))

    @property
    def limits_broken(self) -> list[str]:
        """The limits of the problem a simulated vault (a hand-tuned technique: ``vaultopt
        simulate``, a problem file simulated on the fly) breaks at any instant, in words;
        [] for an optimiser's result (its own check is :attr:`not_verified`) and for a file
        that predates the key."""
        if self.kind == "optimise":
            return []
        return list(self.summary.get("limits_broken") or [])

    @property
    def breaks_limits(self) -> str | None:
        """A valid simulated vault that breaks limits of the problem, in words (None
        otherwise): it releases towards the mat and peaks over the bar zone, but it is not a
        vault the athlete could do within the problem's strength and range limits."""
        if not self.valid or not self.limits_broken:
            return None
        b = limits_words(self.summary)       # as people read them: degrees, ms
        more = f" and {len(b) - 2} more" if len(b) > 2 else ""
        return f"breaks {counted(len(b), 'limit')} of the problem: " + "; ".join(b[:2]) + more

    @property
    def not_verified(self) -> str | None:
        """Why an optimiser's result is not verified, in words (None when it is, or when the
        run is no optimiser result or its file predates the key): a valid vault the
        re-simulation does not confirm (a limit broken between the collocation points, or
        heights that disagree) must not read as an achieved one (docs/reports.md)."""
        if self.kind != "optimise" or self.summary.get("verified", True):
            return None
        broken = limits_words(self.summary.get("solver") or {})
        if broken:
            return "the re-simulated vault breaks " + "; ".join(broken)
        msg = str(self.summary.get("message") or "")
        part = next((m for m in msg.split("; ") if "re-simulation does not verify" in m), "")
        return part or "the re-simulation does not confirm the optimiser's vault"

    @property
    def release_time_s(self) -> float:
        """Release time (s): the end of the stored trajectory (for an optimiser result, its
        re-simulation; the collocation's own release time is ``summary["release_time_s"]``)."""
        t = self.trajectory.get("time_s")
        if t is not None and len(t):
            return float(t[-1])
        return float(self.get("release_time_s", float("nan")))

    @property
    def peak_x_m(self):
        """x (m) of the peak; an optimiser's re-simulated value when present."""
        v = self.get("resimulated_peak_x_m")
        return self.get("peak_x_m") if v is None else v

    @property
    def time_to_peak_s(self) -> float:
        v = self.get("time_to_peak_s")
        if v is None:  # ballistic rise time of the CoM from its release velocity
            vy = self.get("com_vy_release_mps", float(self.col("com_vy_mps")[-1]))
            v = max(float(vy), 0.0) / G
        return float(v)

    @property
    def bar_zone(self) -> tuple[float, float]:
        lim = getattr(self.problem, "limits", None)
        if lim is not None:
            return float(lim.bar_x_min), float(lim.bar_x_max)
        return BAR_ZONE

    @property
    def n_joints(self) -> int:
        n = 0
        while f"M{n + 1}_Nm" in self.trajectory:
            n += 1
        return n

    @property
    def pole_properties(self):
        """PoleProperties of this run: the summary's pole (an optimiser may change it), else the
        problem's."""
        base = getattr(self.problem, "pole", None)
        p = self.summary.get("pole") or {}
        B = p.get("stiffness_Nm2", p.get("stiffness"))
        L = p.get("length_m", p.get("length"))
        EA = p.get("axial_stiffness_N", p.get("axial_stiffness"))
        if B is None or L is None:
            if base is None:
                return None
            return base
        if (EA is None and base is not None
                and not {"axial_stiffness_N", "axial_stiffness"} & set(p)):
            EA = base.axial_stiffness
        spring = base.spring if base is not None else None
        if "spring_stiffness_Npm" in p and "spring_length_m" in p:   # as used (maybe optimised)
            spring = Spring(float(p["spring_stiffness_Npm"]), float(p["spring_length_m"]),
                            p.get("spring_placement", "inserted"), p.get("spring_min_length_m"))
        return PoleProperties(float(B), float(L), None if EA is None else float(EA), spring)

    @property
    def segments(self):
        ath = getattr(self.problem, "athlete", None)
        if ath is not None:
            return tuple(ath.segments)
        return REIJNE2016_SEGMENTS

    @property
    def joint_names(self) -> list[str]:
        """Joint names of this run's athlete: wrist, shoulder, then from the segment names (hip,
        knee, ...; ``model.athlete.joint_name``)."""
        return list(Chain(self.segments).joint_names)[:max(self.n_joints, 1)]

    def col(self, name):
        return np.asarray(self.trajectory[name], dtype=float)

    def has(self, name) -> bool:
        return name in self.trajectory

    @property
    def t(self):
        return self.col("time_s")

    # -- re-simulation inputs ----------------------------------------------------------------
    def initial_state(self):
        """Take-off state (q, qd) from the first trajectory row (the optimiser may have changed
        the take-off), else the problem's."""
        n = self.n_joints
        thetas = ["theta_rad"] + [f"theta{j + 1}_rad" for j in range(2, n)]
        names = ["x1_m", "y1_m", "phi_rad"] + thetas
        names += ["vx1_mps", "vy1_mps", "dphi_radps"] + ["d" + t.replace("_rad", "_radps")
                                                          for t in thetas]
        if n >= 2 and all(self.has(c) for c in names):
            return np.array([float(self.trajectory[c][0]) for c in names])
        return self.problem.takeoff_state


def _read_problem(result) -> tuple[object | None, list]:
    """The problem stored in a result directory; without its [torques] if they cannot be read
    (e.g. a torques.file that was not copied along)."""
    notes = []
    text = result.problem_text
    if text is None:
        return None, [f"{result.path}: no problem.toml; segment data and limits assumed"]
    path = str(result.path / "problem.toml")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return None, [f"{path}: unreadable ({exc})"]
    try:
        return problem_from_dict(d, path, source_text=text), notes
    except ProblemError as exc:
        if "torques" in d:
            d = dict(d)
            d.pop("torques")
            try:
                p = problem_from_dict(d, path, source_text=text)
                return p, [f"{exc}; its hand-tuned torque profile is ignored"]
            except ProblemError:
                pass
        return None, [str(exc)]


def _profile_from_columns(cols: dict):
    names = []
    j = 1
    while f"M{j}_Nm" in cols:
        names.append(f"M{j}_Nm")
        j += 1
    if "time_s" not in cols or not names:
        return None
    return TorqueProfile(np.asarray(cols["time_s"], float),
                         np.column_stack([np.asarray(cols[n], float) for n in names]))


def run_from_result(result, label: str | None = None) -> Run:
    """A Run from a loaded :class:`vaultopt.results.Result`."""
    problem, notes = _read_problem(result)
    torques = _profile_from_columns(result.torques) if result.torques is not None else None
    if torques is None and problem is not None:
        torques = problem.torques
    return Run(label=label or result.path.name, source=str(result.path), kind=result.kind,
               summary=dict(result.summary), trajectory=result.trajectory, problem=problem,
               torques=torques, result=result, meta=dict(result.meta), notes=notes)


def run_from_problem(problem, label: str | None = None, torques=None, source=None) -> Run:
    """Simulate a problem (its own torques, or ``torques``) on the fly."""
    sim = simulate_problem(problem, torques=torques)
    prof = torques if torques is not None else problem.torques
    return Run(label=label or problem.name, source=source or str(problem.path), kind="problem",
               summary=simulation_summary(problem, sim), trajectory=trajectory_columns(sim),
               problem=problem, torques=prof)


def load_run(path, label: str | None = None) -> Run:
    """A result directory, or a problem file (``.toml``) simulated on the fly."""
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".toml":
        prob = load_problem(p)
        return run_from_problem(prob, label=label or p.stem, source=str(p))
    if p.is_file():
        raise res_io.ResultError(f"{p}: not a result directory or a problem file (.toml)")
    marker = p / res_io.MARKER
    if p.is_dir() and marker.is_file():
        try:
            kind = json.loads(marker.read_text()).get("kind")
        except (json.JSONDecodeError, AttributeError):
            kind = None
        if kind in ("compare", "export"):
            raise res_io.ResultError(f"{p}: the output of 'vaultopt {kind}', not a result of "
                                     "'vaultopt simulate' or 'vaultopt optimise'")
    return run_from_result(res_io.load_result(p), label=label)


def load_runs(paths, labels=None) -> list[Run]:
    """Load several runs; labels default to the directory (or file) names, made unique."""
    labels = list(labels or [])
    if labels and len(labels) != len(paths):
        raise ValueError(f"{len(labels)} labels for {len(paths)} inputs")
    runs = [load_run(p, labels[i] if labels else None) for i, p in enumerate(paths)]
    seen = {}
    for r in runs:
        if r.label in seen:
            seen[r.label] += 1
            r.label = f"{r.label} ({seen[r.label]})"
        else:
            seen[r.label] = 1
    return runs
