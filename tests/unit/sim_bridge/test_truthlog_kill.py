"""The truth CSV survives a killed bridge (issue #13 item 5): after SIGKILL of a real `sim-bridge
run`, every line of truth0.csv and truth0.events.csv is complete (whole lines are written, the
header at once), and the readers (read_truth, read_events: what `companion sitl` uses) return
every complete row and skip a cut last line, wherever the cut falls, without an exception."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.truthlog import COLUMNS, TruthLog, read_events, read_truth

ROOT = Path(__file__).resolve().parents[3]


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _complete_lines(text: str) -> list[str]:
    return text.split("\n")[:-1]  # the piece after the last newline is not a complete line


@pytest.mark.sitl
@pytest.mark.timeout(60)
def test_that_a_killed_bridge_leaves_whole_truth_lines_and_the_readers_take_every_complete_row(tmp_path):
    bind, remote, zenoh = _free_ports(3)
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", "--truth-dir", str(tmp_path), "--speed", "10",
           "--mavlink-bind-base", str(bind), "--mavlink-remote-base", str(remote),
           "--zenoh-listen", f"tcp/127.0.0.1:{zenoh}", "--fault", "gust=0.3,-0.2,0.05@1:3"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    path = tmp_path / "truth0.csv"
    try:
        deadline = time.monotonic() + 30.0
        seen = 0
        while seen < 300 and time.monotonic() < deadline and proc.poll() is None:  # >= 3 s simulated
            time.sleep(0.05)
            seen = path.read_text().count("\n") - 2 if path.exists() else 0
        assert seen >= 300, (seen, proc.poll())
        time.sleep(0.033)  # somewhere between two flushes (every 1 s simulated = 0.1 s here)
        on_disk = path.read_text().count("\n") - 2
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    text = path.read_text()
    # whole lines only: the buffered text file wrote 8 KiB blocks, which end mid-line
    assert text.endswith("\n"), repr(text[-80:])
    lines = _complete_lines(text)
    assert lines[0].startswith("# {") and lines[1] == ",".join(COLUMNS)
    rows = lines[2:]
    assert len(rows) >= on_disk >= 300
    assert all(len(r.split(",")) == len(COLUMNS) for r in rows)
    meta, cols = read_truth(path)
    assert meta["cable_length"] > 0 and cols["t"].size == len(rows)
    assert np.all(np.diff(cols["t"]) > 0)
    events = read_events(path)
    assert [k for _, k, _ in events][:2] == ["clock", "mode"]
    # a kill during a write cuts the last line anywhere: cut a copy of the header and the last 4
    # rows at every byte of its last two (and the events file's tail likewise): the complete rows
    # are read, the cut one dropped
    cut = tmp_path / "cut" / "truth0.csv"
    cut.parent.mkdir()
    data = "".join(line + "\n" for line in lines[:2] + rows[-4:]).encode()
    start = len(data) - len(rows[-1]) - len(rows[-2]) - 2
    ev_data = path.with_suffix(".events.csv").read_bytes()
    for n in range(start, len(data) + 1):
        cut.write_bytes(data[:n])
        cut.with_suffix(".events.csv").write_bytes(ev_data[:len(ev_data) - (len(data) - n) % min(300, len(ev_data))])
        complete = len(_complete_lines(data[:n].decode())) - 2
        _, got = read_truth(cut)
        assert got["t"].size == complete, n
        for name in ("t", "f_ext_d", "mode"):
            assert got[name].tolist() == cols[name][len(rows) - 4:len(rows) - 4 + complete].tolist(), (n, name)
        read_events(cut)


def test_that_the_header_is_on_disk_as_soon_as_the_log_is_open_and_an_empty_file_is_a_clear_error(tmp_path):
    log = TruthLog(tmp_path / "truth0.csv", meta={"cable_length": 0.5})
    meta, cols = read_truth(tmp_path / "truth0.csv")  # before any flush: a killed bridge leaves this
    assert meta == {"cable_length": 0.5} and cols["t"].size == 0 and set(cols) == set(COLUMNS)
    assert read_events(tmp_path / "truth0.csv") == []
    log.close()
    (tmp_path / "empty.csv").write_bytes(b"")
    with pytest.raises(ValueError, match="empty.csv: not a truth log"):
        read_truth(tmp_path / "empty.csv")
