"""Ground-truth log of a SITL flight, so a flight's true error can be computed afterwards.

A CSV file per vehicle, one row per logged plant state (100 Hz by default), written as the
flight goes and flushed every second (simulated) and on close, so an interrupted or killed bridge
loses at most the last second. A header line starting with ``#`` records the true disturbance and
the vehicle parameters; events (mode changes, failsafes, faults, cable jerks) go to a second file
``<stem>.events.csv``. ``read_truth(path)`` loads it back as numpy arrays.

Killed bridge. The header lines are on disk as soon as the log is open, and rows and events go to
the files as whole lines, one ``os.write`` per flush (no buffered text file that writes a block
ending mid-line), so a bridge killed between flushes leaves complete lines only. A kill during a
flush's write can cut its last line: ``read_truth`` and ``read_events`` read the lines that end
with a newline and drop a cut last one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

COLUMNS = (
    "t", "p_Q_n", "p_Q_e", "p_Q_d", "v_Q_n", "v_Q_e", "v_Q_d", "q_w", "q_x", "q_y", "q_z",
    "w_x", "w_y", "w_z", "p_L_n", "p_L_e", "p_L_d", "v_L_n", "v_L_e", "v_L_d", "tension_n", "taut",
    "thrust_n", "armed", "mode", "f_ext_n", "f_ext_e", "f_ext_d",
)


class TruthLog:
    def __init__(self, path: Path, *, meta: dict, flush_every_s: float = 1.0) -> None:
        """``path``: the CSV (parents created, an existing file replaced); ``meta``: the header's
        JSON object; ``flush_every_s``: rows go to the file every this many simulated seconds."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
        self._fd = os.open(self.path, flags, 0o644)
        self._ev_fd = os.open(self.path.with_suffix(".events.csv"), flags, 0o644)
        self._rows: list[str] = []
        self._events: list[str] = []
        self._closed = False
        _write_all(self._fd, ("# " + json.dumps(meta) + "\n" + ",".join(COLUMNS) + "\n").encode())
        _write_all(self._ev_fd, b"t,kind,detail\n")
        self._flush_every = flush_every_s
        self._last_flush = 0.0
        self.rows = 0

    def write(self, t: float, state, thrust_n: float, armed: bool, mode: str,
              f_ext_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """One row: the plant state, thrust [N], arming, mode and the external (gust) force
        on the quad's CoM [N, NED]."""
        s = state
        vals = [t, *s.p_Q_ned.tolist(), *s.v_Q_ned.tolist(), *s.quat_wxyz.tolist(), *s.omega_frd.tolist(),
                *s.p_L_ned.tolist(), *s.v_L_ned.tolist(), s.tension_n]
        fx, fy, fz = f_ext_ned
        self._rows.append(",".join(f"{v:.9g}" for v in vals) + f",{int(s.cable_taut)},{thrust_n:.6g},{int(armed)},"
                          f"{mode},{fx:.6g},{fy:.6g},{fz:.6g}\n")
        self.rows += 1
        if t - self._last_flush >= self._flush_every:
            self.flush()
            self._last_flush = t

    def event(self, t: float, kind: str, detail: str = "") -> None:
        self._events.append(f"{t:.6f},{kind},{json.dumps(detail)}\n")

    def flush(self) -> None:
        """Write the rows and events queued since the last flush, as whole lines."""
        if self._closed:
            return
        if self._rows:
            _write_all(self._fd, "".join(self._rows).encode())
            self._rows.clear()
        if self._events:
            _write_all(self._ev_fd, "".join(self._events).encode())
            self._events.clear()

    def close(self) -> None:
        if not self._closed:
            self.flush()
            self._closed = True
            os.close(self._fd)
            os.close(self._ev_fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:  # a short write continues where it stopped
        view = view[os.write(fd, view):]


def _lines(path: Path) -> list[str]:
    """The file's complete lines (ending with a newline), without it: a cut last line is dropped."""
    return path.read_text(encoding="utf-8").split("\n")[:-1]


def read_truth(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, columns) of a truth log; ``mode`` stays a string array. Reads the complete lines
    (a log cut by a killed bridge: every row but a cut last one).

    Raises:
        ValueError: not a truth log (empty, or no ``# {meta}`` and column header lines).
    """
    path = Path(path)
    lines = _lines(path)
    if len(lines) < 2 or not lines[0].startswith("# {"):
        raise ValueError(f"{path}: not a truth log (expected a '# {{...}}' line and the column names; "
                         f"got {len(lines)} complete line(s))")
    meta = json.loads(lines[0][2:])
    header = lines[1].strip().split(",")
    rows = [line.split(",") for line in lines[2:] if line.strip()]
    rows = [r for r in rows if len(r) == len(header)]
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        vals = [r[i] for r in rows]
        cols[name] = np.array(vals) if name == "mode" else np.array(vals, dtype=float)
    return meta, cols


def read_events(path: Path) -> list[tuple[float, str, str]]:
    """(t [s], kind, detail) rows of the events file of the truth log at ``path`` (its complete
    lines, as ``read_truth``)."""
    rows = [line.split(",", 2) for line in _lines(Path(path).with_suffix(".events.csv"))[1:]]
    return [(float(r[0]), r[1], json.loads(r[2])) for r in rows if len(r) == 3]
