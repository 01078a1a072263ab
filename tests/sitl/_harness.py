"""Tiny stand-in for the bridge loop (sim_bridge/bridge.py will replace it): one Plant +
EmulatedAutopilot (+ VehicleEndpoint) stepped at 1 kHz, either by hand (`step_for`, unit
tests) or in a background thread at real time (`start`, SITL tests).

Ground: the plant of #2 has no ground contact yet, so this harness provides one for the
vehicle only: while the vehicle rests on the ground (quad z >= ground_z) the plant is not
stepped until the motors lift more than the weight; a vehicle that reaches the ground is
put at rest there (a new plant at the exact hover state, zero velocity). The load hangs
below the ground plane meanwhile (it is ignored; DESIGN's landed start arrives with #3's
ground contact in the plant).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import threading
import time

import numpy as np

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.control import yaw_of
from sim_bridge.mavlink_endpoint import VehicleEndpoint
from sim_bridge.plant import Plant, PlantParams

DT = 1e-3


class SimVehicle:
    """Plant + autopilot (+ endpoint unless ``network=False``) with a ground at ground_z.

    Args:
        personality: "px4" or "ardupilot".
        index: vehicle index (ports 14580 + i / 14540 + i); sysid = index + 1 unless given.
        airborne: start hovering at ``start_alt`` above the ground, armed, in the hold mode.
        params, signing_key, rates, battery_soc: passed to the autopilot / endpoint.
    """

    def __init__(self, personality: str = "px4", *, index: int = 0, sysid: int | None = None,
                 network: bool = True, airborne: bool = False, start_alt: float = 1.5,
                 params: dict | None = None, signing_key: bytes | None = None,
                 rates: dict | None = None, battery_soc: float = 1.0,
                 plant_params: PlantParams | None = None, ground_z: float = 0.0,
                 speed: float = 1.0) -> None:
        self.pp = plant_params or PlantParams()
        self.ground_z = ground_z
        self.speed = speed
        l = self.pp.cable_length
        z0 = ground_z - start_alt if airborne else ground_z
        self.plant = Plant(self.pp, Plant.hover_state(self.pp, np.array([0.0, 0.0, z0 + l])),
                           integrator="rk2")
        self.resting = not airborne
        self.touchdowns = 0
        self.impact_speed = 0.0
        self.ap = EmulatedAutopilot(personality, self.pp, params=params,
                                    sysid=index + 1 if sysid is None else sysid,
                                    airborne=airborne, battery_soc=battery_soc)
        self.ep = (VehicleEndpoint(self.ap, index=index, signing_key=signing_key, rates=rates)
                   if network else None)
        self.t = 0.0
        self.steps = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.max_step_s = 0.0

    # ------------------------------------------------------------------ stepping

    def _lift_n(self, d) -> float:
        if not d.motors_on:
            return 0.0
        return self.pp.thrust_from_throttle(d.thrust_norm) * self.pp.thrust_factor(self.t)

    def step(self) -> None:
        """One 1 ms loop iteration: poll, autopilot, plant (or ground), telemetry."""
        t, plant = self.t, self.plant
        if self.ep is not None:
            self.ep.poll(t)
        d = self.ap.step(t, DT, plant)
        if self.resting and self._lift_n(d) > self.pp.m_T * self.pp.g * 1.02:
            self.resting = False
        if not self.resting:
            if d.motors_on:
                plant.step_rates(DT, d.omega_cmd_frd, d.thrust_norm)
            else:
                plant.step_rates(DT, (0.0, 0.0, 0.0), 0.0)
            p, q, _ = plant.pose()
            if p[2] >= self.ground_z:
                self._touchdown(p, q)
        if self.ep is not None:
            self.ep.send_telemetry(t, self.plant)
        self.steps += 1
        self.t = self.steps * DT

    def _touchdown(self, p: tuple, q: tuple) -> None:
        s = self.plant.state()
        self.impact_speed = float(s.v_Q_ned[2])
        self.touchdowns += 1
        l = self.pp.cable_length
        rest = Plant.hover_state(self.pp, np.array([p[0], p[1], self.ground_z + l]), yaw_of(q))
        self.plant = Plant(self.pp, rest, integrator="rk2")
        self.resting = True

    def step_for(self, seconds: float) -> None:
        for _ in range(int(round(seconds / DT))):
            self.step()

    def run_until(self, predicate, timeout_s: float) -> bool:
        """Step until predicate(self) or timeout_s of sim time; returns whether it held."""
        end = self.t + timeout_s
        while self.t < end:
            self.step()
            if self.steps % 10 == 0 and predicate(self):
                return True
        return bool(predicate(self))

    # ------------------------------------------------------------------ observation

    @property
    def altitude(self) -> float:
        """Height of the vehicle above the ground [m] (true state)."""
        return self.ground_z - self.plant.pose()[0][2]

    @property
    def tilt_deg(self) -> float:
        _, x, y, _ = self.plant.pose()[1]
        return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))

    # ------------------------------------------------------------------ real time thread

    def _run(self) -> None:
        t0 = time.monotonic()
        try:
            while not self._stop.is_set():
                target = (time.monotonic() - t0) * self.speed
                n = 0
                while self.t < target and n < 200:
                    s0 = time.perf_counter()
                    self.step()
                    self.max_step_s = max(self.max_step_s, time.perf_counter() - s0)
                    n += 1
                time.sleep(0.001)
        except BaseException as e:  # noqa: BLE001 - the vehicle thread's error, surfaced by stop()
            self.error = e

    def start(self) -> "SimVehicle":
        self._thread = threading.Thread(target=self._run, name="sim-vehicle", daemon=True)
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.ep is not None:
            self.ep.close()
        if self.error is not None:
            raise RuntimeError("simulation loop failed") from self.error

    def __enter__(self) -> "SimVehicle":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_for(predicate, timeout_s: float, poll_s: float = 0.02) -> bool:
    """Wall-clock wait until predicate() is true (SITL tests)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


class Gcs:
    """A pymavlink ground station on udpin:127.0.0.1:(14540 + index), with a reader thread
    (last message of each type, every STATUSTEXT and COMMAND_ACK) and an optional
    SET_ATTITUDE_TARGET streamer thread. Sends are serialised by a lock."""

    def __init__(self, index: int, *, sysid: int = 255, compid: int = 190,
                 signing_key: bytes | None = None, timeout_s: float = 5.0) -> None:
        from pymavlink import mavutil
        self.mavutil = mavutil
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + index}",
                                            source_system=sysid, source_component=compid)
        self.lock = threading.Lock()
        self.last: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.texts: list[str] = []
        self.acks: list[object] = []
        self._stop = threading.Event()
        self._sp = None
        self._sp_hz = 0.0
        hb = self.m.wait_heartbeat(timeout=timeout_s)
        if hb is None:
            self.m.close()
            raise TimeoutError(f"no HEARTBEAT on 127.0.0.1:{14540 + index} in {timeout_s} s")
        self.target = hb.get_srcSystem()
        self.last["HEARTBEAT"] = hb
        if signing_key is not None:
            self.m.setup_signing(signing_key, sign_outgoing=True)
        self._reader = threading.Thread(target=self._read, name="gcs-reader", daemon=True)
        self._reader.start()
        self._streamer = threading.Thread(target=self._stream, name="gcs-stream", daemon=True)
        self._streamer.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.m.recv_match(blocking=True, timeout=0.1)
            except Exception:  # noqa: BLE001 - the socket closed at shutdown
                return
            if msg is None:
                continue
            typ = msg.get_type()
            self.last[typ] = msg
            self.counts[typ] = self.counts.get(typ, 0) + 1
            if typ == "STATUSTEXT":
                self.texts.append(msg.text)
            elif typ == "COMMAND_ACK":
                self.acks.append(msg)

    def _stream(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            sp, hz = self._sp, self._sp_hz
            if sp is None or hz <= 0.0:
                time.sleep(0.01)
                nxt = time.monotonic()
                continue
            self.attitude_target(*sp)
            nxt += 1.0 / hz
            time.sleep(max(0.0, nxt - time.monotonic()))

    def stream(self, hz: float, thrust: float, rates=(0.0, 0.0, 0.0), *, type_mask: int = 128,
               q=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Stream SET_ATTITUDE_TARGET at hz (0 stops); replaces the streamed setpoint."""
        self._sp = (thrust, rates, type_mask, q)
        self._sp_hz = hz

    def attitude_target(self, thrust, rates=(0.0, 0.0, 0.0), type_mask=128, q=(1.0, 0.0, 0.0, 0.0),
                        *, target: int | None = None) -> None:
        with self.lock:
            self.m.mav.set_attitude_target_send(0, self.target if target is None else target, 1,
                                                type_mask, list(q), rates[0], rates[1], rates[2],
                                                thrust)

    def command(self, command: int, *params: float, target: int | None = None,
                timeout_s: float = 3.0):
        """COMMAND_LONG; returns the matching COMMAND_ACK's result, or None on timeout."""
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.acks)
        with self.lock:
            self.m.mav.command_long_send(self.target if target is None else target, 1, command,
                                         0, *p)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for ack in self.acks[n0:]:
                if ack.command == command:
                    return ack.result
            time.sleep(0.01)
        return None

    def send(self, name: str, *args) -> None:
        with self.lock:
            getattr(self.m.mav, name + "_send")(*args)

    def wait_text(self, fragment: str, timeout_s: float) -> bool:
        return wait_for(lambda: any(fragment in s for s in self.texts), timeout_s)

    def close(self) -> None:
        self._stop.set()
        self._streamer.join(timeout=2.0)
        self._reader.join(timeout=2.0)
        self.m.close()


def stop_process_group(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """SIGINT the process group of ``proc`` (started with ``start_new_session=True``, e.g. a
    sim-bridge); SIGKILL it if it has not ended within ``timeout_s``."""
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A free loopback port of ``kind`` (UDP by default)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly_against_bridge(tmp_path, cfg, cfg_paths, *, speed: float, on_phase, abort, split_cores: bool = False):
    """`fly` in this process against a real sim-bridge at ``speed`` (paper-lab, landed, PX4's
    params file), on the bridge's sim clock over zenoh; the flight log at ``tmp_path``/flight.mcap,
    the bridge's truth under ``tmp_path``/truth. ``on_phase(t, phase)`` sees each phase,
    ``abort(clock)`` returns a reason to stop or None. ``split_cores``: the bridge on the first
    core and this process on the others while it flies (as `companion sitl` and the soak run).
    Returns the app."""
    from companion.mocap.zenoh_source import open_mocap_session
    from companion.runtime.app import fly
    from companion.runtime.clock import SimClock
    from slungload_core.config import CONFIG_DIR
    from slungload_tools.sitl import BridgeProcess, SitlOptions, bridge_args

    mav, zport = free_port(), free_port(socket.SOCK_STREAM)
    opts = SitlOptions(config_paths=tuple(cfg_paths), speed=speed, out_dir=tmp_path, mavlink_remote_port=mav,
                       mavlink_bind_port=free_port(), zenoh_port=zport,
                       bridge_args=("--params-file", str(CONFIG_DIR / "px4-offboard.params")))
    cpus = sorted(os.sched_getaffinity(0))
    split = split_cores and len(cpus) >= 2
    bridge = BridgeProcess(bridge_args(opts, tmp_path / "truth"), tmp_path / "bridge.log",
                           cpus={cpus[0]} if split else None)
    session = clock = None
    try:
        if split:
            os.sched_setaffinity(0, set(cpus[1:]))
        bridge.wait_ready(30.0)
        session = open_mocap_session(connect=(f"tcp/127.0.0.1:{zport}",))
        clock = SimClock(session, speed=speed)
        t_wait = time.monotonic() + 10.0
        while clock.ticks == 0 and time.monotonic() < t_wait:
            time.sleep(0.01)

        def progress(msg: str) -> None:
            pass

        progress.on_phase = on_phase  # type: ignore[attr-defined]
        sim_clock = clock
        return fly(cfg, clock=clock, log_path=tmp_path / "flight.mcap", backend="pymavlink",
                   url=f"udpin:127.0.0.1:{mav}", profile="paper-lab", connect=(f"tcp/127.0.0.1:{zport}",),
                   on_progress=progress, abort=lambda: abort(sim_clock))
    finally:
        if clock is not None:
            clock.close()
        if session is not None:
            session.close()
        if split:
            os.sched_setaffinity(0, set(cpus))
        bridge.stop(10.0)
