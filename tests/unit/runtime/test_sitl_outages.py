"""`companion sitl`'s outage metrics (DESIGN.md §9 ``outages``, ``rmse_excluded``): the windows in
track time, the RMS metrics without them, the track's end when it was cut short, and the coasts
counted as carrying the load (slungload_tools.sitl)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.trajectory import make_trajectory
from slungload_tools.sitl import OUTAGE_SETTLE_S, carry_windows, outage_windows, track_cut, truth_metrics

TRACK_T0 = 11.5  # [s] companion clock


def test_that_outages_and_their_exclusions_are_reported_in_track_time():
    out, excl = outage_windows([[24.99, 25.5], [30.0, None]], TRACK_T0)
    assert out == [[13.49, 14.0], [18.5, 18.5]]
    assert excl == [[13.49, 14.0 + OUTAGE_SETTLE_S], [18.5, 18.5 + OUTAGE_SETTLE_S]]
    assert OUTAGE_SETTLE_S == 2.0  # the acceptance's [fault start, fault end + 2 s]


def truth_on(traj, err, t_end=30.0, dt=0.01):
    """A truth log whose load is ``err(t)`` [m, north] off the trajectory (track time = bridge time
    − TRACK_T0), the vehicle hanging 0.5 m above it."""
    t = np.arange(TRACK_T0, TRACK_T0 + t_end, dt)
    p = np.array([traj.sample(x - TRACK_T0).p_ned_derivs[0] for x in t])
    p[:, 0] += [err(x - TRACK_T0) for x in t]
    tr = {"t": t, "p_L_n": p[:, 0], "p_L_e": p[:, 1], "p_L_d": p[:, 2],
          "p_Q_n": p[:, 0], "p_Q_e": p[:, 1], "p_Q_d": p[:, 2] - 0.5}
    tr.update(q_w=np.ones(len(t)), q_x=np.zeros(len(t)), q_y=np.zeros(len(t)), q_z=np.zeros(len(t)))
    return tr


def test_that_the_rms_metrics_leave_the_excluded_windows_out():
    traj = make_trajectory("circle", duration=30.0, blend_time=4.0)
    err = lambda t: 0.10 if 22.0 <= t < 24.0 else 0.005  # noqa: E731 - 10 cm during an outage in the window
    tr = truth_on(traj, err)
    kw = dict(t_map_offset=0.0, track_t0=TRACK_T0, track_t1=TRACK_T0 + 30.0, kind="circle", cable_length=0.5,
              control=None)
    plain = truth_metrics(tr, traj, **kw)
    m = truth_metrics(tr, traj, excluded=[[22.0, 24.5]], **kw)
    assert plain["load_rmse_m"] > 0.04 and "load_rmse_track_m" not in plain
    assert m["load_rmse_m"] == pytest.approx(0.005, abs=1e-4)
    assert m["load_max_err_m"] == pytest.approx(0.005, abs=1e-4)
    assert m["load_rmse_with_outages_m"] == pytest.approx(plain["load_rmse_m"])
    assert m["load_rmse_track_m"] == pytest.approx(0.005, abs=1e-4)  # t >= 0 minus the window
    # an outage before the window (t >= 20 s): the window is clean, the track RMSE leaves it out too
    tr2 = truth_on(traj, lambda t: 0.10 if 13.0 <= t < 14.0 else 0.005)
    m2 = truth_metrics(tr2, traj, excluded=[[13.0, 16.0]], **kw)
    assert m2["load_rmse_m"] == pytest.approx(0.005, abs=1e-4) and m2["load_rmse_track_m"] == pytest.approx(0.005,
                                                                                                          abs=1e-4)
    assert truth_metrics(tr2, traj, **kw)["load_rmse_m"] == pytest.approx(0.005, abs=1e-4)


EVENTS = [(9.0, "phase", "handover -> goto_start"), (11.5, "phase", "goto_start -> track"),
          (25.1, "phase", "track -> coast"), (25.5, "phase", "coast -> reacquire"),
          (25.6, "phase", "reacquire -> track"), (30.0, "phase", "track -> brake"),
          (33.0, "phase", "brake -> lower_vehicle")]


def test_that_a_coast_is_still_the_track_and_still_carries_the_load():
    assert track_cut(EVENTS, 11.5) == 30.0  # the track ended at the brake, not at the coast
    assert track_cut(EVENTS[:2] + [(25.1, "phase", "track -> coast"), (25.8, "phase", "coast -> mocap_lost")],
                     11.5) == 25.8
    assert carry_windows(EVENTS, 40.0) == [(9.0, 30.0)]  # ground contact judged through the coast
