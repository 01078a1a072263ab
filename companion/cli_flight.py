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
    """The whole mission against the configured vehicle and mocap (the arena). Prints the start
    (trajectory, duration, log), each phase as it changes, a progress line (companion.cli_common
    .Progress) and the end (exit, the load error the companion measured, the log)."""
    from companion.cli_common import Progress
    from companion.runtime.app import fly
    from companion.runtime.clock import ScaledClock

    cfg = _flight_config(args, trajectory=getattr(args, "trajectory", None), duration=getattr(args, "duration", None))
    from companion.runtime.controller_setup import check_realtime

    check_realtime(cfg)  # estimation.source = "truth" is the in-process sim's (exit 2, naming the key)
    from companion.runtime.app import trajectory_of

    # before anything connects: a csv_file that is missing or does not parse is one config-error
    # line (exit 2), not a mocap probe first (fly's plan check then flies this same trajectory)
    trajectory = trajectory_of(cfg)
    log = _log_path(args)
    _say(f"mission: {cfg.trajectory.kind} for {cfg.trajectory.duration:g} s; log {log}")
    from companion.runtime.live import live_port

    _mocap_precheck(cfg)
    clock = ScaledClock(1.0)
    progress = Progress(args.cmd, track_s=cfg.trajectory.duration)
    progress.attach_clock(clock)
    with progress:
        app = fly(cfg, clock=clock, log_path=log, on_progress=progress, live_port=live_port(args, cfg),
                  trajectory=trajectory)
    for line in run_summary(app, cfg, log):
        _say(line)
    return exit_code(app.exit, app.code)


def _mocap_precheck(cfg) -> None:
    """Listen to the mocap input for a moment before the flight and say what arrives, or what
    to fix (companion.hints); the flight itself waits in preflight until fresh mocap arrives."""
    from companion.cli_status import mocap_rows

    watch = _mocap_watch(cfg)
    if watch is None:
        return
    try:
        m = watch.result()
    finally:
        watch.close()
    for _, text in mocap_rows(m):
        _say(f"mocap: {text}")
    for p in m["problems"]:
        _say(f"mocap problem: {p}")


def run_summary(app, cfg, log: Path | None) -> list[str]:
    """The end of a flight in words: exit (and the landing after a verdict), the load's RMS
    error over the metric window as the companion measured it (its mocap-based estimate, the
    log's /control e_x: no ground truth in the arena), the step timing, the log."""
    out = [f"exit: {app.exit}"]
    res = app.result
    if res is not None:
        for _, kind, text in res.events:
            if kind == "mission_end":  # after a crashed/diverged verdict: how the failsafe landing went
                out.append(f"then the landing: {text}")
        if str(app.exit).startswith("vehicle_failsafe"):
            from companion.hints import fix_text

            out.append(f"fix: {fix_text('vehicle_failsafe')}")
        rmse = _logged_rmse(log, cfg.trajectory.kind, res.track_t0, res.track_t1)
        if rmse is not None:
            out.append(f"load RMSE {rmse[0] * 100:.2f} cm over track t >= {rmse[1]:g} s (the companion's "
                       f"mocap estimate, not ground truth)")
        t = res.timing
        out.append(f"control step p50 {t['compute_s']['p50'] * 1e3:.2f} ms, p99 {t['compute_s']['p99'] * 1e3:.2f} ms; "
                   f"mocap arrival -> sent p99 {t['arrival_to_send_s']['p99'] * 1e3:.2f} ms")
    if log is not None and Path(log).exists():
        out.append(f"log: {log}")
    return out


def _logged_rmse(log: Path | None, kind: str, t0: float | None, t1: float | None) -> tuple[float, float] | None:
    """(RMS of |e_x| [m], window start [s, track time]) from the log's /control over the track's
    metric window (companion.runtime.metrics.window_start_for); None without a track or a log."""
    if log is None or t0 is None or not Path(log).exists():
        return None
    try:
        import numpy as np

        from companion.runtime.flightlog_read import read_log
        from companion.runtime.metrics import window_start_for

        c = read_log(log).get("/control")
        if not c or not len(c.get("t", [])):
            return None
        t = np.asarray(c["t"], float) - t0
        w0 = window_start_for(kind)
        end = (t1 - t0) if t1 is not None else t[-1]
        sel = (t >= w0) & (t <= end)
        if not np.any(sel):
            w0, sel = 0.0, (t >= 0.0) & (t <= end)
        e = np.linalg.norm(np.asarray(c["e_x"], float)[sel], axis=1)
        e = e[np.isfinite(e)]
        return (float(np.sqrt(np.mean(e ** 2))), w0) if len(e) else None
    except Exception:  # noqa: BLE001 - the summary must not hide the flight's exit
        return None


def _connect(args, cfg):
    """(link, info, t_connect [s, monotonic], the link's stats then) of the configured vehicle
    (LinkError if none)."""
    from companion.link import open_link
    from companion.runtime.app import link_config

    link = open_link(link_config(cfg, time.monotonic, backend=args.link, url=args.url))
    info = link.connect(args.timeout)
    _say(f"vehicle: {info.autopilot} sysid {info.sysid} compid {info.compid} firmware {info.firmware or '?'}")
    return link, info, time.monotonic(), link.stats()


def _link(args, cfg):
    return _connect(args, cfg)[0]


def _mocap_watch(cfg):
    """A `MocapWatch` on the configured mocap input, or None (said why) if it cannot open."""
    from companion.cli_status import MocapWatch

    try:
        return MocapWatch(cfg)
    except Exception as exc:  # noqa: BLE001 - zenoh's errors have no common type; the status says it
        _say(f"mocap: cannot open the mocap input on {cfg.mocap.connect}: {exc}")
        return None


def _emit(args, report: dict, lines: list[str]) -> None:
    """One JSON object with --json, else the lines (what happened, then the table)."""
    if getattr(args, "json", False):
        print(json.dumps(report, default=str))
    else:
        print("\n".join(lines), flush=True)


def cmd_vehicle(args) -> int:
    """arm / disarm / kill / status: one command with acks and retries, then exit; prints
    what was done and the vehicle's answer in words, then its state (companion.cli_status),
    or with --json one JSON object (today's keys, plus vehicle, link, params, command,
    answer and, for status, mocap)."""
    from companion import cli_status as cs
    from companion.link import LinkError

    cfg = _flight_config(args)
    watch = _mocap_watch(cfg) if args.cmd == "status" else None
    try:
        try:
            link, info, t_conn, base = _connect(args, cfg)
        except (LinkError, TimeoutError, OSError) as exc:
            _say(f"no vehicle: {exc}")
            if watch is not None:
                mocap = watch.result()
                problems = [f"no vehicle: {exc}", *mocap["problems"]]
                _emit(args, {"vehicle": None, "error": f"no vehicle: {exc}", "mocap": mocap},
                      [cs.table([("vehicle", f"none on {args.url or cfg.link.url}"), *cs.mocap_rows(mocap)]
                                + [("problem" if i == 0 else "", p) for i, p in enumerate(problems)])])
            return 3
        try:
            return _vehicle_command(args, cfg, link, info, (t_conn, base), watch)
        finally:
            link.close()
    finally:
        if watch is not None:
            watch.close()


def _vehicle_command(args, cfg, link, info, conn, watch) -> int:
    from companion import cli_status as cs
    from companion.link import LinkError

    cmd = args.cmd
    t_conn, base = conn
    before = cs.vehicle_report(link, info, cfg, t_conn)
    answer: dict = {"command": cmd}
    lines: list[str] = []
    code = 0
    if cmd == "status":
        before["preflight"] = link.preflight()
        cs.read_failsafe_params(link, info.autopilot)
    elif cmd == "arm" and (problems := link.preflight()):
        answer.update(ok=False, result="preflight", text="arm refused: preflight problems (not sent)",
                      problems=problems)
        lines.append(answer["text"])
        lines.extend(f"  {p}" for p in problems)
        for p in problems if args.json else ():  # (the words are on stdout otherwise)
            _say(f"preflight: {p}")
        code = 4
    else:
        t0 = time.monotonic()
        try:
            getattr(link, cmd)()
            answer.update(ok=True, result="ACCEPTED", seconds=round(time.monotonic() - t0, 3),
                          text=cs.accepted_text(cmd, time.monotonic() - t0))
        except LinkError as exc:
            text, fix = cs.refusal(cmd, exc, before, info.autopilot)
            answer.update(ok=False, result=cs.ack_name(exc.result), statustext=exc.statustext, text=text,
                          fix=fix, error=str(exc))
            if args.json:
                _say(f"{text}; fix: {fix}")
            code = 1
        lines.append(answer["text"])
    mocap = watch.result() if watch is not None else None  # (waits out its listening time)
    if cmd == "status":  # and the link's: heartbeats and bytes over LINK_WAIT_S at least
        time.sleep(max(0.0, t_conn + cs.LINK_WAIT_S - time.monotonic()))
    report = cs.vehicle_report(link, info, cfg, t_conn, preflight=before["preflight"], base=base)
    if cmd == "status":
        report.update(command=cmd, mocap=mocap)
        lines.append(cs.status_table(report))
    else:
        report.update(command=cmd, answer=answer)
        lines.append(cs.short_status(report))
        if answer.get("fix"):
            lines.append(f"fix: {answer['fix']}")
    _emit(args, report, lines)
    return code


def cfg_args(p: argparse.ArgumentParser, trajectory: bool = True) -> None:
    p.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; over configs/default.toml, in order)")
    if trajectory:
        p.add_argument("--trajectory", help="trajectory preset (configs/trajectory/NAME.toml)")
        p.add_argument("--duration", type=float, help="track duration [s] (overrides trajectory.duration)")


def live_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--live", action="store_true",
                   help="serve the flight to Foxglove (WebSocket on 127.0.0.1, port [live] port; exit 7 if taken)")
    p.add_argument("--live-port", type=int, metavar="PORT", help="the live view's port (implies --live)")


def add_commands(sub) -> None:
    r = sub.add_parser("run", help="fly the whole mission (arena): take off, track, land")
    cfg_args(r)
    r.add_argument("--log", metavar="FILE.mcap", help="flight log (default logs/flight-<UTC time>.mcap)")
    live_args(r)
    r.set_defaults(func=cmd_run)
    t = sub.add_parser("track", help="fly a trajectory (take off, track NAME for S seconds, land)")
    cfg_args(t, trajectory=False)
    t.add_argument("--trajectory", required=True)
    t.add_argument("--duration", type=float, required=True)
    t.add_argument("--log", metavar="FILE.mcap")
    live_args(t)
    t.set_defaults(func=cmd_run)
    for name, what in (("arm", "arm (after the preflight checks)"), ("disarm", "disarm (refused in the air)"),
                       ("kill", "force disarm, also in the air: the motors stop"),
                       ("status", "the vehicle, link, mocap and preflight problems as a table (--json: one object)")):
        v = sub.add_parser(name, help=what)
        cfg_args(v, trajectory=False)
        v.add_argument("--link", choices=["pymavlink", "mavsdk"], help="link backend (default: [link] backend)")
        v.add_argument("--url", help="MAVLink URL (default: [link] url)")
        v.add_argument("--timeout", type=float, default=5.0, help="wait this long for the vehicle [s]")
        v.add_argument("--json", action="store_true", help="print one JSON object (for scripts) instead of words")
        v.set_defaults(func=cmd_vehicle)
