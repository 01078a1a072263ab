"""The bridge's radio emulation (`VehicleEndpoint(link=LinkProfile)`) over a real loopback UDP
socket and a pymavlink sender: setpoints are applied latency ± jitter after they arrive
(sim time, the loop's 1 ms steps) and lost with the configured probability; a perfect link
changes nothing; scope "all" delays commands too. Ports: MAVLink 14727-14729."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink import mavutil

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.impairments import DelayLine, LinkProfile
from sim_bridge.mavlink_endpoint import VehicleEndpoint
from sim_bridge.plant import PlantParams
from slungload_core.config import load_config, profile_path

DT = 1e-3
N = 2000              # setpoints
PERIOD = 25           # loop steps between setpoints (40 Hz)


class Rig:
    """Autopilot + endpoint on 127.0.0.1:port and a pymavlink client sending to it."""

    def __init__(self, port: int, link: LinkProfile, seed: int = 3) -> None:
        self.ap = EmulatedAutopilot("px4", PlantParams(), sysid=1)
        self.ep = VehicleEndpoint(self.ap, bind=f"127.0.0.1:{port}", remote="", link=link,
                                  rng=np.random.default_rng(seed), link_step=DT)
        self.client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                                 source_component=190)
        self.steps = 0

    @property
    def t(self) -> float:
        return self.steps * DT

    def arrive(self, counter: str, n: int) -> None:
        """Poll at the current time until the endpoint has heard n messages of `counter`."""
        deadline = time.monotonic() + 2.0
        while self.ep.counters.get(counter, 0) < n:
            assert time.monotonic() < deadline, f"{counter} did not reach {n}"
            self.ep.poll(self.t)

    def step(self) -> None:
        self.steps += 1
        self.ep.poll(self.t)

    def close(self) -> None:
        self.client.close()
        self.ep.close()


def _setpoint_delays(rig: Rig) -> tuple[dict[int, float], int]:
    """Send N setpoints (thrust encodes the index); {index: applied delay [s]}, sent."""
    applied: dict[int, float] = {}
    last = None
    for k in range(N):
        t_send = rig.t
        rig.client.mav.set_attitude_target_send(0, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0,
                                                0.0, 0.2 + 1e-4 * k)
        rig.arrive("sp_heard", k + 1)                     # received at t_send
        for _ in range(PERIOD):
            sp = rig.ap.sp_att
            if sp is not None and sp is not last:
                last = sp
                j = round((sp.thrust - 0.2) / 1e-4)
                applied[j] = sp.t - (j * PERIOD) * DT
            rig.step()
        assert t_send == pytest.approx(k * PERIOD * DT)
    return applied, N


def test_that_setpoints_are_delayed_by_the_configured_latency_and_lost_at_the_configured_rate():
    imp = load_config([profile_path("paper-lab")]).impairments     # 10 ms ± 3 ms
    loss = 0.05                                  # paper-lab's 0.5 % needs 10x more samples
    rig = Rig(14727, LinkProfile(latency=imp.link_latency, jitter=imp.link_latency_jitter,
                                 loss=loss))
    try:
        applied, sent = _setpoint_delays(rig)
        ep = rig.ep
    finally:
        rig.close()
    d = np.array(list(applied.values()))
    lost = sent - d.size
    # uniform ±3 ms, rounded to the 1 ms step: sigma^2 = 3^2/3 + 1/12 ms^2 -> sigma 1.76 ms
    sigma = math.sqrt(imp.link_latency_jitter ** 2 / 3.0 + DT ** 2 / 12.0)
    assert abs(d.mean() - imp.link_latency) < 4.0 * sigma / math.sqrt(d.size)   # ±0.16 ms
    assert d.std() == pytest.approx(sigma, rel=0.1)
    assert d.min() >= imp.link_latency - imp.link_latency_jitter - 1e-9
    assert d.max() <= imp.link_latency + imp.link_latency_jitter + 1e-9
    se = math.sqrt(loss * (1.0 - loss) / sent)
    assert abs(lost / sent - loss) < 4.0 * se                                     # ±0.02
    assert ep.counters["link_emul_dropped"] == lost
    assert ep.counters["link_emul_delayed"] == d.size == ep.counters["sp_rx"]
    assert ep.link_mean_delay_s == pytest.approx(d.mean(), abs=1e-12)
    print(f"\nradio: mean delay {d.mean() * 1e3:.3f} ms (set {imp.link_latency * 1e3:g}), std "
          f"{d.std() * 1e3:.3f} ms (expect {sigma * 1e3:.3f}), lost {lost}/{sent} = "
          f"{lost / sent:.4f} (set {loss})")


def test_that_a_perfect_link_applies_setpoints_at_once_and_counts_nothing():
    rig = Rig(14728, LinkProfile())
    try:
        for k in range(20):
            rig.client.mav.set_attitude_target_send(0, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.0,
                                                    0.0, 0.0, 0.3)
            rig.arrive("sp_rx", k + 1)
            assert rig.ap.sp_att.t == rig.t                 # handled in the poll that read it
            for _ in range(10):
                rig.step()
        assert "link_emul_delayed" not in rig.ep.counters and math.isnan(rig.ep.link_mean_delay_s)
    finally:
        rig.close()


def test_that_scope_all_delays_commands_as_well():
    rig = Rig(14729, LinkProfile(latency=0.02, scope="all"))
    try:
        t0 = rig.t
        rig.client.mav.command_long_send(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)
        rig.arrive("link_emul_delayed", 1)
        assert not rig.ap.armed
        for _ in range(19):
            rig.step()
        assert not rig.ap.armed
        rig.step()
        assert rig.ap.armed and rig.t - t0 == pytest.approx(0.02)
    finally:
        rig.close()


def test_that_the_seed_fixes_which_packets_are_lost_and_their_delays():
    def run(seed):
        line = DelayLine(latency=0.01, jitter=0.003, loss=0.2, rng=np.random.default_rng(seed))
        kept = [k for k in range(500) if line.send(k * 0.02, k)]
        return kept, [round(a[0], 12) for a in sorted(line._heap)]
    assert run(5) == run(5) and run(5) != run(6)


def test_that_a_profile_with_negative_delays_is_refused():
    with pytest.raises(ValueError, match="jitter: expected <= latency"):
        LinkProfile(latency=0.001, jitter=0.003)
    with pytest.raises(ValueError, match="scope"):
        LinkProfile(scope="uplink")
