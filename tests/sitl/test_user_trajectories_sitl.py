"""Issue #11: the user trajectory kinds through a real `sim-bridge` process (`companion sitl`,
paper-lab profile): the waypoint square and the CSV example, from the ground, scored against
the bridge's ground truth.  Ports: MAVLink 14888, 14890; zenoh 7524, 7525 (this file only)."""

from __future__ import annotations

import pytest

from tests.sitl.test_companion_sitl import landed_and_disarmed, sitl

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

BAR = 0.015  # [m] load RMSE, paper-lab (issue #11)
INDEX = {"square": 44, "csv": 45}  # sitl() port indices: MAVLink 14800 + 2 i, zenoh 7480 + i


@pytest.mark.parametrize("traj", ["square", "csv"])
def test_that_the_user_trajectories_fly_through_sitl_within_1_5_cm(tmp_path, traj):
    m, p = sitl(tmp_path, INDEX[traj], "--trajectory", traj, "--profile", "paper-lab")
    print(f"sitl {traj}: load RMSE {m['load_rmse_m'] * 100:.2f} cm, max {m.get('load_max_err_m', float('nan')) * 100:.2f} cm, "
          f"exit {m['exit']}")  # pytest -rP
    assert m["exit"] == "completed", (m["exit"], p.stderr[-3000:])
    assert m["trajectory"] == ("waypoints" if traj == "square" else "csv")
    assert m["load_rmse_m"] <= BAR, m["load_rmse_m"]
    landed_and_disarmed(m)
