"""The exit rules' building blocks (companion.runtime.exits): exit strings, geofence, tilt and
the load-error watch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.runtime.exits import (
    LOAD_ERR_BOUND_M,
    LOAD_ERR_HOLD_S,
    LOAD_ERR_MAX_M,
    LoadErrorWatch,
    crashed,
    diverged,
    fence_breach,
    tilt_deg,
)

LO, HI = (-3.0, -3.0, -3.0), (3.0, 3.0, 0.5)


def test_that_exit_strings_follow_the_contract():
    assert crashed("load touched the ground", 12.345) == "crashed: load touched the ground at t=12.35 s"
    assert diverged("non-finite state", 0.0) == "diverged: non-finite state at t=0.00 s"


def test_that_the_geofence_bounds_are_inclusive_and_the_breach_is_measured():
    assert fence_breach({"load": (3.0, -3.0, 0.5), "vehicle": (0, 0, -3.0)}, LO, HI) is None
    what, over = fence_breach({"load": (0, 0, -1), "vehicle": (0.1, 3.25, -1.5)}, LO, HI)
    assert what == "vehicle left the geofence at [0.10, 3.25, -1.50] m NED" and over == pytest.approx(0.25)
    what, over = fence_breach({"load": (0, math.nan, -1)}, LO, HI)
    assert what.startswith("load left the geofence") and over == math.inf


def test_that_tilt_is_the_angle_of_body_z_from_down():
    a = math.radians(30.0)
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    assert tilt_deg(R) == pytest.approx(30.0)
    assert tilt_deg(R.tolist()) == pytest.approx(30.0) and tilt_deg(np.eye(3)) == 0.0


def test_that_the_load_error_watch_needs_the_whole_hold_time_without_a_break():
    w, dt = LoadErrorWatch(), 0.01
    above = LOAD_ERR_BOUND_M + 0.01
    n = int(round(LOAD_ERR_HOLD_S / dt))
    assert all(w.update(i * dt, above) is None for i in range(n))  # 0 .. hold - dt
    w.update(n * dt, LOAD_ERR_BOUND_M)  # at the bound: not above, the excursion ends
    t0 = (n + 1) * dt
    verdicts = [w.update(t0 + i * dt, above) for i in range(n + 1)]
    assert verdicts[:-1] == [None] * n
    assert verdicts[-1] == f"diverged: load error {above:.2f} m, above {LOAD_ERR_BOUND_M:g} m for " \
                           f"{LOAD_ERR_HOLD_S:.1f} s at t={t0 + n * dt:.2f} s"


def test_that_a_huge_or_non_finite_load_error_diverges_at_once():
    assert LoadErrorWatch().update(1.0, LOAD_ERR_MAX_M + 0.1).startswith("diverged: load error 5.10 m > 5 m")
    assert LoadErrorWatch().update(2.0, math.nan) == "diverged: non-finite state at t=2.00 s"
    w = LoadErrorWatch()
    w.update(0.0, 1.0)
    w.reset()
    assert w.update(LOAD_ERR_HOLD_S, 1.0) is None  # reset: a new excursion starts
