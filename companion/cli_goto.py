"""`companion goto X Y Z [--yaw DEG] [--hold S] [--frame ned|enu]`: argument parsing and printing
only; the work is companion.runtime.goto (the target, its checks, the exit code) and
companion.runtime.app.fly (the mission)."""

from __future__ import annotations

from companion.cli_common import flight_config as _flight_config
from companion.cli_common import say as _say


def cmd_goto(args) -> int:
    """Take off if needed, move the load to (X, Y, Z), hold, land."""
    from companion.cli_flight import _log_path
    from companion.runtime.app import fly
    from companion.runtime.clock import ScaledClock
    from companion.runtime.goto import goto_exit_code, hold_trajectory

    cfg = _flight_config(args)
    xyz = (float(args.x), float(args.y), float(args.z))
    try:
        traj = hold_trajectory(cfg, xyz, frame=args.frame, yaw_deg=args.yaw, hold_s=args.hold)
    except ValueError as exc:
        _say(f"goto refused: {exc}")
        return 4
    p = traj.sample(0.0).p_ned_derivs[0]
    hold = f"for {args.hold:g} s" if args.hold is not None else "until Ctrl-C"
    log = _log_path(args)
    _say(f"goto: load to ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m NED, heading {args.yaw:g} deg ({args.frame}), "
         f"hold {hold}, then land; log {log}")
    app = fly(cfg, clock=ScaledClock(1.0), log_path=log, backend=args.link, url=args.url, on_progress=_say,
              trajectory=traj)
    events = app.result.events if app.result is not None else None
    code = goto_exit_code(app.exit, app.code, events, hold_s=args.hold)
    if code == 0 and app.exit != "completed":
        _say(f"exit: {app.exit} (the normal end of a goto without --hold: the load was held at the target "
             f"until interrupted, then landed)")
    else:
        _say(f"exit: {app.exit}")
    if app.result is not None:
        for _, kind, text in app.result.events:
            if kind in ("track_start", "track_end", "land_request", "mission_end"):
                _say(f"  {kind}: {text}" if text else f"  {kind}")
    return code


def add_commands(sub) -> None:
    g = sub.add_parser("goto", help="take off if needed, move the load to X Y Z, hold there, land")
    g.add_argument("x", type=float, help="load target x [m] (NED north; ENU east with --frame enu)")
    g.add_argument("y", type=float, help="load target y [m] (NED east; ENU north)")
    g.add_argument("z", type=float, help="load target z [m] (NED: down, so 'goto 0 0 -1' is 1 m up; ENU: up)")
    g.add_argument("--yaw", type=float, default=0.0, metavar="DEG",
                   help="vehicle heading [deg] (NED: from north toward east; ENU: from east toward north)")
    g.add_argument("--hold", type=float, default=None, metavar="S",
                   help="hold at the target this long [s], then land (default: until Ctrl-C)")
    g.add_argument("--frame", choices=["ned", "enu"], default="ned", help="frame of X Y Z and --yaw (default ned)")
    g.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; over configs/default.toml, in order)")
    g.add_argument("--link", choices=["pymavlink", "mavsdk"], help="link backend (default: [link] backend)")
    g.add_argument("--url", help="MAVLink URL (default: [link] url)")
    g.add_argument("--log", metavar="FILE.mcap", help="flight log (default logs/flight-<UTC time>.mcap)")
    g.set_defaults(func=cmd_goto)

