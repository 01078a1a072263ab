"""Free motion (g = 0, no thrust, no drag): the cable force is internal and workless, so total
linear momentum, angular momentum about the system CoM and kinetic energy are invariants.
Measured drift over 5 s at dt = 1 ms of a quad tumbling at ~8 rad/s with the load whirling
(E0 = 0.47 J, |H0| = 0.045 kg m²/s), offset (1, 0.5, -1) cm:
    rk4: |ΔP| ~ 5e-15 kg m/s, |ΔH| ~ 7e-14 kg m²/s, |ΔE| ~ 2e-13 J
    rk2: |ΔP| ~ 2e-15 kg m/s, |ΔH| ~ 4e-8 kg m²/s,  |ΔE| ~ 7e-8 J
Accuracy on the swinging load (bench.swing, 2 s) against rk4 at dt = 0.1 ms:
    rk4: 0.9e-9 m at dt = 1 ms, 5.8e-11 m at 0.5 ms (order 4);
    rk2: 1.9e-4 m at dt = 1 ms, 4.8e-5 m at 0.5 ms (order 2).
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.plant.bench import conservation_drift, swing

LIMITS = {  # integrator: (P [kg m/s], H [kg m^2/s], E [J])
    "rk4": (1e-13, 1e-12, 2e-12),
    "rk2": (1e-13, 2e-7, 3e-7),
}


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.01, 0.005, -0.01)])
@pytest.mark.parametrize("integrator", sorted(LIMITS))
def test_that_momentum_angular_momentum_and_energy_are_conserved_in_free_tumbling(
        integrator, offset):
    drift = conservation_drift(integrator, duration=5.0, dt=1e-3, offset_frd=offset)
    p_lim, h_lim, e_lim = LIMITS[integrator]
    assert drift["slack_steps"] == 0
    assert drift["P_drift"] < p_lim
    assert drift["H_drift"] < h_lim
    assert drift["E_drift"] < e_lim


def test_that_rk4_conserves_far_better_than_rk2_so_the_test_can_tell_them_apart():
    rk4 = conservation_drift("rk4", duration=1.0)
    rk2 = conservation_drift("rk2", duration=1.0)
    assert rk2["E_drift"] > 1e3 * rk4["E_drift"]


def test_that_rk4_and_rk2_converge_with_orders_4_and_2_on_the_swinging_load():
    """Final load position after 1 s of the swinging-load scenario, against rk4 at 0.1 ms."""
    ref = swing("rk4", 1e-4, duration=1.0).p_L_ned

    def err(integrator: str, dt: float) -> float:
        return float(np.linalg.norm(swing(integrator, dt, duration=1.0).p_L_ned - ref))

    e4, e4h = err("rk4", 1e-3), err("rk4", 5e-4)
    e2, e2h = err("rk2", 1e-3), err("rk2", 5e-4)
    assert e4 < 1e-8 and e2 < 3e-4
    assert 10.0 < e4 / e4h < 22.0            # 2^4 = 16
    assert 3.0 < e2 / e2h < 5.0              # 2^2 = 4
