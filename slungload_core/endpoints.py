"""Parsers of the outside addresses a config names: MAVLink URLs, zenoh endpoints, port numbers
and the MAVLink 2 signing-key file.

One definition each, called by the config loader (slungload_core.config: a config that would
fail here is refused at load, naming the key) and by the runtime that opens them
(companion.link.config, companion.mocap.zenoh_source, companion.runtime.app), so the two cannot
disagree.  Every error is a ``ValueError`` saying what was expected and what arrived; callers
prefix the key or field name.

MAVLink URLs (``parse_mavlink_url``):

- pymavlink forms ``udpin:HOST:PORT`` (listen; HOST "" or ``0.0.0.0`` = every interface),
  ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, or a serial device path (``/dev/ttyUSB0``, any
  absolute path, ``COM3``);
- MAVSDK forms ``SCHEME://HOST:PORT`` (SCHEME udpin, udpout, udp, tcpin, tcpout, tcp; HOST may
  be empty = every interface) and ``serial://DEVICE[:BAUD]``.

HOST is an IPv4 address, a bracketed IPv6 address (MAVSDK forms) or a DNS name (RFC 1123
labels; resolved when the link opens); PORT is 1..65535.  ``is_loopback_host`` says whether a
host stays on this computer (127.0.0.0/8, ::1, ``localhost``); others need ``allow_remote``.

zenoh endpoints (``parse_zenoh_endpoint``): ``tcp/IP:PORT`` or ``udp/IP:PORT``, IP a literal
address (IPv6 in brackets or bare), PORT 0..65535 (0: an ephemeral listen port; ``min_port=1`` for a
connect).  Host names are refused although zenoh accepts them: zenoh opens a session to an
unresolvable name without any error and never connects (checked with zenoh 1.x:
``tcp/no-such-host.invalid:7447`` opens in 0.5 s), so a typo would look like a silent mocap.
"""

from __future__ import annotations

import ipaddress
import re
import stat
from pathlib import Path

MAVLINK_PYMAVLINK_KINDS = ("udpin", "udpout", "tcp")
MAVSDK_SCHEMES = ("udpin", "udpout", "udp", "tcpin", "tcpout", "tcp")
ZENOH_PROTOCOLS = ("tcp", "udp")
SIGNING_KEY_BYTES = 32  # MAVLink 2 signing secret [bytes], 64 hex digits in its file
_MAX_KEY_FILE = 4096    # [bytes] a key file is one line; more is not a key file

_LABEL = r"[A-Za-z0-9]([A-Za-z0-9\-]{0,61}[A-Za-z0-9])?"
_HOSTNAME = re.compile(rf"{_LABEL}(\.{_LABEL})*\.?")


def _short(x: object, n: int = 80) -> str:
    r = repr(x)
    return r if len(r) <= n else r[:n - 4] + "...'"


def parse_port(text: str, *, min_port: int = 1, what: str = "port") -> int:
    """A port number from its decimal text: digits only, in [min_port, 65535]."""
    if not (isinstance(text, str) and text.isascii() and text.isdigit() and len(text) <= 5) \
            or not min_port <= int(text) <= 65535:
        raise ValueError(f"{what} expected an integer in [{min_port}, 65535], got {_short(text)}")
    return int(text)


def _check_host(host: str, url: str, *, empty_ok: bool, brackets: bool) -> str:
    """host as written: "" (if empty_ok), an IP literal (IPv6 bracketed if brackets) or a DNS
    name; ValueError otherwise."""
    if host == "" and empty_ok:
        return host
    if brackets and host.startswith("[") and host.endswith("]"):
        try:
            ipaddress.IPv6Address(host[1:-1])
            return host
        except ValueError:
            pass
    try:
        ipaddress.IPv4Address(host)
        return host
    except ValueError:
        pass
    if host.isascii() and _HOSTNAME.fullmatch(host) and len(host) <= 253 \
            and not re.fullmatch(r"[0-9.]+", host):
        return host
    raise ValueError(f"expected a host (an IPv4 address, a DNS name{', [IPv6]' if brackets else ''}"
                     f"{', or empty for every interface' if empty_ok else ''}), got {_short(host)} "
                     f"in {_short(url)}")


def parse_mavlink_url(url: object) -> tuple[str, str, int, bool]:
    """(kind, host_or_device, port, mavsdk_form) of a MAVLink URL (module docstring).

    kind: "udpin" | "udpout" | "tcp" | "serial" for the pymavlink forms, the scheme
    ("udpin", "udpout", "udp", "tcpin", "tcpout", "tcp", "serial") for the MAVSDK forms;
    port 0 for serial (a MAVSDK serial URL's baud is not returned). ValueError otherwise."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f"expected a MAVLink URL, got {_short(url)}")
    u = url.strip()
    if "://" in u:
        scheme, _, rest = u.partition("://")
        if scheme == "serial":
            dev, sep, baud = rest.rpartition(":")
            if not sep:
                dev = rest
            elif not baud.isdigit():
                raise ValueError(f"expected 'serial://DEVICE[:BAUD]', got {_short(url)}")
            if not dev or any(c.isspace() for c in dev):
                raise ValueError(f"expected 'serial://DEVICE[:BAUD]', got {_short(url)}")
            return "serial", dev, 0, True
        host, sep, port = rest.rpartition(":")
        if scheme not in MAVSDK_SCHEMES or not sep:
            raise ValueError(f"expected a MAVSDK URL such as 'udpin://127.0.0.1:14540' "
                             f"({'|'.join(MAVSDK_SCHEMES)}://HOST:PORT or serial://DEVICE:BAUD), "
                             f"got {_short(url)}")
        _check_host(host, url, empty_ok=True, brackets=True)
        return scheme, host, parse_port(port, what=f"the port of {_short(url)}"), True
    for kind in MAVLINK_PYMAVLINK_KINDS:
        if u.startswith(kind + ":"):
            host, sep, port = u[len(kind) + 1:].rpartition(":")
            if not sep or not port.isdigit():
                raise ValueError(f"expected '{kind}:HOST:PORT', got {_short(url)}")
            _check_host(host, url, empty_ok=kind == "udpin", brackets=False)
            return kind, host, parse_port(port, what=f"the port of {_short(url)}"), False
    if (u.startswith("/") or re.fullmatch(r"COM[0-9]{1,3}", u)) and not any(c.isspace() for c in u):
        return "serial", u, 0, False
    raise ValueError(f"expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, a serial device "
                     f"path or a MAVSDK URL (udpin://HOST:PORT, ...), got {_short(url)}")


def is_loopback_host(host: str) -> bool:
    """True if host stays on this computer: 127.0.0.0/8, ::1 (bracketed or not), localhost.
    "" and 0.0.0.0 (every interface) are not."""
    if host.lower() in ("localhost", "localhost."):
        return True
    h = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def mavlink_url_host(url: str) -> str | None:
    """The host of a MAVLink URL (None for a serial device); ValueError if it does not parse."""
    kind, host, _, _ = parse_mavlink_url(url)
    return None if kind == "serial" else host


def parse_zenoh_endpoint(endpoint: object, *, allow_remote: bool,
                         min_port: int = 0) -> tuple[str, str, int]:
    """(protocol, ip, port) of ``tcp/IP:PORT`` / ``udp/IP:PORT`` (module docstring); without
    allow_remote the address must be loopback. ValueError otherwise."""
    proto, sep, addr = str(endpoint).partition("/")
    host, sep2, port = addr.rpartition(":")
    bare = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        ip = ipaddress.ip_address(bare)
    except ValueError:
        ip = None
    if (not isinstance(endpoint, str) or not sep or proto not in ZENOH_PROTOCOLS or not sep2
            or not (port.isascii() and port.isdigit()) or not min_port <= int(port) <= 65535
            or ip is None):
        raise ValueError(f"endpoint expected '<tcp|udp>/<ip>:<port>' (port {min_port}..65535), "
                         f"got {_short(endpoint)}")
    if not allow_remote and not ip.is_loopback:
        raise ValueError(f"endpoint expected a loopback address (127.0.0.0/8 or [::1]; "
                         f"allow_remote=True for an arena host), got {_short(endpoint)}")
    return proto, bare, int(port)


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 signing key in the file at path (``~`` expanded; relative paths
    from the current directory): 64 hex digits, surrounding whitespace ignored.
    ValueError naming the path if it is missing, unreadable or not such a key."""
    shown = _short(str(path))
    try:
        p = Path(path).expanduser()
    except RuntimeError as exc:  # ~user of an unknown user
        raise ValueError(f"{shown}: {exc}") from None
    try:
        st = p.stat()
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"{shown}: is a directory, not a key file")
        if not stat.S_ISREG(st.st_mode):  # a FIFO or a device could block or never end
            raise ValueError(f"{shown}: not a regular file")
        with p.open("rb") as fh:
            raw = fh.read(_MAX_KEY_FILE + 1)
    except FileNotFoundError:
        raise ValueError(f"{shown}: no such file") from None
    except OSError as exc:  # permissions, a name too long, ...
        raise ValueError(f"{shown}: cannot read it ({exc.strerror or exc})") from None
    text = raw.decode("ascii", errors="replace").strip()
    ok = len(raw) <= _MAX_KEY_FILE and len(text) == 2 * SIGNING_KEY_BYTES \
        and re.fullmatch(r"[0-9A-Fa-f]+", text) is not None
    if not ok:
        n = len(raw) if len(raw) <= _MAX_KEY_FILE else f"more than {_MAX_KEY_FILE}"
        raise ValueError(f"{shown}: expected 64 hex digits (a 32-byte key), got a file of "
                         f"{n} bytes that is not")
    return bytes.fromhex(text)
