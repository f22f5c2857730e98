"""A pole as a coach buys it, converted to the model's pole: bending stiffness B and grip
length L (docs/pole.md, "A pole from the catalogue").

* **Grip length.** The model's pole runs from its tip in the box (the origin) to the top hand;
  nothing above the hands is modelled (docs/problem-format.md, ``[pole]``). A catalogue pole of
  length ``catalogue_length`` held with the top hand ``grip_below_top`` below its top end gives

      L = catalogue_length - grip_below_top                                      (m)

* **Bending stiffness from the flex test.** Manufacturers rest the pole on two supports a span
  S apart, hang a load F (50 lbf = 222.4 N by the common convention) at mid-span and read the
  deflection delta, the *flex number* (in cm on the pole). For a uniform, simply supported beam
  with a central point load and small deflection (Euler-Bernoulli, shear neglected), the
  mid-span deflection is delta = F S^3 / (48 EI), so

      B = EI = F S^3 / (48 delta)                                               (N m^2)

  Its uncertainty from the readings: u(B)/B = sqrt((u_delta/delta)^2 + (3 u_S/S)^2)
  (``FLEX_READING_UNCERTAINTY``, ``SPAN_UNCERTAINTY``); what the formula leaves out (a tapered,
  pre-bent pole, brands' spans) is in docs/pole.md.

* **Weight rating.** Recorded and reported, never converted: brands rate poles of the same flex
  differently (docs/pole.md), so a rating alone does not give B.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: one pound-force (N)
LBF = 4.4482216152605
#: one pound (kg)
LB = 0.45359237
#: the flex-test load by the common convention: a 50 lb weight at mid-span (N)
FLEX_LOAD_DEFAULT = 50.0 * LBF
#: reading uncertainty of a flex number (m): the same pole reads differently by about 0.2 cm
#: from test to test (docs/pole.md)
FLEX_READING_UNCERTAINTY = 0.002
#: uncertainty of the support span (m) of a flex rig (placement of the supports)
SPAN_UNCERTAINTY = 0.005
#: the three-point formula is a small-deflection formula: the flex must be below this fraction of
#: the span (flex numbers are 10-30 cm over spans of 3-5 m)
MAX_FLEX_RATIO = 0.1


def flex_stiffness(load: float, span: float, flex: float) -> float:
    """Bending stiffness (N m^2) of a uniform beam from a three-point flex test.

    Parameters
    ----------
    load : float
        Load F (N) hung at mid-span.
    span : float
        Distance S (m) between the two supports.
    flex : float
        Mid-span deflection delta (m) under the load.

    Returns
    -------
    float
        EI = F S^3 / (48 delta): the simply supported Euler-Bernoulli beam with a central point
        load, delta = F S^3 / (48 EI).
    """
    return load * span ** 3 / (48.0 * flex)


def flex_stiffness_uncertainty(span: float, flex: float,
                               u_flex: float = FLEX_READING_UNCERTAINTY,
                               u_span: float = SPAN_UNCERTAINTY) -> float:
    """Relative standard uncertainty (-) of :func:`flex_stiffness` from the readings:
    sqrt((u_delta/delta)^2 + (3 u_S/S)^2) (first-order propagation; the load is a calibrated
    weight)."""
    return math.hypot(u_flex / flex, 3.0 * u_span / span)


def grip_length(catalogue_length: float, grip_below_top: float) -> float:
    """The model's pole length L (m), tip in the box to the top hand: the catalogue length less
    the part of the pole above the top hand."""
    return catalogue_length - grip_below_top


def _ft_in(m: float) -> str:
    inches = m / 0.0254
    ft = int(inches // 12)
    return f"{ft}'{inches - 12 * ft:.0f}\""


@dataclass(frozen=True)
class PoleCatalogue:
    """A pole as bought (any of the catalogue numbers may be missing) and the model's pole it
    gives. Lengths in m, load in N, weight rating in kg, stiffness in N m^2.

    ``length`` and ``stiffness`` are the model's L and B, whether converted (``length_from`` /
    ``stiffness_from`` = "catalogue" / "flex test") or given directly ("given")."""

    length: float
    stiffness: float
    length_from: str = "given"
    stiffness_from: str = "given"
    catalogue_length: float | None = None
    grip_below_top: float | None = None
    flex: float | None = None
    flex_span: float | None = None
    flex_load: float | None = None
    weight_rating: float | None = None

    @property
    def stiffness_uncertainty(self) -> float | None:
        """Relative uncertainty of B from the flex readings (None: B given directly)."""
        if self.flex is None:
            return None
        return flex_stiffness_uncertainty(self.flex_span, self.flex)

    def to_dict(self) -> dict:
        """The ``pole_catalogue`` entry of summary.json / solution.json (docs/results-format.md):
        SI, the unit in every key."""
        return {"catalogue_length_m": self.catalogue_length,
                "grip_below_top_m": self.grip_below_top,
                "flex_m": self.flex, "flex_span_m": self.flex_span,
                "flex_load_N": self.flex_load, "weight_rating_kg": self.weight_rating,
                "length_m": self.length, "length_from": self.length_from,
                "stiffness_Nm2": self.stiffness, "stiffness_from": self.stiffness_from,
                "stiffness_rel_uncertainty": self.stiffness_uncertainty,
                "formula": ("L = catalogue_length - grip_below_top; "
                            "B = F S^3 / (48 delta) (three-point flex test)")}

    @classmethod
    def from_dict(cls, d: dict) -> "PoleCatalogue":
        """The inverse of :meth:`to_dict` (as read back from summary.json / solution.json)."""
        return cls(length=d["length_m"], stiffness=d["stiffness_Nm2"],
                   length_from=d.get("length_from", "given"),
                   stiffness_from=d.get("stiffness_from", "given"),
                   catalogue_length=d.get("catalogue_length_m"),
                   grip_below_top=d.get("grip_below_top_m"), flex=d.get("flex_m"),
                   flex_span=d.get("flex_span_m"), flex_load=d.get("flex_load_N"),
                   weight_rating=d.get("weight_rating_kg"))

    def words(self) -> str:
        """The conversion in one line, as the terminal and the report show it."""
        parts = []
        if self.length_from == "catalogue":
            parts.append(f"{self.catalogue_length:.2f} m ({_ft_in(self.catalogue_length)}) pole, "
                         f"top hand {self.grip_below_top:.2f} m below its top -> grip length "
                         f"L = {self.length:.3f} m")
        elif self.catalogue_length is not None:
            parts.append(f"{self.catalogue_length:.2f} m ({_ft_in(self.catalogue_length)}) pole "
                         f"gripped at L = {self.length:.3f} m "
                         f"({self.catalogue_length - self.length:.2f} m below its top)")
        if self.stiffness_from == "flex test":
            u = self.stiffness_uncertainty
            parts.append(f"flex {self.flex * 100:.1f} cm over a {self.flex_span:.3f} m span "
                         f"under {self.flex_load:.1f} N -> B = F S³/(48 flex) = "
                         f"{self.stiffness:.0f} N m² (± {u * 100:.1f} % from the readings)")
        if self.weight_rating is not None:
            parts.append(f"weight rating {self.weight_rating:.1f} kg "
                         f"({self.weight_rating / LB:.0f} lb; not used by the model)")
        return "; ".join(parts)
