"""The vehicle's attitude predicted over the known latencies, for the vehicle-only law (pure: no
clocks).

Why: the slung-load law flies the `ModelObserver`'s prediction to the time its setpoint takes
effect (``t_eff + prediction.horizon_extra``: the 45 Hz link's hold, its latency, and the rate
loop and motors). The vehicle-only law (take-off, landing, slack-cable hold; the observer's
taut-cable model does not hold there) flew the mocap estimate at its capture stamp, 40-70 ms
older. The finite-time attitude law's gain k_R |e_R|^(2/p − 2) grows as the error shrinks, so
with that delay it limit-cycles: measured (the soak, paper-lab SITL at 10×) body-rate commands
rotating at ~2.5 Hz, |ω_xy| rms 1.4-1.9 rad/s in every take-off (the tilt ±1.5° about its
mean), against 0.3-0.5 rad/s once the slung-load law flies; the two take-offs of 192 where it
grew through the hand-over put the load on the ground.

Model: the observer's input model and attitude step (companion.estimation.observer
`_propagate`), without the cable:
  ω̇ = (ω_cmd − ω)/τ_ω,  Ṙ = R [ω]^,
each body-rate command in force from the time it reaches the vehicle (`command`), over the
steps of `observer._steps` (a step that a command switch falls inside is split there), the lag
exact per step (`observer._lag_gain`), the attitude by the first-order quaternion update,
renormalised. The position is carried by the velocity, p(t) = p + v (t − t_0), the velocity
held: the vehicle law's position loop (k_x = 4 /s², k_v = 3 /s) is two orders slower than the
attitude loop, so tens of milliseconds matter in attitude only.
"""

from __future__ import annotations

import math
from collections import deque

from companion.estimation.observer import _lag_gain, _steps
from slungload_core.maths import quat_mul


class AttitudePredictor:
    """Body-rate commands as sent (`command`), and the attitude they give later (`predict`)."""

    __slots__ = ("tau_omega", "substep", "_cmds")

    def __init__(self, tau_omega: float, substep: float, keep: int = 64) -> None:
        """``tau_omega`` [s] the rate loop's stand-in (``prediction.tau_omega``), ``substep`` [s]
        the integration step (``prediction.predict_substep``), ``keep`` the commands remembered
        (a prediction spans the last few: 64 is ~1.4 s at 45 Hz)."""
        if not (math.isfinite(tau_omega) and tau_omega >= 0.0):
            raise ValueError(f"AttitudePredictor: tau_omega must be a finite number >= 0, got {tau_omega!r}")
        if not (math.isfinite(substep) and substep > 0.0):
            raise ValueError(f"AttitudePredictor: substep must be a finite number > 0, got {substep!r}")
        self.tau_omega, self.substep = float(tau_omega), float(substep)
        self._cmds: deque[tuple[float, float, float, float, float]] = deque(maxlen=keep)

    def command(self, t_effective: float, omega_cmd_frd) -> None:
        """A body-rate setpoint [rad/s, FRD] that reaches the vehicle at ``t_effective`` [s]; a
        later-computed one supersedes those queued after it (as `ModelObserver.command`)."""
        c = self._cmds
        while c and c[-1][0] >= t_effective:
            c.pop()
        w = omega_cmd_frd
        c.append((float(t_effective), 0.0, float(w[0]), float(w[1]), float(w[2])))

    def clear(self) -> None:
        self._cmds.clear()

    def predict(self, t0: float, quat_ned_frd, omega_frd, t1: float) -> tuple[tuple, tuple]:
        """(quat (w, x, y, z), ω [rad/s, FRD]) at ``t1`` [s] from the attitude and body rate at
        ``t0`` with the commands known so far (unchanged if ``t1 <= t0``)."""
        quat = tuple(float(v) for v in quat_ned_frd)
        w0, w1, w2 = (float(v) for v in omega_frd)
        if not t1 > t0:
            return quat, (w0, w1, w2)
        tau = self.tau_omega
        lag_h, aw = -1.0, 1.0
        for h, cur in _steps(t0, t1, self.substep, self._cmds):
            if h != lag_h:
                lag_h, aw = h, _lag_gain(h, tau)
            if cur is not None:
                w0 += (cur[2] - w0) * aw
                w1 += (cur[3] - w1) * aw
                w2 += (cur[4] - w2) * aw
            qw, qx, qy, qz = quat_mul(quat, (1.0, 0.5 * h * w0, 0.5 * h * w1, 0.5 * h * w2))
            n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            quat = (qw * n, qx * n, qy * n, qz * n)
        return quat, (w0, w1, w2)
