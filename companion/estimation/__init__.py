"""Mocap frames -> load, vehicle and cable state (pure: no I/O, no clocks).

``StateEstimator`` (in ``estimator``, whose docstring holds the measured filter comparison)
turns ``MocapFrame`` s into ``EstimatedState`` s and raises ``BadSampleError`` on frames it
refuses. ``benchmark`` measures accuracy and speed; ``synthetic`` makes test streams.
"""

from companion.estimation.estimator import StateEstimator
from companion.estimation.types import BadSampleError, EstimatedState, MocapFrame

__all__ = ["BadSampleError", "EstimatedState", "MocapFrame", "StateEstimator"]
