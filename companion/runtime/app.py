"""Wiring of the real-time app: config → link, mocap input, flight log, `Flight`; used by
`companion run` (the arena) and `companion sitl` (through a sim-bridge process).

Ctrl-C lands (a second Ctrl-C hands the landing to the autopilot); the flight log is flushed
and closed on every exit path; the link is closed last, after the vehicle has disarmed or the
flight ended otherwise (closing never disarms: only `companion kill` does that in the air).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from companion.runtime.clock import ScaledClock, SimClock
from companion.runtime.flight import Flight, FlightResult, VehicleLost
from companion.runtime.mission import MissionConfig, SafetyConfig
from companion.runtime.trajectory_config import trajectory_from_config
from slungload_core.config import Config, ConfigError
from slungload_core.endpoints import read_signing_key

if TYPE_CHECKING:  # fly imports the link itself, when it flies
    from companion.link import LinkStats

log = logging.getLogger("companion.app")


def trajectory_of(cfg: Config):
    """The load reference of ``cfg`` (every kind, the csv file read): see trajectory_config."""
    return trajectory_from_config(cfg)


def mission_config(cfg: Config) -> MissionConfig:
    d: dict[str, Any] = cfg.mission.to_dict()
    return MissionConfig(**d)


def safety_config(cfg: Config) -> SafetyConfig:
    d: dict[str, Any] = cfg.safety.to_dict()
    d["fence_min_ned"] = tuple(float(v) for v in d["fence_min_ned"])
    d["fence_max_ned"] = tuple(float(v) for v in d["fence_max_ned"])
    return SafetyConfig(**d)


def signing_key(cfg: Config) -> bytes | None:
    """The link's signing key, read with the loader's parser (slungload_core.endpoints), which
    checked the file at load; ConfigError naming the key if it changed since."""
    path = cfg.link.signing_key_file
    if not path:
        return None
    try:
        return read_signing_key(path)
    except ValueError as exc:
        raise ConfigError(f"link.signing_key_file: {exc}") from None


def link_config(cfg: Config, clock, *, backend: str | None = None, url: str | None = None):
    from companion.link import LinkConfig, ThrustCurve

    lc = cfg.link
    return LinkConfig(backend=backend or lc.backend, url=url or lc.url, baud=lc.baud, rate_hz=lc.rate_hz,
                      budget_bytes_s=lc.budget_bytes_s, signing_key=signing_key(cfg),
                      thrust_curve=ThrustCurve.from_config(cfg), command_timeout_s=lc.command_timeout,
                      command_retries=lc.command_retries, heartbeat_timeout_s=cfg.safety.link_timeout_s,
                      source_system=lc.source_system, target_system=lc.target_system,
                      allow_remote=lc.allow_remote, clock=clock)


def mocap_config(cfg: Config, *, connect: tuple[str, ...] | None = None):
    from companion.mocap.input import MocapInputConfig

    m = cfg.mocap
    return MocapInputConfig(frame=m.frame, quad_body=m.quad_body, load_body=m.load_body, namespace=m.namespace,
                            key_style=m.key_style, domain_id=m.domain_id,
                            connect=tuple(connect or m.connect.split(",")), mode=m.mode, allow_remote=m.allow_remote,
                            max_age_s=m.max_age, max_speed_m_s=m.max_speed, jump_margin_m=m.jump_margin,
                            clock_min_latency_s=m.latency_min)


@dataclass(slots=True)
class AppResult:
    result: FlightResult | None
    exit: str
    code: int
    link_stats: LinkStats | None = None
    mocap_stats: dict | None = None
    log_path: Path | None = None


def fly(cfg: Config, *, clock: ScaledClock | SimClock, log_path: Path | None, backend: str | None = None,
        url: str | None = None, connect: tuple[str, ...] | None = None, connect_timeout_s: float = 15.0,
        on_progress=None, abort=None, profile: str | None = None, trajectory=None,
        live_port: int | None = None) -> AppResult:
    """The whole mission on ``cfg``: connect, preflight, fly, land, disarm; never raises for a
    flight problem (the exit reason and code say what happened). ``abort()`` (optional) is
    polled; a true value is an emergency reason to stop the loop (e.g. the SITL bridge died).
    ``trajectory``: fly this one instead of ``trajectory_of(cfg)`` (``companion goto``). First of
    all, before anything connects, the plan check (companion.runtime.plan: geofence, thrust,
    tilt along the whole trajectory): a refused plan exits 4 (``plan refused: ...``)."""
    from companion.link import LinkError, open_link
    from companion.mocap.input import MocapInput
    from companion.runtime import plan
    from companion.runtime.controller_setup import check_realtime

    check_realtime(cfg)  # ConfigError (exit 2) for an in-process-only config: goto, soak, bench too
    say = on_progress or (lambda msg: None)
    traj = trajectory if trajectory is not None else trajectory_of(cfg)
    line, refused = plan.preflight(cfg, traj)
    say(line)
    if refused is not None:
        return AppResult(None, refused, 4)
    flog = None
    if log_path is not None:
        from companion.runtime.flightlog import FlightLog

        flog = FlightLog(log_path, clock=clock)
        import json

        flog.metadata("config", {s: json.dumps(v, default=str) for s, v in cfg.to_dict().items()})
        flog.metadata("flight", {"trajectory": getattr(traj, "kind", cfg.trajectory.kind), "controller": "slungload",
                                 "link": backend or cfg.link.backend, "profile": profile or "arena"})
    link = mocap = live = None
    flight = None
    try:
        from companion.runtime.live import EXIT_LIVE, LiveError, attach_scene

        try:  # the Foxglove scene in the log, and with live_port the live view (--live) fed from it
            live = attach_scene(flog, cfg, traj, live_port=live_port)
        except LiveError as exc:
            return AppResult(None, str(exc), EXIT_LIVE)
        mocap = MocapInput(mocap_config(cfg, connect=connect), clock=clock)
        link = open_link(link_config(cfg, clock, backend=backend, url=url))
        say(f"waiting for the vehicle on {url or cfg.link.url} ...")
        try:
            info = link.connect(connect_timeout_s)
        except (LinkError, TimeoutError) as exc:
            return AppResult(None, f"no vehicle: {exc}", 3)
        say(f"vehicle: {info.autopilot} sysid {info.sysid} firmware {info.firmware or '?'}")
        problems = link.preflight()
        if problems:
            for p in problems:
                say(f"preflight: {p}")
            return AppResult(None, "preflight refused: " + " | ".join(problems), 4)
        flight = Flight(cfg, traj, link=link, mocap=mocap, clock=clock, flightlog=flog,
                        mission=mission_config(cfg), safety=safety_config(cfg), link_latency_s=cfg.link.latency,
                        progress=getattr(on_progress, "on_phase", None) or (lambda t, ph: say(f"t={t:7.2f} s  {ph}")),
                        abort=abort)
        with _land_on_sigint(flight):
            try:
                res = flight.run()
            except VehicleLost as exc:
                return AppResult(None, str(exc), 5, link.stats(), mocap.stats(), log_path)
        code = 0 if res.exit == "completed" else 1
        return AppResult(res, res.exit, code, link.stats(), mocap.stats(), log_path)
    finally:
        if flog is not None:
            try:
                if flight is not None:
                    flight.flush_log()
            finally:
                flog.close()
        if live is not None:
            live.close()
        if link is not None:
            link.close()
        if mocap is not None:
            mocap.close()


class _land_on_sigint:
    """SIGINT/SIGTERM → ``flight.request_land`` (the main thread keeps flying); restores the
    previous handlers on exit. Only installs from the main thread."""

    def __init__(self, flight: Flight) -> None:
        self.flight = flight
        self.old: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, frame) -> None:
        print("companion: interrupted: landing (again to hand the landing to the autopilot)", file=sys.stderr,
              flush=True)
        self.flight.request_land("interrupted" if signum == signal.SIGINT else "terminated")

    def __exit__(self, *exc) -> None:
        for sig, h in self.old.items():
            signal.signal(sig, h)
