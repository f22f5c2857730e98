"""Joint torques as functions of time: the piecewise-linear profile (the one definition).

The optimiser's torques are linear between the mesh points (collocation.py); a hand-tuned
profile, a torques CSV and an exported optimum are all this type.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class TorqueProfile:
    """Piecewise-linear joint torques, held constant before the first and after the last knot.

    Parameters
    ----------
    time : array_like, shape (n_knots,)
        Knot times (s), strictly increasing, >= 0 (the problem loaders check values).
    M : array_like, shape (n_knots, n_joints)
        Torques (N m) at the knots; column k-1 is M<k> (M1 wrist on the pole top, M2 shoulder,
        further joints along the chain). Both arrays are stored read-only.
    """

    time: np.ndarray
    M: np.ndarray

    def __post_init__(self):
        t = np.array(self.time, dtype=float).reshape(-1)
        m = np.array(self.M, dtype=float)
        if m.ndim == 1:
            m = m.reshape(-1, 1)
        if m.ndim != 2 or m.shape[0] != t.shape[0] or t.shape[0] == 0:
            raise ValueError(f"TorqueProfile: M must have shape (n_knots, n_joints) with "
                             f"n_knots = len(time) >= 1 (got time {t.shape}, M {m.shape})")
        t.flags.writeable = False
        m.flags.writeable = False
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "M", m)

    @classmethod
    def zeros(cls, n_joints: int) -> "TorqueProfile":
        """No torque at any joint."""
        return cls(np.zeros(1), np.zeros((1, n_joints)))

    @property
    def n_knots(self) -> int:
        return self.time.shape[0]

    @property
    def n_joints(self) -> int:
        return self.M.shape[1]

    @property
    def M1(self) -> np.ndarray:
        """Wrist torque at the knots (N m)."""
        return self.M[:, 0]

    @property
    def M2(self) -> np.ndarray:
        """Shoulder torque at the knots (N m)."""
        return self.M[:, 1]

    def value(self, t) -> np.ndarray:
        """Torques (N m) at time(s) t (s).

        Returns
        -------
        ndarray
            Shape (n_joints,) for a scalar t, t.shape + (n_joints,) for an array.
        """
        ta = np.asarray(t, dtype=float)
        return np.stack([np.interp(ta, self.time, self.M[:, j]) for j in range(self.n_joints)],
                        axis=-1)

    def slope(self, t) -> np.ndarray:
        """Right-sided time derivative (N m/s) at t, shaped like ``value``; 0 outside the knots."""
        tt = np.atleast_1d(np.asarray(t, float))
        if self.time.size < 2:
            out = np.zeros((tt.size, self.n_joints))
        else:
            i = np.searchsorted(self.time, tt, side="right")
            ok = (i > 0) & (i < self.time.size)
            ic = np.clip(i, 1, self.time.size - 1)
            sl = (self.M[ic] - self.M[ic - 1]) / (self.time[ic] - self.time[ic - 1])[:, None]
            out = np.where(ok[:, None], sl, 0.0)
        return out[0] if np.ndim(t) == 0 else out.reshape(np.shape(t) + (self.n_joints,))

    def columns(self) -> dict:
        """The profile as columns ``time_s, M1_Nm, M2_Nm, ...`` (the torques.csv layout)."""
        cols = {"time_s": self.time}
        for j in range(self.n_joints):
            cols[f"M{j + 1}_Nm"] = self.M[:, j]
        return cols

    def __eq__(self, other):
        if not isinstance(other, TorqueProfile):
            return NotImplemented
        return (self.time.shape == other.time.shape and self.M.shape == other.M.shape
                and bool(np.array_equal(self.time, other.time))
                and bool(np.array_equal(self.M, other.M)))

    def __hash__(self):
        return hash((self.time.tobytes(), self.M.shape, self.M.tobytes()))

    def __repr__(self):
        return (f"TorqueProfile(n_knots={self.n_knots}, n_joints={self.n_joints}, "
                f"time=[{self.time[0]:g} .. {self.time[-1]:g}] s)")
