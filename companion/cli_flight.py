"""`companion run|track|arm|disarm|kill|status|plot|sitl`: argument parsing and printing only;
the work lives in companion.runtime (app, sitl, logplot) and companion.link."""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from companion.config import ConfigError, load_config


def _say(msg: str) -> None:
    print(f"companion: {msg}", file=sys.stderr, flush=True)


def exit_code(exit_reason: str, code: int) -> int:
    """The process exit code of a flight: 0 only for ``completed`` (DESIGN.md §9), else the
    flight's own non-zero code (1 when it has none)."""
    return 0 if exit_reason == "completed" else (code or 1)


def _flight_config(args, *, trajectory: str | None = None, duration: float | None = None):
    from companion.cli import config_paths, trajectory_path

    paths = config_paths(args)
    if trajectory:
        paths.insert(0, trajectory_path(trajectory))
    over = {"trajectory": {"duration": duration}} if duration is not None else {}
    return load_config(paths, over)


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


def cmd_plot(args) -> int:
    from companion.runtime.logplot import plot_log

    try:
        paths = plot_log(Path(args.log), Path(args.out))
    except (FileNotFoundError, ValueError) as exc:
        _say(str(exc))
        return 2
    for p in paths:
        print(p)
    return 0


def cmd_sitl(args) -> int:
    from companion.cli import config_paths
    from companion.runtime.sitl import SitlOptions, run_sitl

    over: dict = {}
    if args.duration is not None:
        over.setdefault("trajectory", {})["duration"] = args.duration
    if args.seed is not None:
        over.setdefault("sim", {})["seed"] = args.seed
    paths = config_paths(args)
    cfg = load_config(paths, over)
    out = Path(args.out)
    extra = [p for p in paths if p.parent.name != "sim"]  # the profile goes as --profile
    if args.duration is not None:
        out.mkdir(parents=True, exist_ok=True)
        dpath = out / "duration.toml"
        dpath.write_text(f"[trajectory]\nduration = {args.duration!r}\n", encoding="utf-8")
        extra.append(dpath)
    params = list(args.param)
    if args.autopilot == "ardupilot" and not any(p.startswith("GUID_OPTIONS=") for p in params) \
            and not args.no_guid_fix:
        params.append("GUID_OPTIONS=8")  # thrust as thrust: what the README tells arena users to set
    opts = SitlOptions(config_paths=tuple(extra), profile=args.profile, autopilot=args.autopilot,
                       link_backend=args.link, faults=tuple(args.fault), speed=args.speed, out_dir=out,
                       mavlink_remote_port=args.mavlink_port, mavlink_bind_port=args.mavlink_port + 40,
                       zenoh_port=args.zenoh_port, seed=cfg.sim.seed, bridge_params=tuple(params),
                       mocap_also=tuple(args.mocap_also))
    quiet = args.json
    say = (lambda m: None) if quiet else _say
    say(f"sitl: {args.profile} / {cfg.trajectory.kind} / {args.autopilot} via {args.link}, speed {args.speed:g}x; "
        f"output in {out}")
    m = run_sitl(cfg, opts, say=say)
    if args.plots and (out / "flight.mcap").exists():
        try:
            from companion.runtime.logplot import plot_log

            m["plots"] = [str(p) for p in plot_log(out / "flight.mcap", out)]
        except Exception as exc:  # noqa: BLE001 - plots must not hide the flight's result
            say(f"plots failed: {exc}")
    (out / "metrics.json").write_text(json.dumps(m, indent=1, default=str), encoding="utf-8")
    if quiet:
        print(json.dumps(m, default=str))
    else:
        _print_sitl(m)
    return exit_code(str(m.get("exit")), int(m.get("code", 1)))


def _print_sitl(m: dict) -> None:
    print(f"exit                 {m['exit']}")
    for key, label in (("mission_exit", "companion reported"), ("mission_end", "then the landing")):
        if key in m:
            print(f"  {label:19s}{m[key]}")
    if "load_rmse_m" in m:
        print(f"load RMSE            {m['load_rmse_m'] * 100:.2f} cm  (track t >= {m['window_start_s']:g} s; max "
              f"{m['load_max_err_m'] * 100:.2f} cm)  vs the bridge's ground truth")
        print(f"vehicle RMSE         {m['quad_rmse_m'] * 100:.2f} cm   cable error RMS {m['cable_err_rms_rad']:.4f} rad")
        print(f"disturbance est      {[round(v, 4) for v in m.get('disturbance_est_n', [])]} N (body)")
    t = m.get("timing")
    if t:
        print(f"control step         p50 {t['compute_s']['p50'] * 1e3:.2f} ms  p99 {t['compute_s']['p99'] * 1e3:.2f} ms")
        print(f"mocap -> sent        p50 {t['arrival_to_send_s']['p50'] * 1e3:.2f} ms  "
              f"p99 {t['arrival_to_send_s']['p99'] * 1e3:.2f} ms")
    ls = m.get("link_stats")
    if ls:
        print(f"link                 {ls['sent']} setpoints, {ls['bytes_per_s_out']:.0f} B/s out "
              f"(budget {ls['budget_bytes_s']:.0f} B/s)")
    vf = m.get("vehicle_final")
    if vf:
        print(f"vehicle at the end   armed={vf['armed']} mode={vf['mode']} z={vf['p_Q_d']:.3f} m")
    for p in m.get("plots", []):
        print(f"plot                 {p}")
    print(f"wall                 {m['wall_s']:.1f} s")


def add_commands(sub) -> None:
    def cfg_args(p, trajectory=True):
        p.add_argument("--config", action="append", default=[], metavar="FILE",
                       help="TOML overlay (repeatable; over configs/default.toml, in order)")
        if trajectory:
            p.add_argument("--trajectory", help="trajectory preset (configs/trajectory/NAME.toml)")
            p.add_argument("--duration", type=float, help="track duration [s] (overrides trajectory.duration)")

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
    p = sub.add_parser("plot", help="PNG figures of a flight log")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=cmd_plot)
    s = sub.add_parser("sitl", help="fly the whole mission through a sim-bridge process; print metrics")
    cfg_args(s)
    s.add_argument("--profile", default="paper-lab", help="simulation profile (configs/sim/)")
    s.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    s.add_argument("--link", choices=["pymavlink", "mavsdk"], default="pymavlink")
    s.add_argument("--fault", action="append", default=[], metavar="KIND@T[:DURATION]",
                   help="sim-bridge fault (T in simulated seconds from the bridge's start)")
    s.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="autopilot parameter of the simulated vehicle")
    s.add_argument("--no-guid-fix", action="store_true",
                   help="ArduPilot: keep GUID_OPTIONS at its default (the companion must refuse to fly)")
    s.add_argument("--speed", type=float, default=1.0, help="times real time (bridge and companion clock)")
    s.add_argument("--seed", type=int)
    s.add_argument("--json", action="store_true", help="print one JSON object of metrics only")
    s.add_argument("--out", default="out/sitl", metavar="DIR", help="log, truth, plots (default out/sitl)")
    s.add_argument("--no-plots", dest="plots", action="store_false")
    s.add_argument("--mavlink-port", type=int, default=14540, help="companion's MAVLink port (bridge sends here)")
    s.add_argument("--zenoh-port", type=int, default=7447, help="bridge's zenoh listen port")
    s.add_argument("--mocap-also", action="append", default=[], metavar="LOCATOR",
                   help="also connect the mocap input to this zenoh endpoint (a second publisher)")
    s.set_defaults(func=cmd_sitl)
