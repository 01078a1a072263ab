"""ControlState's two constructors: the same state, the same errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.types import ControlState

Q = (0.6, 0.0, 0.8)
R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
ARGS = (1.5, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), Q, (0.0, 0.4, 0.0), R, (0.01, -0.02, 0.03), (4.0, 5.0, -6.0),
        (0.5, 0.6, 0.7))


def test_that_from_floats_builds_the_same_state_as_the_checked_constructor():
    a, b = ControlState(*ARGS), ControlState.from_floats(*ARGS)
    for name in ("p_L_ned", "v_L_ned", "q", "omega_L_ned", "R_ned_frd", "omega_frd", "p_Q_ned", "v_Q_ned"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype == np.float64 and x.shape == y.shape
        np.testing.assert_array_equal(x, y)
    assert a.t == b.t == 1.5


@pytest.mark.parametrize("field, value, message", [
    (1, (1.0, math.nan, 0.0), "`p_L_ned` must be finite"),
    (6, (math.inf, 0.0, 0.0), "`omega_frd` must be finite"),
    (5, [[1.0, 0.0, 0.0], [0.0, math.nan, -1.0], [0.0, 1.0, 0.0]], "`R_ned_frd` must be finite"),
    (3, (0.0, 0.0, 1.1), "`q` must be a unit vector"),
    (8, (0.0, 0.0), "`v_Q_ned` to have shape (3,)"),
])
def test_that_from_floats_rejects_what_the_checked_constructor_rejects(field, value, message):
    args = list(ARGS)
    args[field] = value
    for make in (ControlState, ControlState.from_floats):
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            make(*args)
