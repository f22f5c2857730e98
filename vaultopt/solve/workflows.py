"""Problem-level entry points of the solving layer: a problem in, a simulated vault out.

The model and the simulator of an athlete are built once per process and cached (building the
CasADi graph costs ~15 ms, the integrators ~60 ms on first use).
"""
from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from vaultopt.model.pole import PoleProperties, PoleSolver, Spring
from vaultopt.model.torques import TorqueProfile
from vaultopt.model.vault import VaultModel
from vaultopt.problem.types import Problem, Simulation
from vaultopt.solve.limits_check import VERIFY_REL, check_limits
from vaultopt.solve.simulate import SimResult, Simulator


@lru_cache(maxsize=8)
def _model(segments, spring=False):
    return VaultModel(segments, spring=spring)


@lru_cache(maxsize=8)
def _simulator(segments, rtol, atol, compiled=False, spring=False):
    return Simulator(_model(segments, spring), rtol=rtol, atol=atol, compiled=compiled)


def model_for(problem: Problem) -> VaultModel:
    """The symbolic model of the problem's athlete (cached per athlete and spring or not)."""
    return _model(tuple(problem.athlete.segments), problem.pole.spring is not None)


def simulator_for(problem: Problem) -> Simulator:
    """The simulator of the problem's athlete and tolerances (cached)."""
    s = problem.simulation
    return _simulator(tuple(problem.athlete.segments), s.rtol, s.atol, s.compiled,
                      problem.pole.spring is not None)


def bar_zone(problem: Problem) -> tuple[float, float]:
    """The problem's bar zone (m): ``limits.bar_x_min .. limits.bar_x_max``."""
    return problem.limits.bar_x_min, problem.limits.bar_x_max


def simulate_problem(problem: Problem, torques: TorqueProfile | None = None,
                     pole: PoleProperties | None = None, x0=None,
                     settings: Simulation | None = None, **changes) -> SimResult:
    """Forward-simulate a problem.

    Parameters
    ----------
    problem : Problem
    torques : TorqueProfile, optional
        Instead of the problem's own profile.
    pole : PoleProperties, optional
        Instead of the problem's pole.
    x0 : array_like, optional
        Take-off state (q, qd) instead of the problem's.
    settings : Simulation, optional
        Instead of the problem's [simulation]; ``changes`` (e.g. ``release_time=0.9``) are
        applied on top.

    Returns
    -------
    SimResult
        Its ``summary["limits_broken"]``: the limits of ``problem.limits`` the simulated vault
        breaks at any instant, in words (:func:`vaultopt.solve.limits_check.check_limits` at
        the verification's tolerance), so that a hand-tuned vault that is "valid" (it releases
        towards the mat and peaks over the bar zone) but breaks a strength limit says so;
        ``summary["limit_violations"]``: the same as numbers (``Violation.to_dict``), from which
        reports write them in degrees and ms.
    """
    prof = torques if torques is not None else problem.torques
    s = settings or problem.simulation
    if changes:
        s = dataclasses.replace(s, **changes)
    sim = simulator_for(problem).run(pole or problem.pole,
                                     problem.takeoff_state if x0 is None else x0,
                                     prof, s, bar_zone(problem))
    broken = check_limits(problem, sim, torques=prof, rel=VERIFY_REL)
    sim.summary["limits_broken"] = [v.words for v in broken]
    sim.summary["limit_violations"] = [v.to_dict() for v in broken]
    return sim


def pole_calculator(stiffness, length, chord, moment, axial_stiffness=None,
                    spring: Spring | None = None) -> dict:
    """One pole state: forces (N), strain energy (J), largest bending moment (N m), shape.

    Parameters
    ----------
    stiffness : float
        Bending stiffness B (N m^2).
    length : float
        Pole length L (m), box to top hand.
    chord : float
        Distance box to hands (m).
    moment : float
        End moment M1 at the hands (N m, positive clockwise: bends the pole further).
    axial_stiffness : float, optional
        EA (N) of a series spring.
    spring : Spring, optional
        A spring at the bottom (thesis ch. 7): adds ``spring_length_m``,
        ``spring_compression_m`` and ``spring_energy_J`` (``strain_energy_J`` is the pole's plus
        the spring's); ``chord_ratio`` is then against the total length (L, or L + l0 added).
    """
    props = PoleProperties(stiffness, length, axial_stiffness, spring)
    solver = PoleSolver(props)
    sol = solver.solve(chord, moment)
    out = dict(stiffness_Nm2=stiffness, length_m=length, chord_m=chord,
               chord_ratio=chord / props.total_length, moment_Nm=moment,
               euler_load_N=props.euler_load, ok=sol.ok)
    out.update(sol.as_dict())
    if spring is not None:
        out.update(sol.spring_dict(), spring_compression_m=spring.length - sol.spring_length,
                   spring_stiffness_Npm=spring.stiffness, spring_rest_length_m=spring.length,
                   spring_placement=spring.placement, bending_length_m=props.bending_length)
    if sol.ok:
        prof = solver.profile(sol, n=101)
        i = int(np.argmax(np.abs(prof["eta"])))
        out["max_deflection_m"] = float(prof["eta"][i])
        out["max_deflection_at_s_m"] = float(prof["s"][i])
        out["max_bending_at_s_m"] = float(prof["s"][int(np.argmax(np.abs(prof["m"])))])
    return out
