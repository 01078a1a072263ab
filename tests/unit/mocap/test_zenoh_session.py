"""sim_bridge.zenoh_session without a network: loopback-only endpoints, the session config,
fault payload parsing and the FaultListener queue (fed by a fake session)."""

from __future__ import annotations

import json

import pytest

from sim_bridge.zenoh_session import (
    FAULT_MAX_BYTES,
    FAULT_REJECT_REASONS,
    FaultListener,
    MalformedFaultError,
    check_loopback_endpoint,
    fault_key,
    publish_fault,
    session_config,
)


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "udp/127.0.0.1:0", "tcp/127.3.2.1:65535",
                                "tcp/[::1]:7447"])
def test_that_loopback_endpoints_are_accepted(ep):
    assert check_loopback_endpoint(ep) == ep


@pytest.mark.parametrize(("ep", "match"), [
    ("tcp/0.0.0.0:7447", "loopback address"),
    ("tcp/[::]:7447", "loopback address"),
    ("tcp/192.168.1.20:7447", "loopback address"),
    ("udp/224.0.0.224:7446", "loopback address"),
    ("tcp/localhost:7447", "<loopback ip>:<port 0-65535>"),
    ("tcp/127.0.0.1", "<loopback ip>:<port 0-65535>"),
    ("tcp/127.0.0.1:70000", "<loopback ip>:<port 0-65535>"),
    ("tcp/127.0.0.1:-1", "<loopback ip>:<port 0-65535>"),
    ("127.0.0.1:7447", "'<tcp|udp>/<loopback ip>:<port>'"),
    ("quic/127.0.0.1:7447", "'<tcp|udp>/<loopback ip>:<port>'"),
    (7447, "expected a str"),
])
def test_that_other_endpoints_are_rejected(ep, match):
    with pytest.raises(ValueError, match=match):
        check_loopback_endpoint(ep)


def test_that_the_default_config_is_a_loopback_peer_without_multicast():
    cfg = session_config()
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("connect/endpoints")) == []
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


def test_that_router_and_client_modes_are_configurable():
    cfg = session_config(listen=("tcp/127.0.0.1:7450",), mode="router")
    assert json.loads(cfg.get_json("mode")) == "router"
    cfg = session_config(listen=(), connect=("tcp/127.0.0.1:7450",), mode="client")
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7450"]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"mode": "bridge"}, "mode expected one of"),
    ({"mode": "client"}, "client' cannot listen"),
    ({"mode": "client", "listen": ()}, "needs a router"),
    ({"listen": "tcp/127.0.0.1:7447"}, "sequences of endpoints"),
    ({"connect": ("tcp/10.0.0.1:7447",)}, "loopback address"),
])
def test_that_bad_session_options_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        session_config(**kwargs)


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
        self.subs, self.puts, self.undeclared = {}, [], 0

    def declare_subscriber(self, key, cb):
        self.subs[key] = cb
        session = self

        class Sub:
            def undeclare(self):
                session.undeclared += 1
        return Sub()

    def put(self, key, payload, **opts):
        self.puts.append((key, payload))

    def feed(self, key, raw):
        self.subs[key](FakeSample(key, raw))


def test_that_a_fault_is_parsed_and_polled_in_order():
    s = FakeSession()
    fl = FaultListener(s, "arena")
    assert fl.key == fault_key("arena") == "arena/sim/fault" and set(s.subs) == {fl.key}
    assert fl.drain() == []
    s.feed(fl.key, b'{"kind": "gust", "duration": 2.5, "force": 0.3, "direction": [1, 0, 0]}')
    s.feed(fl.key, b'{"kind": "mocap_blackout"}')
    assert fl.drain() == [{"kind": "gust", "duration": 2.5, "force": 0.3, "direction": [1, 0, 0]},
                         {"kind": "mocap_blackout"}]
    assert fl.poll() == [] and (fl.received, fl.accepted) == (2, 2)      # poll = drain
    assert sum(fl.rejected.values()) == 0


@pytest.mark.parametrize(("raw", "reason"), [
    (b"\xff\xfe", "utf8"),
    (b'{"kind": "gust"', "json"),
    (b"", "json"),
    (b"[" * 3000 + b"]" * 3000, "too_large"),
    (b"[" * 2000 + b"]" * 2000, "json"),
    (b'{"kind": "x", "pad": "' + b"a" * FAULT_MAX_BYTES + b'"}', "too_large"),
    (b'["gust", 1.0]', "not_object"),
    (b'"gust"', "not_object"),
    (b'{"duration": 1}', "kind"),
    (b'{"kind": "  "}', "kind"),
    (b'{"kind": 3}', "kind"),
    (b'{"kind": "gust", "duration": -1}', "duration"),
    (b'{"kind": "gust", "duration": "2"}', "duration"),
    (b'{"kind": "gust", "duration": true}', "duration"),
    (b'{"kind": "gust", "duration": NaN}', "non_finite"),
    (b'{"kind": "gust", "force": Infinity}', "non_finite"),
    (b'{"kind": "gust", "force": [1e999, 0, 0]}', "non_finite"),
])
def test_that_malformed_faults_are_counted_by_reason(raw, reason):
    s = FakeSession()
    fl = FaultListener(s)
    s.feed(fl.key, raw)
    assert fl.drain() == []
    assert fl.rejected == {r: int(r == reason) for r in FAULT_REJECT_REASONS}
    assert fl.last_error.startswith(f"fault rejected ({reason})")
    assert (fl.received, fl.accepted) == (1, 0)


def test_that_a_full_queue_drops_and_counts_overflow():
    s = FakeSession()
    fl = FaultListener(s, maxsize=2)
    for k in range(5):
        s.feed(fl.key, json.dumps({"kind": "gust", "n": k}).encode())
    assert [f["n"] for f in fl.drain()] == [0, 1]
    assert fl.rejected["overflow"] == 3 and fl.accepted == 2


def test_that_publish_fault_checks_and_sends_json():
    s = FakeSession()
    publish_fault(s, {"kind": "thrust_loss", "duration": 1.0, "fraction": 0.3}, namespace="mocap")
    (key, payload), = s.puts
    assert key == "mocap/sim/fault" and json.loads(payload) == {"kind": "thrust_loss",
                                                                "duration": 1.0, "fraction": 0.3}
    with pytest.raises(MalformedFaultError, match="duration"):
        publish_fault(s, {"kind": "gust", "duration": -2})
    with pytest.raises(ValueError, match="Out of range float"):
        publish_fault(s, {"kind": "gust", "force": float("nan")})
    assert len(s.puts) == 1


@pytest.mark.parametrize("ns", ["", "a*", "/m", "m/", "a//b", "x$"])
def test_that_bad_fault_namespaces_are_rejected(ns):
    with pytest.raises(ValueError, match="namespace expected a zenoh key prefix"):
        FaultListener(FakeSession(), ns)


def test_that_close_undeclares_once():
    s = FakeSession()
    fl = FaultListener(s)
    fl.close()
    fl.close()
    assert s.undeclared == 1
