"""Impairment models between the plant and its users: a noisy, late, lossy mocap, and a lossy
radio link with latency (DESIGN.md §7, paper-lab profile).

Both are driven by the caller's stepped clock (no wall clock here) and a numpy Generator, so
a flight is reproducible from its seed.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np


class DelayLine:
    """Packets arrive ``latency ± jitter`` [s] after they are sent, or are lost with ``loss``.

    Jitter is uniform in [−jitter, +jitter]; arrivals can overtake each other when the jitter
    exceeds the send period, as on a real network: receivers must check stamps.
    """

    def __init__(self, *, latency: float, jitter: float, loss: float, rng: np.random.Generator) -> None:
        if latency < 0 or jitter < 0 or jitter > latency + 1e-12 and latency > 0:
            raise ValueError(f"need 0 <= jitter <= latency, got latency={latency}, jitter={jitter}")
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {loss}")
        self.latency, self.jitter, self.loss = latency, jitter, loss
        self._rng = rng
        self._heap: list[tuple[float, int, object]] = []
        self._n = 0
        self.sent = 0
        self.lost = 0

    def send(self, t: float, payload: object) -> bool:
        """Put `payload` on the line at t [s]; False if it is lost."""
        self.sent += 1
        if self.loss > 0.0 and self._rng.random() < self.loss:
            self.lost += 1
            return False
        lat = self.latency
        if self.jitter > 0.0:
            lat += self._rng.uniform(-self.jitter, self.jitter)
        self._n += 1
        heapq.heappush(self._heap, (t + lat, self._n, payload))
        return True

    def pending(self, t: float) -> bool:
        """True if a payload has arrived by t (cheap check before ``deliver``)."""
        h = self._heap
        return bool(h) and h[0][0] <= t + 1e-12

    def deliver(self, t: float) -> list:
        """Payloads whose arrival time is <= t, in arrival order."""
        out = []
        h = self._heap
        while h and h[0][0] <= t + 1e-12:
            out.append(heapq.heappop(h)[2])
        return out


LINK_SCOPES = ("setpoints", "all")


@dataclass(frozen=True, slots=True)
class LinkProfile:
    """The radio between the companion and one bridge vehicle (`VehicleEndpoint`): what
    arrives from the companion is delayed by ``latency ± jitter`` [s] (uniform, sim time)
    and lost with probability ``loss``, as `DelayLine`. ``scope``: "setpoints" (only
    SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED) or "all" (every message). The
    vehicle's own telemetry is not impaired (the paper's radio impairs the uplink).
    """

    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    scope: str = "setpoints"

    def __post_init__(self) -> None:
        for name in ("latency", "jitter", "loss"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"LinkProfile.{name}: expected a finite number >= 0, got {v!r}")
        if self.jitter > self.latency:
            raise ValueError(f"LinkProfile.jitter: expected <= latency {self.latency} s (delays "
                             f"cannot be negative), got {self.jitter}")
        if not self.loss < 1.0:
            raise ValueError(f"LinkProfile.loss: expected a fraction in [0, 1), got {self.loss}")
        if self.scope not in LINK_SCOPES:
            raise ValueError(f"LinkProfile.scope: expected one of {LINK_SCOPES}, got {self.scope!r}")

    @property
    def active(self) -> bool:
        """False for a perfect link (no delay, no loss): the endpoint then bypasses it."""
        return self.latency > 0.0 or self.loss > 0.0


@dataclass(frozen=True, slots=True)
class MocapSample:
    """What a mocap system reports for one frame, NED/FRD (the bridge publishes it as ENU/FLU).

    t_capture [s]; p_quad_ned [m] (3,); quat_ned_frd (w, x, y, z); p_load_ned [m] (3,).
    """

    t_capture: float
    p_quad_ned: np.ndarray
    quat_ned_frd: np.ndarray
    p_load_ned: np.ndarray


class MocapSampler:
    """Captures the plant at ``rate`` [Hz] with Gaussian noise, drops and latency.

    Position noise ``pos_noise`` [m, 1σ] on both bodies; attitude noise ``att_noise_deg`` [deg,
    1σ per axis] as a small body-frame rotation; each frame dropped with probability ``drop``;
    frames reach the user ``latency ± jitter`` [s] after capture, stamped with the capture time.
    """

    def __init__(
        self, *, rate: float, pos_noise: float, att_noise_deg: float, latency: float, jitter: float,
        drop: float, rng: np.random.Generator,
    ) -> None:
        if rate <= 0:
            raise ValueError(f"mocap rate must be > 0 Hz, got {rate}")
        self.period = 1.0 / rate
        self.pos_noise = pos_noise
        self.att_noise = math.radians(att_noise_deg)
        self._rng = rng
        self._line = DelayLine(latency=latency, jitter=jitter, loss=drop, rng=rng)
        self._next_k = 0
        self._next_t = 0.0
        self.captured = 0

    def due(self, t: float) -> bool:
        return t + 1e-9 >= self._next_t

    def capture(self, t: float, p_quad_ned, quat_ned_frd, p_load_ned) -> None:
        """Capture the true state at ``t`` (call when ``due(t)``)."""
        self._next_k += 1
        self._next_t = self._next_k * self.period
        self.captured += 1
        pq = [float(v) for v in p_quad_ned]
        pl = [float(v) for v in p_load_ned]
        w, x, y, z = (float(v) for v in quat_ned_frd)
        if self.pos_noise > 0 or self.att_noise > 0:
            n = self._rng.normal(0.0, 1.0, 9).tolist()
            sp = self.pos_noise
            pq = [pq[i] + sp * n[i] for i in range(3)]
            pl = [pl[i] + sp * n[3 + i] for i in range(3)]
            if self.att_noise > 0:
                # q ⊗ (1, d/2): a small body-frame rotation d ~ N(0, att_noise²) per axis
                h = 0.5 * self.att_noise
                a, b, c = h * n[6], h * n[7], h * n[8]
                w, x, y, z = (w - x * a - y * b - z * c, x + w * a + y * c - z * b,
                              y + w * b + z * a - x * c, z + w * c + x * b - y * a)
                k = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
                w, x, y, z = w * k, x * k, y * k, z * k
        self._line.send(t, MocapSample(t, np.array(pq), np.array((w, x, y, z)), np.array(pl)))

    def pending(self, t: float) -> bool:
        return self._line.pending(t)

    def deliver(self, t: float) -> list[MocapSample]:
        return self._line.deliver(t)

    @property
    def dropped(self) -> int:
        return self._line.lost
