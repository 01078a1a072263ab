"""The trajectory interface: a reference jet sample and the ``Trajectory`` protocol.

Controllers need the reference and its derivatives up to order 6 (DESIGN.md §5: the
feedforward of q_d, omega_L_d, omega_b_d and their derivatives is computed analytically),
so a sample carries the whole jet, never a differenced signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

JET_ORDER = 6
"""Highest time-derivative order in a :class:`RefJet` (rows 0..JET_ORDER)."""


@dataclass(frozen=True, slots=True)
class RefJet:
    """Load reference and heading, with time derivatives 0..6, at one time.

    t:     [s] the time that was sampled (as passed to ``Trajectory.sample``).
    p_ned_derivs: shape (7, 3); row k = k-th time derivative of the load reference position
           [m/s^k], NED.
    yaw_derivs: shape (7,); row k = k-th time derivative of the heading psi [rad/s^k]; the heading
           direction is ``r1 = (cos psi, sin psi, 0)`` in NED (psi from North toward East).
           psi is continuous in time, not wrapped to (-pi, pi].
    """

    t: float
    p_ned_derivs: np.ndarray
    yaw_derivs: np.ndarray

    def __post_init__(self) -> None:
        if not math.isfinite(self.t):
            raise ValueError(f"t: expected a finite time [s], got {self.t!r}")
        for name, shape in (("p_ned_derivs", (JET_ORDER + 1, 3)), ("yaw_derivs", (JET_ORDER + 1,))):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.dtype != np.float64:
                value = np.asarray(value, dtype=np.float64)
                object.__setattr__(self, name, value)
            if value.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {value.shape}")
            # sum() is finite iff every entry is, unless finite entries overflow (then check all)
            if not math.isfinite(float(value.sum())) and not np.isfinite(value).all():
                raise ValueError(f"{name}: expected finite values, got {value.tolist()}")

    @classmethod
    def from_rows(cls, t: float, p_flat: list[float], yaw: list[float]) -> RefJet:
        """A sample from plain floats, ``p_flat`` the 21 entries of p_ned_derivs row by row: read-only
        arrays, the same checks in pure Python (the trajectories' hot path, 100 Hz and more)."""
        if len(p_flat) != 3 * (JET_ORDER + 1) or len(yaw) != JET_ORDER + 1 or not (
                math.isfinite(t) and math.isfinite(sum(p_flat)) and math.isfinite(sum(yaw))):
            bad: tuple[Any, ...] = (np.reshape(p_flat, (-1, 3)) if len(p_flat) % 3 == 0 else p_flat, yaw)
            return cls(t, *bad)  # the constructor's checks raise the errors
        p, y = np.array(p_flat).reshape(JET_ORDER + 1, 3), np.array(yaw)
        p.flags.writeable = y.flags.writeable = False
        return cls._checked(t, p, y)

    def retimed(self, t: float) -> RefJet:
        """The same jet labelled with another time (a trajectory shifted on the clock)."""
        if not math.isfinite(t):
            raise ValueError(f"t: expected a finite time [s], got {t!r}")
        return RefJet._checked(t, self.p_ned_derivs, self.yaw_derivs)

    @classmethod
    def _checked(cls, t: float, p_ned_derivs: np.ndarray, yaw: np.ndarray) -> RefJet:
        """Without __post_init__: for arrays that were already checked."""
        self = object.__new__(cls)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "p_ned_derivs", p_ned_derivs)
        object.__setattr__(self, "yaw_derivs", yaw)
        return self


@runtime_checkable
class Trajectory(Protocol):
    """A load reference defined for all t; see :func:`make_trajectory`.

    ``duration`` [s] is the total length including the start and stop blends.
    ``sample(t)`` is defined for every finite t: before 0 it returns the t = 0 jet (hover,
    derivatives zero); after ``duration`` it holds the final point with derivatives zero.
    """

    duration: float

    def sample(self, t: float) -> RefJet: ...
