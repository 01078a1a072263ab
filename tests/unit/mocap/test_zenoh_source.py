"""companion.mocap.zenoh_source without a network (a fake session feeds samples): decoding,
bodies, arrival stamps, queue bounds, callbacks, malformed counting, endpoint checks."""

from __future__ import annotations

import pytest

from companion.mocap.zenoh_source import PoseSample, ZenohMocapSource, open_mocap_session
from slungload_core.cdr import MALFORMED_REASONS, encode_pose_stamped


class FakeZBytes:
    def __init__(self, raw: bytes) -> None:
        self._raw = raw

    def to_bytes(self) -> bytes:
        return self._raw


class FakeSample:
    def __init__(self, key: str, raw: bytes) -> None:
        self.key_expr, self.payload = key, FakeZBytes(raw)


class FakeSession:
    def __init__(self) -> None:
        self.subs, self.undeclared = {}, 0

    def declare_subscriber(self, key, cb):
        self.subs[key] = cb
        session = self

        class Sub:
            def undeclare(self):
                session.undeclared += 1
        return Sub()

    def feed(self, key: str, raw: bytes) -> None:
        (cb,) = self.subs.values()
        cb(FakeSample(key, raw))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        self.t += 0.01
        return self.t


def pose(stamp: float, p=(1.0, 2.0, 3.0), q=(0.0, 0.0, 0.0, 1.0)) -> bytes:
    return encode_pose_stamped(stamp, "world", p, q)


def test_that_samples_are_decoded_with_body_and_arrival_time():
    s, clock = FakeSession(), Clock()
    src = ZenohMocapSource(s, namespace="arena/mocap", clock=clock)
    assert set(s.subs) == {"arena/mocap/*/pose"}
    s.feed("arena/mocap/quad1/pose", pose(1.5, (0.1, 0.2, 0.3), (0.0, 0.0, 0.6, 0.8)))
    got = src.get(timeout=0)
    assert got == PoseSample("arena/mocap/quad1/pose", "quad1", 1.5, "world", (0.1, 0.2, 0.3),
                             (0.0, 0.0, 0.6, 0.8), pytest.approx(100.01))
    assert src.get(timeout=0) is None
    assert (src.received, src.delivered) == (1, 1)


def test_that_a_full_queue_drops_the_oldest():
    s = FakeSession()
    src = ZenohMocapSource(s, maxsize=3)
    for k in range(5):
        s.feed("mocap/quad/pose", pose(k * 0.01))
    assert [round(x.stamp_s, 2) for x in src.drain()] == [0.02, 0.03, 0.04]
    assert src.overflowed == 2 and src.drain() == []


def test_that_a_callback_gets_samples_and_its_errors_are_counted():
    s, got = FakeSession(), []

    def cb(sample):
        if sample.body == "load":
            raise RuntimeError("boom")
        got.append(sample)
    src = ZenohMocapSource(s, callback=cb)
    s.feed("mocap/quad/pose", pose(0.0))
    s.feed("mocap/load/pose", pose(0.0))
    assert [g.body for g in got] == ["quad"] and src.drain() == []
    assert (src.received, src.delivered, src.callback_errors) == (2, 1, 1)
    assert "callback raised RuntimeError('boom')" in src.last_error


@pytest.mark.parametrize(("raw", "reason"), [
    (b"", "truncated"), (b"\x00\x00" + pose(1.0)[2:], "encapsulation"),
    (pose(1.0) + b"\x00", "length"), (pose(1.0)[:40], "truncated"),
    (pose(1.0)[:28] + b"\x00\x00\x00\x00\x00\x00\xf8\x7f" + pose(1.0)[36:], "non_finite"),
])
def test_that_malformed_payloads_are_counted_by_reason_and_dropped(raw, reason):
    s = FakeSession()
    src = ZenohMocapSource(s)
    s.feed("mocap/quad/pose", raw)
    s.feed("mocap/quad/pose", pose(2.0))
    assert [x.stamp_s for x in src.drain()] == [2.0]
    assert src.malformed == {r: int(r == reason) for r in MALFORMED_REASONS}
    assert src.last_error.startswith(f"mocap/quad/pose: malformed PoseStamped ({reason})")
    assert (src.received, src.delivered) == (2, 1)


@pytest.mark.parametrize("ns", ["", "a*", "/m", "m/", "a//b"])
def test_that_bad_namespaces_are_rejected(ns):
    with pytest.raises(ValueError, match="namespace expected"):
        ZenohMocapSource(FakeSession(), namespace=ns)


def test_that_close_undeclares_once():
    s = FakeSession()
    with ZenohMocapSource(s):
        pass
    assert s.undeclared == 1


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"connect": ("tcp/192.168.0.7:7447",)}, "loopback address"),
    ({"connect": ("tcp/localhost:7447",)}, "'<tcp|udp>/<ip>:<port>'"),
    ({"connect": "tcp/127.0.0.1:7447"}, "sequences of endpoints"),
    ({"listen": ("tcp/0.0.0.0:7447",)}, "loopback address"),
    ({"mode": "bridge"}, "mode expected"),
])
def test_that_the_session_refuses_non_loopback_or_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        open_mocap_session(**kwargs)
