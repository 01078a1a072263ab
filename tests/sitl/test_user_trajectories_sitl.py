"""Issue #11: a user trajectory through a real `sim-bridge` process (`companion sitl`,
paper-lab profile): the CSV example, from the ground, scored against the bridge's ground truth.
Ports: MAVLink 14890; zenoh 7525 (this file only).

Only the CSV kind flies here (suite time: one 20 s flight less). The waypoint square flew
too, and proved nothing the CSV flight and the in-process flights do not: what a SITL flight
adds (the trajectory built from the config files in both processes, mocap over zenoh, the
link, the bridge's truth) does not depend on the kind -- both kinds are the same
`trajectory_from_config` -> `Trajectory.sample` path, and the CSV kind is the one that also
reads a file named relative to its config; the square's own accuracy on paper-lab (1.5 cm, and
every corner within 3 cm) is asserted in-process by tests/closed_loop/test_user_trajectories.py.
`companion sitl --trajectory square --profile paper-lab` still flies it on demand."""

from __future__ import annotations

import pytest

from tests.sitl.test_companion_sitl import landed_and_disarmed, sitl

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

BAR = 0.015  # [m] load RMSE, paper-lab (issue #11)
INDEX = {"csv": 45}  # sitl() port indices: MAVLink 14800 + 2 i, zenoh 7480 + i


@pytest.mark.parametrize("traj", ["csv"])
def test_that_the_user_trajectories_fly_through_sitl_within_1_5_cm(tmp_path, traj):
    m, p = sitl(tmp_path, INDEX[traj], "--trajectory", traj, "--profile", "paper-lab")
    print(f"sitl {traj}: load RMSE {m['load_rmse_m'] * 100:.2f} cm, max {m.get('load_max_err_m', float('nan')) * 100:.2f} cm, "
          f"exit {m['exit']}")  # pytest -rP
    assert m["exit"] == "completed", (m["exit"], p.stderr[-3000:])
    assert m["trajectory"] == ("waypoints" if traj == "square" else "csv")
    assert m["load_rmse_m"] <= BAR, m["load_rmse_m"]
    landed_and_disarmed(m)
