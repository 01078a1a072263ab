"""MAVProxy, a separate process driven through its stdin, against both personalities:
mode changes, arming (and a refused arming), takeoff and landing, asserted on the
vehicle's own state and its physical response.

MAVProxy 1.8.75 reads no stdin with --non-interactive (that flag only skips the shell),
so it runs without it, with a pipe as stdin. Its `mode <NAME>` command is broken for PX4
in this version (pymavlink's px4_map tuple reaches command_long_send: "required argument
is not a float"), so PX4 modes are set with `long DO_SET_MODE <base> <main> <sub>`, the
same COMMAND_LONG QGroundControl sends.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

import pytest

from tests.sitl._harness import SimVehicle, wait_for

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(120)]
MAVPROXY = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


class MavProxy:
    """mavproxy.py on udpin:127.0.0.1:(14540 + index); `cmd` writes a line to its stdin."""

    def __init__(self, index: int, tmp_path) -> None:
        if not os.path.exists(MAVPROXY):
            pytest.skip("MAVProxy not installed (pip install MAVProxy, the test extra)")
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{14540 + index}",
             "--no-state", f"--state-basedir={tmp_path}",
             "--default-modules=link,mode,arm,param,cmdlong"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=tmp_path, start_new_session=True, bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def cmd(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def saw(self, fragment: str, timeout_s: float) -> bool:
        return wait_for(lambda: any(fragment in s for s in self.lines), timeout_s)

    def close(self) -> None:
        """EOF on stdin ends MAVProxy's input loop; SIGKILL the process group after 3 s."""
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)
        except (ProcessLookupError, OSError):
            pass
        self._reader.join(timeout=2)


@pytest.fixture
def session(request, tmp_path):
    personality, index = request.param
    v = SimVehicle(personality, index=index).start()
    mp = MavProxy(index, tmp_path)
    try:
        assert mp.saw(f"online system {index + 1}", 20.0), "\n".join(mp.lines)
        yield v, mp
    finally:
        mp.close()
        v.stop()


@pytest.mark.parametrize("session", [("ardupilot", 23)], indirect=True)
def test_that_mavproxy_changes_modes_arms_takes_off_and_lands_ardupilot(session):
    v, mp = session
    assert v.ap.mode_name == "STABILIZE"
    mp.cmd("mode LAND")
    assert wait_for(lambda: v.ap.mode_name == "LAND", 5.0)
    mp.cmd("arm throttle")
    assert mp.saw("AP: Arm: Mode not armable", 5.0)
    assert not v.ap.armed
    mp.cmd("mode GUIDED_NOGPS")
    assert wait_for(lambda: v.ap.custom_mode == 20, 5.0)
    mp.cmd("mode ALT_HOLD")
    assert wait_for(lambda: v.ap.custom_mode == 2, 5.0)
    mp.cmd("mode GUIDED")
    assert wait_for(lambda: v.ap.mode_name == "GUIDED", 5.0)
    assert mp.saw("GUIDED>", 3.0)                 # MAVProxy's prompt follows the heartbeat
    mp.cmd("arm throttle")
    assert wait_for(lambda: v.ap.armed, 5.0)
    assert mp.saw("AP: Arming motors", 3.0)
    assert v.altitude == 0.0                      # armed in GUIDED without a target: idle
    mp.cmd("takeoff 1.5")
    assert wait_for(lambda: v.altitude > 1.3, 8.0), v.altitude
    assert wait_for(lambda: abs(v.altitude - 1.5) < 0.1 and v.ap.mode.behaviour == "external", 5.0)
    mp.cmd("mode LAND")
    assert wait_for(lambda: not v.ap.armed, 15.0)
    assert v.altitude == 0.0 and v.ap.mode_name == "LAND"
    assert mp.saw("AP: Disarming motors", 3.0)


@pytest.mark.parametrize("session", [("px4", 24)], indirect=True)
def test_that_mavproxy_changes_modes_arms_takes_off_and_lands_px4(session):
    v, mp = session
    assert v.ap.mode_name == "AUTO.LOITER"
    mp.cmd("long DO_SET_MODE 1 6 0")              # OFFBOARD without setpoints: refused
    assert mp.saw("AP: Switching to Offboard is currently not available", 5.0)
    assert mp.saw("DO_SET_MODE: TEMPORARILY_REJECTED", 3.0)
    mp.cmd("long DO_SET_MODE 1 1 0")              # MANUAL needs an RC: refused
    assert mp.saw("AP: Switching to Manual is currently not available", 5.0)
    mp.cmd("long DO_SET_MODE 1 3 0")              # POSCTL
    assert wait_for(lambda: v.ap.custom_mode == 3 << 16, 5.0)
    assert mp.saw("POSCTL>", 3.0)
    mp.cmd("param set MIS_TAKEOFF_ALT 1.2")
    assert wait_for(lambda: v.ap.params.get("MIS_TAKEOFF_ALT") == pytest.approx(1.2), 5.0)
    mp.cmd("arm throttle")
    assert wait_for(lambda: v.ap.armed, 5.0)
    assert mp.saw("AP: Armed by external command", 3.0)
    mp.cmd("long DO_SET_MODE 1 4 2")              # AUTO.TAKEOFF
    assert wait_for(lambda: v.altitude > 1.0, 8.0), v.altitude
    assert wait_for(lambda: v.ap.mode_name == "AUTO.LOITER", 5.0)
    assert abs(v.altitude - 1.2) < 0.15
    mp.cmd("disarm")                              # in the air: refused
    assert mp.saw("AP: Disarming denied: not landed", 5.0)
    assert v.ap.armed
    mp.cmd("long NAV_LAND")
    assert wait_for(lambda: v.ap.mode_name == "AUTO.LAND", 5.0)
    assert wait_for(lambda: not v.ap.armed, 15.0)
    assert v.altitude == 0.0
    assert mp.saw("AP: Disarmed by landing", 3.0)
