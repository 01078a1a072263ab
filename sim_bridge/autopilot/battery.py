"""Simulated flight battery for telemetry and the battery checks (not the plant's thrust).

A LiPo pack of `n_cells` cells and `capacity_mah`: the open-circuit cell voltage falls
linearly from 4.2 V (full) to 3.5 V (empty) with the state of charge; the terminal voltage
sags by I R under load. The current follows the thrust actually produced, I = I_idle +
k f [A], with k chosen so that hovering the default vehicle (2.55 N) draws ~5 A (a 2S
800 mAh Blade 200QX-class pack lasts ~9 min in hover). The plant's own battery-sag model
(thrust lost over time, `PlantParams.battery_sag`) is separate; this one only feeds
SYS_STATUS / BATTERY_STATUS and the autopilots' low-battery checks.
"""

from __future__ import annotations

V_FULL_CELL = 4.2      # [V] open-circuit voltage of a full cell
V_EMPTY_CELL = 3.5     # [V] open-circuit voltage of an empty cell
I_IDLE = 0.3           # [A] electronics and idling motors
K_CURRENT = 1.8        # [A/N] current per newton of thrust
R_CELL = 0.015         # [ohm] internal resistance per cell


class Battery:
    """State of charge [0, 1], voltage [V], current [A] and consumed charge [mAh]."""

    __slots__ = ("n_cells", "capacity_mah", "soc", "consumed_mah", "current_a", "voltage_v")

    def __init__(self, n_cells: int, capacity_mah: float, soc: float = 1.0) -> None:
        if not 0.0 <= soc <= 1.0:
            raise ValueError(f"Battery: soc expected in [0, 1], got {soc!r}")
        self.n_cells = int(n_cells)
        self.capacity_mah = float(capacity_mah)
        self.soc = float(soc)
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.voltage_v = self._terminal(0.0)

    def _terminal(self, current_a: float) -> float:
        ocv = V_EMPTY_CELL + (V_FULL_CELL - V_EMPTY_CELL) * self.soc
        return self.n_cells * (ocv - R_CELL * current_a)

    def update(self, dt: float, thrust_n: float, motors_on: bool) -> None:
        """Advance dt [s] while producing thrust_n [N] (0 with the motors off)."""
        i = (I_IDLE + K_CURRENT * max(0.0, thrust_n)) if motors_on else 0.05
        mah = i * dt / 3.6
        self.consumed_mah += mah
        self.soc = max(0.0, self.soc - mah / self.capacity_mah)
        self.current_a = i
        self.voltage_v = self._terminal(i)

    @property
    def resting_voltage_v(self) -> float:
        """Open-circuit pack voltage [V] (what a check at rest sees)."""
        return self._terminal(0.0)

    @property
    def remaining_pct(self) -> int:
        return int(round(100.0 * self.soc))
