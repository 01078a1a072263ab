"""MAVLink on the wire for `VehicleEndpoint`: UDP addresses, and splitting one datagram into
frames while classifying what cannot be a frame (the first line of bad-input handling).

Addresses are "host:port" (optionally "udp://host:port"); "" means none (answer peers only).

A datagram may hold several frames (v2: magic 0xFD, 12-byte header+CRC, +13 signature bytes
when incompat flag 1 is set; v1: magic 0xFE, 8 bytes). Unknown incompat flags and bytes
that are not a magic are reported and skipped to the next magic byte; a frame running past
the end of the datagram is reported and ends it. Decoding (CRC, signature, message id) is
the dialect's, in the endpoint.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator


def _resync(data: bytes, i: int) -> int:
    hits = [j for j in (data.find(b"\xfd", i), data.find(b"\xfe", i)) if j >= 0]
    return min(hits) if hits else len(data)


def split_frames(data: bytes, bad: Callable[..., None]) -> Iterator[tuple[bytearray, bool]]:
    """Yield (frame bytes, signed) in order; ``bad(key, detail)`` for each problem, with key
    ``rx_bad_truncated`` | ``rx_bad_incompat_flags`` | ``rx_bad_magic``."""
    n, i = len(data), 0
    while i < n:
        magic = data[i]
        if magic == 0xFD:
            if n - i < 12:
                bad("rx_bad_truncated")
                return
            flags = data[i + 2]
            if flags & ~1:
                bad("rx_bad_incompat_flags", f"0x{flags:02x}")
                i = _resync(data, i + 1)
                continue
            flen = 12 + data[i + 1] + (13 if flags & 1 else 0)
        elif magic == 0xFE:
            if n - i < 8:
                bad("rx_bad_truncated")
                return
            flen = 8 + data[i + 1]
            flags = 0
        else:
            bad("rx_bad_magic", f"0x{magic:02x}")
            i = _resync(data, i + 1)
            continue
        if i + flen > n:
            bad("rx_bad_truncated", f"{n - i} of {flen} bytes")
            return
        yield bytearray(data[i:i + flen]), bool(flags & 1)
        i += flen


def udp_address(spec: str, what: str) -> tuple[str, int] | None:
    """("host", port) of "host:port" / "udp://host:port" (host "" -> 127.0.0.1); None for "".

    Raises:
        ValueError: not host:port with a port in 1..65535, naming `what`.
    """
    s = spec.strip()
    if s.startswith("udp://"):
        s = s[6:]
    if s == "":
        return None
    host, sep, port = s.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not sep or not 0 < p < 65536:
        raise ValueError(f"VehicleEndpoint.{what}: expected 'host:port', got {spec!r}")
    return (host or "127.0.0.1", p)
