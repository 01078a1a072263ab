"""Load reference trajectories with analytic time derivatives 0..6 and C^6 start/stop blends.

Public API: :func:`trajectory_from_settings` builds any kind from a ``[trajectory]`` section
(the user kinds ``waypoints`` and ``csv`` too); :func:`make_trajectory` builds a :class:`Trajectory` whose ``sample(t)`` returns
a :class:`RefJet` (position jet ``p_ned_derivs`` shape (7, 3), heading jet ``yaw_derivs`` shape (7,)).
"""

from companion.trajectory.factory import (
    DEFAULT_ALTITUDE_M,
    KINDS,
    USER_KINDS,
    make_trajectory,
    trajectory_from_settings,
)
from companion.trajectory.reference import JET_ORDER, RefJet, Trajectory

__all__ = ["DEFAULT_ALTITUDE_M", "JET_ORDER", "KINDS", "USER_KINDS", "RefJet", "Trajectory", "make_trajectory",
           "trajectory_from_settings"]
