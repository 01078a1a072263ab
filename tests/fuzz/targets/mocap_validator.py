"""Fuzz target "mocap_validator": sequences of decoded mocap samples through `MocapInput.feed`
(`SampleValidator` -> `ClockSync` -> `FrameAssembler`), a fresh input per sequence.

Inputs (`strategy`; hypothesis draws a seed, `gen_input` builds the sequence with
`random.Random`, as in the posestamped_cdr target, for speed): a stateful story of 1-24 events
around a real vehicle + load pair captured at ~100 Hz: real captures (jittered intervals,
either body first, the load sometimes occluded), a second consistent track interleaved with
the real one (a fake flood on the vehicle's key), single outliers, repeated samples, stamps
going backwards (lone or as a run), a real relocation, a mocap clock reset, gaps, NaN / inf /
huge / denormal values in any field (stamp, position, quaternion, arrival time), stamps in the
future, late arrivals, an unknown body and samples that are not samples (wrong arity, strings).

Checks (a failure raises from `check`: a crash): nothing raises out of `feed`;
``internal_errors`` stays 0; each sample is counted exactly once (accepted or under one
reject reason); after every sample, each body's track (position, stamp, interval) and the
clock offset are finite and the position within ``max_position_m``; every frame delivered
(complete or vehicle-only) is finite, its quaternion unit, its positions within the bound, its
capture times strictly increasing.

Outcome: "accepted" if the sequence's last sample was accepted, else "rejected: <the
validator's reason for it>".
"""

from __future__ import annotations

import math
import random
import struct

from hypothesis import strategies as st

from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.validate import REJECT_REASONS
from companion.mocap.zenoh_source import PoseSample

NAME = "mocap_validator"

OFFSET, LAT = 100.0, 0.002               # [s] companion - mocap clock, delivery latency
IDENT = (0.0, 0.0, 0.0, 1.0)
HOSTILE = (math.nan, math.inf, -math.inf, 1e154, -1e200, 1.7e308, 5e-324, -0.0, 1e4 + 1.0,
           2.0**31 + 1.0, -2.0**31 - 1.0, 1e-300)
_CFG = MocapInputConfig()
EVENTS = ("real", "real", "real", "real", "fake", "outlier", "repeat", "back", "back_run",
          "relocate", "clock_reset", "gap", "bad", "future", "late", "ghost", "not_a_sample")


def _s(body: str, stamp, p, q, t_arr) -> PoseSample:
    return PoseSample(f"mocap/{body}/pose", body, stamp, "world", p, q, t_arr)


def gen_input(seed: int) -> list[PoseSample]:
    """The sample sequence of ``seed`` (module docstring)."""
    r = random.Random(seed)
    t, ta = 1.0, 1.0 + OFFSET + LAT              # mocap stamp, companion arrival
    p = [0.0, 0.0, 1.0]                         # real vehicle, ENU [m]
    fake = [r.uniform(-5, 5), r.uniform(-5, 5), 1.0]
    last: PoseSample | None = None
    out: list[PoseSample] = []

    def capture() -> None:
        nonlocal last
        q = IDENT
        sq = _s("quad", t, tuple(p), q, ta)
        sl = _s("load", t + r.choice((0.0, 0.0, 0.001, 0.003)), (p[0], p[1], p[2] - 0.5),
                IDENT, ta + 0.0002)
        pair = [sq] if r.random() < 0.1 else [sq, sl]         # an occluded load
        if r.random() < 0.3:
            pair.reverse()
        out.extend(pair)
        last = pair[-1]

    for _ in range(r.randint(1, 24)):
        ev = r.choice(EVENTS)
        if ev in ("real", "fake", "outlier", "repeat", "back", "bad", "future", "late",
                  "ghost", "not_a_sample"):
            dt = 0.01 * r.choice((1.0, 1.0, 1.0, 0.5, 1.5)) + r.uniform(-0.001, 0.001)
            t += dt
            ta += dt + r.uniform(-0.0005, 0.0005)
            for i in range(3):
                p[i] += r.uniform(-0.02, 0.02)
            capture()
        if ev == "fake":
            for j in range(r.randint(1, 6)):
                for i in range(2):
                    fake[i] += r.uniform(-0.01, 0.01)
                out.append(_s("quad", t + 0.0015 * (j + 1), tuple(fake), IDENT,
                              ta + 0.0015 * (j + 1)))
        elif ev == "outlier":
            out.append(_s(r.choice(("quad", "load")), t + 0.004,
                          (p[0] + r.uniform(-50, 50), p[1], p[2]), IDENT, ta + 0.004))
        elif ev == "repeat" and last is not None:
            out.append(last)
        elif ev == "back":
            out.append(_s("quad", t - r.uniform(0.0, 2.0), tuple(p), IDENT, ta + 0.001))
        elif ev == "back_run":
            t0 = t - r.uniform(0.05, 5.0)
            for j in range(r.randint(2, 8)):
                out.append(_s("quad", t0 + 0.01 * j, tuple(p), IDENT, ta + 0.001 * (j + 1)))
        elif ev == "relocate":
            for i in range(2):
                p[i] += r.uniform(-5, 5)
        elif ev == "clock_reset":
            t -= r.uniform(1.0, 1000.0)
        elif ev == "gap":
            g = r.choice((0.05, 0.2, 1.5, 30.0))
            t += g
            ta += g
        elif ev == "bad":
            out.append(_bad(r, t + 0.002, p, ta + 0.002))
        elif ev == "future":
            out.append(_s("quad", t + r.uniform(0.006, 100.0), tuple(p), IDENT, ta + 0.002))
        elif ev == "late":
            out.append(_s("load", t + 0.005, (p[0], p[1], p[2] - 0.5), IDENT,
                          ta + r.uniform(0.06, 3.0)))
        elif ev == "ghost":
            out.append(_s(r.choice(("ghost", "quad2", "", "load ")), t + 0.002, tuple(p), IDENT,
                          ta + 0.002))
        elif ev == "not_a_sample":
            out.append(r.choice((
                _s("quad", t + 0.002, (p[0], p[1]), IDENT, ta),
                _s("quad", t + 0.002, tuple(p), (0.0, 1.0), ta),
                _s("quad", str(t), tuple(p), IDENT, ta),
                _s("load", t + 0.002, ("0", 0.0, 1.0), IDENT, ta),
                _s("quad", t + 0.002, None, IDENT, ta),                      # type: ignore[arg-type]
                _s("quad", t + 0.002, tuple(p), IDENT, None),                # type: ignore[arg-type]
                _s("quad", t + 0.002, (10**400, 0.0, 1.0), IDENT, ta),
                PoseSample("k", ["quad"], t, "world", tuple(p), IDENT, ta),  # type: ignore[arg-type]
            )))
    return out


def _bad(r: random.Random, t: float, p, ta: float) -> PoseSample:
    vals = [t, p[0], p[1], p[2], 0.0, 0.0, 0.0, 1.0, ta]
    for _ in range(r.randint(1, 3)):
        i = r.randrange(len(vals))
        vals[i] = r.choice(HOSTILE) if r.random() < 0.8 else struct.unpack("<d", r.randbytes(8))[0]
    return _s(r.choice(("quad", "load")), vals[0], tuple(vals[1:4]), tuple(vals[4:8]), vals[8])


def strategy():
    """Seeds mapped to sample sequences (`gen_input`)."""
    return st.integers(0, 2**64 - 1).map(gen_input)


class _Clock:
    t = 0.0

    def __call__(self) -> float:
        return self.t


def check(data: list[PoseSample]) -> str:
    clock = _Clock()
    frames: list[tuple[float, tuple, tuple | None, tuple | None]] = []

    def on_frame(f, t_arr) -> None:
        frames.append((f.t_capture, tuple(f.p_quad_ned), tuple(f.quat_ned_frd),
                       tuple(f.p_load_ned)))

    def on_vehicle_only(t, p, q) -> None:
        frames.append((t, tuple(p), tuple(q), None))

    mi = MocapInput(_CFG, clock=clock, on_frame=on_frame, on_vehicle_only=on_vehicle_only,
                    subscribe=False)
    try:
        return _run(mi, clock, data, frames)
    finally:
        mi.__dict__.clear()         # break its reference cycles now: freed at once


def _in(b: float, *vals) -> bool:
    """All |v| <= b (so finite: NaN compares False)."""
    for v in vals:
        if not -b <= v <= b:
            return False
    return True


def _run(mi: MocapInput, clock: _Clock, data, frames) -> str:
    va = mi.validator
    bound, tmax = _CFG.max_position_m, 2.0**31
    reason = "accepted"
    n_before = 0
    accepted, rejected = va.accepted, va.rejected
    for k, s in enumerate(data):
        ta = s.t_arrival
        clock.t = ta if isinstance(ta, float) and math.isfinite(ta) else clock.t
        acc0, rej0 = sum(accepted.values()), sum(rejected.values())
        before = dict(rejected)
        mi.feed(s)
        if mi.internal_errors:
            raise RuntimeError(f"feed raised internally at sample {k}: {s!r}")
        acc = sum(accepted.values()) - acc0
        if acc + sum(rejected.values()) - rej0 != 1:
            raise RuntimeError(f"sample {k} counted {acc} accepted, "
                               f"{sum(rejected.values()) - rej0} rejected: {s!r}")
        if acc:
            reason = "accepted"
            for kind, tr in va._tracks.items():       # only an acceptance changes a track
                if tr.p is None:
                    continue
                if not (_in(bound, *tr.p) and _in(tmax, tr.stamp, tr.t_seen)
                        and (tr.dt is None or _in(tmax, tr.dt))):
                    raise RuntimeError(f"{kind} track state not finite / out of bounds after "
                                       f"sample {k}: {tr.p}, {tr.stamp}, {tr.t_seen}, {tr.dt}")
            off = mi.clock_sync.offset
            if off is not None and not _in(2 * tmax, off):
                raise RuntimeError(f"clock offset {off} after sample {k}")
        else:
            reason = "rejected: " + next(r for r in REJECT_REASONS if rejected[r] != before[r])
        if len(frames) > n_before:
            for t, pq, qq, pl in frames[n_before:]:
                if not (_in(2 * tmax, t) and _in(bound, *pq)):
                    raise RuntimeError(f"frame not finite / out of bounds: {t}, {pq}")
                if qq is None or not _in(1.0 + 1e-9, *qq) \
                        or abs(math.fsum(v * v for v in qq) - 1.0) > 1e-9:
                    raise RuntimeError(f"frame quaternion not unit: {qq}")
                if pl is not None and not _in(bound, *pl):
                    raise RuntimeError(f"load position not finite / out of bounds: {pl}")
            n_before = len(frames)
    complete = [f[0] for f in frames if f[3] is not None]
    if any(not b > a for a, b in zip(complete, complete[1:])):
        raise RuntimeError(f"frame capture times not increasing: {complete}")
    if sum(accepted.values()) + sum(rejected.values()) != len(data):
        raise RuntimeError("samples not counted exactly once")
    return reason
