"""A flight log survives a killed process (issue #13 item 5): after SIGKILL the MCAP file is read
by the standard ``mcap`` readers (``make_reader`` (seeking), ``NonSeekingReader``, ``StreamReader``:
what Foxglove does) without an exception, with every message flushed before the kill, on the
declared channels and schemas (JSON Schema, and the protobuf /scene and /tf); the project's reader
agrees. And at every intermediate state of the writer's file writes (a kill *during* a write), the
file is still read, with either the old or the new messages."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from companion.runtime.flightlog import TOPICS, FlightLog, McapFile, load_log

ROOT = Path(__file__).resolve().parents[3]
STEP_TOPICS = ("/state", "/reference", "/control", "/timing", "/setpoint")
SCENE = ("/scene", "/tf", "/plots", "/health")
PAGE = 4096

# One 100 Hz control step's records (the topics FlightRecorder writes), then the scene feed on the
# writer thread (FlightLog.derive, as `companion run --live` / the flight does). After each explicit
# flush() the child prints "<steps> <derived messages>": all of them are on disk at that moment.
_CHILD = r"""
import math, os, sys, time
from companion.runtime.flightlog import FlightLog
from companion.runtime.foxglove_scene import SceneFeed

log = FlightLog(sys.argv[1], flush_interval_s=float(sys.argv[2]), validate=False)
log.derive(SceneFeed(rate_hz=30.0, track_s=2.0))
log.metadata("run", {"pid": str(os.getpid())})
Z = (0.0, 0.0, 0.0)
k = 0
while True:
    t = 1.0 + 0.01 * k
    p_L = (math.cos(t), math.sin(t), -1.0)
    log.write("/state", t, {"t": t, "phase": "track", "p_L_ned": p_L, "v_L_ned": Z, "p_Q_ned": (p_L[0], p_L[1], -2.0),
                            "v_Q_ned": Z, "q": (0.0, 0.0, 1.0), "omega_L": Z, "quat_ned_frd": (1.0, 0.0, 0.0, 0.0),
                            "omega_frd": (0.1, -0.2, 0.3)})
    log.write("/reference", t, {"t": t, "p_L_ref_ned": p_L, "v_L_ref_ned": Z, "a_L_ref_ned": Z, "yaw_ref": 0.0})
    log.write("/control", t, {"t": t, "phase": "track", "controller": "slungload", "thrust_n": 2.5, "thrust_norm": 0.45,
                              "omega_cmd_frd": Z, "omega_d_frd": Z, "q_d": (0.0, 0.0, 1.0), "R_d_quat": (1.0, 0.0, 0.0, 0.0),
                              "delta_hat_frd": Z, "f_load_ned": Z, "f_vehicle_ned": Z, "drag_c_load": 0.0,
                              "drag_c_vehicle": 0.0, "wind_ned": Z, "psi_att": 0.01, "e_x": (0.05, 0.0, 0.0),
                              "e_q": Z, "taut": True})
    log.write("/timing", t, {"t": t, "compute_s": 4e-4, "arrival_to_send_s": 6e-4, "period_s": 0.01,
                             "overrun": False, "frame_age_s": 0.005})
    log.write("/setpoint", t, {"t": t, "seq": k, "omega_frd": Z, "thrust_norm": 0.45, "sent": True, "bytes": 51})
    k += 1
    if k % 20 == 0:
        assert log.flush(timeout_s=10.0)
        print(k, log.stats().derived, flush=True)
    time.sleep(0.0005)
"""


def _kill_child(path: Path, interval_s: float, flushes: int, extra_s: float) -> tuple[int, int, int]:
    """Run the writer child, wait for ``flushes`` reported flushes (+ ``extra_s``), SIGKILL it.
    Returns (exit code, steps flushed, derived messages flushed) of the last report."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(interval_s)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT, start_new_session=True)
    last = (0, 0)
    try:
        for _ in range(flushes):
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            last = tuple(int(x) for x in line.split())
        time.sleep(extra_s)
        os.kill(proc.pid, signal.SIGKILL)  # (the reports printed after `last` are not counted)
        proc.communicate(timeout=20.0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, last[0], last[1]


def _read_all(path: Path) -> dict:
    """Everything the three standard readers give; any exception fails the test."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        seeking = [(c.topic, m) for _, c, m in reader.iter_messages()]
    with open(path, "rb") as fh:
        ordered = [(c.topic, m) for _, c, m in NonSeekingReader(fh).iter_messages()]  # log-time order: all or nothing
    with open(path, "rb") as fh:
        records = list(StreamReader(fh, validate_crcs=True).records)
    schemas = {r.id: r for r in records if isinstance(r, Schema)}
    channels = {r.id: r for r in records if isinstance(r, Channel)}
    stream = [(channels[r.channel_id].topic, r) for r in records if isinstance(r, Message)]
    return {"summary": summary, "seeking": seeking, "ordered": ordered, "stream": stream, "schemas": schemas,
            "channels": channels, "footer": [r for r in records if isinstance(r, Footer)]}


@pytest.mark.sitl
@pytest.mark.parametrize(("interval_s", "flushes", "extra_s"), [(0.05, 8, 0.037), (1.0, 5, 0.0)])
def test_that_a_killed_writer_leaves_a_log_the_standard_mcap_readers_read(tmp_path, interval_s, flushes, extra_s):
    path = tmp_path / "killed.mcap"
    code, steps, derived = _kill_child(path, interval_s, flushes, extra_s)
    assert code == -signal.SIGKILL
    got = _read_all(path)  # raised RecordLengthLimitExceeded (seeking) / EndOfFile before the fix
    assert got["summary"] is None  # killed: no summary, the seeking reader scans the file linearly
    assert len(got["footer"]) == 1 and got["footer"][0].summary_start == 0
    counts = Counter(topic for topic, _ in got["stream"])
    for key in ("seeking", "ordered"):  # the three readers give the same messages
        assert Counter(topic for topic, _ in got[key]) == counts, key
    for topic in STEP_TOPICS:  # every step flushed before the kill, maybe a few more
        assert counts[topic] >= steps, (topic, counts[topic], steps)
    assert sum(counts[t] for t in SCENE) >= derived > 0
    seq = [m.sequence for topic, m in got["stream"] if topic == "/setpoint"]
    assert seq == list(range(1, len(seq) + 1))  # no message lost or doubled in the middle
    by_topic = {c.topic: c for c in got["channels"].values()}
    assert set(by_topic) == set(TOPICS) | set(SCENE)
    for topic in TOPICS:
        c = by_topic[topic]
        assert (c.message_encoding, got["schemas"][c.schema_id].encoding) == ("json", "jsonschema"), topic
    for topic in ("/scene", "/tf"):
        c = by_topic[topic]
        assert (c.message_encoding, got["schemas"][c.schema_id].encoding) == ("protobuf", "protobuf"), topic
        assert counts[topic] > 0
    data = load_log(path)  # the project's reader agrees, and says the log is unfinished
    assert data.truncated != ""
    assert {t: n for t, n in data.counts.items() if n} == dict(counts)
    assert data.metadata["run"]["pid"]


def test_that_a_cleanly_closed_log_keeps_its_summary_and_index(tmp_path):
    path = tmp_path / "clean.mcap"
    with FlightLog(path, validate=False, flush_interval_s=0.01) as log:
        for k in range(300):
            log.write("/event", 1.0 + 0.01 * k, {"kind": "k", "text": str(k)})
            if k % 50 == 0:
                assert log.flush()
    got = _read_all(path)
    assert got["summary"] is not None and len(got["summary"].chunk_indexes) >= 6
    assert got["summary"].statistics.message_count == 300
    assert [m.sequence for _, m in got["seeking"]] == list(range(1, 301))  # through the chunk index
    assert len(got["stream"]) == len(got["ordered"]) == 300
    assert load_log(path).truncated == ""


# --- a kill during a write: every intermediate state of the file ------------------------------

def _images(before: bytes, ops: list[tuple[int, bytes]], rng: random.Random):
    """The file after ops[:i] and the first n bytes of ops[i] (a write cut by a kill). The kernel
    copies a write page by page and stops between pages for a fatal signal, so every op is cut at
    every page boundary of the file; the bulk write (op 1) and the padding (op 2), which the
    design makes safe against any cut, also at every byte of their first record's header (what
    decides how a reader goes on) and at 12 random bytes beyond.
    Yields (label, bytes)."""
    img = bytearray(before)
    for i, (off, data) in enumerate(ops):
        cuts = {0, len(data), *(p - off for p in range(-(-off // PAGE) * PAGE, off + len(data), PAGE))}
        if i in (1, 2):  # every byte of the record header (opcode, length), 12 random cuts beyond
            cuts |= {*range(min(len(data), 12) + 1), len(data) - 1, *rng.sample(range(len(data)), min(12, len(data)))}
        for n in sorted(cuts):
            cut = bytearray(img)
            part = data[:n]
            if n and off > len(cut):
                cut.extend(bytes(off - len(cut)))  # a hole reads as zeros (a write of 0 bytes makes none)
            cut[off:off + len(part)] = part
            yield f"op {i} byte {n}/{len(data)}", bytes(cut)
        if off > len(img):
            img.extend(bytes(off - len(img)))
        img[off:off + len(data)] = data
    yield "done", bytes(img)


def _messages_or_fail(path: Path, label: str) -> int:
    with open(path, "rb") as fh:
        n1 = sum(1 for _ in make_reader(fh).iter_messages())
    with open(path, "rb") as fh:
        n2 = sum(1 for _ in NonSeekingReader(fh).iter_messages())
    assert n1 == n2, label
    assert sum(load_log(path).counts.values()) == n1, label
    return n1


def test_that_every_state_of_an_interrupted_write_is_read_with_the_old_or_the_new_messages(tmp_path):
    """FlightLog's file (flightlog.McapFile) under an mcap Writer: each commit's writes cut at
    every byte: the readers never raise and see the messages of the last complete commit or of
    the new one; the last commit (close) adds the summary."""
    rng = random.Random(13)
    path = tmp_path / "w.mcap"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        out = McapFile(fd, fsync=False)
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        ch = w.register_channel("/event", "json", w.register_schema("E", "jsonschema", b"{}"))
        out.commit()
        total = 0
        for round_ in range(4):
            final = round_ == 3
            before = path.read_bytes()
            n_new = (37, 5, 20, 0)[round_]  # the last round: close; round 2 spans several pages
            for k in range(n_new):
                text = rng.randbytes(600 if round_ == 2 else 1 + k % 17).hex().encode()  # (zstd: not compressible)
                w.add_message(ch, total + k, b'{"text": "%s"}' % text, total + k, total + k + 1)
            if final:
                ops = out.finish(w)
            else:
                w.flush()
                ops = out.commit()
            assert ops and path.read_bytes() != before
            assert round_ != 2 or len(ops[1][1]) > 2 * PAGE
            probe = tmp_path / "probe.mcap"
            seen = set()
            for label, img in _images(before, ops, rng):
                probe.write_bytes(img)
                seen.add(_messages_or_fail(probe, f"round {round_}, {label}"))
            assert seen == ({total, total + n_new} if n_new else {total}), seen
            total += n_new
            assert _messages_or_fail(path, "file") == total
    finally:
        os.close(fd)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count == total


def test_that_the_end_records_never_straddle_a_page(tmp_path):
    """The writes that extend the file (the END of a commit, the footer of the close) lie within
    one page, so a kill cannot cut them: over 300 logs of random sizes, some of which put them
    across a page boundary unless moved."""
    rng = random.Random(5)
    moved_end = moved_footer = 0
    for k in range(300):
        path = tmp_path / f"{k}.mcap"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            out = McapFile(fd, fsync=False)
            w = Writer(out, compression=CompressionType.NONE)
            w.start(profile="", library="test")
            ch = w.register_channel("/event", "json", w.register_schema("E", "jsonschema", b"{}"))
            out.commit()
            for _ in range(2):
                for i in range(rng.randrange(1, 40)):
                    w.add_message(ch, i, b'{"t": "%s"}' % (b"x" * rng.randrange(1, 200)), i)
                w.flush()
                natural = out.tell()  # where the END would go unmoved
                ops = out.commit()
                off, end = ops[0]
                assert end[-8:] == b"\x89MCAP0\r\n" and off // PAGE == (off + len(end) - 1) // PAGE
                moved_end += natural // PAGE != (natural + len(end) - 1) // PAGE
            ops = out.finish(w)
            for off, data in (ops[0], ops[3]):
                assert len(data) == 37 and off // PAGE == (off + 36) // PAGE
            moved_footer += ops[1][1][0] == 0x80  # a padding record in front of the Data End
        finally:
            os.close(fd)
        if k % 50 == 0:
            assert _messages_or_fail(path, str(k)) > 0
    assert moved_end >= 3 and moved_footer >= 1, (moved_end, moved_footer)
