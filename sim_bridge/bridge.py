"""`sim-bridge run`: the SITL vehicle(s) — plant, emulated autopilot, MAVLink, mocap — in real time.

Per vehicle i: a Plant stepped at 1 kHz, an EmulatedAutopilot (PX4 or ArduPilot behaviour),
a VehicleEndpoint on UDP 127.0.0.1:(14580+i) → (14540+i) (addresses of vehicle 0 configurable,
``BridgeOptions.mavlink_bind`` / ``mavlink_remote``) with the radio emulation of the profile
(``impairments.link_latency ± link_latency_jitter``, ``link_loss``; `impairments.LinkProfile`),
and mocap publishers for ``quad<i>`` / ``load<i>`` on one shared zenoh session. One loop
(`Bridge.step`) steps every vehicle:

  poll MAVLink → autopilot demand → plant step (with faults: thrust loss, gust force; motors
  stopped when the demand says so) → telemetry → mocap capture, and publish the mocap
  samples whose latency has elapsed;

paced against the monotonic clock at ``speed`` × real time (``speed = 0``: as fast as it can),
or in lockstep (after each mocap frame, wait up to ``lockstep_timeout`` s for the companion's
next setpoint, so a slow companion sees the same flight as a fast one). Only this loop reads
a clock. Faults come from the command line and from the zenoh key ``<ns>/sim/fault``. A put
on ``<ns>/sim/battery_swap`` (payload ``{}`` or ``{"vehicle": i}``) puts a charged pack into
every (that) vehicle standing disarmed on the ground, as a lab swaps packs between flights:
the autopilot's battery full again and the plant's thrust sag from zero (`Plant.fresh_pack`);
a vehicle armed or in the air keeps its pack and the swap is counted ``refused``.
Ground truth goes to a CSV per vehicle (sim_bridge.truthlog) for ``companion sitl``.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim_bridge.autopilot.battery import Battery
from sim_bridge.faults import Fault, FaultSchedule, FaultSpecError, fault_from_message
from sim_bridge.impairments import LinkProfile, MocapSampler
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.truthlog import TruthLog

if TYPE_CHECKING:  # imported where the bridge is built (they bring in zenoh and pymavlink)
    from sim_bridge.autopilot import EmulatedAutopilot
    from sim_bridge.mavlink_endpoint import VehicleEndpoint
    from sim_bridge.mocap_pub import MocapPublisher

log = logging.getLogger("sim_bridge")
SPIN_S = 0.0002  # [s] the loop sleeps to within this of a step's wall time, then spins
MAX_SLEEP_S = 0.1  # [s] longest single sleep of the pacing: stop() (SIGINT/SIGTERM) is seen within it
CLOCK_EVERY = 10  # [steps] sim-clock publication period (10 ms of simulated time, 100 Hz)
_CLOCK = struct.Struct("<d")  # <ns>/sim/clock payload: simulated time [s], float64 LE


@dataclass(frozen=True, slots=True)
class BridgeOptions:
    """How to run the bridge. The values `sim-bridge run` uses come from the config's
    [bridge] section and the command line (`sim_bridge.from_config.bridge_options`); the
    defaults here are for tests that build a Bridge directly."""

    vehicles: int = 1
    personality: str = "px4"
    speed: float = 1.0  # × real time; 0 = as fast as possible
    lockstep: bool = False
    lockstep_timeout: float = 0.2  # [s wall]
    slip_after: float | None = None  # [s wall] behind pace by more: re-anchor (slip) instead of catching up
    duration: float = math.inf  # [s sim]
    faults: tuple[Fault, ...] = ()
    namespace: str = "mocap"
    zenoh_listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    mavlink_bind: str = "127.0.0.1:14580"  # vehicle 0; vehicle i: port + i
    mavlink_remote: str = "127.0.0.1:14540"  # vehicle 0; "" = answer peers only
    signing_key: bytes | None = None
    truth_dir: Path | None = None
    start: str = "hover"  # "hover" (cable taut) | "landed" (load on the ground)
    spacing: float = 1.5  # [m] between vehicles along north
    seed: int = 0
    autopilot_params: dict = field(default_factory=dict)
    telemetry_rates: dict = field(default_factory=dict)  # [Hz] by stream name
    link_scope: str = "setpoints"  # what the radio emulation delays/drops (LinkProfile.scope)


def vehicle_address(spec: str, index: int) -> str:
    """'host:port' of vehicle `index` from vehicle 0's 'host:port' (port + index); '' stays ''."""
    from sim_bridge.mavlink_frames import udp_address

    addr = udp_address(spec, "address")
    if addr is None:
        return ""
    if not 0 < addr[1] + index < 65536:
        raise ValueError(f"MAVLink address: expected 'host:port' with port + {index} in 1..65535, got {spec!r}")
    return f"{addr[0]}:{addr[1] + index}"


@dataclass(slots=True)
class _Vehicle:
    index: int
    plant: Plant
    autopilot: EmulatedAutopilot
    endpoint: VehicleEndpoint
    mocap: MocapSampler
    publisher: MocapPublisher
    faults: FaultSchedule
    truth: TruthLog | None
    last_mode: str = ""
    last_armed: bool = False
    mocap_published: int = 0
    mocap_withheld: int = 0
    gust: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _start_state(params: PlantParams, opts: BridgeOptions, i: int, altitude: float):
    p_L = np.array([opts.spacing * i, 0.0, -altitude])
    if opts.start == "landed":
        landed = getattr(Plant, "landed_state", None)
        if landed is None:
            raise ValueError("start = 'landed' needs the plant's landed_state (ground contact)")
        return landed(params, p_L[:2], 0.0)
    return Plant.hover_state(params, p_L)


class Bridge:
    """Owns the vehicles, the zenoh session and the loop (see the module docstring)."""

    def __init__(self, params: PlantParams, impairments, opts: BridgeOptions, *, altitude: float = 1.0) -> None:
        from sim_bridge.autopilot import EmulatedAutopilot
        from sim_bridge.mavlink_endpoint import VehicleEndpoint
        from sim_bridge.mocap_pub import MocapPublisher
        from sim_bridge.zenoh_session import open_session

        self.opts = opts
        self.params = params
        self.dt = 1e-3
        self.t = 0.0
        self.steps = 0
        self.slips = 0
        self._stop = False
        self.faults_applied = 0
        self.fault_rejects: dict[str, int] = {}
        self._fault_log_t: dict[str, float] = {}
        self.session = open_session(listen=opts.zenoh_listen)
        from sim_bridge.zenoh_session import FaultListener

        self._fault_listener = FaultListener(self.session, opts.namespace)
        from sim_bridge.zenoh_session import battery_swap_listener

        self._swap_listener = battery_swap_listener(self.session, opts.namespace, opts.vehicles)
        self._swap_done = {"applied": 0, "refused": 0}
        import zenoh

        # the simulation clock, as ROS's /clock: `companion sitl` runs its clock on it, so a
        # stalled or sped-up simulator is the same flight (sim_bridge.zenoh_session.clock_key)
        self._clock_pub = self.session.declare_publisher(
            f"{opts.namespace}/sim/clock", congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME, express=True)
        rng = np.random.default_rng(opts.seed)
        imp = impairments
        self.link = LinkProfile(latency=imp.link_latency, jitter=imp.link_latency_jitter, loss=imp.link_loss,
                                scope=opts.link_scope)
        self.vehicles: list[_Vehicle] = []
        for i in range(opts.vehicles):
            plant = Plant(params, _start_state(params, opts, i, altitude), integrator="rk2")
            ap = EmulatedAutopilot(opts.personality, params, params=dict(opts.autopilot_params), sysid=i + 1,
                                   airborne=opts.start == "hover")
            ep = VehicleEndpoint(ap, index=i, bind=vehicle_address(opts.mavlink_bind, i),
                                 remote=vehicle_address(opts.mavlink_remote, i), signing_key=opts.signing_key,
                                 rates=dict(opts.telemetry_rates), link=self.link,
                                 rng=np.random.default_rng((opts.seed, 1, i)), link_step=self.dt)
            sampler = MocapSampler(rate=imp.mocap_rate, pos_noise=imp.mocap_pos_noise,
                                   att_noise_deg=imp.mocap_att_noise_deg, latency=imp.mocap_latency,
                                   jitter=imp.mocap_latency_jitter, drop=imp.mocap_drop, rng=rng)
            pub = MocapPublisher(self.session, namespace=opts.namespace, index=i)
            truth = None
            if opts.truth_dir is not None:
                meta = {"vehicle": i, "personality": opts.personality, "disturbance_frd": params.disturbance_frd.tolist(),
                        "cable_length": params.cable_length, "m_Q": params.m_Q, "m_L": params.m_L}
                truth = TruthLog(Path(opts.truth_dir) / f"truth{i}.csv", meta=meta)
            v = _Vehicle(i, plant, ap, ep, sampler, pub, FaultSchedule(opts.faults), truth)
            self.vehicles.append(v)

    # ------------------------------------------------------------------ loop

    def stop(self) -> None:
        self._stop = True

    def status_line(self) -> str:
        o = self.opts
        pace = "lockstep" if o.lockstep else ("as fast as possible" if o.speed <= 0 else f"{o.speed:g}x real time")
        links = ", ".join(f"udp {vehicle_address(o.mavlink_bind, i)}->{vehicle_address(o.mavlink_remote, i) or 'peers'}"
                          for i in range(o.vehicles))
        lk = self.link
        radio = (f"; radio {lk.latency * 1e3:g}±{lk.jitter * 1e3:g} ms, {lk.loss * 100:g} % loss on {lk.scope}"
                 if lk.active else "")
        return (f"sim-bridge: {o.vehicles} vehicle(s), {o.personality}, MAVLink {links}; mocap on zenoh "
                f"{','.join(o.zenoh_listen)} as {o.namespace}/<body>/pose; {pace}; start {o.start}{radio}")

    def run(self) -> dict:
        o = self.opts
        wall0 = time.monotonic()
        for v in self.vehicles:  # lets `companion sitl` map sim time onto its own clock exactly
            if v.truth is not None:
                v.truth.event(self.t, "clock", json.dumps({"monotonic_t0": wall0 - self.t / o.speed if o.speed > 0
                                                           else wall0, "speed": o.speed}))
                v.truth.flush()
        behind_max = 0.0
        gc_old = gc.get_threshold()
        gc.collect()
        gc.freeze()  # the startup heap is never scanned again: no long full collections mid-flight
        gc.set_threshold(100_000, gc_old[1], gc_old[2])  # no collector pauses mid-flight (see companion.runtime.gcmode)
        try:
            while not self._stop and self.t < o.duration:
                frame_out = self.step()
                if self.steps % CLOCK_EVERY == 0:
                    self._clock_pub.put(_CLOCK.pack(self.t))
                if o.lockstep:
                    if frame_out:
                        self._wait_for_setpoints(wall0)
                elif o.speed > 0:
                    target = wall0 + self.t / o.speed
                    lag = time.monotonic() - target
                    if lag < 0:
                        self._wait_until(target)
                    else:
                        if lag > behind_max:
                            behind_max = lag
                        if o.slip_after is not None and lag > o.slip_after:
                            # a process stall: continue at pace from here instead of running the
                            # missed time at full speed (a companion on <ns>/sim/clock then sees
                            # a pause, not a fast-forward)
                            wall0 += lag
                            self.slips += 1
        finally:
            gc.set_threshold(*gc_old)
            gc.unfreeze()
            self.close()
        return {"sim_time_s": self.t, "wall_s": time.monotonic() - wall0, "behind_max_s": behind_max,
                "slips": self.slips, "faults": self.fault_stats(), "battery_swaps": dict(self.swaps),
                "vehicles": [self._summary(v) for v in self.vehicles]}

    def step(self) -> bool:
        """One loop iteration (dt of sim time, no pacing): faults from zenoh, every vehicle;
        True if a mocap frame went out."""
        self._poll_faults()
        if self.steps % 20 == 0:  # both control keys every 20 ms
            self._poll_swaps()
        frame_out = False
        for v in self.vehicles:
            frame_out |= self._step_vehicle(v)
        self.steps += 1
        self.t = self.steps * self.dt
        return frame_out

    def _step_vehicle(self, v: _Vehicle) -> bool:
        t, dt = self.t, self.dt
        fs = v.faults.at(t)
        ep = v.endpoint
        ep.drop_link = fs.link_lost
        ep.poll(t)
        d = v.autopilot.step(t, dt, v.plant)
        plant = v.plant
        plant.set_thrust_loss(1.0 - fs.thrust_scale)
        if fs.gust_ned != v.gust:
            plant.set_external_force(fs.gust_ned)
            v.gust = fs.gust_ned
        if d.motors_on:
            plant.step_rates(dt, d.omega_cmd_frd, d.thrust_norm)
        else:
            plant.step_motors_off(dt)
        ep.send_telemetry(t, plant)
        published = False
        m = v.mocap
        if m.due(t):
            m.capture(t, *plant.pose())
        if m.pending(t):
            for smp in m.deliver(t):
                if fs.mocap_blackout:
                    v.mocap_withheld += 1
                    continue
                v.publisher.publish(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned,
                                    load_visible=not fs.load_occluded)
                v.mocap_published += 1
                published = True
        if v.truth is not None and self.steps % 10 == 0:
            ap = v.autopilot
            v.truth.write(t, plant.state(exact_tension=False), plant.thrust_applied_n, ap.armed, ap.mode_name,
                          v.gust)
            if ap.mode_name != v.last_mode or ap.armed != v.last_armed:
                v.truth.event(t, "mode", f"{ap.mode_name} armed={ap.armed}")
                v.last_mode, v.last_armed = ap.mode_name, ap.armed
        return published

    def _wait_until(self, target: float) -> None:
        """Sleep until the monotonic time `target` [s]: sleeps of at most `MAX_SLEEP_S` down to
        `SPIN_S` before it, then a spin; returns early once stop() was called (a signal
        handler's flag is seen within 0.1 s whatever the speed)."""
        while not self._stop:
            left = target - time.monotonic()
            if left <= 0.0:
                return
            if left > SPIN_S:
                time.sleep(min(left - SPIN_S, MAX_SLEEP_S))
            else:
                while time.monotonic() < target:
                    pass
                return

    def _wait_for_setpoints(self, wall0: float) -> None:
        """Lockstep: block until every vehicle has a setpoint newer than its last frame."""
        deadline = time.monotonic() + self.opts.lockstep_timeout
        want = [v.endpoint.counters.get("sp_heard", 0) + 1 for v in self.vehicles]
        while time.monotonic() < deadline and not self._stop:
            for v in self.vehicles:
                v.endpoint.poll(self.t)
            if all(v.endpoint.counters.get("sp_heard", 0) >= w for v, w in zip(self.vehicles, want, strict=True)):
                return
            time.sleep(0.0002)
        for v in self.vehicles:
            v.endpoint.counters["lockstep_timeouts"] = v.endpoint.counters.get("lockstep_timeouts", 0) + 1

    def _poll_faults(self) -> None:
        fl = self._fault_listener
        if fl is None or self.steps % 20:
            return
        for msg in fl.drain():
            try:
                fault = fault_from_message(msg, self.t, vehicles=len(self.vehicles))
            except FaultSpecError as exc:
                self._reject_fault(exc.reason, str(exc))
                continue
            except Exception as exc:  # noqa: BLE001 - a fault message must never stop the loop (counted, logged)
                self._reject_fault("internal", repr(exc))
                continue
            idx = msg.get("vehicle")
            self.faults_applied += 1
            for v in self.vehicles:
                if idx is None or idx == v.index:
                    v.faults.add(fault)
                    if v.truth is not None:
                        v.truth.event(self.t, "fault", f"{fault.kind} {fault.value} from {fault.start} for {fault.duration}")

    @property
    def swaps(self) -> dict[str, int]:
        """Battery swaps on ``<ns>/sim/battery_swap``: ``received`` payloads, ``malformed`` (the
        listener's rejects, by reason in ``swap_rejects``), ``applied`` and ``refused`` (armed or
        in the air)."""
        sl = self._swap_listener
        return {"received": sl.received, "malformed": sum(sl.rejected.values()), **self._swap_done}

    @property
    def swap_rejects(self) -> dict[str, int]:
        return {k: n for k, n in self._swap_listener.rejected.items() if n}

    def _poll_swaps(self) -> None:
        for msg in self._swap_listener.drain():
            idx = msg["vehicle"]
            for v in self.vehicles:
                if idx is not None and idx != v.index:
                    continue
                ap = v.autopilot
                if ap.armed or not v.plant.quad_landed:
                    self._swap_done["refused"] += 1
                    log.warning("battery swap refused for vehicle %d: %s", v.index,
                                "armed" if ap.armed else "not on the ground")
                    continue
                ap.battery = Battery(ap.battery.n_cells, ap.battery.capacity_mah)
                v.plant.fresh_pack()
                self._swap_done["applied"] += 1
                if v.truth is not None:
                    v.truth.event(self.t, "battery_swap", "a charged pack")

    def _reject_fault(self, reason: str, text: str) -> None:
        self.fault_rejects[reason] = self.fault_rejects.get(reason, 0) + 1
        if self.t - self._fault_log_t.get(reason, -math.inf) >= 5.0:   # one line per reason per 5 s
            self._fault_log_t[reason] = self.t
            log.warning("fault message rejected (%s, %d so far): %s", reason, self.fault_rejects[reason], text)

    def fault_stats(self) -> dict:
        """Fault messages on ``<ns>/sim/fault``: ``received`` payloads, ``accepted`` by the
        listener's form check, ``applied`` as faults, ``rejected`` {reason: count} (the
        listener's reasons, `sim_bridge.zenoh_session.FAULT_REJECT_REASONS`, and the bridge's,
        `sim_bridge.faults.REJECT_REASONS` and "internal"); only reasons seen are listed."""
        fl = self._fault_listener
        rejected = {k: n for k, n in (fl.rejected if fl is not None else {}).items() if n}
        for k, n in self.fault_rejects.items():
            rejected[k] = rejected.get(k, 0) + n
        return {"received": fl.received if fl is not None else 0,
                "accepted": fl.accepted if fl is not None else 0,
                "applied": self.faults_applied, "rejected": rejected}

    def _summary(self, v: _Vehicle) -> dict:
        ep = v.endpoint
        return {"index": v.index, "mode": v.autopilot.mode_name, "armed": v.autopilot.armed,
                "mocap_published": v.mocap_published, "mocap_withheld": v.mocap_withheld,
                "mocap_dropped": v.mocap.dropped, "mavlink": dict(ep.counters),
                "link_mean_delay_ms": ep.link_mean_delay_s * 1e3,
                "autopilot": dict(getattr(v.autopilot, "counters", {}))}

    def close(self) -> None:
        for v in self.vehicles:
            for obj in (v.endpoint, v.publisher):
                try:
                    obj.close()
                except Exception:  # closing must not mask the loop's error (logged: not a blind except)
                    log.exception("closing %r", obj)
            if v.truth is not None:
                v.truth.close()
        try:
            self._clock_pub.undeclare()
        except Exception:
            log.exception("closing the clock publisher")
        self._swap_listener.close()
        if self._fault_listener is not None and hasattr(self._fault_listener, "close"):
            self._fault_listener.close()
        try:
            self.session.close()
        except Exception:
            log.exception("closing the zenoh session")
