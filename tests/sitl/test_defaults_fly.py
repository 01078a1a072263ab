"""Issue #9 item 5: what a new user tries first flies. A plain `sim-bridge run --start landed`
and a plain `companion track --trajectory circle --duration 26` -- no overlays, no profile, the
default ports, run from a folder outside the repository -- take off, fly the circle, land and
disarm, and the companion says `completed` (before: `landed early: cable slack for 3 s`).
Real time (the companion on its own clock, as in an arena): about 50 s. 26 s of circle, as the
SITL missions fly it (tests/sitl/test_companion_sitl.py DUR): the RMS window (t >= 20 s of
the track, DESIGN.md) and 6 s of it; the 30 s flown before cost 4 s more of real time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.runtime.flightlog_read import read_log
from sim_bridge.truthlog import read_truth
from tests.sitl._harness import stop_process_group

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

VENV_BIN = Path(sys.executable).parent
DURATION = 26.0  # [s] of circle (module docstring)


def test_plain_bridge_and_plain_companion_track_complete_the_circle(tmp_path):
    bridge = subprocess.Popen(
        [str(VENV_BIN / "sim-bridge"), "run", "--start", "landed", "--truth-dir", str(tmp_path / "truth"),
         "--duration", "200"],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        p = subprocess.run([str(VENV_BIN / "companion"), "track", "--trajectory", "circle", "--duration", f"{DURATION:g}",
                            "--log", str(tmp_path / "flight.mcap")],
                           cwd=tmp_path, capture_output=True, text=True, timeout=150)
    finally:
        stop_process_group(bridge)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "exit: completed" in p.stderr
    _, tr = read_truth(tmp_path / "truth" / "truth0.csv")
    airborne = -tr["p_L_d"] > 0.5  # the load well off the ground (the circle flies it at 1 m)
    assert np.count_nonzero(airborne) * 0.01 >= DURATION  # truth rows at 100 Hz: the whole track aloft
    assert tr["armed"][-1] == 0 and tr["p_Q_d"][-1] > -0.10  # landed and disarmed
    ctl = read_log(tmp_path / "flight.mcap")["/control"]
    track = np.array([ph == "track" for ph in ctl["phase"]])
    t = np.array(ctl["t"])[track]
    e = np.linalg.norm(np.array(ctl["e_x"])[track], axis=1)
    assert t[-1] - t[0] >= DURATION - 1.0
    assert float(np.sqrt(np.mean(e[t >= t[0] + 20.0] ** 2))) <= 0.03  # the circle's window and bar
