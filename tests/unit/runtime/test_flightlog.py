"""Tests for companion.runtime.flightlog: exact round trip, Foxglove-readable schemas, non-blocking
write() cost and drops, close on signals, crash recovery, the reader's errors and /truth append."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from companion.runtime.flightlog import TOPICS, FlightLog, NotAnMcapError, append_records, load_log, read_log
from companion.runtime.flightlog_topics import check_record

ROOT = Path(__file__).parents[3]
T0 = 1000.0  # companion monotonic clock at log start [s]
G = 9.81
CABLE_M = 0.6
PHASES = ((0.0, "idle"), (2.0, "takeoff"), (8.0, "track"), (52.0, "land"), (58.0, "idle"))


def _phase(s: float) -> str:
    return [name for start, name in PHASES if s >= start][-1]


def _quat_yaw_pitch_roll(yaw: float, pitch: float, roll: float) -> tuple[float, ...]:
    """Hamilton (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def synthetic_flight(duration_s: float = 60.0, rate_hz: float = 100.0) -> dict[str, list]:
    """Analytic flight, ``{topic: [(t, record), ...]}`` in write order: circle reference of radius
    1 m at 1.5 m altitude, load error decaying with 5 s, cable along the flat-output direction,
    constant disturbance; /setpoint at 45 Hz, /vehicle at 10 Hz, two /mocap bodies per step,
    an /event at each phase change; all topics of TOPICS."""
    out: dict[str, list] = {k: [] for k in TOPICS}
    w = 2 * math.pi / 10.0
    last_phase, last_sp = None, -1
    for k in range(int(round(duration_s * rate_hz))):
        s = k / rate_hz
        t = T0 + s
        ph = _phase(s)
        ref = (math.cos(w * s), math.sin(w * s), -1.5)
        vref = (-w * math.sin(w * s), w * math.cos(w * s), 0.0)
        aref = (-w * w * math.cos(w * s), -w * w * math.sin(w * s), 0.0)
        dec = 0.05 * math.exp(-s / 5.0)
        e = (dec * math.cos(3 * s), dec * math.sin(3 * s), 0.5 * dec)
        p_L = tuple(r + d for r, d in zip(ref, e))
        qv = (-aref[0], -aref[1], G)
        nq = math.sqrt(sum(x * x for x in qv))
        q = tuple(x / nq for x in qv)
        p_Q = tuple(a - CABLE_M * b for a, b in zip(p_L, q))
        yaw = 0.3 * math.sin(0.2 * s)
        quat = _quat_yaw_pitch_roll(yaw, 0.1 * math.sin(w * s), -0.1 * math.cos(w * s))
        quat_d = _quat_yaw_pitch_roll(yaw + 0.01, 0.1 * math.sin(w * s), -0.1 * math.cos(w * s))
        om = (0.2 * math.sin(s), 0.1 * math.cos(s), 0.05)
        om_cmd = (0.21 * math.sin(s), 0.1 * math.cos(s), 0.05)
        dhat = (0.02 * (1 - math.exp(-s / 3)), -0.015 * (1 - math.exp(-s / 3)), 0.0)
        out["/state"].append((t, {
            "phase": ph, "p_L_ned": p_L, "v_L_ned": vref, "p_Q_ned": p_Q, "v_Q_ned": vref,
            "q": q, "omega_L": (0.0, 0.0, w), "quat_ned_frd": quat, "omega_frd": om}))
        out["/reference"].append((t, {"p_L_ref_ned": ref, "v_L_ref_ned": vref,
                                      "a_L_ref_ned": aref, "yaw_ref": yaw}))
        out["/control"].append((t, {
            "phase": ph, "controller": "slungload", "thrust_n": 3.0 + 0.1 * math.sin(s),
            "thrust_norm": 0.45 + 0.01 * math.sin(s), "omega_cmd_frd": om_cmd,
            "omega_d_frd": om, "q_d": q, "R_d_quat": quat_d, "delta_hat_frd": dhat,
            "f_load_ned": (0.01 * math.sin(s), 0.02, 0.0), "f_vehicle_ned": (0.0, 0.0, 0.0),
            "drag_c_load": 0.01, "drag_c_vehicle": 0.002 * s, "wind_ned": (1.5, -0.8, 0.0),
            "psi_att": 0.3 * math.exp(-s), "e_x": e, "e_q": (0.0, 0.0, 0.0), "taut": s >= 4.0}))
        out["/timing"].append((t, {
            "compute_s": 3e-4 + 1e-5 * (k % 7), "arrival_to_send_s": 6e-4 + 1e-5 * (k % 11),
            "period_s": 0.01, "overrun": k % 997 == 0, "frame_age_s": 0.005}))
        for body, p in (("quad", p_Q), ("load", p_L)):
            bad = k % 500 == 250 and body == "load"
            out["/mocap"].append((t, {
                "stamp": t - 0.005, "body": body, "p_ned": p, "quat_ned_frd": quat,
                "accepted": not bad, "reason": "jump" if bad else ""}))
        out["/truth"].append((t, {"p_L_ned": p_L, "p_Q_ned": p_Q, "q": q,
                                  "delta_true_frd": (0.02, -0.015, 0.0)}))
        sp = int(s * 45.0)
        if sp != last_sp:
            last_sp = sp
            out["/setpoint"].append((t, {"seq": sp, "omega_frd": om_cmd, "thrust_norm": 0.45,
                                         "sent": True, "bytes": 51}))
        if k % 10 == 0:
            out["/vehicle"].append((t, {
                "armed": 2.0 <= s < 58.0, "mode": "OFFBOARD", "landed_state": 2,
                "battery_v": 12.4 - 0.01 * s, "link_alive": True}))
        if ph != last_phase:
            out["/event"].append((t, {"kind": "phase", "text": f"{last_phase} -> {ph}"}))
            last_phase = ph
    return out


METADATA = {"config": {"profile": "paper-lab", "trajectory": "circle", "controller": "slungload"},
            "version": {"companion": "0.1.0"}}


def write_synthetic_log(path: Path, flight: dict[str, list], **kw) -> FlightLog:
    """All records in time order (as the loop would write them), with METADATA; closed."""
    items = sorted(((t, i, topic, rec) for topic, rows in flight.items()
                    for i, (t, rec) in enumerate(rows)), key=lambda x: (x[0], x[1]))
    with FlightLog(path, validate=True, max_queue=1_000_000, **kw) as log:
        for name, data in METADATA.items():
            log.metadata(name, data)
        for t, _, topic, rec in items:
            log.write(topic, t, rec)
    return log


@pytest.fixture(scope="module")
def flight() -> dict[str, list]:
    return synthetic_flight()


@pytest.fixture(scope="module")
def logged(flight, tmp_path_factory) -> tuple[Path, FlightLog]:
    path = tmp_path_factory.mktemp("flightlog") / "flight.mcap"
    return path, write_synthetic_log(path, flight)


def test_that_read_log_returns_exactly_what_was_written(flight, logged):
    path, log = logged
    assert log.stats().dropped == 0 and log.stats().encode_errors == 0
    topics = read_log(path)
    for topic, rows in flight.items():
        got = topics[topic]
        assert len(got["t"]) == len(rows), topic
        np.testing.assert_allclose(got["t"], [t for t, _ in rows], rtol=0, atol=1e-12)
        for field in rows[0][1]:
            want = [rec[field] for _, rec in rows]
            col = got[field]
            if isinstance(want[0], str):
                assert col == want, (topic, field)
            elif isinstance(want[0], bool):
                assert col.dtype == bool and col.tolist() == want, (topic, field)
            elif isinstance(want[0], int):
                assert col.dtype == np.int64 and col.tolist() == want, (topic, field)
            else:
                want_arr = np.asarray(want, dtype=float)
                assert col.shape == want_arr.shape, (topic, field, col.shape)
                np.testing.assert_allclose(col, want_arr, rtol=0, atol=1e-12, err_msg=field)
    assert topics["/state"]["p_L_ned"].shape == (6000, 3)
    assert topics["/control"]["R_d_quat"].shape == (6000, 4)


def test_that_counts_and_metadata_survive(flight, logged):
    path, _ = logged
    data = load_log(path)
    assert data.truncated == ""
    assert data.counts == {topic: len(rows) for topic, rows in flight.items()}
    assert data.counts["/setpoint"] == 2700 and data.counts["/vehicle"] == 600
    assert data.counts["/mocap"] == 12000 and data.counts["/event"] == 5
    assert data.metadata == METADATA


def test_that_the_file_is_what_foxglove_reads(flight, logged):
    """Foxglove: message encoding "json", schema encoding "jsonschema", and its JSON Schema parser
    (mcap-support parseJsonSchema) accepts only one string ``type`` per property; indexed file."""
    path, _ = logged
    allowed = {"boolean", "string", "number", "integer", "object", "array"}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, "no chunk index"
        assert summary.statistics.message_count == sum(len(r) for r in flight.values())
        assert {c.topic for c in summary.channels.values()} == set(TOPICS)
        for channel in summary.channels.values():
            assert channel.message_encoding == "json"
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema"
            doc = json.loads(schema.data)
            assert doc["type"] == "object"
            assert set(doc["properties"]) == {f for f, _, _ in TOPICS[channel.topic]}
            for name, prop in doc["properties"].items():
                assert isinstance(prop["type"], str) and prop["type"] in allowed, name
                if prop["type"] == "array":
                    assert prop["items"]["type"] in allowed - {"array"}, name
        n = 0
        for _, _channel, message in reader.iter_messages(topics=["/control"]):
            rec = json.loads(message.data, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
            assert message.log_time == message.publish_time == round(rec["t"] * 1e9)
            n += 1
        assert n == len(flight["/control"])


def test_that_non_finite_and_none_values_are_null_in_the_file_and_nan_when_read(tmp_path):
    path = tmp_path / "nan.mcap"
    with FlightLog(path) as log:
        for k, p in enumerate([(1.0, math.nan, 2.0), None, (math.inf, 0.0, 0.0)]):
            log.write("/reference", 1.0 + k, {"p_L_ref_ned": p, "v_L_ref_ned": np.zeros(3),
                                              "a_L_ref_ned": (0.0, 0.0, 0.0),
                                              "yaw_ref": np.float64(k) if k != 1 else None})
    with open(path, "rb") as fh:
        raw = [m.data for _, _, m in make_reader(fh).iter_messages()]
    assert all(b"NaN" not in r and b"Infinity" not in r for r in raw)
    assert json.loads(raw[0])["p_L_ref_ned"] == [1.0, None, 2.0]
    got = read_log(path)["/reference"]
    np.testing.assert_array_equal(np.isnan(got["p_L_ref_ned"]),
                                  [[False, True, False], [True, True, True], [True, False, False]])
    np.testing.assert_array_equal(got["yaw_ref"], [0.0, np.nan, 2.0])


def test_that_an_unknown_topic_raises_naming_it(tmp_path):
    with FlightLog(tmp_path / "x.mcap", validate=False) as log:
        with pytest.raises(ValueError, match="'/staet'"):
            log.write("/staet", 1.0, {})
        assert log.stats().dropped == 0


@pytest.mark.parametrize(
    ("record", "match"),
    [
        ({"kind": "x", "txt": "y"}, "unknown field.*'txt'"),
        ({"kind": "x"}, "missing field.*'text'"),
        ({"kind": 3, "text": "y"}, "'kind': expected string"),
    ],
)
def test_that_debug_mode_checks_fields_and_kinds(tmp_path, record, match):
    with FlightLog(tmp_path / "x.mcap", validate=True) as log:
        with pytest.raises(ValueError, match=match):
            log.write("/event", 1.0, record)


def test_that_debug_mode_checks_vectors_bools_and_time():
    good = {"seq": 1, "omega_frd": (0.0, 0.0, 0.0), "thrust_norm": 0.5, "sent": True, "bytes": 51}
    check_record("/setpoint", 1.0, good)
    with pytest.raises(ValueError, match="'omega_frd': expected vec3"):
        check_record("/setpoint", 1.0, {**good, "omega_frd": (0.0, 0.0)})
    with pytest.raises(ValueError, match="'sent': expected boolean"):
        check_record("/setpoint", 1.0, {**good, "sent": 1})
    with pytest.raises(ValueError, match="t: expected a finite number"):
        check_record("/setpoint", math.nan, good)
    with pytest.raises(ValueError, match="differs"):
        check_record("/setpoint", 1.0, {**good, "t": 2.0})


def test_that_write_is_cheap_and_never_blocks(tmp_path):
    """60 000 calls (100 s of 100 Hz × 6 topics) in a burst: the per-call cost percentiles."""
    rec = {"compute_s": 3e-4, "arrival_to_send_s": 6e-4, "period_s": 0.01, "overrun": False,
           "frame_age_s": 0.005}
    cost_ns = np.empty(60_000)
    with FlightLog(tmp_path / "cost.mcap", validate=False, max_queue=100_000) as log:
        for k in range(cost_ns.size):
            t = 1.0 + k * 1e-3
            start = time.perf_counter_ns()
            log.write("/timing", t, rec)
            cost_ns[k] = time.perf_counter_ns() - start
    p50_us, p99_us = np.percentile(cost_ns, [50, 99]) / 1e3
    print(f"write() cost p50 {p50_us:.2f} us, p99 {p99_us:.2f} us")
    assert p50_us < 5.0 and p99_us < 50.0, (p50_us, p99_us)
    assert log.stats().dropped == 0 and log.stats().written == cost_ns.size


def test_that_a_100_hz_loop_with_6_topics_drops_nothing(flight, tmp_path):
    topics = ("/state", "/reference", "/control", "/timing", "/mocap", "/setpoint")
    steps = 200
    with FlightLog(tmp_path / "rt.mcap", validate=False, flush_interval_s=0.5) as log:
        next_t = time.monotonic()
        for k in range(steps):
            next_t += 0.01
            time.sleep(max(0.0, next_t - time.monotonic()))
            for topic in topics:
                log.write(topic, time.monotonic(), flight[topic][k][1])
    stats = log.stats()
    assert stats.dropped == 0 and stats.written == steps * len(topics)
    assert stats.max_queued < 200, stats  # the writer keeps up; the queue never builds up
    assert stats.flushes >= 3  # periodic flushes happened during the 2 s
    assert load_log(tmp_path / "rt.mcap").counts["/control"] == steps


def test_that_a_full_queue_drops_and_counts_instead_of_blocking(tmp_path):
    n = 20_000
    with FlightLog(tmp_path / "full.mcap", validate=False, max_queue=50) as log:
        start = time.perf_counter()
        for k in range(n):
            log.write("/event", 1.0 + k * 1e-4, {"kind": "k", "text": "x" * 200})
        burst_s = time.perf_counter() - start
    stats = log.stats()
    assert stats.dropped > 0 and stats.written + stats.dropped == n, stats
    assert stats.max_queued <= 50
    assert burst_s < 0.5, burst_s  # ~1 µs per call: the caller never waited for the disk
    assert load_log(tmp_path / "full.mcap").counts["/event"] == stats.written


def test_that_close_is_idempotent_and_later_writes_are_dropped(tmp_path):
    log = FlightLog(tmp_path / "c.mcap", validate=False)
    log.write("/event", 1.0, {"kind": "a", "text": "b"})
    log.close()
    log.close()
    log.write("/event", 2.0, {"kind": "a", "text": "late"})
    assert log.stats().dropped == 1
    with pytest.raises(ValueError, match="closed"):
        log.metadata("late", {"a": "b"})
    data = load_log(tmp_path / "c.mcap")
    assert data.counts["/event"] == 1 and data.truncated == ""


def test_that_flush_puts_records_on_disk_before_close(tmp_path):
    path = tmp_path / "f.mcap"
    log = FlightLog(path, validate=False, flush_interval_s=3600.0)
    for k in range(50):
        log.write("/event", 1.0 + k, {"kind": "k", "text": str(k)})
    assert log.flush(timeout_s=5.0)
    data = load_log(path)  # unfinished: no summary yet, read sequentially
    assert data.counts["/event"] == 50 and data.truncated != ""
    log.close()
    assert load_log(path).truncated == ""


def test_that_a_cut_file_reads_up_to_its_last_complete_chunk(tmp_path):
    path = tmp_path / "cut.mcap"
    log = FlightLog(path, validate=False, flush_interval_s=3600.0)
    for chunk in range(5):
        for k in range(100):
            log.write("/event", 1.0 + chunk * 100 + k, {"kind": "k", "text": str(chunk * 100 + k)})
        assert log.flush()
    log.close()
    whole = path.read_bytes()
    with open(path, "rb") as fh:
        chunks = sorted(make_reader(fh).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) == 5  # one per flush
    for i, chunk in enumerate(chunks):  # cut in the middle of chunk i: chunks 0..i-1 survive
        cut = tmp_path / f"cut{i}.mcap"
        cut.write_bytes(whole[: chunk.chunk_start_offset + chunk.chunk_length // 2])
        data = load_log(cut)
        texts = data.topics.get("/event", {}).get("text", [])
        assert data.truncated != ""
        assert texts == [str(k) for k in range(100 * i)], (i, len(texts))
        assert data.counts.get("/event", 0) == 100 * i  # chunk 0 also holds the channels


def test_that_bad_files_raise_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not an MCAP flight log \\(no such file\\)"):
        load_log(tmp_path / "missing.mcap")
    text = tmp_path / "notes.txt"
    text.write_text("hello, this is not MCAP\n")
    with pytest.raises(NotAnMcapError, match=rf"^{text}: not an MCAP flight log \("):
        read_log(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(NotAnMcapError, match="empty file"):
        read_log(empty)


def test_that_foreign_channels_are_counted_not_decoded_and_odd_fields_stay_lists(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        cdr = w.register_channel("/ros/pose", "cdr", w.register_schema("P", "ros2msg", b"x"))
        js = w.register_channel("/misc", "json", 0)
        for k in range(3):
            w.add_message(cdr, k, b"\x00\x01\xff", k)
            w.add_message(js, k, json.dumps({"v": [1.0] * (k + 1), "n": k}).encode(), k)
        w.finish()
    data = load_log(path)
    assert data.counts == {"/ros/pose": 3, "/misc": 3} and "/ros/pose" not in data.topics
    assert data.topics["/misc"]["v"] == [[1.0], [1.0, 1.0], [1.0, 1.0, 1.0]]  # ragged: a list
    assert data.topics["/misc"]["n"].tolist() == [0, 1, 2]


def test_that_append_records_adds_truth_in_time_order(flight, tmp_path):
    path = tmp_path / "a.mcap"
    part = {k: v[:300] for k, v in flight.items() if k not in ("/truth", "/mocap")}
    write_synthetic_log(path, part)
    rows = [{"t": t, **rec} for t, rec in flight["/truth"][:300]]
    assert append_records(path, "/truth", rows) == 300
    data = load_log(path)
    assert data.truncated == "" and data.metadata == METADATA
    assert data.counts["/truth"] == 300 and data.counts["/control"] == 300
    np.testing.assert_array_equal(data.topics["/truth"]["p_L_ned"],
                                  [rec["p_L_ned"] for _, rec in flight["/truth"][:300]])
    np.testing.assert_array_equal(data.topics["/state"]["t"],
                                  [t for t, _ in flight["/state"][:300]])
    with open(path, "rb") as fh:
        times = [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert times == sorted(times)
    with pytest.raises(ValueError, match="'/tru'"):
        append_records(path, "/tru", rows)


# --- processes -----------------------------------------------------------------------------

_CHILD = """
import os, sys, time
from companion.runtime.flightlog import FlightLog
log = FlightLog(sys.argv[1], flush_interval_s=float(sys.argv[2]), validate=False)
if sys.argv[3] == "close_on_signals":
    log.close_on_signals()
log.metadata("run", {"pid": str(os.getpid())})
i = 0
while True:
    log.write("/event", time.monotonic(), {"kind": "tick", "text": str(i)})
    print(i, flush=True)
    i += 1
    time.sleep(0.005)
"""


def _default_signals() -> None:
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def _run_child(path: Path, interval_s: float, mode: str, sig: int, after_lines: int,
               extra_s: float = 0.0) -> tuple[int, list[tuple[float, int]], float]:
    """Start the writer child, wait for ``after_lines`` records (+ ``extra_s``), send ``sig``.
    Returns (exit code, [(arrival time, index)], signal time)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # SIG_DFL for SIGINT and SIGHUP in the child: a suite started in the background by a
    # non-interactive shell inherits SIGINT *ignored*, one under nohup SIGHUP, and the child would
    # then never see the signal under test
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(interval_s), mode],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                            cwd=ROOT, start_new_session=True,
                            preexec_fn=_default_signals)
    lines: list[tuple[float, int]] = []
    try:
        deadline = time.monotonic() + 30.0
        while len(lines) < after_lines and time.monotonic() < deadline:
            lines.append((time.monotonic(), int(proc.stdout.readline())))
        t_end = time.monotonic() + extra_s
        while time.monotonic() < t_end:
            lines.append((time.monotonic(), int(proc.stdout.readline())))
        t_sig = time.monotonic()
        proc.send_signal(sig)
        rest, _ = proc.communicate(timeout=20.0)
        lines += [(math.inf, int(x)) for x in rest.split()]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, lines, t_sig


@pytest.mark.sitl
@pytest.mark.parametrize(("sig", "mode"), [(signal.SIGTERM, "close_on_signals"),
                                           (signal.SIGHUP, "close_on_signals"),
                                           (signal.SIGINT, "default")])
def test_that_a_signalled_process_leaves_a_complete_log_with_every_record(tmp_path, sig, mode):
    path = tmp_path / "sig.mcap"
    code, lines, _ = _run_child(path, 1.0, mode, sig, after_lines=100)
    assert code == -sig, code  # closed, then died of the signal as before (exit status kept)
    data = load_log(path)
    assert data.truncated == ""  # summary and index written
    texts = data.topics["/event"]["text"]
    printed = max(i for _, i in lines)
    assert texts == [str(k) for k in range(len(texts))]
    assert len(texts) >= printed + 1, (len(texts), printed)
    assert data.metadata["run"]["pid"]


@pytest.mark.sitl
def test_that_a_killed_process_keeps_everything_before_the_last_periodic_flush(tmp_path):
    path = tmp_path / "kill.mcap"
    interval_s = 0.1
    code, lines, t_kill = _run_child(path, interval_s, "none", signal.SIGKILL, after_lines=50,
                                     extra_s=0.5)
    assert code == -signal.SIGKILL
    data = load_log(path)
    assert data.truncated != ""  # no summary: read sequentially up to the last complete chunk
    texts = data.topics["/event"]["text"]
    assert texts == [str(k) for k in range(len(texts))]
    # Everything written well before the kill (4 flush intervals of margin) is on disk.
    old = max(i for t, i in lines if t < t_kill - 4 * interval_s)
    assert len(texts) >= old + 1, (len(texts), old)
    assert len(texts) <= max(i for _, i in lines) + 1
