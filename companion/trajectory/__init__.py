"""Load reference trajectories with analytic time derivatives 0..6 and C^6 start/stop blends.

Public API: :func:`make_trajectory` builds a :class:`Trajectory` whose ``sample(t)`` returns
a :class:`RefJet` (position jet ``p_ned_derivs`` shape (7, 3), heading jet ``yaw_derivs`` shape (7,)).
"""

from companion.trajectory.factory import DEFAULT_ALTITUDE_M, KINDS, make_trajectory
from companion.trajectory.reference import JET_ORDER, RefJet, Trajectory

__all__ = ["DEFAULT_ALTITUDE_M", "JET_ORDER", "KINDS", "RefJet", "Trajectory", "make_trajectory"]
