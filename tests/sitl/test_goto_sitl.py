"""Issue #11 item 3: `companion goto` from the ground to a point and back down, through a real
`sim-bridge` process started landed (paper-lab profile) and the real `companion goto` process,
judged on the bridge's ground truth: the load gets to the point and is held there within 3 cm,
the vehicle lands and disarms, exit 0. A target outside the fence exits 4 before it connects,
and the vehicle is never armed for it. Real time (the companion on its own clock): about 35 s."""

from __future__ import annotations

import signal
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
MAV_BIND, MAV_REMOTE, ZENOH = 14900, 14910, 7530  # ports of this test only
TARGET = np.array([0.3, 0.2, -0.9])  # [m] NED: 0.9 m up
HOLD_S = 3.0


def _bridge(tmp_path: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [str(VENV_BIN / "sim-bridge"), "run", "--start", "landed", "--truth-dir", str(tmp_path / "truth"),
         "--duration", "200", "--zenoh-listen", f"tcp/127.0.0.1:{ZENOH}", "--mavlink-bind-base", str(MAV_BIND),
         "--mavlink-remote-base", str(MAV_REMOTE)],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=(tmp_path / "bridge.log").open("w"), start_new_session=True)


def _goto(tmp_path: Path, *args: str, timeout: float) -> subprocess.CompletedProcess:
    overlay = tmp_path / "mocap.toml"
    overlay.write_text(f'[mocap]\nconnect = "tcp/127.0.0.1:{ZENOH}"\n', encoding="utf-8")
    return subprocess.run([str(VENV_BIN / "companion"), "goto", *args, "--config", str(overlay),
                           "--url", f"udpin:127.0.0.1:{MAV_REMOTE}", "--log", str(tmp_path / "flight.mcap")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=timeout)


def test_goto_takes_off_holds_the_load_at_the_point_lands_and_a_target_outside_the_fence_is_refused(tmp_path):
    bridge = _bridge(tmp_path)
    try:
        refused = _goto(tmp_path, "0", "3.5", "-1", "--hold", "1", timeout=30)
        p = _goto(tmp_path, *(f"{v:g}" for v in TARGET), "--hold", f"{HOLD_S:g}", timeout=150)
    finally:
        stop_process_group(bridge)
    # the refused target: exit 4, named, before anything connected
    assert refused.returncode == 4, refused.stderr[-2000:]
    assert "goto refused: target (0, 3.5, -1) NED: load at y = 3.50 m NED is outside the geofence" in refused.stderr
    assert "waiting for the vehicle" not in refused.stderr

    assert p.returncode == 0, p.stderr[-3000:]
    assert "exit: completed" in p.stderr and "plan ok" in p.stderr
    _, tr = read_truth(tmp_path / "truth" / "truth0.csv")
    armed = np.asarray(tr["armed"], int)
    assert np.count_nonzero(np.diff(armed) == 1) == 1  # armed once: for the goto, never for the refusal
    assert armed[-1] == 0 and tr["p_Q_d"][-1] > -0.10  # landed and disarmed
    p_L = np.column_stack([tr["p_L_n"], tr["p_L_e"], tr["p_L_d"]])
    err = np.linalg.norm(p_L - TARGET, axis=1)
    assert float(np.min(err)) <= 0.01
    # the hold: the load within 3 cm of the point for (almost) the whole hold (truth rows at 100 Hz)
    assert np.count_nonzero(err <= 0.03) * 0.01 >= HOLD_S - 0.5

    # the flight log: the hold phase ("track") of HOLD_S, the load's error at its end <= 3 cm
    ctl = read_log(tmp_path / "flight.mcap")["/control"]
    hold = np.array([ph == "track" for ph in ctl["phase"]])
    t = np.asarray(ctl["t"], float)[hold]
    e = np.linalg.norm(np.asarray(ctl["e_x"], float)[hold], axis=1)
    assert t[-1] - t[0] == pytest.approx(HOLD_S, abs=0.1)
    assert float(np.max(e[t >= t[-1] - 1.0])) <= 0.03  # the final second of the hold


def test_goto_without_hold_holds_until_ctrl_c_then_lands_and_exits_0(tmp_path):
    """No --hold: the hold lasts until SIGINT; the landing that follows is the normal end of a
    goto (exit 0, the exit string still says it was interrupted)."""
    import threading
    import time

    overlay = tmp_path / "mocap.toml"
    overlay.write_text(f'[mocap]\nconnect = "tcp/127.0.0.1:{ZENOH}"\n', encoding="utf-8")
    bridge = _bridge(tmp_path)
    lines: list[str] = []
    try:
        proc = subprocess.Popen([str(VENV_BIN / "companion"), "goto", "-0.2", "0.1", "-0.8", "--config", str(overlay),
                                 "--url", f"udpin:127.0.0.1:{MAV_REMOTE}", "--log", str(tmp_path / "flight.mcap")],
                                cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
        reader.start()
        deadline = time.monotonic() + 60.0
        while not any(ln.rstrip().endswith(" track") for ln in lines):
            assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)[-3000:]
            time.sleep(0.05)
        time.sleep(2.0)  # held for a while
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
        reader.join(5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        stop_process_group(bridge)
    err = "".join(lines)
    assert code == 0, err[-3000:]
    assert "exit: landed early: interrupted (the normal end of a goto without --hold" in err
    assert "hold until Ctrl-C" in err
    _, tr = read_truth(tmp_path / "truth" / "truth0.csv")
    assert tr["armed"][-1] == 0 and tr["p_Q_d"][-1] > -0.10  # landed and disarmed
    p_L = np.column_stack([tr["p_L_n"], tr["p_L_e"], tr["p_L_d"]])
    assert np.count_nonzero(np.linalg.norm(p_L - np.array([-0.2, 0.1, -0.8]), axis=1) <= 0.03) * 0.01 >= 1.5
