"""Numbers and words of the reporting layer: one number formatter for every table, CSV, sentence
and figure label (no "-0" / "-0.0": a value that rounds to zero is written without a minus), and
the direction words of the joint torques.

Sign conventions of the torques (docs/model.md, "Athlete" and "Pole"):

* M1 > 0 is the moment of the wrists on the pole top in the sense of increasing φ (clockwise):
  it bends the pole further; M1 < 0 works against the bend.
* M2 > 0 acts on the body in the sense of increasing the shoulder angle θ (θ = 0 at take-off,
  body in line with the arms; θ grows towards π as the body swings up and inverts):
  it swings the body up; M2 < 0 holds the swing back.
"""
from __future__ import annotations

import math
import re

from vaultopt.model.constants import G
from vaultopt.solve.limits_check import READABLE_UNITS, Violation, pair

DASH = "—"


def num(v, spec: str = "g", dash: str = DASH) -> str:
    """``format(v, spec)``, with ``dash`` for None, NaN or infinity, and never a negative zero:
    a value that rounds to zero in ``spec`` is written "0" ("+0" when the spec asks for a
    sign), e.g. ``num(-0.0004, ".3f") == "0.000"``, ``num(-0.2, "+.0f") == "+0"``."""
    if v is None:
        return dash
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return format(v, spec) if spec not in ("g", "") else str(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return dash
    s = format(f, spec)
    if s.startswith("-") and _is_zero(s[1:]):
        s = ("+" if "+" in spec else "") + s[1:]
    return s


def _is_zero(s: str) -> bool:
    """Whether a formatted magnitude (digits, point, exponent, unit suffix like "%") is zero."""
    m = re.match(r"^[0-9.]*", s)
    digits = m.group(0) if m else ""
    return bool(digits) and set(digits) <= {"0", "."}


def no_negative_zero(text: str) -> str:
    """Replace stand-alone "-0", "-0.0", "-0.00", ... in already formatted text by the same
    without the minus (a safety net for text built elsewhere)."""
    return re.sub(r"(?<![\w.])-(0(?:\.0+)?)(?![\d.])", r"\1", text)


# ============================================================================ torque words
#: direction words per joint (1-based) and sign: (short sense, coach verb phrase)
_SENSE = {
    1: {+1: "bending the pole further", -1: "against the bend"},
    2: {+1: "swinging the body up", -1: "holding the swing back"},
}


#: direction words of the joints beyond the shoulder, by joint name (docs/model.md: theta3 is hip
#: flexion, theta4 minus knee flexion; a positive torque increases its joint angle)
_SENSE_BY_NAME = {
    "hip": {+1: "flexing the hip", -1: "extending the hip"},
    "knee": {+1: "extending the knee", -1: "flexing the knee"},
}


def torque_sense(j: int, sign: float, name: str | None = None) -> str:
    """Direction words of torque ``M<j>`` with the sign of ``sign`` (docs/model.md): M1 > 0
    "bending the pole further", M1 < 0 "against the bend"; M2 > 0 "swinging the body up"
    (θ increasing), M2 < 0 "holding the swing back" (θ decreasing); other joints "in the
    sense of increasing / decreasing joint angle <j>"."""
    s = 1 if sign > 0 else -1
    if name in _SENSE_BY_NAME:
        return _SENSE_BY_NAME[name][s]
    if j in _SENSE:
        return _SENSE[j][s]
    return f"in the sense of {'increasing' if s > 0 else 'decreasing'} joint angle {j}"


def dominant_sense(j: int, values, name: str | None = None) -> str:
    """The sense of a torque over an interval from its samples: the sign of its mean when that
    mean is at least half the mean size, else "changing sense"."""
    vals = [float(x) for x in values]
    if not vals:
        return "no torque"
    size = sum(abs(x) for x in vals) / len(vals)
    mean = sum(vals) / len(vals)
    if size < 1.0:
        return "no torque"
    if abs(mean) >= 0.5 * size:
        return torque_sense(j, mean, name)
    return "changing sense"


def torque_words(j: int, value: float, name: str | None = None) -> str:
    """A torque value as its size and direction, e.g. ``torque_words(1, -469.2) ==
    "469 N m against the bend"``; "no torque" below 0.5 N m."""
    v = float(value)
    if abs(v) < 0.5:
        return "no torque"
    return f"{abs(v):.0f} N m {torque_sense(j, v, name)}"


def senses(j: int, a_values, b_values, b_label: str, name: str | None = None) -> str:
    """The senses of two torques over the same interval: "both <sense>" or
    "<sense a>; <b_label>: <sense b>"."""
    sa, sb = dominant_sense(j, a_values, name), dominant_sense(j, b_values, name)
    if sa == sb:
        return "no torque in either" if sa == "no torque" else f"both {sa}"
    return f"{sa}; {b_label}: {sb}"


def plant_words(plant: dict | None, mass_kg: float | None = None) -> str:
    """The energy lost at the plant in words ("" without a loss): the fraction, the kinetic
    energy before and after (J), the speed of the arms' CoM before and after (m/s) and, with
    the athlete's mass, the height that energy would have lifted him (m).

    Parameters
    ----------
    plant : dict or None
        The ``plant`` entry of summary.json / solution.json
        (:func:`vaultopt.model.takeoff.plant_summary`).
    mass_kg : float, optional
        Total mass of the athlete (kg).
    """
    if not plant or not plant.get("energy_loss"):
        return ""
    lost = plant["energy_lost_J"]
    height = (f", the energy of {num(lost / (mass_kg * G), '.2f')} m of height"
              if mass_kg else "")
    return (f"the plant takes {num(plant['energy_loss'] * 100, '.0f')} % of the kinetic energy: "
            f"{num(plant['kinetic_energy_before_J'], '.0f')} J before, "
            f"{num(plant['kinetic_energy_after_J'], '.0f')} J after ({num(lost, '.0f')} J "
            f"lost{height}); the arms' centre of mass moves at "
            f"{num(plant['speed_before_mps'], '.2f')} m/s before and "
            f"{num(plant['speed_after_mps'], '.2f')} m/s after")


def clearance_words(bc: dict) -> str:
    """One line on the bar every body point clears with the posture frozen after release."""
    h = bc.get("bar_height_m")
    if h is not None and h == h:
        return (f"over the bar (posture frozen after release; the athlete's own movement "
                f"over the bar not modelled): every body point above {h:.3f} m at "
                f"x = {bc['bar_x_m']:+.2f} m ({bc['limiting_point']} closest)")
    miss = [n for n, p in bc["points"].items() if p.get("height_over_bar_m") is None]
    return ("over the bar (posture frozen after release): no bar in the bar zone is passed by "
            f"every body point ({', '.join(miss)}: not over the bar's plane after release)")


def counted(n: int, noun: str) -> str:
    """"1 limit", "4 limits": a count and its noun."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


#: the optimiser's statuses (Ipopt's return status, vaultopt's verdicts) in a coach's words
STATUS_WORDS = {
    "Solve_Succeeded": "optimal to the solver's tolerance",
    "Solved_To_Acceptable_Level": "optimal to the solver's looser (acceptable) tolerance",
    "Infeasible (least-violation vault)": "no vault meets every limit; the closest one found",
    "Infeasible_Problem_Detected": "the solver found no vault that meets every limit",
    "Maximum_Iterations_Exceeded": "stopped by the iteration limit",
    "Maximum_WallTime_Exceeded": "stopped by the time limit",
    "Maximum_CpuTime_Exceeded": "stopped by the time limit",
    "Restoration_Failed": "the solver could not get back to the model's equations",
    "Search_Direction_Becomes_Too_Small": "the solver made no further progress",
    "Diverging_Iterates": "the solver's iterates diverged",
    "User_Requested_Stop": "stopped on request",
}


def status_words(status: str) -> str:
    """An optimiser status as a coach reads it, the solver's own word after it in parentheses:
    "optimal to the solver's tolerance (solver status: Solve_Succeeded)"."""
    status = str(status or "")
    words = STATUS_WORDS.get(status)
    return f"{words} (solver status: {status})" if words else f"solver status: {status}"


def ms(t: float) -> str:
    """A time from take-off as people read it in reports: "871 ms" (t in s)."""
    return f"{num(1e3 * t, '.0f')} ms"


def limits_words(record: dict, words: str = "limits_broken",
                 numbers: str = "limit_violations") -> list[str]:
    """The limits a vault breaks, as people read them (degrees, degrees per second, ms after
    take-off: ``Violation.readable_words``), from a record that stores them as numbers
    (``numbers``: a summary, a robustness case, a robust scenario); the SI sentences of
    ``words`` for a record written before the numbers were stored."""
    if record.get(numbers) is not None and len(record[numbers]) == len(record.get(words) or []):
        return [Violation.from_dict(d).readable_words for d in record[numbers]]
    return list(record.get(words) or [])


_NUM = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
#: "VALUE UNIT <relation> BOUND UNIT" of an angle or angular speed in the SI words of a limit
_RAD_PAIR = re.compile(rf"({_NUM}) (rad/s|rad)\b(?!/) (<|>|[a-z ]*?(?:below|above)[a-z ]*?) "
                       rf"({_NUM}) \2\b(?!/)")
_RAD_ONE = re.compile(rf"({_NUM}) (rad/s|rad)\b(?!/)")
_AT_T = re.compile(rf"\bat t = ({_NUM}) s\b")
_T_IS = re.compile(rf"\bt = ({_NUM}) s\b")


def readable_units(text: str) -> str:
    """SI words of the solver and the simulator (a sweep row's ``missed``) in the units people
    read: angles in degrees, angular speeds in degrees per second (a value and its limit with
    enough digits to show their difference: ``limits_check.pair``), instants in ms after
    take-off ("at t = 0.872 s" -> "at 872 ms"); other numbers as they are."""
    def two(m):
        u = READABLE_UNITS[m.group(2)]
        a, b = pair(math.degrees(float(m.group(1))), math.degrees(float(m.group(4))))
        return f"{a}{u} {m.group(3)} {b}{u}"

    def one(m):
        v = math.degrees(float(m.group(1)))
        return f"{pair(v, v)[0]}{READABLE_UNITS[m.group(2)]}"

    text = _RAD_PAIR.sub(two, text)
    text = _RAD_ONE.sub(one, text)
    text = _AT_T.sub(lambda m: f"at {ms(float(m.group(1)))}", text)
    return _T_IS.sub(lambda m: f"t = {ms(float(m.group(1)))}", text)
