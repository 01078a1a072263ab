"""The top-level handler of every command line (issue #13 item 2): no traceback escapes.

``run_main(prog, fn)`` calls ``fn()`` and turns what escapes it into an exit code:

* ``KeyboardInterrupt`` (Ctrl-C outside a flight's own handler): ``<prog>: interrupted``, 130;
* ``SystemExit``: passes (argparse's 2, a command's explicit exit);
* any other exception: one line on stderr,
  ``<prog>: internal error: <Type>: <message> (crash report: <path>)``, and a crash report file
  (the traceback, argv, versions, the config files named on the command line, the working
  directory), exit ``EXIT_INTERNAL``.

An exception that ends a thread of the command (``threading.excepthook``, while ``fn`` runs)
is reported the same way, ``<prog>: internal error in thread <name>: ...``, and the command
goes on (its exit code is its own).

The report goes to ``crash_dir(out_dir)``: the command's ``--out`` folder when it has one (its
``crash/`` subfolder), else ``$XDG_STATE_HOME/slungload/crash/`` (default
``~/.local/state/slungload/crash/``); when that cannot be written, the system's temporary
folder. The line names the file that was written (or says that none could be).

Exit codes of the ``companion`` and ``sim-bridge`` commands (README "Exit codes"):

====  ==========================================================================
0     completed (and ``goto`` without ``--hold`` ended by Ctrl-C at the target)
1     the mission ended otherwise (the reason is printed); sim-bridge: a socket/session
2     config error (one line naming the key), a bad argument
3     no vehicle
4     preflight or plan refused
5     vehicle lost
6     sim-bridge did not start (e.g. its port in use: the line names it)
7     the live view's port is taken
70    internal error: a bug (EX_SOFTWARE of sysexits.h); see the crash report
130   interrupted (Ctrl-C) before a flight's own Ctrl-C handling (which lands)
====  ==========================================================================
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
import tempfile
import threading
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

EXIT_INTERNAL = 70  # sysexits.h EX_SOFTWARE: not used by any command for anything else
EXIT_INTERRUPTED = 130
_PACKAGES = ("slungload-companion", "numpy", "scipy", "numba", "pymavlink", "eclipse-zenoh", "mavsdk", "mcap",
             "foxglove-sdk")


def state_crash_dir() -> Path:
    """``$XDG_STATE_HOME/slungload/crash`` (XDG base directory spec; default ~/.local/state)."""
    base = os.environ.get("XDG_STATE_HOME") or ""
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".local" / "state"
    return root / "slungload" / "crash"


def crash_dir(out_dir: str | os.PathLike | None = None) -> Path:
    """Where a crash report goes: ``<out_dir>/crash`` with an output folder, else the state dir."""
    return Path(out_dir) / "crash" if out_dir else state_crash_dir()


def _versions() -> list[str]:
    from importlib import metadata

    rows = [f"python {sys.version.split()[0]} ({sys.executable})", f"platform {platform.platform()}"]
    for name in _PACKAGES:
        try:
            rows.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            pass
    return rows


def config_paths_of(argv: Sequence[str]) -> list[str]:
    """The files after ``--config`` (``--config F`` and ``--config=F``) in ``argv``."""
    out, it = [], iter(argv)
    for a in it:
        if a == "--config":
            out.append(next(it, ""))
        elif a.startswith("--config="):
            out.append(a.partition("=")[2])
    return out


def out_dir_of(argv: Sequence[str]) -> str | None:
    """The value of ``--out`` in ``argv`` (None without one)."""
    it = iter(argv)
    for a in it:
        if a == "--out":
            return next(it, None)
        if a.startswith("--out="):
            return a.partition("=")[2]
    return None


def report_text(exc: BaseException, *, prog: str, argv: Sequence[str]) -> str:
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    lines = [f"{prog}: internal error (a bug; please report it with this file)",
             f"time {_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')}",
             f"argv {[prog, *argv]!r}", f"cwd {os.getcwd()}", f"pid {os.getpid()}",
             "config files " + (", ".join(f"{p} ({'exists' if Path(p).exists() else 'missing'})"
                                          for p in config_paths_of(argv)) or "none"),
             *_versions(), "", tb]
    return "\n".join(lines)


def write_report(exc: BaseException, *, prog: str, argv: Sequence[str],
                 out_dir: str | os.PathLike | None = None) -> tuple[Path | None, str]:
    """Write the crash report; (its path, or None, and the reason when none could be written).
    Tries ``crash_dir(out_dir)``, the state dir, then the temporary folder."""
    text = report_text(exc, prog=prog, argv=argv)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    name = f"{prog}-{stamp}-{os.getpid()}.txt"
    why = ""
    dirs = [crash_dir(out_dir), state_crash_dir(), Path(tempfile.gettempdir()) / "slungload-crash"]
    for d in dict.fromkeys(dirs):
        try:
            d.mkdir(parents=True, exist_ok=True)
            path = d / name
            path.write_text(text, encoding="utf-8")
            return path, ""
        except OSError as e:
            why = f"{type(e).__name__}: {e}"
    return None, why


def one_line(exc: BaseException, limit: int = 300) -> str:
    """``<Type>: <message>`` on one line (newlines folded, long messages cut)."""
    msg = " | ".join(s.strip() for s in str(exc).splitlines() if s.strip())
    if len(msg) > limit:
        msg = msg[: limit - 3] + "..."
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def handle(exc: BaseException, *, prog: str, argv: Sequence[str], out_dir: str | os.PathLike | None = None,
           where_raised: str = "") -> int:
    """Report an unexpected exception (the one line and the file); returns ``EXIT_INTERNAL``.
    ``where_raised``: e.g. `` in thread NAME`` (after "internal error")."""
    try:
        path, why = write_report(exc, prog=prog, argv=argv, out_dir=out_dir)
        where = f"crash report: {path}" if path is not None else f"no crash report: {why}"
    except Exception as e:  # noqa: BLE001 - the handler itself must not raise
        where = f"no crash report: {type(e).__name__}: {e}"
    try:
        print(f"{prog}: internal error{where_raised}: {one_line(exc)} ({where})", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed: the exit code still says it
        pass
    return EXIT_INTERNAL


def run_main(prog: str, fn: Callable[[], int], argv: Sequence[str] | None = None, *,
             out_dir: str | os.PathLike | None = None) -> int:
    """``fn()``'s exit code; what escapes it as described in the module docstring. ``argv``
    (default sys.argv[1:]) goes into the report; ``out_dir`` (default: ``--out`` in argv)
    is where the report goes."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out = out_dir if out_dir is not None else out_dir_of(argv)

    def thread_hook(a: threading.ExceptHookArgs) -> None:
        if a.exc_type is SystemExit or a.exc_value is None:
            return
        name = a.thread.name if a.thread is not None else "?"
        handle(a.exc_value, prog=prog, argv=argv, out_dir=out, where_raised=f" in thread {name}")

    old_hook, threading.excepthook = threading.excepthook, thread_hook
    try:
        return fn()
    except KeyboardInterrupt:
        try:
            print(f"{prog}: interrupted", file=sys.stderr, flush=True)
        except (OSError, ValueError):
            pass
        return EXIT_INTERRUPTED
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001 - the point of the handler
        return handle(exc, prog=prog, argv=argv, out_dir=out)
    finally:
        threading.excepthook = old_hook
