"""The flight director's sequence and failsafes on synthetic states (pure logic, no I/O)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.control.types import VehicleModel
from companion.estimation.types import EstimatedState
from companion.runtime.flightlog_topics import encode_record
from companion.runtime.mission import FlightDirector, MissionConfig, SafetyConfig, VehicleView
from companion.runtime.mission_types import Action, Exit, Mode, Phase
from companion.trajectory import make_trajectory

MODEL = VehicleModel(m_Q=0.21, m_L=0.05, cable_length=0.5, inertia_diag=(2e-4, 2e-4, 3e-4))
DT = 0.01


def state(t, p_Q, p_L, v=(0.0, 0.0, 0.0)):
    p_Q, p_L = np.array(p_Q, float), np.array(p_L, float)
    d = p_L - p_Q
    n = float(np.linalg.norm(d))
    z = np.zeros(3)
    return EstimatedState(float(t), p_L, np.array(v, float), z, p_Q, np.array(v, float), z, np.eye(3), z, d / n,
                          z, z, n, abs(n - 0.5) <= 0.03)


def ground(t):
    return state(t, (0, 0, -0.05), (0, 0, 0.0))


def hanging(t, z_L=-0.15, x=0.0):
    return state(t, (x, 0, z_L - 0.5), (x, 0, z_L))


ON = VehicleView(link_alive=True, armed=True, offboard=True, mode="offboard")
OFF = VehicleView(link_alive=True, armed=False, offboard=False, mode="hold")


class Run:
    def __init__(self, kind="hover", duration=4.0, safety=SafetyConfig(), **mission):
        traj = make_trajectory(kind, duration=duration, blend_time=1.0, altitude=0.5)
        self.d = FlightDirector(MODEL, traj, MissionConfig(**mission), safety)
        self.t = 0.0
        self.actions = []

    def step(self, est, view=ON, age=0.005, ok=True):
        dem = self.d.step(self.t, est, view, age)
        if dem.action is not None:
            self.actions.append(dem.action)
            self.d.action_result(self.t, dem.action, ok, "" if ok else "DENIED")
        self.t = round(self.t + DT, 9)
        return dem

    def until(self, phase, est_fn, view=ON, limit=60.0):
        while self.d.phase != phase:
            assert self.t < limit, f"stuck in {self.d.phase} (wanted {phase})"
            self.step(est_fn(self.t), view)

    def to_track(self):
        self.until("arming", ground, OFF)
        self.until("takeoff", ground, OFF)
        self.until("handover", lambda t: hanging(t))
        self.until("track", lambda t: hanging(t))


def test_ground_start_streams_before_the_mode_switch_then_offboard_then_arm():
    r = Run()
    r.until("takeoff", ground, OFF)
    assert r.actions == ["offboard", "arm"]
    first_ok = min(t for t, k, _ in r.d.events if k == "action_ok")
    assert first_ok >= MissionConfig().stream_before_s
    dem = r.step(ground(r.t))
    assert dem.mode == "vehicle" and dem.mass_ff == pytest.approx(MODEL.m_Q, abs=1e-12)
    climb_to = dem.ref_vehicle.sample(1e3).p_ned_derivs[0]
    assert climb_to[2] == pytest.approx(0.0 - 0.5 - 0.15)  # ℓ + lift above the load's ground


def test_take_off_beside_the_load_climbs_to_a_point_over_the_load():
    """The last mission landed ``land_offset_m`` beside the load: the climb ends over the load,
    not over the vehicle (which lifted the load off swinging and dragged it along the ground)."""
    r = Run()
    beside = lambda t: state(t, (0.3, -0.1, -0.05), (0, 0, 0.0))  # noqa: E731
    r.until("takeoff", beside, OFF)
    dem = r.step(beside(r.t))
    plan = dem.ref_vehicle
    start, top = plan.sample(0.0).p_ned_derivs[0], plan.sample(1e3).p_ned_derivs[0]
    assert start[:2] == pytest.approx([0.3, -0.1], abs=1e-9)
    assert top == pytest.approx([0.0, 0.0, 0.0 - 0.5 - 0.15], abs=1e-9)


def test_feedforward_mass_ramps_to_the_total_mass_when_taut():
    r = Run()
    r.until("takeoff", ground, OFF)
    masses = [r.step(hanging(r.t, z_L=0.0)).mass_ff for _ in range(40)]
    assert masses[0] < MODEL.m_Q + 0.1 * MODEL.m_L
    assert masses[-1] == pytest.approx(MODEL.m_T)
    assert max(np.diff(masses)) <= MODEL.m_L * DT / 0.3 + 1e-12  # the ramp, not a step


def test_handover_blends_smoothly_and_track_follows():
    r = Run()
    r.until("arming", ground, OFF)
    r.until("takeoff", ground, OFF)
    r.until("handover", lambda t: hanging(t))
    blends = []
    while r.d.phase == "handover":
        dem = r.step(hanging(r.t))
        if dem.mode == "blend":
            blends.append(dem.blend)
    assert dem.mode == "slungload"
    assert blends[0] < 1e-9 and max(blends) > 0.99 and np.all(np.diff(blends) >= -1e-12)
    r.until("track", lambda t: hanging(t))
    assert r.d.track_t0 is not None


def test_full_mission_lands_and_disarms():
    r = Run()
    r.to_track()
    r.until("lower", lambda t: hanging(t))
    r.until("release", lambda t: state(t, (0, 0, -0.45), (0, 0, 0.0)))  # load resting, cable slack
    r.until("descend", lambda t: state(t, (0.3, 0, -0.3), (0, 0, 0.0)))
    r.until("touchdown", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)))
    r.until("done", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)))
    assert r.d.exit == "completed" and r.actions[-1] == "disarm"


@pytest.mark.parametrize("coast_s", [0.0, 0.6])
def test_mocap_lost_levels_then_autolands_after_land_after_s(coast_s):
    """A blackout in the track: coasted for safety.blackout_coast_s (0 = not at all, the path
    before issue #9 item 4), then level at hover thrust, the autopilot's LAND after land_after_s."""
    r = Run(duration=20.0, safety=SafetyConfig(blackout_coast_s=coast_s))
    r.to_track()
    t_lost = r.t
    old = hanging(r.t)
    dem = r.step(old, age=0.2)
    assert r.d.phase == "track"  # one late step: the loop may have been held up, not the mocap
    dem = r.step(old, age=0.21)
    if coast_s > 0:
        assert r.d.phase == "coast" and dem.mode == "slungload"
        while r.d.phase == "coast":
            r.step(None, age=0.2 + r.t - t_lost)
        assert 0.2 + r.t - t_lost == pytest.approx(coast_s + 2 * DT, abs=0.015)
        t_level = r.t - DT
    else:
        t_level = t_lost + DT
    assert r.d.phase == "mocap_lost"
    dem = r.step(None, age=0.2 + r.t - t_lost)
    assert dem.mode == "level" and dem.mass_ff == pytest.approx(MODEL.m_T)
    while r.d.phase == "mocap_lost":
        r.step(None, age=0.2 + r.t - t_lost)
    assert r.d.phase == "autoland" and r.t - t_level == pytest.approx(1.0 + DT, abs=0.015)  # confirm step
    assert r.actions[-1] == "autoland"
    r.step(None, view=OFF, age=5.0)
    assert r.d.exit.startswith("autoland")


def test_mocap_back_within_a_second_brakes_vehicle_only_then_lands():
    r = Run(duration=20.0, safety=SafetyConfig(blackout_coast_s=0.0))  # (coasted: test_mission_outage)
    r.to_track()
    for _ in range(30):
        r.step(None, age=0.3)
    dem = r.step(hanging(r.t))
    assert r.d.phase == "recover" and dem.mode == "level"
    while r.d.phase == "recover":
        dem = r.step(hanging(r.t))
    assert r.d.phase == "brake" and dem.mode == "vehicle" and dem.seed == "vehicle"
    ref = dem.ref_vehicle.sample(r.t)
    np.testing.assert_allclose(ref.p_ned_derivs[0], hanging(r.t).p_Q_ned)  # picks the vehicle up where it is
    assert dem.mass_ff == pytest.approx(MODEL.m_T)
    r.until("lower_vehicle", lambda t: hanging(t))
    assert r.t - min(t for t, k, _ in r.d.events if k == "mocap_back") >= MissionConfig().recover_settle_s - 1e-9


def test_slack_cable_in_track_goes_vehicle_only():
    r = Run(duration=20.0)
    r.to_track()

    def slack(t):  # 0.35 m apart: slack
        return state(t, (0, 0, -0.5), (0, 0, -0.15))

    n = 0
    while r.d.phase == "track":
        r.step(slack(r.t))
        n += 1
    assert r.d.phase == "slack_hold" and n * DT == pytest.approx(0.15, abs=0.02)
    assert r.step(slack(r.t)).mode == "vehicle"


def test_vehicle_leaving_offboard_is_reported_and_not_fought():
    r = Run(duration=20.0)
    r.to_track()
    dem = r.step(hanging(r.t), view=VehicleView(True, True, False, "land"))
    assert r.d.phase == "vehicle_failsafe" and dem.mode == "none"
    assert any(k == "vehicle_failsafe" for _, k, _ in r.d.events)
    r.step(hanging(r.t), view=OFF)
    assert r.d.exit.startswith("vehicle_failsafe")


def test_second_land_request_hands_over_to_the_autopilot():
    r = Run(duration=20.0)
    r.to_track()
    r.d.request_land(r.t, "interrupted")
    assert r.d.phase == "goto_land"
    r.d.request_land(r.t, "interrupted again")
    assert r.d.phase == "autoland"
    assert r.step(hanging(r.t)).action == "autoland"


def test_refused_arm_ends_the_mission_with_the_reason():
    """A refused OFFBOARD is asked again OFFBOARD_RETRIES times, each after another
    stream_before_s of idle setpoints, then ends the mission with the vehicle's reason."""
    from companion.runtime.mission import OFFBOARD_RETRIES

    r = Run()
    r.until("arming", ground, OFF)
    asked = []
    while r.d.exit is None:
        dem = r.step(ground(r.t), OFF, ok=False)
        if dem.action == "offboard":
            asked.append(r.t)
        assert r.t < 10
    assert r.d.exit.startswith("refused: offboard") and "DENIED" in r.d.exit
    assert len(asked) == 1 + OFFBOARD_RETRIES
    gaps = [b - a for a, b in zip(asked, asked[1:])]
    assert all(g >= r.d.cfg.stream_before_s - 1e-9 for g in gaps), gaps


def test_an_offboard_refused_once_is_asked_again_and_the_flight_goes_on():
    """The link's PX4 stream check resets on a gap (a host hiccup): one refusal is not the end."""
    r = Run()
    r.until("arming", ground, OFF)
    refused = 0
    while r.d.phase == "arming":
        dem = r.step(ground(r.t), OFF, ok=refused > 0)
        if dem.action == "offboard" and refused == 0:
            refused = 1
        assert r.t < 10
    assert r.d.exit is None and r.d.phase != "arming"
    assert any(e[1] == "offboard_retry" for e in r.d.events), r.d.events


def test_preflight_refuses_a_load_neither_resting_nor_hanging():
    r = Run()
    while r.d.exit is None:
        r.step(state(r.t, (0, 0, -1.0), (0, 0, -0.3)), OFF)  # 0.7 m: longer than the cable
        assert r.t < 10
    assert r.d.exit.startswith("preflight failed") and r.t == pytest.approx(5.0, abs=0.05)


def test_heading_never_steps_between_phases():
    """The circle turns its heading with the tangent (tens of radians over a flight): every
    phase must continue from the last reference heading, or the vehicle sees a yaw step."""
    r = Run(kind="circle", duration=12.0)
    yaws, last = [], None
    r.to_track()
    while r.d.phase in ("track", "goto_land"):  # the load where its reference is (no exit rule fires)
        p_L = r.d.load_plan.traj.sample(r.t).p_ned_derivs[0]
        dem = r.step(state(r.t, p_L - np.array([0.0, 0.0, 0.5]), p_L))
        if dem.ref_load is not None:
            y = float(dem.ref_load.sample(r.t).yaw_derivs[0])
            if last is not None:
                yaws.append(abs(y - last))
            last = y
    assert r.d.phase == "lower"
    assert max(yaws) < 1.7 * DT * 1.5  # never more than the circle's own turn rate allows


def test_slack_that_persists_lands_vehicle_only():
    r = Run(duration=20.0)
    r.to_track()

    def slack(t):
        return state(t, (0, 0, -0.5), (0, 0, -0.15))

    r.until("slack_hold", slack)
    r.until("descend", slack)
    assert any(k == "land_request" and "slack" in x for _, k, x in r.d.events)


def test_that_phases_modes_actions_and_exits_are_their_strings_in_json_and_comparisons():
    """The enums' values are the strings of the logs, the events and the JSON output."""
    assert {p.value for p in Phase} == {
        "preflight", "arming", "takeoff", "liftoff", "handover", "goto_start", "track", "goto_land", "lower", "release",
        "sidestep", "descend", "descend_direct", "touchdown", "slack_hold", "brake", "lower_vehicle", "coast",
        "coast_load", "reacquire", "mocap_lost", "recover", "vehicle_failsafe", "autoland", "done"}
    assert [m.value for m in Mode] == ["idle", "vehicle", "slungload", "blend", "level", "none"]
    assert [a.value for a in Action] == ["offboard", "arm", "disarm", "autoland"]
    assert json.dumps(Phase.TRACK) == '"track"' and json.dumps(Exit.COMPLETED) == '"completed"'
    r = Run()
    r.to_track()
    dem = r.step(hanging(r.t))
    assert json.dumps({"phase": dem.phase, "controller": dem.mode}) == '{"phase": "track", "controller": "slungload"}'
    assert encode_record({"phase": dem.phase, "action": Action.ARM}) == b'{"phase":"track","action":"arm"}'
    assert dem.phase == "track" and f"{dem.phase}" == str(dem.phase) == "track" and {"track": 1}[dem.phase] == 1
    assert ("handover -> goto_start" in [x for _, k, x in r.d.events if k == "phase"]) and r.actions == ["offboard", "arm"]
    r.until("lower", lambda t: hanging(t))
    r.until("release", lambda t: state(t, (0, 0, -0.45), (0, 0, 0.0)))
    r.until("done", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)))
    assert json.dumps({"exit": r.d.exit}) == '{"exit": "completed"}' and r.d.exit == "completed"


def test_that_every_phase_has_one_handler():
    assert set(Run().d.handlers) == set(Phase)
