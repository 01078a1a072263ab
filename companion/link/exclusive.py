"""Exclusive UDP binding for the companion's link (issue #13): no SO_REUSEADDR / SO_REUSEPORT,
so a second companion or GCS on the port is refused instead of sharing its datagrams. One
place for the bind and its refusal, used by the pymavlink udpin server (companion.link.transport)
and by the MAVSDK backend's probe before MAVSDK binds (companion.link.mavsdk_link)."""

from __future__ import annotations

import errno
import socket

from companion.link.types import LinkError


def port_in_use(url: str) -> LinkError:
    """The one refusal for a taken port, naming ``link.url``."""
    return LinkError(f"link.url {url}: port in use (another companion or GCS?)")


def bind_udp_exclusive(url: str, host: str, port: int) -> socket.socket:
    """A UDP socket bound to host:port without address reuse; LinkError naming ``url`` if the
    port is taken (`port_in_use`) or cannot be bound."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise port_in_use(url) from None
        raise LinkError(f"link.url {url}: cannot listen on {host or '*'}:{port}: {e.strerror or e}") from None
    return sock
