"""The generated straight-line controller equals the interpreted jet graph."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import attitude, jet
from companion.control.desired import desired_attitude
from companion.control.external import ExternalForces, external_terms
from companion.control.slungload import closed_loop_jets, compile_law
from tests.unit.control.test_slungload import GAINS, MODEL, lissajous_derivs, rot_exp, yaw_derivs


def random_case(rng):
    q = rng.normal(size=3) + np.array([0, 0, 3.0])
    q /= np.linalg.norm(q)
    wL = np.cross(q, rng.normal(size=3))
    R = rot_exp(rng.normal(size=3), 0.3)
    return (tuple(rng.normal(size=3) * 0.2 + [0, 0, -1]), tuple(rng.normal(size=3) * 0.3), tuple(q), tuple(wL),
            tuple(tuple(r) for r in R.tolist()), tuple(rng.normal(size=3)), tuple(rng.normal(size=3) * 0.05),
            float(rng.uniform(0, 30)))


def random_forces(rng) -> ExternalForces:
    """External-force estimates of drag size (~0.1 N) on the load and the vehicle."""
    return ExternalForces(tuple(rng.normal(size=3) * 0.1), tuple(rng.normal(size=3) * 0.1))


@pytest.mark.parametrize("torque", [False, True])
def test_that_the_generated_law_matches_the_interpreted_jets(torque):
    fn = compile_law(MODEL, GAINS, with_rate_derivative=torque)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x0, v0, q0, wL0, R, om, dh, t = random_case(rng)
        P, Y = lissajous_derivs(t), yaw_derivs(t)
        terms = external_terms(MODEL, random_forces(rng))
        G = closed_loop_jets(MODEL, GAINS, x0, v0, q0, wL0, R, om, dh, P, terms)
        des = desired_attitude(G.F, jet.sconst_from_derivatives(Y), GAINS.force_floor, with_rate_derivative=torque)
        F0, qd0, eq0, ew0, b1, b2, r3, wd, wdd, flags = fn(
            P, Y, x0, v0, q0, wL0, attitude.mat_vec(R, dh), attitude.mat_vec(R, om), *terms)
        np.testing.assert_allclose(F0, G.F.get(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(qd0, G.qd.get(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(eq0, G.e_q.get(0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ew0, G.e_w.get(0), rtol=1e-12, atol=1e-12)
        Rd = np.array(des.R_d)
        np.testing.assert_allclose(np.column_stack([b1, b2, r3]), Rd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(wd, des.omega_d, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(wdd, des.omegadot_d, rtol=1e-9, atol=1e-9)
        assert flags == (G.floor_c.engaged, False, False)


def test_that_the_generated_guards_engage_like_the_interpreted_ones():
    fn = compile_law(MODEL, GAINS, with_rate_derivative=False)
    P = [(0.0, 0.0, -1.0)] + [(0.0, 0.0, 0.0)] * 6
    P[2] = (0.0, 0.0, MODEL.g)  # free-falling reference: F_c = 0
    out = fn(P, [0.0] * 7, (0.0, 0.0, -1.0), (0, 0, 0), (0, 0, 1.0), (0, 0, 0), (0, 0, 0), (0, 0, 0),
             *external_terms(MODEL, None))
    assert out[-1][0] is True
    assert all(math.isfinite(v) for vec in out[:-1] for v in vec)


@pytest.mark.parametrize("law,drag", [("rate", False), ("torque", False), ("rate", True), ("torque", True)])
def test_that_the_compiled_controller_step_equals_the_interpreted_one(law, drag):
    from types import SimpleNamespace

    from companion.control.external import DragModel
    from companion.control.slungload import SlungLoadController
    from companion.control.types import ControlState

    fast = SlungLoadController(MODEL, GAINS, law=law, drag_model=drag)
    slow = SlungLoadController(MODEL, GAINS, law=law, compiled=False, drag_model=drag)
    model = DragModel(0.02, 0.01, (1.5, -0.8, 0.1)) if drag else None
    rng = np.random.default_rng(5)
    for _ in range(20):
        x0, v0, q0, wL0, R, om, dh, t = random_case(rng)
        s = ControlState(t, x0, v0, q0, wL0, np.array(R), om, np.zeros(3), np.zeros(3))
        ref = SimpleNamespace(p_ned_derivs=np.array(lissajous_derivs(t)), yaw_derivs=np.array(yaw_derivs(t)))
        ext = random_forces(rng)
        a, b = fast.update(s, ref, 0.01, ext, model), slow.update(s, ref, 0.01, ext, model)
        assert_same_step(a, b)
        np.testing.assert_allclose(a.delta_hat_frd, b.delta_hat_frd, rtol=1e-12, atol=1e-15)


def assert_same_step(a, b) -> None:
    """A compiled and an interpreted ControlOutput agree (tolerances: rounding through ω_b^d)."""
    assert a.thrust_n == pytest.approx(b.thrust_n, rel=1e-12)
    np.testing.assert_allclose(a.F_ned, b.F_ned, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.R_d_ned_frd, b.R_d_ned_frd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.omega_d_frd, b.omega_d_frd, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(a.omega_cmd_frd, b.omega_cmd_frd, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.torque_frd, b.torque_frd, rtol=1e-9, atol=1e-12)
    assert a.force_floor_active == b.force_floor_active


@pytest.mark.parametrize("law", ["rate", "torque"])
@pytest.mark.parametrize("mass", [None, 0.21, 0.137])
def test_that_the_compiled_vehicle_only_step_equals_the_interpreted_one(law, mass):
    """The vehicle-only law (take-off, landing, slack hold) through jetcode: same outputs as
    the node graph, for the carried masses the flight ramps through and a running integral."""
    from types import SimpleNamespace

    from companion.control.quad_only import QuadOnlyController
    from companion.control.types import ControlState

    kw = dict(k_x=3.0, k_v=2.5, k_R=5.0, k_omega_b=25.0, k_i=0.8, i_max=0.3, law=law)
    fast = QuadOnlyController(MODEL, GAINS, **kw)
    slow = QuadOnlyController(MODEL, GAINS, compiled=False, **kw)
    rng = np.random.default_rng(11)
    for n in range(30):
        fast.ref_is_vehicle = slow.ref_is_vehicle = n % 2 == 0
        fast.mass_ff = slow.mass_ff = mass
        x0, v0, q0, wL0, R, om, _, t = random_case(rng)
        p_Q = np.array(x0) - MODEL.cable_length * np.array(q0)
        s = ControlState(t, x0, v0, q0, wL0, np.array(R), om, p_Q, np.array(v0) * 0.5)
        ref = SimpleNamespace(p_ned_derivs=np.array(lissajous_derivs(t)), yaw_derivs=np.array(yaw_derivs(t)))
        a, b = fast.update(s, ref, 0.01), slow.update(s, ref, 0.01)
        assert_same_step(a, b)
        np.testing.assert_allclose(fast.integral_ned, slow.integral_ned, rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(fast.integral_ned) > 0.01  # the integral ran (and was compared)
