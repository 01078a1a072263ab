"""The libmotioncapture reader, run as its own process (`source.MocapSource` starts it).

Why a process and not a thread: ``motioncapture.connect`` holds the GIL while it blocks (its
binding has no ``gil_scoped_release``; measured: VICON and OptiTrack connects to a host that
does not answer never return), which would freeze the whole bridge, its report lines and its
Ctrl-C; and a ``waitForNextFrame`` blocked on a dropped host cannot be abandoned from Python.
A process can be killed and started again.

Protocol (a `multiprocessing.connection.Connection` on the inherited pipe fd, pickled
tuples, child -> parent only):

    ("connected", t_mono)                       connect returned
    ("frame", t_mono, t_wall, bodies, names)    one mocap frame
    ("error", what, message)                    connect or waitForNextFrame raised; exits

``t_mono`` (time.monotonic, system-wide on Linux) and ``t_wall`` (time.time, epoch) [s] are
read right after waitForNextFrame returned: the receipt time (libmotioncapture gives no
capture time). ``bodies``: {wanted name: (px, py, pz, qw, qx, qy, qz) as the system gives them
(float32 -> float; its world frame, Hamilton w first) or None when the system does not report
the body this frame}. ``names``: the sorted names the system tracks, sent when they change
(else None).

SIGINT is ignored (a terminal's Ctrl-C goes to the parent, which kills the child); the child
dies with its parent (PR_SET_PDEATHSIG) and when the pipe breaks.
"""

from __future__ import annotations

import importlib
import json
import signal
import sys
import time
from multiprocessing.connection import Connection

from slungload_core.proc import die_with_parent


def run(conn: Connection, system: str, options: dict[str, str], wanted: list[str]) -> int:
    """Connect to ``system`` with libmotioncapture ``options`` and stream frames to ``conn``
    until an error (or the parent kills us). Returns the exit code."""
    try:
        motioncapture = importlib.import_module("motioncapture")
    except ImportError as exc:
        conn.send(("error", "import", f"{exc}; install it with: pip install 'slungload-companion[mocap]'"))
        return 2
    try:
        mc = motioncapture.connect(system, options)
    except Exception as exc:  # noqa: BLE001 - the binding raises RuntimeError and others; all mean "retry"
        conn.send(("error", "connect", f"{type(exc).__name__}: {exc}"))
        return 1
    conn.send(("connected", time.monotonic()))
    last_names: tuple[str, ...] | None = None
    wait, send, mono, wall = mc.waitForNextFrame, conn.send, time.monotonic, time.time
    while True:
        try:
            wait()
        except Exception as exc:  # noqa: BLE001 - as above
            send(("error", "waitForNextFrame", f"{type(exc).__name__}: {exc}"))
            return 1
        t_mono, t_wall = mono(), wall()
        rbs = mc.rigidBodies
        bodies: dict[str, tuple[float, ...] | None] = {}
        for n in wanted:
            rb = rbs.get(n)
            if rb is None:
                bodies[n] = None
            else:
                p, r = rb.position, rb.rotation
                bodies[n] = (float(p[0]), float(p[1]), float(p[2]), r.w, r.x, r.y, r.z)
        names = tuple(sorted(rbs))
        try:
            send(("frame", t_mono, t_wall, bodies, None if names == last_names else names))
        except (BrokenPipeError, OSError):
            return 0
        last_names = names


def main(argv: list[str]) -> int:
    """``python -m companion.mocap_bridge.worker FD JSON``: JSON = {"system", "options",
    "wanted"}; FD = the write end of the pipe to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(signal.SIGKILL)  # (not Linux: the broken pipe still ends us)
    fd, spec = int(argv[0]), json.loads(argv[1])
    conn = Connection(fd, readable=False)
    try:
        return run(conn, spec["system"], spec["options"], spec["wanted"])
    except (BrokenPipeError, OSError):
        return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
