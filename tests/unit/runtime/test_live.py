"""The Foxglove scene (companion.runtime.foxglove_scene) in the flight log and on the live
server (companion.runtime.live): what a standard MCAP reader gets, the frames (world ENU),
decimation, a server nobody listens to, a port in use, and the shipped layout's topics."""

from __future__ import annotations

import json
import math
import os
import socket
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from companion.runtime.flightlog import TOPICS, FlightLog, load_log
from companion.runtime.flightlog_topics import SCENE_TOPICS
from companion.runtime.foxglove_scene import CHANNELS, TOPIC_NAMES, SceneFeed
from companion.runtime.live import EXIT_LIVE, LiveError, LiveServer

ROOT = Path(__file__).resolve().parents[3]
LAYOUT = ROOT / "configs" / "foxglove-layout.json"
RATE_HZ, DURATION_S, STEP_S = 30.0, 10.0, 0.01


# --- a minimal protobuf wire decoder (no protobuf package needed) ---------------------------

def wire_fields(buf: bytes) -> dict[int, list]:
    """Protobuf wire format → {field number: [values]}: varints as int, fixed64 as double,
    fixed32 as float, length-delimited as bytes (decode nested messages again)."""
    out: dict[int, list] = {}
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        num, wt = key >> 3, key & 7
        v: object
        if wt == 0:
            v, i = _varint(buf, i)
        elif wt == 1:
            v = struct.unpack_from("<d", buf, i)[0]
            i += 8
        elif wt == 2:
            n, i = _varint(buf, i)
            v = bytes(buf[i:i + n])
            i += n
        elif wt == 5:
            v = struct.unpack_from("<f", buf, i)[0]
            i += 4
        else:
            raise ValueError(f"protobuf wire type {wt} at byte {i}")
        out.setdefault(num, []).append(v)
    return out


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        b = buf[i]
        i += 1
        v |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return v, i


def scene_entities(data: bytes) -> dict[str, dict[int, list]]:
    """foxglove.SceneUpdate bytes → {entity id: entity fields} (SceneUpdate.entities = 2,
    SceneEntity.frame_id = 2, .id = 3)."""
    ents = [wire_fields(e) for e in wire_fields(data).get(2, [])]
    return {e[3][0].decode(): e for e in ents}


def vec(data: bytes, n: int = 3) -> list[float]:
    f = wire_fields(data)
    return [f.get(k, [0.0])[0] for k in range(1, n + 1)]  # proto3: a zero double is not written


# --- a synthetic flight's records ------------------------------------------------------------

def _records(n_steps: int):
    """100 Hz steps: the load circles 1 m around (0, 0, -1) NED, the vehicle 1 m above it,
    heading north (identity attitude NED/FRD), a 0.05 m load error along north."""
    for k in range(n_steps):
        t = 1.0 + k * STEP_S
        p_L = (math.cos(t), math.sin(t), -1.0)
        p_Q = (p_L[0], p_L[1], -2.0)
        yield "/state", t, {"t": t, "phase": "track", "p_L_ned": p_L, "v_L_ned": (0.0, 0.0, 0.0), "p_Q_ned": p_Q,
                            "v_Q_ned": (0.0, 0.0, 0.0), "q": (0.0, 0.0, 1.0), "omega_L": (0.0, 0.0, 0.0),
                            "quat_ned_frd": (1.0, 0.0, 0.0, 0.0), "omega_frd": (0.1, -0.2, 0.3)}
        yield "/reference", t, {"t": t, "p_L_ref_ned": (p_L[0] - 0.05, p_L[1], -1.0), "v_L_ref_ned": (0.0, 0.0, 0.0),
                                "a_L_ref_ned": (0.0, 0.0, 0.0), "yaw_ref": 0.0}
        yield "/control", t, {"t": t, "phase": "track", "controller": "slungload", "thrust_n": 2.5, "thrust_norm": 0.45,
                              "omega_cmd_frd": (0.0, 0.0, 0.0), "omega_d_frd": (0.0, 0.0, 0.0),
                              "q_d": (math.sin(0.1), 0.0, math.cos(0.1)), "R_d_quat": (1.0, 0.0, 0.0, 0.0),
                              "delta_hat_frd": (0.0, 0.0, 0.0), "f_load_ned": (0.0, 0.0, 0.0),
                              "f_vehicle_ned": (0.0, 0.0, 0.0), "drag_c_load": 0.0, "drag_c_vehicle": 0.0,
                              "wind_ned": (0.0, 0.0, 0.0), "psi_att": 0.01, "e_x": (0.05, 0.0, 0.0),
                              "e_q": (0.0, 0.0, 0.0), "taut": True}
        yield "/timing", t, {"t": t, "compute_s": 4e-4, "arrival_to_send_s": 6e-4 if k % 2 == 0 else None,
                             "period_s": STEP_S, "overrun": False, "frame_age_s": 0.005}
        yield "/setpoint", t, {"t": t, "seq": k, "omega_frd": (0.0, 0.0, 0.0), "thrust_norm": 0.45, "sent": k % 2 == 0,
                               "bytes": 51 if k % 2 == 0 else 0}


def _feed(**kw) -> SceneFeed:
    path = np.array([[math.cos(a), math.sin(a), -1.0] for a in np.linspace(0.0, 2 * math.pi, 50)])
    return SceneFeed(rate_hz=RATE_HZ, track_s=5.0, path_ned=path, link_budget_bytes_s=2800.0, **kw)


@pytest.fixture(scope="module")
def scene_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "scene.mcap"
    n = int(round(DURATION_S / STEP_S))
    with FlightLog(path) as flog:
        flog.derive(_feed())
        for topic, t, rec in _records(n):
            flog.write(topic, t, rec)
    return path, n, flog.stats()


def test_that_the_log_keeps_its_json_topics_and_adds_the_scene_at_the_live_rate(scene_log):
    path, n, stats = scene_log
    data = load_log(path)
    assert data.truncated == "" and stats.derive_errors == 0
    for topic in ("/state", "/reference", "/control", "/timing", "/setpoint"):
        assert data.counts[topic] == n, topic
    expect = RATE_HZ * DURATION_S
    for topic in TOPIC_NAMES:  # decimated from 100 Hz to rate_hz, not one per record
        assert abs(data.counts[topic] - expect) <= 2, (topic, data.counts[topic])
    plots, health = data.topics["/plots"], data.topics["/health"]
    np.testing.assert_allclose(plots["load_err_m"], 0.05, atol=1e-12)
    np.testing.assert_allclose(plots["cable_err_rad"], 0.1, atol=1e-9)
    assert set(plots["phase"]) == {"track"} and np.all(plots["phase_index"] >= 0)
    full = health["t"] >= 1.0 + 1.0  # a full 1 s window: every 2nd step sent 51 B, on a frame
    np.testing.assert_allclose(health["link_rate_hz"][full], 50.0, atol=1.5)
    np.testing.assert_allclose(health["link_bytes_s"][full], 51 * 50.0, atol=51 * 1.5)
    np.testing.assert_allclose(health["link_budget_use"][full], 51 * 50.0 / 2800.0, atol=0.03)
    np.testing.assert_allclose(health["mocap_rate_hz"][full], 50.0, atol=1.5)
    np.testing.assert_allclose(health["mocap_age_ms"], 5.0)


def test_that_a_standard_mcap_reader_finds_the_sdk_schemas_and_decodes_the_scene_in_enu(scene_log):
    from foxglove.messages import FrameTransforms, SceneUpdate

    path, _, _ = scene_log
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {c.topic: c for c in summary.channels.values()}
        assert set(by_topic) == set(TOPICS) | set(TOPIC_NAMES)
        for topic, cls in (("/scene", SceneUpdate), ("/tf", FrameTransforms)):
            ch = by_topic[topic]
            schema = summary.schemas[ch.schema_id]
            assert (ch.message_encoding, schema.encoding) == ("protobuf", "protobuf")
            assert schema.name == cls.get_schema().name and schema.data == bytes(cls.get_schema().data)
        for topic in SCENE_TOPICS:
            assert by_topic[topic].message_encoding == "json"
        last: dict[str, bytes] = {}
        seen: set[str] = set()
        for _, channel, message in reader.iter_messages(topics=["/scene", "/tf"]):
            last[channel.topic] = message.data
            if channel.topic == "/scene":
                seen |= set(scene_entities(message.data))
    assert seen == {"vehicle", "load", "cable", "load_ref", "track", "path"}
    # the last step: t = 10.99 s; p_L NED (cos t, sin t, -1) → ENU (sin t, cos t, 1); vehicle 1 m above
    t = 1.0 + (int(round(DURATION_S / STEP_S)) - 1) * STEP_S
    tf = wire_fields(wire_fields(last["/tf"])[1][0])
    assert (tf[2][0], tf[3][0]) == (b"world", b"vehicle")
    np.testing.assert_allclose(vec(tf[4][0]), [math.sin(t), math.cos(t), 2.0], atol=0.2)  # within one 30 Hz period
    # heading north, level: FLU → ENU is a +90° yaw, quaternion (x, y, z, w) = (0, 0, sin 45°, cos 45°)
    np.testing.assert_allclose(vec(tf[5][0], 4), [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-12)
    try:
        from mcap_protobuf.decoder import DecoderFactory
    except ImportError:
        return  # the standard protobuf decoder is optional here; the wire decoding above stands
    with open(path, "rb") as fh:
        dec = list(make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/tf"]))
    assert dec[-1][3].transforms[0].child_frame_id == "vehicle"


def test_that_append_records_keeps_the_scene_channels_and_their_schemas(scene_log, tmp_path):
    import shutil

    from companion.runtime.flightlog import append_records

    path = tmp_path / "appended.mcap"
    shutil.copy(scene_log[0], path)
    before = load_log(path).counts
    assert append_records(path, "/truth", [{"t": 1.5, "p_L_ned": (0.0, 0.0, -1.0), "p_Q_ned": (0.0, 0.0, -2.0),
                                            "q": (0.0, 0.0, 1.0), "delta_true_frd": (0.0, 0.0, 0.0)}]) == 1
    after = load_log(path).counts
    assert after == {**before, "/truth": 1}
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None
        scene = next(c for c in summary.channels.values() if c.topic == "/scene")
        assert summary.schemas[scene.schema_id].encoding == "protobuf"
        assert summary.schemas[scene.schema_id].data == next(c.schema_data for c in CHANNELS if c.topic == "/scene")


def test_that_live_publishing_with_no_client_is_counted_not_sent(tmp_path):
    n = int(round(DURATION_S / STEP_S))
    feed = _feed()
    with LiveServer(0) as server, FlightLog(tmp_path / "x.mcap") as flog:
        assert server.topics() == TOPIC_NAMES and server.port > 0
        flog.derive(feed, sinks=(server.publish,))
        for topic, t, rec in _records(n):
            flog.write(topic, t, rec)
        flog.flush()
        assert sum(server.published.values()) == 0  # nobody subscribed: nothing handed to the SDK
        assert sum(server.skipped.values()) == feed.messages
    assert feed.records == 5 * n
    assert abs(feed.emitted - RATE_HZ * DURATION_S) <= 2  # the scene is built at 30 Hz, not per record
    assert feed.messages == 4 * feed.emitted


def test_that_a_port_in_use_is_a_live_error_naming_the_port_and_the_fix():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(LiveError, match=rf"127\.0\.0\.1:{port}.*--live-port"):
            LiveServer(port)


def test_that_companion_run_on_a_taken_port_exits_7_with_a_message_not_a_traceback(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        p = subprocess.run([sys.executable, "-m", "companion.cli", "run", "--live-port", str(port),
                            "--log", str(tmp_path / "f.mcap")], capture_output=True, text=True, timeout=60,
                           cwd=tmp_path, env=env)
    assert p.returncode == EXIT_LIVE == 7, p.stderr[-2000:]
    assert f"127.0.0.1:{port}" in p.stderr and "--live-port" in p.stderr
    assert "Traceback" not in p.stderr


def _layout_paths(layout: dict) -> list[str]:
    """Every message path the layout's panels read: 3D topics, plot and state-transition series."""
    out: list[str] = []
    for panel_id, cfg in layout["configById"].items():
        if panel_id.startswith("3D!"):
            out += list(cfg.get("topics", {}))
        out += [s["value"] for s in cfg.get("paths", [])]
    return out


def test_that_the_layout_reads_only_topics_and_fields_the_live_server_and_the_log_have(scene_log):
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    assert {"configById", "layout"} <= set(layout)
    paths = _layout_paths(layout)
    topics = {p.split(".")[0] for p in paths}
    assert {"/scene", "/tf", "/plots", "/health"} <= topics
    with LiveServer(0) as server:
        live = set(server.topics())
    with open(scene_log[0], "rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None
        logged = {c.topic for c in summary.channels.values()}
    assert topics <= live and topics <= logged, (topics - live, topics - logged)
    schemas = {c.topic: json.loads(c.schema_data) for c in CHANNELS if c.message_encoding == "json"}
    for p in paths:
        if "." in p:  # /topic.field or /topic.field[i]: the field exists in the channel's schema
            topic, field = p.split(".", 1)
            name = field.split("[")[0]
            assert name in schemas[topic]["properties"], p
    ids = set(layout["configById"])

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(ids)  # every configured panel is placed, once
