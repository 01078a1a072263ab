"""``companion mocap-bridge``: read a mocap system through libmotioncapture and publish the
companion's mocap keys (package docstring; frames and stamp: `publish`; reconnects:
`source`; the report line: `stats`).

Exit codes: 0 after Ctrl-C / SIGTERM (the zenoh session closed, the worker killed); 2 for a
usage or config error, a missing ``[mocap]`` extra, a listen port zenoh refuses.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import time
from pathlib import Path

SYSTEMS = ("vicon", "optitrack", "qualisys", "vrpn", "nokov", "fzmotion", "motionanalysis", "mock")
MOCK_RATE_HZ = 100


def say(msg: str) -> None:
    print(f"mocap-bridge: {msg}", file=sys.stderr, flush=True)


def _fail(msg: str) -> int:
    print(f"companion mocap-bridge: {msg}", file=sys.stderr, flush=True)
    return 2


def parse_bodies(text: str) -> dict[str, str]:
    """``quad=NAME,load=NAME`` (either or both) -> {"quad": NAME, "load": NAME}."""
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        role, sep, name = item.partition("=")
        if not sep or role not in ("quad", "load") or not name or any(c.isspace() for c in name):
            raise ValueError(f"--bodies expected 'quad=NAME,load=NAME', got {text!r} (at {item!r})")
        out[role] = name
    return out


def parse_options(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k:
            raise ValueError(f"--option expected KEY=VALUE (a libmotioncapture connect option), got {item!r}")
        out[k] = v
    return out


def cmd_mocap_bridge(args: argparse.Namespace) -> int:
    from slungload_core.config import load_config
    cfg = load_config([Path(p) for p in args.config])
    bc, mc = cfg.mocap_bridge, cfg.mocap
    system = args.system or bc.system
    host = args.host if args.host is not None else bc.host
    try:
        bodies = parse_bodies(args.bodies or "")
        options = parse_options(args.option)
    except ValueError as exc:
        return _fail(str(exc))
    quad_name = bodies.get("quad") or bc.quad_name or mc.quad_body
    load_name = bodies.get("load") or bc.load_name or mc.load_body
    if quad_name == load_name:
        return _fail(f"the vehicle and the load map to the same rigid body {quad_name!r} (--bodies / "
                     "mocap_bridge.quad_name, load_name)")
    if mc.key_style != "ros2dds":
        return _fail(f"publishes the ros2dds key layout (<namespace>/<body>/pose) only, but mocap.key_style is "
                     f"{mc.key_style!r}: set mocap.key_style = 'ros2dds' for the companion that reads it")
    if system == "mock":
        rate = args.mock_rate or MOCK_RATE_HZ
        options.setdefault("rigid_bodies", args.mock_bodies
                           or f"{quad_name}(0,0,1,1,0,0,0);{load_name}(0,0,0,1,0,0,0)")
        options.setdefault("frequency", str(int(rate)))
    else:
        if not host:
            return _fail(f"--system {system} needs the mocap host: --host HOST (or mocap_bridge.host)")
        options.setdefault("hostname", host)
    listen = args.listen or bc.listen
    try:
        importlib.import_module("motioncapture")  # only to say early that the extra is missing
    except ImportError as exc:
        return _fail(f"needs libmotioncapture (the 'motioncapture' package): {exc}; install it with: "
                     "pip install 'slungload-companion[mocap]'")
    from companion.mocap_bridge.publish import BridgeSessionError, PosePublisher, open_bridge_session
    from companion.mocap_bridge.source import MocapSource
    from companion.mocap_bridge.stats import BridgeStats
    try:
        session = open_bridge_session(listen, allow_remote=mc.allow_remote)
    except ValueError as exc:
        return _fail(f"mocap_bridge.listen: {exc} (a non-loopback listen needs mocap.allow_remote = true)")
    except BridgeSessionError as exc:
        return _fail(str(exc))
    pub = PosePublisher(session, namespace=mc.namespace, quad_body=mc.quad_body, load_body=mc.load_body,
                        system_latency=mc.system_latency)
    src = MocapSource(system, options, [quad_name, load_name], reconnect_s=bc.reconnect_s,
                      stall_s=bc.stall_s, connect_timeout_s=bc.connect_timeout_s, say=say)
    stats = BridgeStats({"quad": quad_name, "load": load_name})
    frame_note = ("world ENU / body FLU as the system gives them (a z-up world assumed)" if mc.frame == "enu" else
                  "the system's frames as given; mocap.frame = 'ned': the companion reads them as NED/FRD")
    say(f"{src.where} -> zenoh {listen}: '{quad_name}' -> {pub.quad_key}, '{load_name}' -> {pub.load_key}; "
        f"{frame_note}; stamp = receipt time - {1e3 * mc.system_latency:.1f} ms (mocap.system_latency: "
        "libmotioncapture gives no capture time); Ctrl-C stops")
    stop: list[int] = []
    old = {s: signal.signal(s, lambda signum, _frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        _loop(src, pub, stats, bc.report_s, stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        src.close()
        pub.close()
        session.close()
    if src.fatal is not None:
        return _fail(src.fatal)
    t = stats.total
    say(f"stopped ({signal.Signals(stop[0]).name if stop else 'error'}): {stats.total_frames} frames; "
        f"quad '{quad_name}' published {t['quad'].published}, dropouts {t['quad'].dropouts}; "
        f"load '{load_name}' published {t['load'].published}, dropouts {t['load'].dropouts}; "
        f"{src.connects} connects, {src.drops} drops")
    return 0


def _loop(src, pub, stats, report_s: float, stop: list[int]) -> None:
    quad, load = src.wanted
    clock = time.monotonic
    t_win = clock()
    t_report = t_win + report_s
    connects = 0
    while not stop and src.fatal is None:
        r = src.poll(max(0.0, min(0.05, t_report - clock())))
        if src.connects != connects:
            connects = src.connects
            stats.reconnected()
        if r is not None:
            sq, sl = pub.publish(r.t_wall, r.bodies.get(quad), r.bodies.get(load))
            stats.add(r.t_mono, clock(), {"quad": sq, "load": sl})
        now = clock()
        if now >= t_report:
            streaming = src.state == "streaming"
            line = stats.line(now - t_win, src.names if streaming else None)
            say(line if streaming else f"{line} | not connected ({src.state} {src.where})")
            t_win = now
            t_report = max(t_report + report_s, now + 0.5 * report_s)


def add_commands(sub) -> None:
    m = sub.add_parser("mocap-bridge", help="a mocap system (libmotioncapture) -> the companion's zenoh pose keys")
    m.add_argument("--system", choices=SYSTEMS, help="libmotioncapture backend (default mocap_bridge.system)")
    m.add_argument("--host", help="mocap server host name or address (default mocap_bridge.host)")
    m.add_argument("--bodies", metavar="quad=NAME,load=NAME",
                   help="the rigid-body names in the mocap system (default mocap_bridge.quad_name/load_name, "
                        "else mocap.quad_body/load_body)")
    m.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; over configs/default.toml, in order)")
    m.add_argument("--listen", metavar="LOCATOR", help="zenoh locator to listen on (default mocap_bridge.listen)")
    m.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a libmotioncapture connect option (e.g. interface_ip=... for optitrack; repeatable)")
    m.add_argument("--mock-bodies", metavar="SPEC",
                   help="--system mock: its static bodies 'name(x,y,z,qw,qx,qy,qz);...' (default: the two "
                        "bodies, the vehicle 1 m above the load)")
    m.add_argument("--mock-rate", type=int, metavar="HZ", help=f"--system mock: frames per second (default {MOCK_RATE_HZ})")
    m.set_defaults(func=cmd_mocap_bridge)
