"""`companion sitl` judges the exit on the bridge's truth too: ground contact of either body
while the director carried the load (its CARRY_PHASES, from its events) is a crash, even when
the companion's mocap-based check saw nothing (slungload_tools.sitl.truth_verdict)."""

from __future__ import annotations

import numpy as np

from companion.runtime.exits import truth_ground_contact
from slungload_tools.sitl import carry_windows, truth_verdict

EVENTS = [
    (1.0, "phase", "preflight -> arming"), (3.0, "phase", "arming -> takeoff"),
    (8.0, "phase", "takeoff -> handover"), (9.0, "phase", "handover -> goto_start"),
    (11.0, "phase", "goto_start -> track"), (15.0, "land_request", "interrupted"),
    (31.0, "phase", "track -> goto_land"), (34.0, "phase", "goto_land -> lower"),
    (36.0, "phase", "lower -> release"),
]


def truth(load_z, quad_z=None, dt=0.01, t_end=40.0):
    t = np.arange(0.0, t_end, dt)
    zl = np.array([load_z(ti) for ti in t])
    zq = np.array([(quad_z or (lambda ti: load_z(ti) - 0.5))(ti) for ti in t])
    return {"t": t, "p_L_d": zl, "p_Q_d": zq}


def test_that_the_carry_windows_run_from_goto_start_to_the_lowering():
    assert carry_windows(EVENTS, 40.0) == [(9.0, 34.0)]
    assert carry_windows(EVENTS[:5], 20.0) == [(9.0, 20.0)]  # still tracking at the end
    slack = EVENTS[:5] + [(14.0, "phase", "track -> slack_hold"), (16.0, "phase", "slack_hold -> handover"),
                          (17.0, "phase", "handover -> goto_land"), (20.0, "phase", "goto_land -> lower")]
    assert carry_windows(slack, 30.0) == [(9.0, 14.0), (17.0, 20.0)]



def test_that_the_vehicle_link_lost_closes_the_carry_window_until_it_is_back():
    """With the link lost the vehicle's own failsafe flies it: the truth does not judge that
    stretch as the companion's crash (the director reports it after its vehicle_failsafe exit)."""
    lost = EVENTS[:5] + [(19.0, "link_lost", ""), (22.0, "link_back", ""), (22.0, "phase", "track -> vehicle_failsafe")]
    assert carry_windows(lost, 40.0) == [(9.0, 19.0)]
    blip = EVENTS[:5] + [(19.0, "link_lost", ""), (19.5, "link_back", ""), (31.0, "phase", "track -> goto_land"),
                         (34.0, "phase", "goto_land -> lower")]
    assert carry_windows(blip, 40.0) == [(9.0, 19.0), (19.5, 34.0)]
    tr = truth(lambda t: 0.0 if t >= 21.0 else -0.8)  # set down by the vehicle's failsafe landing
    assert truth_verdict(tr, carry_windows(lost, 40.0), t_map_offset=0.0, ground_z_ned=0.0, landing_gear_m=0.05) is None


def test_that_the_load_on_the_ground_mid_track_is_a_crash_at_the_first_truth_sample():
    tr = truth(lambda t: 0.0 if 20.0 <= t <= 22.0 else -0.8)  # the ground holds it at z = 0
    v = truth_verdict(tr, carry_windows(EVENTS, 40.0), t_map_offset=0.0, ground_z_ned=0.0, landing_gear_m=0.05)
    assert v == "crashed: load touched the ground at t=20.00 s"


def test_that_the_load_resting_before_take_off_and_after_lowering_is_no_crash():
    tr = truth(lambda t: 0.0 if (t < 8.5 or t > 34.5) else -0.8)
    assert truth_verdict(tr, carry_windows(EVENTS, 40.0), t_map_offset=0.0, ground_z_ned=0.0,
                         landing_gear_m=0.05) is None


def test_that_the_vehicle_on_the_ground_and_a_shifted_clock_are_judged():
    tr = truth(lambda t: -0.2, quad_z=lambda t: -0.05 if 25.0 <= t else -0.7)  # landed at 25 s (bridge)
    v = truth_verdict(tr, carry_windows(EVENTS, 40.0), t_map_offset=2.0, ground_z_ned=0.0, landing_gear_m=0.05)
    assert v == "crashed: vehicle touched the ground at t=27.00 s"  # companion time = bridge + 2 s


def test_that_one_millimetre_above_the_ground_is_no_contact_and_the_earliest_body_wins():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert truth_ground_contact(t, np.full(4, -0.0011), np.full(4, -0.6), ground_z_ned=0.0, landing_gear_m=0.05,
                                t0=0.0, t1=3.0) is None
    v = truth_ground_contact(t, np.array([-0.5, -0.5, 0.0, 0.0]), np.array([-0.5, -0.05, -0.05, -0.05]),
                             ground_z_ned=0.0, landing_gear_m=0.05, t0=0.0, t1=3.0)
    assert v == "crashed: vehicle touched the ground at t=1.00 s"
