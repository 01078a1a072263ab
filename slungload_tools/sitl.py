"""`companion sitl`: fly the whole mission through a separate `sim-bridge` process and score it.

  1. start ``sim-bridge run`` (same config files, the profile, ``--start landed``, the chosen
     autopilot personality, faults, ``--speed``, its own ports), wait for its status line;
  2. fly `companion.runtime.app.fly` against it exactly as in the arena (zenoh mocap in,
     MAVLink out), the companion clock scaled by the same speed;
  3. stop the bridge, read its ground truth (sim_bridge.truthlog) and compute the DESIGN.md §8
     metrics of the track phase against the reference the companion flew (`truth_metrics`);
  4. judge the exit on the truth too (`truth_verdict`): either body on the ground while the
     load was carried (the director's ``CARRY_PHASES``, from its events) makes a flight that the
     companion saw as ``completed`` or ``landed early: ...`` ``crashed: <body> touched the ground
     at t=<s> s`` (``mission_exit`` keeps what the companion reported), exit code 1.

Mocap outages (DESIGN.md §9, issue #9 item 4): ``outages`` lists each one the companion saw
([start, end] from the last complete frame before it to the first after, the director's
``outages``) and ``rmse_excluded`` the interval left out of the RMS metrics for it, [start,
end + ``OUTAGE_SETTLE_S``] (the outage and the re-join after it); both in seconds of track time,
the clock of ``window_start_s`` (0 = the track's start, ``track_start_s`` on the companion's
clock). ``load_rmse_m`` and the other RMS metrics are over the window minus those intervals;
``load_rmse_track_m`` over the whole track minus them (the window may start after an outage);
``load_rmse_with_outages_m`` over the window with them. ``max_tilt_deg`` is over the whole
track, outages included.

If the bridge dies mid-flight the companion stops within the link/mocap timeouts and this
returns a non-"completed" exit naming the bridge's exit code.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.runtime.exits import truth_ground_contact
from companion.runtime.metrics import compute_metrics, window_start_for
from companion.runtime.mission_types import CARRY_PHASES, OUTAGE_PHASES

OUTAGE_SETTLE_S = 2.0  # [s] after an outage's end, still left out of the RMS metrics (the re-join)


@dataclass(frozen=True, slots=True)
class SitlOptions:
    config_paths: tuple[Path, ...] = ()
    profile: str = "paper-lab"
    autopilot: str = "px4"
    link_backend: str = "pymavlink"
    faults: tuple[str, ...] = ()
    speed: float = 1.0
    out_dir: Path = Path("out/sitl")
    mavlink_remote_port: int = 14540  # the bridge sends here; the companion listens
    mavlink_bind_port: int = 14580
    zenoh_port: int = 7447
    seed: int = 0
    bridge_params: tuple[str, ...] = ()  # NAME=VALUE autopilot parameter overrides
    bridge_args: tuple[str, ...] = ()
    ready_timeout_s: float = 20.0
    pin_cpus: bool = True  # bridge on one core, companion on the others (as two machines would be)
    mocap_also: tuple[str, ...] = ()  # further zenoh endpoints the companion connects to
    sim_clock: bool = True  # run the companion on the bridge's <ns>/sim/clock (as use_sim_time)
    live_port: int | None = None  # --live: the Foxglove live view on 127.0.0.1:<port> (0: a free port)


class BridgeProcess:
    """``sim-bridge run`` as a child process; its stderr goes to ``<out>/bridge.log``.

    Process hygiene (issue #13 item 4): the bridge runs in its own session and process group,
    so a terminal's Ctrl-C (SIGINT to the foreground group) reaches only the companion, which
    lands the vehicle first and then stops the bridge (``stop``); and it dies with this process
    (slungload_core.proc: PR_SET_PDEATHSIG and the watchdog on its stdin, a pipe from us that
    the kernel closes when we die, however we die), so a SIGKILL orphans nothing and frees
    the ports. Spawn it from the main thread (PR_SET_PDEATHSIG follows the spawning thread).
    """

    def __init__(self, args: list[str], log_path: Path, *, cpus: set[int] | None = None) -> None:
        from slungload_core.proc import child_env

        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = log_path.open("w", encoding="utf-8")
        exe = Path(sys.executable).with_name("sim-bridge")
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sim_bridge.cli"]
        self.cmd = cmd + ["run", *args]
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.PIPE,
                                     start_new_session=True, env=child_env())
        if cpus:  # (from here, not a preexec_fn: that runs between fork and exec of a threaded parent)
            try:
                os.sched_setaffinity(self.proc.pid, cpus)
            except OSError:  # it already exited: wait_ready says why
                pass
        log_path.with_name("bridge.pid").write_text(str(self.proc.pid), encoding="utf-8")

    def wait_ready(self, timeout_s: float) -> str:
        """The bridge's status line; RuntimeError (one line: its own last words, the log's
        path) if it exits or is not ready within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
            for line in text.splitlines():
                if line.startswith("sim-bridge:") and "vehicle(s)" in line:
                    return line
            if self.proc.poll() is not None:
                said = [ln[len("sim-bridge:"):].strip() for ln in text.splitlines() if ln.startswith("sim-bridge:")]
                why = said[-1] if said else (text.strip().splitlines() or ["(nothing)"])[-1]
                raise RuntimeError(f"sim-bridge exited with code {self.proc.returncode}: {why[:400]} "
                                   f"(see {self.log_path})")
            time.sleep(0.05)
        raise RuntimeError(f"sim-bridge not ready after {timeout_s:.0f} s (see {self.log_path})")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self._log.close()
        return self.proc.returncode


def ports_in_use(o: SitlOptions) -> list[str]:
    """The bridge's ports (zenoh TCP listen, vehicle 0's MAVLink UDP bind) that something on
    127.0.0.1 already holds, each as one phrase naming it and the option that moves it."""
    import socket

    taken = []
    for kind, port, what in ((socket.SOCK_STREAM, o.zenoh_port, "zenoh listen port, --zenoh-port"),
                             (socket.SOCK_DGRAM, o.mavlink_bind_port, "the bridge's MAVLink port, --mavlink-port + 40")):
        s = socket.socket(socket.AF_INET, kind)
        try:
            if kind == socket.SOCK_STREAM:  # as zenoh's listener does: a TIME_WAIT leftover is no obstacle
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            proto = "tcp" if kind == socket.SOCK_STREAM else "udp"
            taken.append(f"{proto} 127.0.0.1:{port} ({what}) is in use ({exc.strerror or exc})")
        finally:
            s.close()
    return taken


def bridge_args(o: SitlOptions, truth_dir: Path) -> list[str]:
    a = ["--profile", o.profile, "--autopilot", o.autopilot, "--start", "landed", "--speed", f"{o.speed:g}",
         "--truth-dir", str(truth_dir), "--zenoh-listen", f"tcp/127.0.0.1:{o.zenoh_port}",
         "--mavlink-bind-base", str(o.mavlink_bind_port), "--mavlink-remote-base", str(o.mavlink_remote_port),
         "--seed", str(o.seed)]
    if o.sim_clock:
        a += ["--slip-after", "20"]  # the companion follows <ns>/sim/clock: a stall is a pause
    for p in o.config_paths:
        a += ["--config", str(p)]
    for f in o.faults:
        a += ["--fault", f]
    if o.bridge_params:  # autopilot parameters go through the bridge's [bridge] params table
        path = truth_dir.parent / "bridge-params.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        items = []
        for kv in o.bridge_params:
            name, sep, value = kv.partition("=")
            if not sep or not name.strip():
                raise ValueError(f"autopilot parameter: expected NAME=VALUE, got {kv!r}")
            float(value)  # a number, or ValueError naming it below
            items.append(f"{name.strip()} = {value.strip()}")
        path.write_text(f"[bridge]\npersonality = \"{o.autopilot}\"\nparams = {{ " + ", ".join(items) + " }\n",
                        encoding="utf-8")
        a += ["--config", str(path)]
    return a + list(o.bridge_args)


def truth_metrics(truth: dict, ref_traj, *, t_map_offset: float, track_t0: float, track_t1: float,
                  kind: str, cable_length: float, control: dict | None, excluded=()) -> dict:
    """DESIGN.md §8 accuracy metrics of the track phase from the bridge's ground truth.

    ``truth``: sim_bridge.truthlog.read_truth arrays on the bridge's clock; ``t_map_offset``:
    companion time − bridge time; ``ref_traj``: the trajectory as flown (started at
    ``track_t0`` companion time); ``control``: the companion log's /control (q_d, psi_att) or
    None. The RMS window starts ``window_start_for(kind)`` after the track start, as in the sim;
    ``excluded``: [start, end] intervals [s, track time] left out of the RMS metrics (module
    docstring: outages), which then also reports ``load_rmse_track_m`` and
    ``load_rmse_with_outages_m``.
    """
    t_loc = np.asarray(truth["t"]) + t_map_offset
    sel = (t_loc >= track_t0) & (t_loc <= track_t1)
    if not np.any(sel):
        return {"load_rmse_m": None, "note": "no ground truth inside the track phase"}
    t_rel = t_loc[sel] - track_t0
    refs = [ref_traj.sample(float(t)) for t in t_rel]
    p_ref = np.array([r.p_ned_derivs[0] for r in refs])
    a_ref = np.array([r.p_ned_derivs[2] for r in refs])
    p_L = np.column_stack([truth["p_L_n"], truth["p_L_e"], truth["p_L_d"]])[sel]
    p_Q = np.column_stack([truth["p_Q_n"], truth["p_Q_e"], truth["p_Q_d"]])[sel]
    d = p_L - p_Q
    q = d / np.linalg.norm(d, axis=1, keepdims=True)
    quat = np.column_stack([truth["q_w"], truth["q_x"], truth["q_y"], truth["q_z"]])[sel]
    from slungload_core.geometry.so3 import quat_to_R

    R = np.array([quat_to_R(v) for v in quat]) if len(quat) else np.zeros((0, 3, 3))
    if control is not None and len(control.get("t", [])):
        tc = np.asarray(control["t"]) - track_t0
        qd = np.column_stack([np.interp(t_rel, tc, np.asarray(control["q_d"])[:, i]) for i in range(3)])
        qd /= np.linalg.norm(qd, axis=1, keepdims=True)
        psi = np.interp(t_rel, tc, np.asarray(control["psi_att"]))
    else:
        qd, psi = q.copy(), np.zeros(len(t_rel))
    log = {"t": t_rel, "p_L": p_L, "p_L_ref": p_ref, "a_L_ref": a_ref, "p_Q": p_Q, "q": q, "q_d": qd,
           "psi_att": psi, "R_ned_frd": R, "saturated": np.zeros(len(t_rel), bool)}
    w0 = window_start_for(kind)
    m: dict[str, Any] = compute_metrics(log, window_start_s=w0, cable_length=cable_length)
    if not excluded:
        return m
    keep = np.ones(len(t_rel), bool)
    for a, b in excluded:
        keep &= ~((t_rel >= a) & (t_rel <= b))
    err = np.linalg.norm(p_L - p_ref, axis=1)
    win = t_rel >= w0 - 1e-9
    m["load_rmse_with_outages_m"] = m["load_rmse_m"]
    sel = keep & (t_rel >= 0.0)
    m["load_rmse_track_m"] = float(np.sqrt(np.mean(err[sel] ** 2))) if np.any(sel) else None
    if np.any(keep & win) or (not np.any(win) and np.any(keep)):
        kept = compute_metrics({k: v[keep] for k, v in log.items()}, window_start_s=w0, cable_length=cable_length)
        for k in ("load_rmse_m", "load_max_err_m", "quad_rmse_m", "cable_err_rms_rad", "attitude_psi_rms"):
            m[k] = kept[k]
    return m


def outage_windows(outages, track_t0: float) -> tuple[list, list]:
    """(``outages``, ``rmse_excluded``) in track time [s] from the director's [start, end]
    outages on the companion clock (module docstring); an outage never closed ends at its start."""
    out, excl = [], []
    for a, b in outages:
        b = a if b is None else b
        out.append([round(a - track_t0, 3), round(b - track_t0, 3)])
        excl.append([round(a - track_t0, 3), round(b - track_t0 + OUTAGE_SETTLE_S, 3)])
    return out, excl


def carry_windows(events, t_end: float) -> list[tuple[float, float]]:
    """[t_start, t_stop] companion-clock intervals [s] the director spent in ``CARRY_PHASES``
    with the vehicle link up, from its ("phase", "a -> b") and "link_lost" / "link_back" events;
    an interval still open at the end closes at ``t_end``. With the link lost the vehicle's own
    failsafe flies it (a breach then is the director's ``failsafe_verdict``, reported after the
    ``vehicle_failsafe`` exit), so the truth does not judge it as the companion's crash."""
    windows: list[tuple[float, float]] = []
    start = None
    carried, link_up = False, True
    for t, kind, text in events:
        if kind == "phase":
            carried = text.rpartition(" -> ")[2] in CARRY_PHASES
        elif kind in ("link_lost", "link_back"):
            link_up = kind == "link_back"
        else:
            continue
        if carried and link_up and start is None:
            start = float(t)
        elif not (carried and link_up) and start is not None:
            if float(t) > start:
                windows.append((start, float(t)))
            start = None
    if start is not None:
        windows.append((start, float(t_end)))
    return windows


def truth_verdict(truth: dict, windows, *, t_map_offset: float, ground_z_ned: float, landing_gear_m: float) -> str | None:
    """The first ground contact of either body in the truth log inside ``windows`` (companion
    time; ``t_map_offset`` = companion − bridge time) as ``crashed: ...``, or None."""
    t = np.asarray(truth["t"], float) + t_map_offset
    for t0, t1 in windows:
        v = truth_ground_contact(t, truth["p_L_d"], truth["p_Q_d"], ground_z_ned=ground_z_ned,
                                 landing_gear_m=landing_gear_m, t0=t0, t1=t1)
        if v is not None:
            return v
    return None


def run_sitl(cfg, opts: SitlOptions, *, say=lambda msg: None) -> dict:
    """Fly ``cfg`` through a sim-bridge process; returns the metrics dict (``exit``, ``code``)."""
    from companion.runtime.app import fly, trajectory_of
    from companion.runtime.clock import ScaledClock
    from companion.runtime.flightlog_read import read_log
    from sim_bridge.truthlog import read_truth

    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    truth_dir = out / "truth"
    wall0 = time.perf_counter()
    taken = ports_in_use(opts)
    if taken:  # (the bridge would exit 1 on them; said here in one line, naming the port)
        return {"exit": "sim-bridge did not start: " + "; ".join(taken) + " (another sim-bridge or companion sitl "
                "running? choose other ports)", "code": 6, "wall_s": time.perf_counter() - wall0}
    clock_session = None  # (a bridge that never got ready returns before opening it)
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    split = opts.pin_cpus and len(cpus) >= 2
    bridge = BridgeProcess(bridge_args(opts, truth_dir), out / "bridge.log", cpus={cpus[0]} if split else None)
    if split:
        own = set(cpus)
        os.sched_setaffinity(0, set(cpus[1:]))
    try:
        try:
            say(bridge.wait_ready(opts.ready_timeout_s))
        except RuntimeError as exc:
            return {"exit": f"sim-bridge did not start: {exc}", "code": 6, "wall_s": time.perf_counter() - wall0}
        from companion.mocap.zenoh_source import open_mocap_session
        from companion.runtime.clock import SimClock

        clock_session = open_mocap_session(connect=(f"tcp/127.0.0.1:{opts.zenoh_port}",))
        clock = SimClock(clock_session, speed=opts.speed) if opts.sim_clock else ScaledClock(opts.speed)
        if hasattr(say, "attach_clock"):  # a progress line (companion.cli_common.Progress) reads it
            say.attach_clock(clock)
        port = opts.mavlink_remote_port
        url = f"udpin:127.0.0.1:{port}" if opts.link_backend == "pymavlink" else f"udpin://127.0.0.1:{port}"
        died = []

        def abort():
            if bridge.alive():
                return None
            died.append(bridge.proc.returncode)
            return f"sim-bridge exited with code {bridge.proc.returncode} mid-flight"

        app = fly(cfg, clock=clock, log_path=out / "flight.mcap", backend=opts.link_backend, url=url, profile=opts.profile,
                  connect=(f"tcp/127.0.0.1:{opts.zenoh_port}", *opts.mocap_also), on_progress=say, abort=abort,
                  live_port=opts.live_port)
    finally:
        bridge_code = bridge.stop()
        if clock_session is not None:
            if hasattr(clock, "close"):
                clock.close()
            clock_session.close()
        if split:
            os.sched_setaffinity(0, own)
    wall = time.perf_counter() - wall0
    kind = cfg.trajectory.kind
    m = {"trajectory": kind, "controller": "slungload", "profile": opts.profile, "seed": opts.seed,
         "autopilot": opts.autopilot, "link": opts.link_backend, "speed": opts.speed,
         "window_start_s": window_start_for(kind), "exit": app.exit, "code": app.code,
         "bridge_exit_code": bridge_code, "wall_s": wall}
    res = app.result
    if res is not None:
        m["counters"], m["timing"] = res.counters, res.timing
        m["duration_total_s"] = res.t_end
        m["disturbance_est_n"] = res.delta_hat_frd
    if app.link_stats is not None:
        m["link_stats"] = {k: getattr(app.link_stats, k) for k in app.link_stats.__slots__}
    if app.mocap_stats is not None:
        m["mocap_stats"] = app.mocap_stats
    truth_path = truth_dir / "truth0.csv"
    if res is not None:
        ends = [text for _, k, text in res.events if k == "mission_end"]
        if ends:  # the director's verdict is the exit; this is how the landing after it went
            m["mission_end"] = ends[0]
    if res is None or not truth_path.exists():
        return m
    windows = carry_windows(res.events, res.t_end)
    if not windows and res.track_t0 is None:
        return m
    meta, truth = read_truth(truth_path)
    offset = time_offset(truth_dir, clock, app.mocap_stats)
    if cfg.world.ground and not str(m["exit"]).startswith(("crashed:", "diverged:")):
        v = truth_verdict(truth, windows, t_map_offset=offset, ground_z_ned=cfg.world.ground_z_ned,
                          landing_gear_m=cfg.world.landing_gear_height)
        if v is not None:
            m["mission_exit"], m["exit"], m["code"] = m["exit"], v, 1
    if res.track_t0 is None:
        return m
    m["disturbance_true_n"] = meta.get("disturbance_frd", meta.get("disturbance_body"))  # the bridge's truth meta
    flog = read_log(out / "flight.mcap")
    control = flog.get("/control")
    t1 = res.track_t1
    if t1 is None:  # the track was cut short (a crash verdict, a long outage): score it up to there
        t1 = track_cut(res.events, res.track_t0)
    m["track_start_s"] = res.track_t0
    excluded: list[list[float]] = []
    if res.outages:
        m["outages"], excluded = outage_windows(res.outages, res.track_t0)
        m["rmse_excluded"] = excluded
    m.update(truth_metrics(truth, trajectory_of(cfg), t_map_offset=offset, track_t0=res.track_t0, track_t1=t1,
                           kind=kind, cable_length=float(meta.get("cable_length", cfg.plant.cable.length)),
                           control=control, excluded=excluded))
    m["duration_s"] = t1 - res.track_t0
    m["realtime_factor"] = (float(truth["t"][-1]) if len(truth["t"]) else 0.0) / wall
    final = {k: truth[k][-1] for k in ("armed", "p_Q_d")} if len(truth["t"]) else {}
    m["vehicle_final"] = {"armed": bool(final.get("armed", 1)), "mode": str(truth["mode"][-1]) if len(truth["t"]) else "",
                          "p_Q_d": float(final.get("p_Q_d", math.nan))}
    if control is not None and len(control.get("t", [])):
        tn = np.asarray(control["thrust_norm"], float)
        tt = np.asarray(control["t"], float) - res.track_t0
        w = (tt >= window_start_for(kind)) & (tt <= t1 - res.track_t0)
        m["thrust_saturation_fraction"] = float(np.mean(tn[w] >= 0.999)) if np.any(w) else 0.0
    return m


def track_cut(events, track_t0: float) -> float:
    """[s] when a track cut short ended: the first phase change after ``track_t0`` out of the
    track and the coasts through short outages (``track -> coast`` and back is still the track)."""
    for t, k, x in events:
        if k == "phase" and t >= track_t0:
            old, _, new = x.partition(" -> ")
            if old in ("track",) + OUTAGE_PHASES and new not in ("track",) + OUTAGE_PHASES:
                return t
    return track_t0


def time_offset(truth_dir: Path, clock, mocap_stats: dict | None) -> float:
    """Companion time − bridge time: 0 on the bridge's sim clock; else exact when the bridge
    logged its clock origin (a ``clock`` event with the monotonic time of its t = 0); else the
    mocap clock-sync offset."""
    if getattr(clock, "is_sim", False):
        return 0.0
    ev = truth_dir / "truth0.events.csv"
    if ev.exists():
        import json

        for line in ev.read_text(encoding="utf-8").splitlines()[1:]:
            t, kind, detail = line.split(",", 2)
            if kind == "clock":
                d = json.loads(detail)
                d = json.loads(d) if isinstance(d, str) else d
                return (float(d["monotonic_t0"]) - clock.origin) * clock.scale
    if mocap_stats and mocap_stats.get("offset_s") is not None:
        return float(mocap_stats["offset_s"])
    raise RuntimeError("cannot map the bridge's clock onto the companion's (no clock event, no mocap offset)")
