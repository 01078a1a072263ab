"""`companion run|track|arm|disarm|kill|status`: argument parsing and printing only; the work
lives in companion.runtime (app) and companion.link."""

from __future__ import annotations

import argparse
import json
import time
from datetime import datetime, timezone
from pathlib import Path

from companion.cli_common import exit_code
from companion.cli_common import flight_config as _flight_config
from companion.cli_common import say as _say


def _log_path(args) -> Path:
    if getattr(args, "log", None):
        return Path(args.log)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    return Path("logs") / f"flight-{stamp}.mcap"


def cmd_run(args) -> int:
    """The whole mission against the configured vehicle and mocap (the arena)."""
    from companion.runtime.app import fly
    from companion.runtime.clock import ScaledClock

    cfg = _flight_config(args, trajectory=getattr(args, "trajectory", None), duration=getattr(args, "duration", None))
    log = _log_path(args)
    _say(f"mission: {cfg.trajectory.kind} for {cfg.trajectory.duration:g} s; log {log}")
    app = fly(cfg, clock=ScaledClock(1.0), log_path=log, on_progress=_say)
    _say(f"exit: {app.exit}")
    if app.result is not None:
        for _, kind, text in app.result.events:
            if kind == "mission_end":  # after a crashed/diverged verdict: how the failsafe landing went
                _say(f"then the landing: {text}")
        t = app.result.timing
        _say(f"control step p50 {t['compute_s']['p50'] * 1e3:.2f} ms, p99 {t['compute_s']['p99'] * 1e3:.2f} ms; "
             f"mocap arrival -> sent p99 {t['arrival_to_send_s']['p99'] * 1e3:.2f} ms")
    return exit_code(app.exit, app.code)


def _link(args, cfg):
    from companion.link import open_link
    from companion.runtime.app import link_config

    link = open_link(link_config(cfg, time.monotonic, backend=args.link, url=args.url))
    info = link.connect(args.timeout)
    _say(f"vehicle: {info.autopilot} sysid {info.sysid} compid {info.compid} firmware {info.firmware or '?'}")
    return link


def cmd_vehicle(args) -> int:
    """arm / disarm / kill / status: one command with acks and retries, then exit."""
    from companion.link import LinkError

    cfg = _flight_config(args)
    try:
        link = _link(args, cfg)
    except (LinkError, TimeoutError, OSError) as exc:
        _say(f"no vehicle: {exc}")
        return 3
    try:
        if args.cmd == "arm":
            problems = link.preflight()
            if problems:
                for p in problems:
                    _say(f"preflight: {p}")
                return 4
            link.arm()
        elif args.cmd == "disarm":
            link.disarm()
        elif args.cmd == "kill":
            link.kill()
        st = link.status()
        out = {"armed": st.armed, "mode": st.mode, "landed_state": st.landed_state, "battery_v": st.battery_v,
               "battery_remaining": st.battery_remaining, "heartbeat_age_s": round(st.heartbeat_age_s, 3),
               "failsafe": st.failsafe, "altitude_m": st.altitude_m,
               "preflight": link.preflight() if args.cmd == "status" else None,
               "statustexts": [s.text for s in st.statustexts][-5:]}
        print(json.dumps(out))
        return 0
    except LinkError as exc:
        _say(f"{args.cmd} refused: {exc}")
        return 1
    finally:
        link.close()


def cfg_args(p: argparse.ArgumentParser, trajectory: bool = True) -> None:
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; over configs/default.toml, in order)")
    if trajectory:
        p.add_argument("--trajectory", help="trajectory preset (configs/trajectory/NAME.toml)")
        p.add_argument("--duration", type=float, help="track duration [s] (overrides trajectory.duration)")


def add_commands(sub) -> None:
    r = sub.add_parser("run", help="fly the whole mission (arena): take off, track, land")
    cfg_args(r)
    r.add_argument("--log", metavar="FILE.mcap", help="flight log (default logs/flight-<UTC time>.mcap)")
    r.set_defaults(func=cmd_run)
    t = sub.add_parser("track", help="fly a trajectory (take off, track NAME for S seconds, land)")
    cfg_args(t, trajectory=False)
    t.add_argument("--trajectory", required=True)
    t.add_argument("--duration", type=float, required=True)
    t.add_argument("--log", metavar="FILE.mcap")
    t.set_defaults(func=cmd_run)
    for name, what in (("arm", "arm (after the preflight checks)"), ("disarm", "disarm (refused in the air)"),
                       ("kill", "force disarm, also in the air: the motors stop"),
                       ("status", "print the vehicle's state and preflight problems")):
        v = sub.add_parser(name, help=what)
        cfg_args(v, trajectory=False)
        v.add_argument("--link", choices=["pymavlink", "mavsdk"], help="link backend (default: [link] backend)")
        v.add_argument("--url", help="MAVLink URL (default: [link] url)")
        v.add_argument("--timeout", type=float, default=5.0, help="wait this long for the vehicle [s]")
        v.set_defaults(func=cmd_vehicle)
