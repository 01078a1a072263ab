"""Ground-truth log of a SITL flight, so a flight's true error can be computed afterwards.

A CSV file per vehicle, one row per logged plant state (100 Hz by default), written as the
flight goes and flushed every second and on close, so an interrupted or killed bridge loses at
most the last second. A header line starting with ``#`` records the true disturbance and the
vehicle parameters; events (mode changes, failsafes, faults, cable jerks) go to a second file
``<stem>.events.csv``. ``read_truth(path)`` loads it back as numpy arrays.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

COLUMNS = (
    "t", "p_Q_n", "p_Q_e", "p_Q_d", "v_Q_n", "v_Q_e", "v_Q_d", "q_w", "q_x", "q_y", "q_z",
    "w_x", "w_y", "w_z", "p_L_n", "p_L_e", "p_L_d", "v_L_n", "v_L_e", "v_L_d", "tension_n", "taut",
    "thrust_n", "armed", "mode", "f_ext_n", "f_ext_e", "f_ext_d",
)


class TruthLog:
    def __init__(self, path: Path, *, meta: dict, flush_every_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("w", encoding="utf-8")
        self._ev = self.path.with_suffix(".events.csv").open("w", encoding="utf-8")
        self._f.write("# " + json.dumps(meta) + "\n" + ",".join(COLUMNS) + "\n")
        self._ev.write("t,kind,detail\n")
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
        self._f.write(",".join(f"{v:.9g}" for v in vals) + f",{int(s.cable_taut)},{thrust_n:.6g},{int(armed)},{mode},"
                      f"{fx:.6g},{fy:.6g},{fz:.6g}\n")
        self.rows += 1
        if t - self._last_flush >= self._flush_every:
            self.flush()
            self._last_flush = t

    def event(self, t: float, kind: str, detail: str = "") -> None:
        self._ev.write(f"{t:.6f},{kind},{json.dumps(detail)}\n")

    def flush(self) -> None:
        self._f.flush()
        self._ev.flush()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()
            self._ev.close()


def read_truth(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, columns) of a truth log; ``mode`` stays a string array."""
    path = Path(path)
    with path.open(encoding="utf-8") as f:
        meta = json.loads(f.readline()[2:])
        header = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        vals = [r[i] for r in rows if len(r) == len(header)]
        cols[name] = np.array(vals) if name == "mode" else np.array(vals, dtype=float)
    return meta, cols


def read_events(path: Path) -> list[tuple[float, str, str]]:
    """(t [s], kind, detail) rows of the events file of the truth log at ``path``."""
    ev = Path(path).with_suffix(".events.csv")
    with ev.open(encoding="utf-8") as f:
        rows = [line.rstrip("\n").split(",", 2) for line in f.readlines()[1:]]
    return [(float(r[0]), r[1], json.loads(r[2])) for r in rows if len(r) == 3]
