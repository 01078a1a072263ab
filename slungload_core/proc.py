"""Child processes that die with their parent (issue #13 item 4).

Two mechanisms, because neither alone is enough:

* ``die_with_parent()``: Linux ``prctl(PR_SET_PDEATHSIG, sig)``, called in the child itself
  (not in a ``preexec_fn``: that runs between fork and exec in a possibly threaded parent).
  The kernel sends ``sig`` when the *thread* that forked the child exits, which for a parent
  that spawns from its main thread is the process's end; a child started from a worker thread
  would be signalled when that thread ends, so spawn from the main thread or rely on the pipe.
  The parent may already be gone before the child gets here: with ``expected_ppid`` (the
  parent's pid, passed down by the parent) the child then signals itself at once.
* ``watch_stdin(on_eof)``: a daemon thread reading the child's stdin, a pipe from the parent
  that the parent never writes; when the parent dies, in any way and on any OS, the kernel
  closes its end and the read returns EOF.

``CHILD_ENV`` is the environment marker a parent sets to ask for both (value: its pid);
``child_env()`` builds it, ``arm_from_env()`` is the child's side.
"""

from __future__ import annotations

import ctypes
import os
import signal
import stat
import sys
import threading
from collections.abc import Callable

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
CHILD_ENV = "SLUNGLOAD_PARENT_PID"


def die_with_parent(sig: int = signal.SIGKILL, expected_ppid: int | None = None) -> bool:
    """Ask the kernel for ``sig`` when the parent (thread) exits; True if it took (Linux).
    With ``expected_ppid``: a parent already gone (we were re-parented) raises ``sig`` now."""
    ok = False
    if sys.platform.startswith("linux"):
        try:
            ok = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
    if expected_ppid is not None and os.getppid() != expected_ppid:
        os.kill(os.getpid(), sig)
    return ok


def watch_stdin(on_eof: Callable[[], None]) -> threading.Thread | None:
    """Call ``on_eof()`` (from a daemon thread) when stdin, a pipe, reaches EOF or breaks;
    None (no thread) if stdin is not a pipe (a terminal, /dev/null)."""
    try:
        fd = sys.stdin.fileno() if sys.stdin is not None else 0
        if not stat.S_ISFIFO(os.fstat(fd).st_mode):
            return None
    except (OSError, ValueError):
        return None

    def run() -> None:
        try:
            while os.read(fd, 4096):
                pass  # the parent writes nothing; whatever comes is ignored
        except OSError:
            pass
        on_eof()

    t = threading.Thread(target=run, name="parent-watchdog", daemon=True)
    t.start()
    return t


def child_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default os.environ) plus the marker that asks a child to die with this process."""
    return {**(os.environ if env is None else env), CHILD_ENV: str(os.getpid())}


def arm_from_env(sig: int = signal.SIGTERM) -> bool:
    """The child's side of ``child_env``: if the marker is set (and names our parent), die with
    the parent (``sig`` by PR_SET_PDEATHSIG, and the same ``sig`` to ourselves when stdin, the
    parent's pipe, closes). The marker is removed, so our own children do not inherit it.
    True if armed. ``sig`` = SIGTERM lets a process with a SIGTERM handler stop cleanly."""
    raw = os.environ.pop(CHILD_ENV, None)
    if not raw:
        return False
    try:
        ppid = int(raw)
    except ValueError:
        return False
    die_with_parent(sig, expected_ppid=ppid)
    watch_stdin(lambda: os.kill(os.getpid(), sig))
    return True
