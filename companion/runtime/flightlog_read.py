"""Reading a flight log (``companion.runtime.flightlog``) back: columns per topic, metadata,
message counts; tolerant of an unfinished file. And ``append_records``, which adds a topic
(the simulator's "/truth") to a finished log by rewriting it.

An MCAP file that was never closed (the process was killed, the power cut) has no summary or
index: FlightLog leaves it ending on a footer that says so (``summary_start = 0``), and it is read
sequentially with mcap's ``StreamReader`` like any file. A file cut short (a partial copy, an
older writer's killed log) is read up to its last complete record. ``FlightLogData.truncated``
says why the file is not complete ("" when it is).
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from companion.runtime.flightlog_topics import TOPICS, encode_record, time_ns, topic_schema

_log = logging.getLogger(__name__)
MCAP_MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "companion.runtime.flightlog"


class NotAnMcapError(ValueError):
    """The file is not an MCAP file (wrong magic, empty) or holds no readable channel."""


@dataclass(frozen=True, slots=True)
class FlightLogData:
    """A decoded log. ``topics``: as ``read_log``; ``counts``: messages per declared channel
    (0 for a channel without messages); ``metadata``: name → str → str; ``truncated``: why the
    file ended early ("" for a complete file)."""

    topics: dict[str, dict[str, Any]]  # columns: arrays, or lists of strings (read_log)
    counts: dict[str, int]
    metadata: dict[str, dict[str, str]]
    truncated: str


def _column(values: list) -> object:
    """One field over N messages → ndarray (N,) or (N, k), or a list for strings. JSON null
    becomes NaN (numbers, vectors; bool/int columns with a null turn float). Values that do
    not form an array (mixed kinds, ragged vectors: not written by FlightLog) stay a list."""
    try:
        return _array(values)
    except (TypeError, ValueError):
        return values


def _array(values: list) -> object:
    first = next((v for v in values if v is not None), None)
    if isinstance(first, str):
        return values
    if isinstance(first, list):
        width = len(first)
        blank = [math.nan] * width
        return np.array([blank if v is None else v for v in values], dtype=float).reshape(-1, width)
    if first is not None and None not in values:
        if isinstance(first, bool):
            return np.array(values, dtype=bool)
        if isinstance(first, int) and all(
                isinstance(v, int) and not isinstance(v, bool) for v in values):
            return np.array(values, dtype=np.int64)
    return np.array([math.nan if v is None else v for v in values], dtype=float)


def _records(path: Path):
    """Yield the file's MCAP records; a last item ``("truncated", reason)`` if it ends early."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not an MCAP flight log (no such file)")
    with open(path, "rb") as fh:
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            why = "empty file" if not magic else f"starts with {magic!r}, expected the MCAP magic"
            raise NotAnMcapError(f"{path}: not an MCAP flight log ({why})")
        fh.seek(0)
        try:
            yield from StreamReader(fh, validate_crcs=True).records
        except Exception as exc:  # noqa: BLE001 - any reader error: a log cut by a crash (below)
            # A crash mid-chunk leaves a partial record (EndOfFile, struct.error, a zstd or CRC
            # error, ...): whatever it is, report it and keep everything read before it.
            yield ("truncated", f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)


def load_log(path: str | os.PathLike) -> FlightLogData:
    """Decode a flight log; tolerant of an unfinished file (keeps every complete chunk).

    Raises:
        FileNotFoundError: no file at ``path``.
        NotAnMcapError: the file is not MCAP ("<path>: not an MCAP flight log (...)").
    """
    path = Path(path)
    channels: dict[int, str] = {}
    foreign: dict[int, str] = {}
    rows: dict[str, list] = {}
    metadata: dict[str, dict[str, str]] = {}
    truncated = ""
    header = False
    for rec in _records(path):
        if isinstance(rec, tuple):
            truncated = rec[1]
        elif isinstance(rec, Header):
            header = True
        elif isinstance(rec, Channel):
            rows.setdefault(rec.topic, [])
            if rec.message_encoding == MessageEncoding.JSON:  # others (cdr, ...): counted only
                channels[rec.id] = rec.topic
            else:
                foreign[rec.id] = rec.topic
        elif isinstance(rec, Message) and rec.channel_id in foreign:
            rows[foreign[rec.channel_id]].append(None)
        elif isinstance(rec, Message) and rec.channel_id in channels:
            rows[channels[rec.channel_id]].append(json.loads(rec.data))
        elif isinstance(rec, Metadata):
            metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Footer) and rec.summary_start == 0:
            truncated = "no summary: the writer did not close the file (killed, or still writing)"
    if not header:
        raise NotAnMcapError(f"{path}: not an MCAP flight log (no MCAP header: {truncated})")
    topics = {}
    for topic, msgs in rows.items():
        if msgs and msgs[0] is not None:
            names = list(dict.fromkeys(k for m in msgs for k in m))
            topics[topic] = {k: _column([m.get(k) for m in msgs]) for k in names}
    if truncated:
        _log.warning("%s: unfinished flight log, read up to its last flush (%s)", path, truncated)
    return FlightLogData(topics, {k: len(v) for k, v in rows.items()}, metadata, truncated)


def read_log(path: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """``{topic: {field: values}}``: numbers (N,) float, ints (N,) int64, bools (N,) bool,
    vectors (N, 3) / quaternions (N, 4) float, strings lists; null → NaN. Topics without
    messages are left out. See ``load_log`` for counts, metadata and truncation."""
    return load_log(path).topics


def append_records(path: str | os.PathLike, topic: str,
                   rows: Iterable[Mapping[str, object]]) -> int:
    """Rewrite the closed log at ``path`` with ``rows`` (each with ``t``) added on ``topic``
    (e.g. "/truth" from the simulator after a flight); messages end up ordered by log time.
    Atomic (temp file + replace). Returns the number of rows added."""
    if topic not in TOPICS:
        raise ValueError(
            f"flight log: unknown topic {topic!r}; expected one of {', '.join(TOPICS)}")
    path = Path(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    msgs: list[Message] = []
    metas: list[Metadata] = []
    for rec in _records(path):
        if isinstance(rec, tuple):
            raise ValueError(f"{path}: cannot append to an unfinished flight log ({rec[1]})")
        if isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            channels.setdefault(rec.id, rec)
        elif isinstance(rec, Message):
            msgs.append(rec)
        elif isinstance(rec, Metadata):
            metas.append(rec)
    tmp = path.with_name(path.name + ".tmp")
    added = 0
    with open(tmp, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library=LIBRARY)
        sid = {k: w.register_schema(s.name, s.encoding, s.data) for k, s in schemas.items()}
        cid = {k: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0),
                                     c.metadata) for k, c in channels.items()}
        by_topic = {c.topic: cid[k] for k, c in channels.items()}
        if topic not in by_topic:
            s = topic_schema(topic)
            by_topic[topic] = w.register_channel(topic, MessageEncoding.JSON, w.register_schema(
                s["title"], SchemaEncoding.JSONSchema, json.dumps(s).encode()))
        out = [(m.log_time, cid[m.channel_id], m) for m in msgs if m.channel_id in cid]
        for i, row in enumerate(rows):
            t_ns = time_ns(row["t"])
            data = encode_record(dict(row))
            out.append((t_ns, by_topic[topic], Message(0, t_ns, data, t_ns, i + 1)))
            added += 1
        out.sort(key=lambda item: item[0])
        for t_ns, channel_id, m in out:
            w.add_message(channel_id, t_ns, m.data, m.publish_time, m.sequence)
        for meta in metas:
            w.add_metadata(meta.name, meta.metadata)
        w.finish()
    os.replace(tmp, path)
    return added
