"""Flight log in MCAP (opens in Foxglove): a non-blocking writer for the 100 Hz loop.

The topic table is ``flightlog_topics.TOPICS``; the reader (``read_log``, ``load_log``,
``append_records``) lives in ``flightlog_read`` and is re-exported here.

One channel per topic of ``TOPICS``, all declared when the file is opened; messages are JSON
(``message_encoding "json"``) with a JSON Schema per channel (``schema encoding "jsonschema"``),
which is what Foxglove reads. Schemas use one ``type`` per property (Foxglove's JSON Schema
parser rejects type unions), so a value that does not apply (a quad-only flight has no ``q_d``)
or is not finite is written as JSON ``null``. ``log_time`` = ``publish_time`` = the record's ``t``
[s on the companion's monotonic clock] in integer nanoseconds.

Writing. ``FlightLog.write(topic, t, record)`` appends ``(topic, t, record)`` to a bounded deque
and returns; a writer thread encodes, chunks (zstd) and writes. A full queue never
blocks the caller: the record is dropped and counted in ``dropped``. The record is taken by
reference: do not mutate it after ``write`` (pass a fresh dict, tuples for vectors). The writer
thread finalises the current chunk and commits it to the file (and fsyncs) every
``flush_interval_s``, so a process that dies without closing (SIGKILL, power cut) keeps every
record up to the last periodic flush.

A killed run's file is a valid MCAP file (``McapFile``). The mcap ``Writer`` writes into memory;
each commit puts the new bytes in the file so that the file always ends on a Data End, a Footer
with ``summary_start = 0`` ("no summary") and the magic, which is what the standard readers need
to read a file without a summary: ``mcap.reader.make_reader`` (it reads the footer, then falls
back to a linear scan) and ``NonSeekingReader``/``StreamReader`` (they stop at the footer);
Foxglove opens an unindexed file by such a scan too (not tested here). It does so even when the
kill lands in the middle of a write: the new bytes go in behind the old end, which masks them
until a last small write turns the old end into a private padding record (MCAP opcodes
0x80-0xFF, skipped by every reader). Those two writes leave a readable file wherever they are
cut; the writes that extend the file (the new end, the close's footer) are placed within one
page, which a kill does not cut (the kernel copies a write page by page and stops for a fatal
signal only between pages). So the readers read the file at every point, with the messages of
the last or of the new commit (tests/unit/runtime/test_flightlog_kill.py cuts each write at
every page boundary, and the other two at every byte). A clean close writes the summary and
index the same way. ``read_log`` also reads a file cut short (a copy interrupted, a disk full)
up to its last complete chunk.

Closing. ``close()`` (idempotent) drains the queue and writes the MCAP summary and index. It runs
on ``with FlightLog(...)`` exit and from ``atexit``, which covers a normal exit, an uncaught
exception and Ctrl-C with Python's default SIGINT handler (KeyboardInterrupt unwinds). A process
killed by SIGTERM or SIGHUP runs neither: call ``close_on_signals()`` from the main thread to
install handlers that close the log and then chain to the handler that was there before (the
default one re-raises the signal, so the exit status still says "killed by SIGTERM"). SIGINT is
deliberately not taken: the flight sequence turns Ctrl-C into "land" and closes the log itself.

Derived channels (the Foxglove scene). ``derive(feed, sinks)`` hands every record, on the writer
thread, to ``feed.feed(topic, t, record)`` (a ``foxglove_scene.SceneFeed``); what it returns,
``[(topic, t, bytes)]``, is written on the feed's ``CHANNELS`` (registered on first use, their
own schema and message encodings: protobuf ``foxglove.SceneUpdate`` / ``foxglove.FrameTransforms``
with the SDK's FileDescriptorSets, JSON for the plots) and passed to each ``sink(topic, t_ns,
data)`` (the live view). The control loop pays nothing for it: ``write`` is unchanged. A feed or
sink that raises is counted (``derive_errors``) and logged once; the flight log goes on.

Debug mode (``validate=True``, or by default under pytest or with ``COMPANION_LOG_VALIDATE=1``)
checks every record's field names and value types against the topic table in ``write`` and
raises ``ValueError`` naming topic and field; off by default in flight to keep ``write`` cheap.
An unknown topic is always a ``ValueError``.
"""

from __future__ import annotations

import atexit
import collections
import copy
import json
import logging
import math
import os
import signal
import struct
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, cast

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from companion.runtime.flightlog_read import (
    LIBRARY,
    MCAP_MAGIC,
    FlightLogData,
    NotAnMcapError,
    append_records,
    load_log,
    read_log,
)
from companion.runtime.flightlog_topics import TOPICS, check_record, encode_record, time_ns, topic_schema

__all__ = [
    "TOPICS", "FlightLog", "FlightLogData", "FlightLogStats", "McapFile", "NotAnMcapError", "append_records",
    "load_log", "read_log",
]

_log = logging.getLogger(__name__)
_POLL_S = 0.01  # writer thread wake-up period when idle [s]
_YIELD_EVERY = 4  # messages encoded between voluntary GIL releases in the writer thread


@dataclass(frozen=True, slots=True)
class FlightLogStats:
    """Writer counters. ``dropped``: records refused (queue full or log closed); ``written``:
    messages handed to the MCAP writer; ``max_queued``: queue high-water mark; ``flushes``:
    periodic and requested flushes; ``encode_errors``: records that could not be JSON-encoded;
    ``derived``: messages of the derived channels written; ``derive_errors``: feed/sink failures."""

    written: int
    dropped: int
    queued: int
    max_queued: int
    flushes: int
    encode_errors: int
    bytes_on_disk: int
    derived: int = 0
    derive_errors: int = 0


# --- the file: always a valid MCAP file, also after a kill mid-write ---------------------------

_OP_FOOTER, _OP_DATA_END, _OP_PAD = 0x02, 0x0F, 0x80  # MCAP opcodes; 0x80-0xFF: private records
_FOOTER_NO_SUMMARY = struct.pack("<BQQQI", _OP_FOOTER, 20, 0, 0, 0) + MCAP_MAGIC  # 37 B
_END = struct.pack("<BQI", _OP_DATA_END, 4, 0) + _FOOTER_NO_SUMMARY  # Data End + footer + magic, 50 B
_PAGE = 4096  # a write within one page is not cut by a kill (the kernel copies page by page)


def _pad(n: int) -> bytes:
    """A private record of ``n`` >= 9 bytes in all (opcode, length, zeros): readers skip it."""
    return struct.pack("<BQ", _OP_PAD, n - 9) + bytes(n - 9)


class McapFile:
    """The output stream of an ``mcap.writer.Writer`` that keeps the file a valid MCAP file
    between and during writes (module docstring). The Writer writes into memory; ``commit()``
    puts what it wrote in the file and returns the writes it made, ``[(offset, bytes)]``.

    Layout: ``[written][END]`` where END (50 B) = Data End + Footer(summary_start 0) + magic.
    A commit of new bytes N, placed behind END at ``b = len(written) + 50``:

    1. END at ``b + len(N')`` (N' = N + padding so that this END does not straddle a page);
    2. N' at ``b`` (the hole between); fsync;
    3. a 50 B padding record over the old END (its first 9 bytes decide: any prefix of them
       leaves a record that skips the rest); fsync.

    Until 3 the readers stop at the old END's footer (the old messages); after 3 they read on to
    the new one. The final commit (after ``Writer.finish()``: N ends with the real footer and
    magic) writes a summary-less footer in place of the real one first, then N, the padding, and
    the real footer last. ``tell()`` is the offset the Writer's next byte will have in the file
    (its chunk and metadata index offsets are right). Args: ``fd`` open for writing (empty);
    ``fsync``: fdatasync after steps 2 and 3 (a power cut keeps the order of the steps).
    """

    def __init__(self, fd: int, *, fsync: bool = True) -> None:
        self._fd = fd
        self._fsync = fsync
        self._buf = bytearray()
        self._written = 0  # file bytes before the END [B]; the END follows when self._ended
        self._ended = False
        self.commits = 0

    # the Writer's side
    def write(self, data: bytes) -> int:
        self._buf += data
        return len(data)

    def tell(self) -> int:
        return self._written + (len(_END) if self._ended else 0) + len(self._buf)

    def flush(self) -> None:
        """(The Writer calls it; the bytes go to the file on ``commit``.)"""

    # the owner's side
    def plan(self, *, final: bool = False) -> list[tuple[int, bytes]]:
        """The writes ``commit(final=final)`` would make now, in order (class docstring)."""
        return self._plan(final)[0]

    def _plan(self, final: bool) -> tuple[list[tuple[int, bytes]], int]:
        """(writes, file bytes before the END afterwards)."""
        new = bytes(self._buf)
        if not self._ended:  # the first commit (magic, header): one write within the first page
            return [(0, new if final else new + _END)], len(new)
        if not new:
            return [], self._written
        b = self._written + len(_END)
        if final:
            k = len(_FOOTER_NO_SUMMARY)
            if len(new) < k or new[-len(MCAP_MAGIC):] != MCAP_MAGIC:
                raise ValueError("McapFile.commit(final=True): the Writer has not finished (no footer yet)")
            foot = b + len(new) - k
            return [(foot, _FOOTER_NO_SUMMARY), (b, new[:-k]), (self._written, _pad(len(_END))),
                    (foot, new[-k:])], b + len(new)
        end = b + len(new)
        if end // _PAGE != (end + len(_END) - 1) // _PAGE:  # the END would straddle a page: move it
            n = _PAGE - end % _PAGE
            new += _pad(n if n >= 9 else n + _PAGE)
            end = b + len(new)
        return [(end, _END), (b, new), (self._written, _pad(len(_END)))], end

    def finish(self, writer: Writer) -> list[tuple[int, bytes]]:
        """``writer.finish()`` (summary, index, footer) and the final commit; returns the writes.
        The footer is placed within one page of the file (a private record before the Data End
        moves it when needed): its two 37 B writes are then not cut by a kill. The footer's place
        is found by finishing a copy of the writer into a scratch stream first."""
        scratch = McapFile(-1, fsync=False)
        scratch._written, scratch._ended, scratch._buf = self._written, self._ended, bytearray(self._buf)
        copy.deepcopy(writer, {id(self): scratch}).finish()
        foot = scratch.tell() - len(_FOOTER_NO_SUMMARY)
        if self._ended and foot // _PAGE != (foot + len(_FOOTER_NO_SUMMARY) - 1) // _PAGE:
            n = _PAGE - foot % _PAGE
            self.write(_pad(n if n >= 9 else n + _PAGE))
        writer.finish()
        return self.commit(final=True)

    def commit(self, *, final: bool = False) -> list[tuple[int, bytes]]:
        """Put what the Writer wrote since the last commit in the file; returns the writes made.
        ``final``: the Writer has finished (summary, footer): the file is complete."""
        ops, written = self._plan(final)
        for i, (off, data) in enumerate(ops):
            view = memoryview(data)
            while view:  # a short write (a signal, a quota) continues where it stopped
                n = os.pwrite(self._fd, view, off)
                view, off = view[n:], off + n
            if self._fsync and i >= 1:  # after the new bytes, before unmasking them; and at the end
                os.fdatasync(self._fd)
        if ops:
            self._written, self._ended = written, not final
            self._buf.clear()
            self.commits += 1
        return ops


def _default_validate() -> bool:
    return os.environ.get("COMPANION_LOG_VALIDATE", "") not in ("", "0") or (
        "PYTEST_CURRENT_TEST" in os.environ)


class FlightLog:
    """MCAP flight log written by a background thread; see the module docstring.

    Args:
        path: output file (parents created; an existing file is replaced).
        flush_interval_s: chunk + file flush period [s]; bounds the data lost by a crash.
        clock: time source for the flush period (injectable for tests).
        max_queue: queue bound [records]; beyond it ``write`` drops and counts.
        validate: check records against the topic table (default: see module docstring).
        fsync: fdatasync in each periodic flush (survives a power cut, not only a crash).
    """

    def __init__(self, path: str | os.PathLike, *, flush_interval_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, max_queue: int = 50_000,
                 validate: bool | None = None, fsync: bool = True) -> None:
        if not (flush_interval_s > 0.0 and math.isfinite(flush_interval_s)):
            raise ValueError(
                f"flush_interval_s: expected a finite number > 0, got {flush_interval_s!r}")
        if max_queue < 1:
            raise ValueError(f"max_queue: expected >= 1, got {max_queue!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.dropped = 0
        self._validate = _default_validate() if validate is None else bool(validate)
        self._interval = float(flush_interval_s)
        self._clock = clock
        self._max_queue = int(max_queue)
        self._queue: collections.deque = collections.deque()
        self._requests: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._closing = False
        self._failed = False
        self._counts = {"written": 0, "max_queued": 0, "flushes": 0, "encode_errors": 0, "derived": 0,
                        "derive_errors": 0}
        self._feed: Any = None  # a foxglove_scene.SceneFeed (duck-typed: CHANNELS, feed)
        self._sinks: tuple = ()
        self._derived_ids: dict[str, int] = {}
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)  # the writer thread's
        self._file = McapFile(self._fd, fsync=fsync)
        self._mcap = Writer(cast(IO[bytes], self._file), compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=LIBRARY)
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for topic in TOPICS:
            schema = topic_schema(topic)
            sid = self._mcap.register_schema(schema["title"], SchemaEncoding.JSONSchema,
                                             json.dumps(schema).encode())
            self._channels[topic] = self._mcap.register_channel(topic, MessageEncoding.JSON, sid)
            self._seq[topic] = 0
        self._file.commit()  # from here on the file is a valid MCAP file (the schemas come with chunk 1)
        # Writer.flush() (mcap 1.6) ends the open chunk; older 1.x writers only have the private
        # method. Without either a crash loses up to one chunk (chunk_size 1 MiB, minutes at
        # 100 Hz) instead of one flush interval.
        self._end_chunk = getattr(self._mcap, "flush", None) or getattr(
            self._mcap, "_Writer__finalize_chunk", None)
        if self._end_chunk is None:
            _log.warning("mcap writer without chunk finalisation: crash recovery loses a chunk")
        self._thread = threading.Thread(target=self._run, name="flightlog-writer", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # --- producer side (any thread) ------------------------------------------------------

    def write(self, topic: str, t: float, record: Mapping[str, object]) -> None:
        """Queue one record of ``topic`` stamped ``t`` [s, companion clock]; never blocks."""
        if topic not in self._channels:
            raise ValueError(
                f"flight log: unknown topic {topic!r}; expected one of {', '.join(TOPICS)}")
        if self._validate:
            check_record(topic, t, record)
        q = self._queue
        if len(q) >= self._max_queue or self._closing:
            self.dropped += 1
            return
        q.append((topic, t, record))

    def derive(self, feed, sinks: Iterable[Callable[[str, int, bytes], None]] = ()) -> None:
        """Attach derived channels (module docstring) before the first ``write``: ``feed`` has
        ``CHANNELS`` (foxglove_scene.DerivedChannel) and ``feed(topic, t, record)``."""
        self._sinks = tuple(sinks)
        self._feed = feed

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Queue an MCAP metadata record (config, profile, version: str → str)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"metadata name: expected a non-empty str, got {name!r}")
        for k, v in data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise ValueError(
                    f"metadata {name!r}: expected str → str, got {k!r}: {type(v).__name__}")
        if self._closing:
            raise ValueError(f"metadata {name!r}: the flight log {self.path} is closed")
        self._requests.append(("metadata", name, dict(data)))
        self._wake.set()

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Write everything queued so far to the file (chunk ended, flushed); True when done."""
        if not self._thread.is_alive():
            return not self._failed
        if self._closing:
            return False
        done = threading.Event()
        self._requests.append(("flush", done))
        self._wake.set()
        return done.wait(timeout_s)

    def close(self, timeout_s: float = 10.0) -> None:
        """Drain, write the summary and index, close the file. Idempotent; safe in a signal
        handler (a second call waits for the first to finish)."""
        self._closing = True
        self._wake.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                _log.error("flight log %s: writer did not finish within %.1f s", self.path,
                           timeout_s)
                return
        atexit.unregister(self.close)

    def close_on_signals(self, signals: Iterable[int] = (signal.SIGTERM, signal.SIGHUP)) -> None:
        """Install handlers (main thread only) that close the log, then chain to the previous
        handler: SIG_DFL is restored and the signal re-raised, a callable is called, SIG_IGN
        stays ignored."""
        for sig in signals:
            previous = signal.getsignal(sig)

            def handler(signum, frame, _previous=previous):
                self.close()
                if callable(_previous):
                    _previous(signum, frame)
                elif _previous in (signal.SIG_DFL, None):
                    signal.signal(signum, signal.SIG_DFL)
                    os.kill(os.getpid(), signum)

            signal.signal(sig, handler)

    def stats(self) -> FlightLogStats:
        c = self._counts
        size = self.path.stat().st_size if self.path.exists() else 0
        return FlightLogStats(c["written"], self.dropped, len(self._queue), c["max_queued"],
                              c["flushes"], c["encode_errors"], size, c["derived"], c["derive_errors"])

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- writer thread -------------------------------------------------------------------

    def _run(self) -> None:
        next_flush = self._clock() + self._interval
        try:
            while True:
                n = self._drain()
                self._serve_requests()
                now = self._clock()
                if now >= next_flush:
                    self._flush_file()
                    next_flush = now + self._interval
                if self._closing and not self._queue and not self._requests:
                    break
                if n == 0:
                    self._wake.wait(_POLL_S)
                    self._wake.clear()
        except Exception:  # noqa: BLE001 - a logging failure must not take the flight down; say so loudly
            _log.exception("flight log %s: writer failed; later records are lost", self.path)
            self._failed = self._closing = True
        finally:
            self._finish()

    def _drain(self) -> int:
        q, n, c = self._queue, 0, self._counts
        c["max_queued"] = max(c["max_queued"], len(q))
        while q:
            topic, t, record = q.popleft()
            self._add(topic, t, record)
            n += 1
            if n % _YIELD_EVERY == 0:
                time.sleep(0)  # release the GIL: the control loop must not wait for the logger
        return n

    def _add(self, topic: str, t: float, record: Mapping[str, object]) -> None:
        rec = dict(record)
        rec["t"] = t
        try:
            data = encode_record(rec)
        except (TypeError, ValueError) as exc:
            self._counts["encode_errors"] += 1
            if self._counts["encode_errors"] == 1:
                _log.warning("flight log: cannot encode a %s record (%s); skipped", topic, exc)
            return
        t_ns = time_ns(t)
        self._seq[topic] += 1
        self._mcap.add_message(self._channels[topic], log_time=t_ns, publish_time=t_ns,
                               data=data, sequence=self._seq[topic])
        self._counts["written"] += 1
        if self._feed is not None:
            self._derive(topic, t, rec)

    def _derive(self, topic: str, t: float, rec: Mapping[str, object]) -> None:
        feed, ids = self._feed, self._derived_ids
        try:
            if not ids:
                for ch in feed.CHANNELS:
                    sid = self._mcap.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
                    ids[ch.topic] = self._mcap.register_channel(ch.topic, ch.message_encoding, sid)
                    self._seq[ch.topic] = 0
            out = feed.feed(topic, t, rec)
            for dtopic, dt, data in out:
                t_ns = time_ns(dt)
                self._seq[dtopic] += 1
                self._mcap.add_message(ids[dtopic], log_time=t_ns, publish_time=t_ns, data=data,
                                       sequence=self._seq[dtopic])
                self._counts["derived"] += 1
                for sink in self._sinks:
                    sink(dtopic, t_ns, data)
                time.sleep(0)  # release the GIL between messages (see _drain)
        except Exception:  # noqa: BLE001 - the scene must not cost the flight log; counted, said once
            self._counts["derive_errors"] += 1
            if self._counts["derive_errors"] == 1:
                _log.exception("flight log: the derived (Foxglove scene) channels failed on a %s record",
                               topic)

    def _serve_requests(self) -> None:
        while self._requests:
            req = self._requests.popleft()
            if req[0] == "metadata":
                self._mcap.add_metadata(req[1], req[2])
            else:
                self._drain()
                self._flush_file()
                req[1].set()

    def _flush_file(self) -> None:
        if self._end_chunk is not None:
            self._end_chunk()
        self._file.commit()
        self._counts["flushes"] += 1

    def _finish(self) -> None:
        try:
            self._drain()
            self._serve_requests()
            self._file.finish(self._mcap)
        except Exception:  # noqa: BLE001 - the file is still closed and the waiters released
            _log.exception("flight log %s: could not finalise the MCAP summary", self.path)
        finally:
            os.close(self._fd)
            for req in self._requests:
                if req[0] == "flush":
                    req[1].set()
