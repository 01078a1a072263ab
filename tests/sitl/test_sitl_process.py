"""Issue #13 item 4: `companion sitl` as a process among processes.

* Ctrl-C in a terminal (SIGINT to the whole foreground process group) lands the vehicle first,
  then stops the bridge (the bridge runs in its own process group, so the terminal's SIGINT
  reaches only the companion); the summary prints for the interrupted flight (no traceback).
* ports already taken: exit 6 ("sim-bridge did not start") with one line naming the port.
* SIGKILL of `companion sitl` takes the bridge with it (slungload_core.proc: PR_SET_PDEATHSIG
  and the stdin watchdog), freeing its ports.

Short flights (a hover, paper-lab, ``--speed 3``) to keep the suite's time: ~25 s in all.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.truthlog import read_truth

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

VENV_BIN = Path(sys.executable).parent
SPEED = "3"


def _cmd(out: Path, mav: int, zen: int, *args: str) -> list[str]:
    return [str(VENV_BIN / "companion"), "sitl", "--no-plots", "--speed", SPEED, "--trajectory", "hover",
            "--duration", "8", "--out", str(out), "--mavlink-port", str(mav), "--zenoh-port", str(zen), *args]


class _Sitl:
    """`companion sitl` in its own process group (as a shell runs a foreground job), its
    stderr read line by line in a thread."""

    def __init__(self, cmd: list[str]) -> None:
        self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  process_group=0, restore_signals=True)
        self.err: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            self.err.append(line)

    def wait_for(self, pattern: str, timeout_s: float) -> None:
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(rx.search(x) for x in list(self.err)):
                return
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        self.p.kill()
        pytest.fail(f"no {pattern!r} on stderr within {timeout_s} s (exit {self.p.poll()}):\n{''.join(self.err)[-3000:]}")

    def finish(self, timeout_s: float) -> tuple[int, str, str]:
        out, _ = self.p.communicate(timeout=timeout_s)
        self._t.join(5)
        return self.p.returncode, out, "".join(self.err)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (not yet reaped by anyone) counts as gone
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _free(port: int, kind: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def test_ctrl_c_lands_the_vehicle_then_stops_the_bridge_and_prints_the_summary(tmp_path):
    out = tmp_path / "out"
    run = _Sitl(_cmd(out, 16200, 7700))
    run.wait_for(r"\btrack: ", 60)
    time.sleep(0.5)
    os.killpg(run.p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground group
    code, stdout, stderr = run.finish(90)
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr[-4000:]
    assert code == 1, (code, stdout, stderr[-3000:])  # README "Exit codes": 1 the mission ended otherwise
    m = json.loads((out / "metrics.json").read_text())
    assert "interrupted" in m["exit"], m["exit"]
    assert re.search(r"^exit\s+.*interrupted", stdout, re.M), stdout  # the summary of the aborted flight
    assert m["bridge_exit_code"] == 0, m  # the bridge stopped when asked, after the landing
    _, truth = read_truth(out / "truth" / "truth0.csv")
    assert float(np.min(truth["p_Q_d"])) < -0.5  # it was flying
    armed = np.asarray(truth["armed"], bool)
    assert not armed[-1] and float(truth["p_Q_d"][-1]) > -0.10, (armed[-1], truth["p_Q_d"][-1])
    # disarmed on the ground for a while before the truth ends (the bridge stopped after the landing)
    t_disarm = float(np.asarray(truth["t"])[np.flatnonzero(armed)[-1]])
    assert float(truth["t"][-1]) - t_disarm > 0.0
    log = (out / "bridge.log").read_text()
    assert "armed=False" in log, log[-2000:]


def test_ports_in_use_are_exit_6_with_one_line_naming_them(tmp_path):
    mav, zen = 16210, 7710
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)  # the bridge's zenoh listen port
    tcp.bind(("127.0.0.1", zen))
    tcp.listen()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the bridge's own MAVLink port: --mavlink-port + 40
    udp.bind(("127.0.0.1", mav + 40))
    try:
        p = subprocess.run(_cmd(tmp_path / "out", mav, zen), capture_output=True, text=True, timeout=60)
    finally:
        tcp.close()
        udp.close()
    assert p.returncode == 6, (p.returncode, p.stdout, p.stderr[-3000:])  # README "Exit codes": 6
    assert "Traceback" not in p.stderr
    exits = [ln for ln in p.stdout.splitlines() if ln.startswith("exit")]
    assert len(exits) == 1 and "sim-bridge did not start" in exits[0], p.stdout
    assert f"tcp 127.0.0.1:{zen}" in exits[0] and f"udp 127.0.0.1:{mav + 40}" in exits[0], exits[0]
    assert len(p.stdout.splitlines()) == 2, p.stdout  # exit and wall: nothing of the bridge's log under it
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["code"] == 6 and "\n" not in m["exit"], m["exit"]


def test_sigkill_of_companion_sitl_takes_the_bridge_with_it(tmp_path):
    out = tmp_path / "out"
    mav, zen = 16220, 7720
    run = _Sitl(_cmd(out, mav, zen))
    run.wait_for(r"\bpreflight: ", 60)  # the flight app runs against the bridge (arming needs no luck under load)
    bridge_pid = int((out / "bridge.pid").read_text())
    assert _alive(bridge_pid)
    run.p.kill()  # SIGKILL: no handler, no finally
    run.finish(10)
    t0 = time.monotonic()
    while _alive(bridge_pid) and time.monotonic() - t0 < 3.0:
        time.sleep(0.05)
    gone_s = time.monotonic() - t0
    if _alive(bridge_pid):
        os.kill(bridge_pid, signal.SIGKILL)  # do not leave it behind for the next test
        pytest.fail("the bridge outlived companion sitl by more than 3 s")
    print(f"bridge gone {gone_s:.2f} s after the SIGKILL")  # pytest -rP
    assert _free(zen, socket.SOCK_STREAM) and _free(mav + 40, socket.SOCK_DGRAM)


def test_the_summary_of_a_flight_without_ground_truth_in_its_track_prints(capsys):
    """An aborted flight (the bridge gone as the track began): truth_metrics' ``load_rmse_m``
    is None, which the text summary multiplied by 100 (a TypeError after the flight)."""
    from slungload_tools.cli import _print_sitl

    _print_sitl({"exit": "sim-bridge exited with code 0 mid-flight", "load_rmse_m": None,
                 "note": "no ground truth inside the track phase", "window_start_s": 20.0, "wall_s": 4.2,
                 "timing": {"compute_s": {"p50": None, "p99": None}, "arrival_to_send_s": {}}})
    out = capsys.readouterr().out.splitlines()
    assert out[0].split(None, 1) == ["exit", "sim-bridge exited with code 0 mid-flight"]
    assert "load RMSE            none: no ground truth inside the track phase" in out
    assert "control step         p50 ? ms  p99 ? ms" in out and out[-1] == "wall                 4.2 s"


_CHILD = ("import sys, time\n"
          "from slungload_core import proc\n"
          "mode = sys.argv[1]\n"
          "if mode == 'pipe':\n"
          "    import os\n"
          "    proc.watch_stdin(lambda: os._exit(3))\n"
          "else:\n"
          "    proc.die_with_parent(expected_ppid=int(sys.argv[2]))\n"
          "print('armed', flush=True)\n"
          "time.sleep(60)\n")


def test_each_mechanism_alone_ends_the_child():
    """slungload_core.proc's two mechanisms one at a time: the stdin pipe's EOF (any OS, any
    death of the parent) and PR_SET_PDEATHSIG (Linux; and a parent already gone at the call)."""
    root = Path(__file__).resolve().parents[2]
    # the pipe: the parent closes its end (as the kernel does when the parent dies)
    c = subprocess.Popen([sys.executable, "-c", _CHILD, "pipe"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True, cwd=root)
    assert c.stdout is not None and c.stdin is not None and c.stdout.readline().strip() == "armed"
    c.stdin.close()
    assert c.wait(5) == 3
    # PR_SET_PDEATHSIG: a middle process starts the child, then is SIGKILLed; stdin is /dev/null here
    mid = ("import subprocess, sys, os\n"
           f"c = subprocess.Popen([sys.executable, '-c', {_CHILD!r}, 'pdeath', str(os.getpid())], "
           "stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)\n"
           "assert c.stdout.readline().strip() == 'armed'\n"
           "print(c.pid, flush=True)\n"
           "import time; time.sleep(60)\n")
    m = subprocess.Popen([sys.executable, "-c", mid], stdout=subprocess.PIPE, text=True, cwd=root)
    assert m.stdout is not None
    child = int(m.stdout.readline())
    m.kill()
    m.wait(5)
    t0 = time.monotonic()
    while _alive(child) and time.monotonic() - t0 < 3.0:
        time.sleep(0.02)
    if _alive(child):
        os.kill(child, signal.SIGKILL)
        pytest.fail("PR_SET_PDEATHSIG did not end the child of a killed parent")
