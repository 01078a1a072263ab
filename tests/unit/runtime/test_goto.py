"""`companion goto` (companion.runtime.goto, companion.cli_goto): the target in NED from either
frame, the targets refused before anything connects (and why, by name), and the exit code of a
goto: completed, or a hold without --hold ended by Ctrl-C after the load got there."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.cli import build_parser, main
from companion.runtime.goto import UNBOUNDED_HOLD_S, goto_exit_code, heading_rad, hold_trajectory, target_ned
from companion.runtime.mission import FlightDirector, MissionConfig, SafetyConfig
from slungload_core.config import load_config
from tests.unit.runtime.test_mission import MODEL, OFF, Run, ground, hanging, state

CFG = load_config([])


def test_that_an_enu_target_and_heading_become_ned():
    assert target_ned((0.3, 0.2, 0.9), "enu").tolist() == [0.2, 0.3, -0.9]
    assert target_ned((0.3, 0.2, -0.9), "ned").tolist() == [0.3, 0.2, -0.9]
    assert math.degrees(heading_rad(0.0, "enu")) == pytest.approx(90.0)  # ENU yaw 0 = east
    assert math.degrees(heading_rad(90.0, "enu")) == pytest.approx(0.0)  # ENU yaw 90 = north
    assert math.degrees(heading_rad(30.0, "ned")) == pytest.approx(30.0)


def test_that_the_hold_is_a_still_point_for_hold_seconds_or_unbounded():
    tr = hold_trajectory(CFG, (0.3, 0.2, -0.9), hold_s=3.0)
    assert tr.duration == 3.0 and tr.kind == "goto"
    for t in (0.0, 1.7, 50.0):
        j = tr.sample(t)
        assert j.t == t and j.p_ned_derivs[0].tolist() == [0.3, 0.2, -0.9]
        assert not np.any(j.p_ned_derivs[1:]) and not np.any(j.yaw_derivs[1:])
    assert hold_trajectory(CFG, (0.0, 0.0, -1.0)).duration == UNBOUNDED_HOLD_S
    with pytest.raises(ValueError, match=r"--hold: expected a finite number > 0 s, got 0.0"):
        hold_trajectory(CFG, (0.0, 0.0, -1.0), hold_s=0.0)


@pytest.mark.parametrize("xyz, frame, words", [
    ((0.0, 0.0, 1.0), "ned", ("below the ground", "'goto 0 0 -1' is 1 m up; or --frame enu")),
    ((0.0, 0.0, -0.05), "ned", ("within 0.1 m of it (world.ground_z_ned = 0 m)",)),
    ((3.5, 0.0, -1.0), "ned", ("load at x = 3.50 m NED is outside the geofence (safety.fence_max_ned[0] = 3 m)",)),
    ((0.0, 0.0, -2.8), "ned", ("vehicle above it at z = -3.30 m NED is outside the geofence "
                               "(safety.fence_min_ned[2] = -3 m)",)),
    ((0.0, -3.2, 1.0), "enu", ("target (0, -3.2, 1) ENU: load at x = -3.20 m NED", "fence_min_ned[0]")),
])
def test_that_a_target_outside_the_fence_or_below_the_ground_is_refused_by_name(xyz, frame, words):
    with pytest.raises(ValueError) as exc:
        hold_trajectory(CFG, xyz, frame=frame)
    for w in words:
        assert w in str(exc.value), str(exc.value)
    if frame == "ned" and xyz[2] < 0:
        assert "--frame enu" not in str(exc.value)  # the sign hint only for z > 0


def test_that_the_command_refuses_an_outside_target_with_exit_4_before_connecting(capsys):
    assert main(["goto", "0", "5", "-1", "--url", "udpin:127.0.0.1:9"]) == 4
    err = capsys.readouterr().err
    assert "goto refused: target (0, 5, -1) NED: load at y = 5.00 m NED is outside the geofence" in err
    assert "waiting for the vehicle" not in err


def test_that_negative_coordinates_parse_and_the_options_have_their_defaults():
    a = build_parser().parse_args(["goto", "0.3", "-0.2", "-0.9"])
    assert (a.x, a.y, a.z, a.frame, a.yaw, a.hold) == (0.3, -0.2, -0.9, "ned", 0.0, None)
    a = build_parser().parse_args(["goto", "1", "2", "3", "--frame", "enu", "--hold", "4", "--yaw", "-30",
                                   "--link", "mavsdk", "--url", "udpin://127.0.0.1:14550", "--log", "x.mcap"])
    assert (a.frame, a.hold, a.yaw, a.link, a.url, a.log) == ("enu", 4.0, -30.0, "mavsdk", "udpin://127.0.0.1:14550",
                                                             "x.mcap")


REACHED = [(10.0, "track_start", "goto for 1000000.0 s"), (30.0, "land_request", "interrupted")]
NOT_REACHED = [(3.0, "land_request", "interrupted")]


@pytest.mark.parametrize("exit_reason, code, events, hold, expected", [
    ("completed", 0, REACHED, 3.0, 0),
    ("completed", 0, REACHED, None, 0),
    ("landed early: interrupted", 1, REACHED, None, 0),  # Ctrl-C: the normal end of a goto
    ("landed early: terminated", 1, REACHED, None, 0),
    ("landed early: interrupted", 1, NOT_REACHED, None, 1),  # stopped before the load got there
    ("landed early: interrupted", 1, REACHED, 3.0, 1),  # --hold given: Ctrl-C cut it short
    ("crashed: load left the geofence at [3.20, 0.00, -1.00] m NED at t=12.00 s", 1, REACHED, None, 1),
    ("landed early: cable slack for 3 s", 1, REACHED, None, 1),
    ("plan refused: t = 0.00 s: ...", 4, None, None, 4),
    ("no vehicle: timeout", 3, None, None, 3),
])
def test_that_only_completed_or_an_interrupted_unbounded_hold_exits_0(exit_reason, code, events, hold, expected):
    assert goto_exit_code(exit_reason, code, events, hold_s=hold) == expected


def _director_on_a_hold(hold_s: float | None):
    r = Run()
    r.d = FlightDirector(MODEL, hold_trajectory(CFG, (0.3, 0.2, -0.9), hold_s=hold_s), MissionConfig(), SafetyConfig())
    return r


def _at_ref(r):
    p_L = r.d.load_plan.traj.sample(r.t).p_ned_derivs[0]
    return state(r.t, p_L - np.array([0.0, 0.0, 0.5]), p_L)


def test_that_ctrl_c_in_an_unbounded_hold_moves_the_load_back_and_lowers_it_at_once():
    """The land request enters goto_land with the hold still the reference; the move above the
    take-off spot is planned at once (the hold is at rest), not after the hold's 1e6 s."""
    r = _director_on_a_hold(None)
    r.until("arming", ground, OFF)
    r.until("takeoff", ground, OFF)
    r.until("handover", lambda t: hanging(t))
    r.until("track", lambda t: _at_ref(r), limit=60.0)
    for _ in range(100):
        r.step(_at_ref(r))
    assert r.d.phase == "track"
    np.testing.assert_allclose(_at_ref(r).p_L_ned, [0.3, 0.2, -0.9], atol=1e-12)
    t_req = r.t
    r.d.request_land(r.t, "interrupted")
    assert r.d.phase == "goto_land"
    r.step(_at_ref(r))
    end = r.d.load_plan.traj.sample(r.d.load_plan.t_end).p_ned_derivs[0]
    np.testing.assert_allclose(end, [0.0, 0.0, -0.15], atol=1e-9)  # takeoff_lift_m above the take-off spot
    assert r.d.load_plan.t_end - t_req < 10.0  # the ~1.1 m move at move_speed, not the rest of the hold
    r.until("lower", lambda t: _at_ref(r), limit=t_req + 15.0)
    assert r.d.exit is None

