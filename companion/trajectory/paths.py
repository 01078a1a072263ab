"""Reference paths ``p(tau)`` and headings ``psi(tau)`` with analytic derivatives 0..6.

Each path is a small class whose ``jet(tau)`` returns four 7-tuples of floats: the
derivatives 0..6 *with respect to the path parameter* tau [s] of the load reference position
North, East, Down [m/s^k] and of the heading psi [rad/s^k] (psi from North toward East, the
heading direction ``r1 = (cos psi, sin psi, 0)`` in NED).  The time warp and the composition
to time derivatives live in ``warped.py``.

Heading: a constant (radians) or ``tangent``, the direction of ``dp/dtau`` projected on the
horizontal plane.  Tangent heading is taken w.r.t. tau, not t, so it stays defined while the
warped reference is at rest during the blends.  Headings are continuous in tau (not wrapped
to (-pi, pi]).
"""

from __future__ import annotations

import math

from companion.trajectory.jet import atan2_jet

_ZEROS6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _sin_cycle(s: float, c: float) -> tuple[float, ...]:
    """``d^k/dtheta^k sin(theta)``, k = 0..7, from ``s = sin theta``, ``c = cos theta``."""
    return (s, c, -s, -c, s, c, -s, -c)


def _cos_cycle(s: float, c: float) -> tuple[float, ...]:
    """``d^k/dtheta^k cos(theta)``, k = 0..7."""
    return (c, -s, -c, s, c, -s, -c, s)


class HoverPath:
    """Fixed point ``(0, 0, -altitude)`` NED [m] with constant heading ``yaw0`` [rad]."""

    __slots__ = ("_p", "_yaw")

    def __init__(self, altitude: float, yaw0: float) -> None:
        self._p = ((0.0,) + _ZEROS6, (0.0,) + _ZEROS6, (-altitude,) + _ZEROS6)
        self._yaw = (yaw0,) + _ZEROS6

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]:
        """Position N, E, D and heading jets w.r.t. tau (all constant)."""
        north, east, down = self._p
        return north, east, down, self._yaw


class LissajousPath:
    """The seed's figure-eight, eq. (17), in NED [m]:

        p(tau) = (a sin(b tau), a sin(2 b tau), -altitude + (a/4) cos(b tau))

    ``a`` [m] > 0, ``b`` [rad/s] != 0.  ``yaw0`` [rad] is a constant heading, or None for the
    tangent heading ``psi = atan2(dE/dtau, dN/dtau)``.  The horizontal tangent
    ``a b (cos(b tau), 2 cos(2 b tau))`` never vanishes (cos(b tau) = 0 forces
    cos(2 b tau) = -1) and never points along ``(0, sign(b))``, so the unwrapped angle takes
    values in a 2 pi window cut at that direction: ``(-3pi/2, pi/2)`` for b > 0,
    ``(-pi/2, 3pi/2)`` for b < 0, and is continuous for all tau.
    """

    __slots__ = ("_b", "_ax", "_ay", "_az", "_altitude", "_yaw", "_positive_b")

    def __init__(self, a: float, b: float, altitude: float, yaw0: float | None) -> None:
        self._b = b
        self._ax = tuple(a * b**k for k in range(8))  # (17) x: a sin(b tau)
        self._ay = tuple(a * (2.0 * b) ** k for k in range(8))  # (17) y: a sin(2 b tau)
        self._az = tuple(0.25 * a * b**k for k in range(7))  # (17) z: (a/4) cos(b tau)
        self._altitude = altitude
        self._yaw = None if yaw0 is None else (yaw0,) + _ZEROS6
        self._positive_b = b > 0.0

    def constants(self) -> dict[str, object]:
        """What ``jet`` computes from (for a compiled copy of it, slungload_tools.traj_kernel):
        ``b``, the coefficients ``ax``, ``ay`` (8 each), ``az`` (7), ``altitude``, ``yaw0`` (None:
        tangent heading), ``positive_b``."""
        return {"b": self._b, "ax": self._ax, "ay": self._ay, "az": self._az, "altitude": self._altitude,
                "yaw0": None if self._yaw is None else self._yaw[0], "positive_b": self._positive_b}

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]:
        """Position N, E, D and heading jets w.r.t. tau at ``tau`` [s]."""
        theta = self._b * tau
        s1 = math.sin(theta)
        c1 = math.cos(theta)
        s2 = 2.0 * s1 * c1
        c2 = c1 * c1 - s1 * s1
        cx = _sin_cycle(s1, c1)
        cy = _sin_cycle(s2, c2)
        cz = _cos_cycle(s1, c1)
        ax, ay, az = self._ax, self._ay, self._az
        x = tuple([ax[k] * cx[k] for k in range(8)])
        y = tuple([ay[k] * cy[k] for k in range(8)])
        z = (az[0] * cz[0] - self._altitude,) + tuple([az[k] * cz[k] for k in range(1, 7)])
        if self._yaw is not None:
            return x[:7], y[:7], z, self._yaw
        yaw = atan2_jet(x[1:], y[1:])
        psi = yaw[0]
        if self._positive_b:
            if psi > 0.5 * math.pi:
                psi -= 2.0 * math.pi
        elif psi < -0.5 * math.pi:
            psi += 2.0 * math.pi
        return x[:7], y[:7], z, (psi,) + yaw[1:]


class CirclePath:
    """Horizontal circle ``(radius cos(omega tau), radius sin(omega tau), -altitude)`` NED [m].

    ``radius`` [m] > 0, ``omega`` [rad/s] != 0 (negative: clockwise seen from above, i.e.
    from North toward West).  Tangent heading ``psi = omega tau + sign(omega) pi/2``,
    analytic; ``yaw0`` [rad] gives a constant heading instead (None = tangent).
    """

    __slots__ = ("_omega", "_ar", "_down", "_yaw", "_yaw_offset")

    def __init__(self, radius: float, omega: float, altitude: float, yaw0: float | None) -> None:
        self._omega = omega
        self._ar = tuple(radius * omega**k for k in range(7))
        self._down = (-altitude,) + _ZEROS6
        self._yaw = None if yaw0 is None else (yaw0,) + _ZEROS6
        self._yaw_offset = math.copysign(0.5 * math.pi, omega)

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]:
        """Position N, E, D and heading jets w.r.t. tau at ``tau`` [s]."""
        theta = self._omega * tau
        s = math.sin(theta)
        c = math.cos(theta)
        cx = _cos_cycle(s, c)
        cy = _sin_cycle(s, c)
        ar = self._ar
        x = tuple([ar[k] * cx[k] for k in range(7)])
        y = tuple([ar[k] * cy[k] for k in range(7)])
        if self._yaw is not None:
            return x, y, self._down, self._yaw
        return x, y, self._down, (theta + self._yaw_offset, self._omega) + _ZEROS6[:5]
