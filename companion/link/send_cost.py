"""What one SET_ATTITUDE_TARGET costs to send: pack (+ sign) + ``sendto`` on a loopback UDP
socket, timed per setpoint (issue #10 item 3; results in BENCHMARKS.md).

Run: ``python -m companion.link.send_cost [--old FRAME_PY] [--n 20000] [--gap-ms 0] [--json]``.

Paths timed, each plain and signed (32-byte key, link id 3), in interleaved batches so that
they share the machine's state:

- ``pymavlink``: `companion.link.transport.pack_setpoint` (pymavlink's encode, pack and
  signing; the link's own send path) then ``socket.sendto``.
- ``frame.py`` (only with ``--old``): the hand-written `SetpointPacker` that issue #10
  removed, loaded from a file for the comparison, e.g.
  ``git show 528dacd:companion/link/frame.py > /tmp/frame_old.py``.

Per send: ``pack`` [us] (the packing and signing alone) and ``send`` [us] (pack + sendto, the
setpoint's whole cost on the caller's thread), median and p99. ``--gap-ms`` sleeps between
sends (the 100 Hz loop idles ~9 ms between frames; caches are cold when it wakes), otherwise
the loop is hot. The receiver is drained between batches (not timed); every received frame
is decoded by pymavlink, with its signature checked for the signed paths, and the counts are
reported (``received``, ``bad_signatures``) so that a path that sends garbage cannot look
fast. Not a test: numbers vary with the machine and its load.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import platform
import socket
import statistics
import time
from dataclasses import asdict, dataclass
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.transport import pack_setpoint

KEY = bytes(range(32))
TIMESTAMP0 = 123_456_789              # signing timestamp [10 us since 2015]; any start will do
SETPOINT: dict[str, Any] = dict(target=(1, 1), type_mask=128, wx=0.12, wy=-0.34, wz=0.056, thrust=0.55)


@dataclass(frozen=True, slots=True)
class SendCost:
    """One path's figures: ``n`` sends, pack / pack + sendto median and p99 [us], and what
    the receiver decoded (``received`` frames of ``expected`` with ``bad_signatures``)."""
    path: str
    signed: bool
    n: int
    gap_ms: float
    pack_p50_us: float
    pack_p99_us: float
    send_p50_us: float
    send_p99_us: float
    received: int
    bad_signatures: int


def _mav(signed: bool) -> mav2.MAVLink:
    m = mav2.MAVLink(None, srcSystem=7, srcComponent=191)
    if signed:
        m.signing.secret_key, m.signing.sign_outgoing = KEY, True
        m.signing.link_id, m.signing.timestamp = 3, TIMESTAMP0
    return m


def _pymavlink_packer(signed: bool) -> Callable[[int], bytes]:
    mav, sp = _mav(signed), SETPOINT
    target, mask, wx, wy, wz, u = (sp["target"], sp["type_mask"], sp["wx"], sp["wy"], sp["wz"],
                                   sp["thrust"])

    def pack(ms: int) -> bytes:
        return pack_setpoint(mav, ms, target, mask, wx, wy, wz, u)
    return pack


def _frame_py_packer(module, signed: bool) -> Callable[[int], bytes]:
    packer, sp = module.SetpointPacker(_mav(signed)), SETPOINT
    (ts, tc), mask, wx, wy, wz, u = (sp["target"], sp["type_mask"], sp["wx"], sp["wy"],
                                     sp["wz"], sp["thrust"])

    def pack(ms: int) -> bytes:
        return packer.pack(ms, ts, tc, mask, wx, wy, wz, u)
    return pack


def load_frame_py(path: str):
    """The old `companion/link/frame.py` as a module, from a file outside the package."""
    spec = importlib.util.spec_from_file_location("frame_py_old", path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"--old: expected a Python file, got {path!r}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Receiver:
    """A loopback UDP socket that counts and checks what arrives (pymavlink decode)."""

    def __init__(self, signed: bool) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.addr = self.sock.getsockname()
        self.mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        if signed:
            self.mav.signing.secret_key = KEY
        self.received = 0

    def drain(self) -> None:
        while True:
            try:
                data = self.sock.recv(2048)
            except BlockingIOError:
                return
            for m in self.mav.parse_buffer(data) or ():
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    self.received += 1

    def close(self) -> None:
        self.sock.close()


def _percentile(xs: list[int], p: float) -> float:
    s = sorted(xs)
    return float(s[min(len(s) - 1, int(round(p / 100.0 * (len(s) - 1))))])


def measure(n: int = 20000, *, old_frame_py: str | None = None, gap_ms: float = 0.0,
            batch: int = 250) -> list[SendCost]:
    """Time ``n`` sends per path (module docstring), interleaved in batches of ``batch``."""
    paths: list[tuple[str, bool, Callable[[int], bytes]]] = []
    old = load_frame_py(old_frame_py) if old_frame_py else None
    for signed in (False, True):
        if old is not None:
            paths.append(("frame.py", signed, _frame_py_packer(old, signed)))
        paths.append(("pymavlink", signed, _pymavlink_packer(signed)))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rxs = [_Receiver(signed) for _, signed, _ in paths]
    pack_ns: list[list[int]] = [[] for _ in paths]
    send_ns: list[list[int]] = [[] for _ in paths]
    clock, gap_s, ms = time.perf_counter_ns, gap_ms * 1e-3, 1000
    for k, (_, _, pack) in enumerate(paths):             # warm up, not recorded
        for _ in range(200):
            tx.sendto(pack(0), rxs[k].addr)
        rxs[k].drain()
        rxs[k].received = 0
    done = 0
    while done < n:
        m = min(batch, n - done)
        for k, (_, _, pack) in enumerate(paths):
            addr, pk, sd = rxs[k].addr, pack_ns[k], send_ns[k]
            for _ in range(m):
                if gap_s:
                    time.sleep(gap_s)
                ms += 10
                t0 = clock()
                buf = pack(ms)
                t1 = clock()
                tx.sendto(buf, addr)
                t2 = clock()
                pk.append(t1 - t0)
                sd.append(t2 - t0)
            rxs[k].drain()
        done += m
    tx.close()
    out = []
    for k, (name, signed, _) in enumerate(paths):
        rx = rxs[k]
        rx.drain()
        out.append(SendCost(
            path=name, signed=signed, n=len(send_ns[k]), gap_ms=gap_ms,
            pack_p50_us=statistics.median(pack_ns[k]) / 1e3,
            pack_p99_us=_percentile(pack_ns[k], 99) / 1e3,
            send_p50_us=statistics.median(send_ns[k]) / 1e3,
            send_p99_us=_percentile(send_ns[k], 99) / 1e3,
            received=rx.received, bad_signatures=rx.mav.signing.badsig_count))
        rx.close()
    return out


def _table(rows: list[SendCost], budget_ms: float = 10.0) -> str:
    lines = ["| path | signed | sends | pack p50 / p99 [us] | pack + sendto p50 / p99 [us] "
             f"| p99 share of {budget_ms:g} ms | received / bad sig |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        share = r.send_p99_us / (budget_ms * 1e3) * 100.0
        lines.append(f"| {r.path} | {'yes' if r.signed else 'no'} | {r.n} | "
                     f"{r.pack_p50_us:.2f} / {r.pack_p99_us:.2f} | "
                     f"{r.send_p50_us:.2f} / {r.send_p99_us:.2f} | {share:.3f} % | "
                     f"{r.received} / {r.bad_signatures} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m companion.link.send_cost",
                                 description="SET_ATTITUDE_TARGET send cost (module docstring)")
    ap.add_argument("--old", metavar="FRAME_PY", help="the removed frame.py, for the comparison")
    ap.add_argument("--n", type=int, default=20000, help="sends per path (default 20000)")
    ap.add_argument("--gap-ms", type=float, default=0.0, help="sleep between sends [ms]")
    ap.add_argument("--json", action="store_true", help="JSON instead of a Markdown table")
    a = ap.parse_args(argv)
    if a.n < 1:
        ap.error(f"--n: expected >= 1, got {a.n}")
    rows = measure(a.n, old_frame_py=a.old, gap_ms=a.gap_ms)
    if a.json:
        print(json.dumps({"python": platform.python_version(), "gc": gc.isenabled(),
                          "rows": [asdict(r) for r in rows]}, indent=1))
    else:
        print(f"Python {platform.python_version()}, gap {a.gap_ms:g} ms")
        print(_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
