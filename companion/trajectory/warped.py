"""A path flown through the C^6 start/stop time warp: the concrete ``Trajectory``.

``sample(t)`` evaluates ``tau(t)`` and its derivatives (``timewarp.py``), the path jet
w.r.t. tau at ``tau(t)`` (``paths.py``), and composes them into time derivatives with Faa
di Bruno (``jet.py``), one Bell table shared by the three axes and the heading.  All scalar
work is plain Python floats; numpy arrays are built once at the end (hot path: once per
100 Hz control step, 1 kHz in the ``theory`` profile).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from companion.trajectory.jet import bell_table, compose
from companion.trajectory.reference import RefJet
from companion.trajectory.timewarp import TimeWarp


class PathJet(Protocol):
    """A path in the path parameter tau: N, E, D and heading jets (7-tuples) w.r.t. tau."""

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]: ...


def _frozen(values: list[float], shape: tuple[int, ...]) -> np.ndarray:
    array = np.array(values, dtype=np.float64).reshape(shape)
    array.flags.writeable = False
    return array


class WarpedTrajectory:
    """``p(tau(t))``, ``psi(tau(t))`` for a path and a :class:`TimeWarp`.

    Attributes: ``kind`` (str), ``duration`` [s], ``blend_time`` [s].  The returned
    :class:`RefJet` arrays are read-only (the constant hover jets are shared between calls).
    """

    __slots__ = ("kind", "duration", "blend_time", "_path", "_warp", "_start", "_end")

    def __init__(self, kind: str, path: PathJet, warp: TimeWarp) -> None:
        self.kind = kind
        self.duration = warp.duration
        self.blend_time = warp.blend_time
        self._path = path
        self._warp = warp
        self._start = self._held(0.0)
        self._end = self._held(warp.tau_end)

    @property
    def path(self) -> PathJet:
        """The path in tau (read-only)."""
        return self._path

    @property
    def warp(self) -> TimeWarp:
        """The time warp tau(t) (read-only)."""
        return self._warp

    def _held(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """Arrays of the hover at path parameter tau: value only, derivatives zero."""
        north, east, down, yaw = self._path.jet(tau)
        p = [north[0], east[0], down[0]] + [0.0] * 18
        return _frozen(p, (7, 3)), _frozen([yaw[0]] + [0.0] * 6, (7,))

    def sample(self, t: float) -> RefJet:
        """Reference jet at time t [s]; t < 0 clamps to 0, t > duration holds the end."""
        t = float(t)
        if not t > 0.0:  # also NaN and -inf: RefJet rejects non-finite t
            p, yaw = self._start
            return RefJet(t, p, yaw)
        if t >= self.duration:
            p, yaw = self._end
            return RefJet(t, p, yaw)
        cruise, w = self._warp.jet(t)
        north, east, down, psi = self._path.jet(w[0])
        if not cruise:
            bell = bell_table(w[1], w[2], w[3], w[4], w[5], w[6])
            north = compose(north, bell)
            east = compose(east, bell)
            down = compose(down, bell)
            psi = compose(psi, bell)
        p_flat = [
            north[0], east[0], down[0],
            north[1], east[1], down[1],
            north[2], east[2], down[2],
            north[3], east[3], down[3],
            north[4], east[4], down[4],
            north[5], east[5], down[5],
            north[6], east[6], down[6],
        ]
        return RefJet.from_rows(t, p_flat, list(psi))
