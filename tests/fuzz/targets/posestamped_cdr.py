"""Fuzz target "posestamped_cdr": mocap payloads through exactly the path a zenoh sample takes.

bytes -> a real zenoh put (one local session, no network) -> `ZenohMocapSource._on_sample`
(slungload_core.cdr `decode_pose_stamped` / `decode_named_pose_array`) -> `MocapInput.feed`
(`SampleValidator` -> `ClockSync` -> `FrameAssembler`). Three sources subscribe the session, one
per payload kind: ``ros2dds`` PoseStamped keys, ``rmw_zenoh`` PoseStamped keys (with an
rmw_zenoh attachment, ignored by the source; there is no attachment parser) and
``named_poses`` NamedPoseArray. Each input gets a fresh `MocapInput` with a track already
established (3 good captures of vehicle and load at (0, 0, 1) / (0, 0, 0.5) m ENU, 100 Hz),
so the jump, clock-sync and staleness checks see the fuzzed sample as a next capture.

Inputs (`strategy`): valid encodings from the project's own layout (`pose_stamped_layout`; the
NamedPoseArray layout of `encode_named_pose_array`, packed here without its finiteness checks)
of poses near the track and of hostile numbers (NaN, inf, 1e154..1.7e308, denormals, just
beyond the 1e4 m bound), any stamps (int32 seconds, nanoseconds >= 1e9), odd frame ids; byte
mutations of those (truncation, extension, bit flips, byte sets, a bad encapsulation header,
huge string lengths, padding bits); raw random bytes. Hypothesis draws a seed per input and
`gen_input` builds the input from it (see the strategy section for why).

Outcome: "accepted" if the validator accepted a sample of the payload (a NamedPoseArray: any
of its poses), else "rejected: <reason>" with the wire layer's reason (`MALFORMED_REASONS`) or
the validator's (`REJECT_REASONS`), or "rejected: empty" for a NamedPoseArray without poses.
A crash (raised from check): an exception escaping the path, a non-zero ``internal_errors`` or
``callback_errors``, a payload counted other than exactly once, an accepted non-finite state.
"""

from __future__ import annotations

import json
import math
import random
import struct
import threading

import zenoh
from hypothesis import strategies as st

from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.zenoh_source import PoseSample, ZenohMocapSource, rmw_zenoh_attachment, rmw_zenoh_key
from slungload_core.cdr import pose_stamped_layout

NAME = "posestamped_cdr"

OFFSET, LAT, RATE = 100.0, 0.002, 0.01      # [s] companion - mocap clock, latency, period
PREFIX = 3                                   # good captures before the fuzzed payload
T_NEXT = 1.0 + PREFIX * RATE                 # [s] mocap stamp of the next capture
BODIES = ("quad", "load", "ghost")
KINDS = ("ros2dds", "rmw_zenoh", "named")
HOSTILE = (math.nan, math.inf, -math.inf, 1e154, -1e200, 1.7e308, 5e-324, -5e-324, -0.0,
           1e4 + 1.0, -9999.0, 2.0, 1e-300, 2.0**31)
IDENT = (0.0, 0.0, 0.0, 1.0)


class _Source(ZenohMocapSource):
    """The real source; signals when zenoh's callback for one payload has returned."""

    def __init__(self, *a, **kw) -> None:
        self.done = threading.Event()
        super().__init__(*a, **kw)

    def _on_sample(self, sample) -> None:
        try:
            super()._on_sample(sample)
        finally:
            self.done.set()


class _State:
    session: zenoh.Session | None = None
    sources: dict[str, _Source] = {}
    pubs: dict[tuple[str, str], zenoh.Publisher] = {}
    mi: MocapInput | None = None
    t = 0.0


S = _State()
_CFG = MocapInputConfig()


def _clock() -> float:
    return S.t


def _feed(sample) -> None:
    mi = S.mi
    if mi is not None:
        mi.feed(sample)


def setup() -> None:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("connect/endpoints", "[]")
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("scouting/multicast/enabled", "false")
    S.session = zenoh.open(cfg)
    S.sources = {
        "ros2dds": _Source(S.session, callback=_feed, clock=_clock),
        "rmw_zenoh": _Source(S.session, callback=_feed, clock=_clock, key_style="rmw_zenoh"),
        "named": _Source(S.session, callback=_feed, clock=_clock, key_style="named_poses"),
    }
    S.pubs = {}
    for body in BODIES:
        S.pubs[("ros2dds", body)] = S.session.declare_publisher(f"mocap/{body}/pose")
        S.pubs[("rmw_zenoh", body)] = S.session.declare_publisher(
            rmw_zenoh_key(0, f"/mocap/{body}/pose"))
    S.pubs[("named", "")] = S.session.declare_publisher("mocap/poses")


def teardown() -> None:
    for src in S.sources.values():
        src.close()
    if S.session is not None:
        S.session.close()
    S.session, S.sources, S.pubs, S.mi = None, {}, {}, None


# ----------------------------------------------------------------------------- encoding
def pack_pose_stamped(sec: int, nsec: int, frame_id: str, p, q) -> bytes:
    """PoseStamped CDR in the project's layout (`pose_stamped_layout`), any numbers."""
    st_, fid = pose_stamped_layout(frame_id)
    return st_.pack(b"\x00\x01\x00\x00", sec, nsec, len(fid), fid, *p, *q)


def pack_named_pose_array(sec: int, nsec: int, frame_id: str, poses) -> bytes:
    """NamedPoseArray CDR, the layout of `encode_named_pose_array`, any numbers."""
    fid = frame_id.encode("utf-8", "surrogatepass") + b"\x00"
    out = bytearray(struct.pack("<4siII", b"\x00\x01\x00\x00", sec, nsec, len(fid)))
    out += fid
    out += b"\x00" * (-(len(out) - 4) % 4)
    out += struct.pack("<I", len(poses))
    for name, p, q in poses:
        nm = name.encode("utf-8", "surrogatepass") + b"\x00"
        out += struct.pack("<I", len(nm)) + nm
        out += b"\x00" * (-(len(out) - 4) % 8)
        out += struct.pack("<7d", *p, *q)
    return bytes(out)


def _stamp(s: float) -> tuple[int, int]:
    sec = math.floor(s)
    return sec, min(round((s - sec) * 1e9), 999_999_999)


# ----------------------------------------------------------------------------- strategy
# Hypothesis draws one integer per input and `gen_input` builds the structured input from it
# with `random.Random` (deterministic: the crash record's repr is the input itself, and
# gen_input(seed) rebuilds it). Hypothesis' own per-draw cost (about 1 ms per example on the
# CI machine even for one integer) would otherwise cap the run far below 300 inputs/s.
_TEXT = "world", "map", "odom", "w", "wörld", "\u2603" * 3, "a/b", " ", "\x7f", "x" * 255


def _num(r: random.Random, good: float, spread: float) -> float:
    u = r.random()
    if u < 0.7:
        return good + r.uniform(-spread, spread)
    if u < 0.85:
        return r.choice(HOSTILE)
    if u < 0.95:
        return struct.unpack("<d", r.randbytes(8))[0]          # any double, NaNs included
    return r.uniform(-1e6, 1e6)


def _gen_pose(r: random.Random, good: bool):
    if good:                                                   # very likely accepted
        p = (r.uniform(-0.02, 0.02), r.uniform(-0.02, 0.02), 1.0 + r.uniform(-0.02, 0.02))
        e = [r.uniform(-0.003, 0.003) for _ in range(3)]
        q = (e[0], e[1], e[2], 1.0 + r.uniform(-0.003, 0.003))
        return p, q
    p = (_num(r, 0.0, 0.1), _num(r, 0.0, 0.1), _num(r, 1.0, 0.1))
    if r.random() < 0.5:
        q = (_num(r, 0.0, 0.005), _num(r, 0.0, 0.005), _num(r, 0.0, 0.005), _num(r, 1.0, 0.005))
    else:
        q = tuple(r.choice(HOSTILE + (0.0, 0.5, 1.0)) for _ in range(4))
    return p, q


def _gen_stamp(r: random.Random, good: bool) -> tuple[int, int]:
    if good or r.random() < 0.6:                    # the next capture, give or take
        return _stamp(T_NEXT + (r.uniform(-0.009, 0.004) if good else r.uniform(-0.03, 0.03)))
    u = r.random()
    if u < 0.4:
        return r.randint(-2**31, 2**31 - 1), r.randint(0, 999_999_999)
    if u < 0.7:
        return r.randint(-2**31, 2**31 - 1), r.randint(10**9, 2**32 - 1)   # nanosec >= 1e9
    return r.choice((0, -1, 2**31 - 1, -2**31, 1)), r.choice((0, 999_999_999, 10**9))


def _gen_text(r: random.Random) -> str:
    if r.random() < 0.7:
        return "world"
    if r.random() < 0.5:
        return r.choice(_TEXT)
    return "".join(chr(r.choice((r.randint(1, 0x7f), r.randint(0x80, 0xd7ff),
                                 r.randint(0xe000, 0x10ffff)))) for _ in range(r.randint(1, 12)))


def _gen_message(r: random.Random, kind: str) -> bytes:
    good = r.random() < 0.35
    sec, nsec = _gen_stamp(r, good)
    fid = "world" if good else _gen_text(r)
    if kind != "named":
        p, q = _gen_pose(r, good)
        return pack_pose_stamped(sec, nsec, fid, p, q)
    poses = []
    for _ in range(r.choice((0, 1, 2, 2, 2, 3, 4))):
        name = r.choice(BODIES) if r.random() < 0.85 else _gen_text(r)
        p, q = _gen_pose(r, good)
        if name == "load" and r.random() < 0.5:
            q = (math.nan,) * 4                     # motion_capture_tracking's point body
        poses.append((name, p, q))
    return pack_named_pose_array(sec, nsec, fid, poses)


def mutate(b: bytes, r: random.Random) -> bytes:
    """1-3 byte mutations: truncation, extension, bit flip, byte set, encapsulation header,
    a huge/odd string length at a length field, the options (padding) byte."""
    out = bytearray(b)
    for _ in range(r.randint(1, 3)):
        op = r.randrange(7)
        if op == 0:
            del out[r.randint(0, len(out)):]
        elif op == 1:
            out += r.randbytes(r.randint(1, 16))
        elif op == 2 and out:
            out[r.randrange(len(out))] ^= 1 << r.randrange(8)
        elif op == 3 and out:
            out[r.randrange(len(out))] = r.randrange(256)
        elif op == 4:
            out[:4] = r.choice((b"\x00\x00\x00\x00", b"\x00\x02\x00\x00", b"\x01\x00\x00\x00",
                                b"\x00\x01\x00\x03", r.randbytes(4)))
        elif op == 5:
            at = r.choice((12, 16, 20, 24, 28, 32, 40))
            if len(out) >= at + 4:
                struct.pack_into("<I", out, at, r.choice((0, 1, 255, 256, 257, 2**31,
                                                          2**32 - 1, r.randrange(2**32))))
        elif op == 6 and len(out) >= 4:
            out[3] = r.randrange(256)
    return bytes(out)


def gen_input(seed: int) -> tuple[str, str, bytes, bytes | None]:
    """(kind, body, payload, attachment) from ``seed``: kind one of `KINDS` (body "" for
    "named"); a message (65 %), a mutated message (25 %) or raw bytes (10 %)."""
    r = random.Random(seed)
    kind = r.choice(KINDS)
    body = "" if kind == "named" else r.choice(("quad", "quad", "load", "load", "ghost"))
    u = r.random()
    if u < 0.65:
        payload = _gen_message(r, kind)
    elif u < 0.9:
        payload = mutate(_gen_message(r, kind), r)
    else:
        payload = r.randbytes(r.randint(0, 160))
    att = None
    if kind == "rmw_zenoh":
        att = rmw_zenoh_attachment(r.randrange(2**63), r.randrange(2**63),
                                   r.randbytes(r.choice((16, 24, 0)))) \
            if r.random() < 0.8 else r.randbytes(r.randint(0, 64))
    return kind, body, payload, att


def strategy():
    """Seeds mapped to structured inputs (`gen_input`)."""
    return st.integers(0, 2**64 - 1).map(gen_input)


# ----------------------------------------------------------------------------- check
def _fresh_input() -> MocapInput:
    mi = MocapInput(_CFG, clock=_clock, subscribe=False)
    for k in range(PREFIX):
        st_ = 1.0 + k * RATE
        S.t = st_ + OFFSET + LAT
        for b, z in (("quad", 1.0), ("load", 0.5)):
            mi.feed(_good(b, st_, z))
    return mi


def _good(b: str, stamp_s: float, z: float) -> PoseSample:
    return PoseSample(f"mocap/{b}/pose", b, stamp_s, "world", (0.0, 0.0, z), IDENT,
                      stamp_s + OFFSET + LAT)


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def check(data) -> str:
    kind, b, payload, attachment = data
    if S.session is None:
        setup()
    mi = _fresh_input()
    S.mi = mi
    src = S.sources[kind]
    va = mi.validator
    mal0, rec0, dlv0 = src.malformed, src.received, src.delivered
    acc0, rej0 = dict(va.accepted), dict(va.rejected)
    S.t = T_NEXT + OFFSET + LAT
    src.done.clear()
    pub = S.pubs[(kind, b)]
    if attachment is None:
        pub.put(payload)
    else:
        pub.put(payload, attachment=attachment)
    if not src.done.wait(5.0):
        raise RuntimeError("zenoh did not deliver the payload within 5 s")
    S.mi = None
    try:
        return _outcome(mi, src, mal0, rec0, dlv0, acc0, rej0)
    finally:
        mi.__dict__.clear()     # break its reference cycles now: freed at once, memory reused


def _outcome(mi, src, mal0, rec0, dlv0, acc0, rej0) -> str:
    va = mi.validator
    if src.internal_errors or src.callback_errors or mi.internal_errors:
        raise RuntimeError(f"internal errors: source {src.internal_errors}, callback "
                           f"{src.callback_errors}, input {mi.internal_errors}: {src.last_error}")
    if src.received != rec0 + 1:
        raise RuntimeError(f"received {src.received - rec0} payloads for one put")
    mal = {r: n - mal0[r] for r, n in src.malformed.items() if n != mal0[r]}
    delivered = src.delivered - dlv0
    acc = sum(va.accepted.values()) - sum(acc0.values())
    rej = {r: n - rej0[r] for r, n in va.rejected.items() if n != rej0[r]}
    if mal:
        if delivered or acc or rej or sum(mal.values()) != 1:
            raise RuntimeError(f"a malformed payload went on: {mal}, {delivered}, {acc}, {rej}")
        return "rejected: " + next(iter(mal))
    if acc + sum(rej.values()) != delivered:
        raise RuntimeError(f"{delivered} samples delivered, {acc} accepted + {rej} rejected")
    for kd, tr in va._tracks.items():
        if tr.p is not None and not (_finite(*tr.p) and _finite(tr.stamp or 0.0)):
            raise RuntimeError(f"{kd} track not finite: {tr.p}, {tr.stamp}")
    off = mi.clock_sync.offset
    if off is not None and not math.isfinite(off):
        raise RuntimeError(f"clock offset {off}")
    last = mi.last_frame()
    if last is not None:
        f = last[0]
        if not (_finite(f.t_capture, *f.p_quad_ned, *f.quat_ned_frd, *f.p_load_ned)
                and abs(math.fsum(v * v for v in f.quat_ned_frd) - 1.0) < 1e-9):
            raise RuntimeError(f"frame not finite / not unit: {f}")
    if acc:
        return "accepted"
    if not delivered:
        return "rejected: empty"
    return "rejected: " + next(iter(rej))
