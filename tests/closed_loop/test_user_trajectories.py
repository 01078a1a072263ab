"""The user trajectory kinds of issue #11 flown closed loop in-process on the paper-lab profile:
the waypoint square (configs/trajectory/square.toml) and the CSV example (csv.toml + path.csv)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.runtime.trajectory_config import trajectory_from_config
from slungload_core.config import load_config, profile_path, trajectory_path


@pytest.mark.slow
@pytest.mark.parametrize("trajectory", ("square", "csv"))
def test_that_paper_lab_flies_the_user_trajectories_within_1_5_cm(flight, trajectory):
    res = flight("paper-lab", trajectory)
    m = res.metrics
    cfg = load_config([profile_path("paper-lab"), trajectory_path(trajectory)])
    traj = trajectory_from_config(cfg)
    assert m["exit"] == "completed"
    assert m["duration_s"] == pytest.approx(cfg.trajectory.duration, abs=0.02)  # the whole plan and the hold
    assert m["window_start_s"] == 10.0
    assert m["load_rmse_m"] <= 0.015
    assert m["thrust_saturation_fraction"] == 0.0
    # the logged reference is the plan's: at the plan's rest points and knots, same position
    t = np.asarray(res.log["t"])
    for tk in traj.rest_times + traj.knot_times:
        i = int(np.argmin(np.abs(t - tk)))
        np.testing.assert_allclose(res.log["p_L_ref"][i], traj.sample(float(t[i])).p_ned_derivs[0], atol=1e-9)
    if trajectory == "square":  # the load passes every corner within 3 cm
        for row in cfg.trajectory.waypoints:
            gap = np.min(np.linalg.norm(np.asarray(res.log["p_L"]) - np.asarray(row[:3]), axis=1))
            assert gap <= 0.03, (row, gap)
