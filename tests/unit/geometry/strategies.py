"""Hypothesis strategies shared by the geometry and frames tests."""

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@st.composite
def unit_vec3(draw) -> np.ndarray:
    v = draw(vec3)
    n = float(np.linalg.norm(v))
    assume(n > 1e-3)
    return v / n


@st.composite
def unit_quat(draw) -> np.ndarray:
    q = np.array(draw(st.tuples(finite, finite, finite, finite)))
    n = float(np.linalg.norm(q))
    assume(n > 1e-3)
    return q / n


@st.composite
def rotvec(draw, max_angle: float = np.pi) -> np.ndarray:
    """Rotation vector with angle in [0, max_angle]."""
    axis = draw(unit_vec3())
    angle = draw(st.floats(min_value=0.0, max_value=max_angle))
    return axis * angle
