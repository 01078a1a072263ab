"""Mocap timing of a real-time `sim-bridge run`, seen by an independent zenoh subscriber.

    python -m slungload_tools.mocap_timing [DURATION_S]      # default 60; prints one JSON object

Starts the bridge (ideal profile, own ports), subscribes to ``mocap/quad/pose`` for DURATION_S,
and reports the arrival rate, period jitter (|period − 10 ms|: p50, p99, max) and the drift of
the capture stamps against the subscriber's monotonic clock. Figures go to BENCHMARKS.md.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from companion.mocap.zenoh_source import ZenohMocapSource

REPO = str(Path(__file__).resolve().parents[1])


def main(dur: float = 60.0) -> dict:
    p = subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "run", "--duration", str(dur + 5), "--mavlink-bind-base", "14900", "--mavlink-remote-base", "14860", "--zenoh-listen", "tcp/127.0.0.1:7499", "--profile", "ideal"], cwd=REPO, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(2.0)
    src = ZenohMocapSource.open(connect=("tcp/127.0.0.1:7499",), namespace="mocap")
    arr, stamps = [], []
    t_end = time.monotonic() + dur
    while time.monotonic() < t_end:
        s = src.get(timeout=0.5)
        if s is not None and s.body == "quad":
            arr.append(s.t_arrival); stamps.append(s.stamp_s)
    src.close()
    os.killpg(p.pid, signal.SIGINT); p.wait(timeout=10)
    t_arr, t_stamp = np.array(arr), np.array(stamps)
    per = np.diff(t_arr)
    jit = np.abs(per - 0.01)
    drift = ((t_stamp[-1]-t_stamp[0]) - (t_arr[-1]-t_arr[0])) / (t_arr[-1]-t_arr[0])
    out = {"frames": len(t_arr), "rate_hz": (len(t_arr)-1)/(t_arr[-1]-t_arr[0]), "period_p50_ms": float(np.median(per)*1e3),
      "jitter_p50_ms": float(np.median(jit)*1e3), "jitter_p99_ms": float(np.percentile(jit,99)*1e3), "jitter_max_ms": float(jit.max()*1e3),
      "drift_pct": float(drift*100), "stamp_gaps": int(np.sum(np.diff(t_stamp) > 0.015))}
    return out


if __name__ == "__main__":
    print(json.dumps(main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)))
