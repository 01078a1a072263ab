"""External forces in the slung-load law (companion.control.external): the derivation checked
by substitution into the model with forces on both bodies, the drag jet against finite
differences, the estimate's mapping, and the Δ̄ bound along the thrust axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control import attitude, jet
from companion.control.external import DragModel, ExternalForces, drag_force, external_terms, load_force_across
from companion.control.slungload import SlungLoadController, _project_delta, closed_loop_jets
from companion.control.types import ControlState, SlungLoadGains
from tests.unit.control.test_slungload import GAINS, MODEL, lissajous_derivs, rot_exp


def _case(rng):
    q = rng.normal(size=3) + np.array([0.0, 0.0, 3.0])
    q /= np.linalg.norm(q)
    wL = np.cross(q, rng.normal(size=3) * 0.5)
    R = rot_exp(rng.normal(size=3), 0.3)
    x = rng.normal(size=3) * 0.2 + [0.0, 0.0, -1.0]
    v = rng.normal(size=3) * 0.5
    return tuple(x), tuple(v), tuple(q), tuple(wL), tuple(tuple(r) for r in R.tolist())


def _cross(a, b):
    return np.cross(np.asarray(a, float), np.asarray(b, float))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_that_the_law_with_exact_force_estimates_gives_the_seeds_closed_loop(seed):
    """Substitute the law's F into the model with a world force on each body, (3') and (5'):
    the cable's angular acceleration is u and the load's v̇ = g e3 + q(q·F_c*)/m_T + F_L/m_L,
    exactly what the jets propagate; and the seed's law (no estimates) is off by the forces."""
    rng = np.random.default_rng(seed)
    x, v, q, wL, R = _case(rng)
    F_L, F_Q = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1
    delta = (0.02, -0.015, 0.01)  # Δ̄ = Δ
    P = lissajous_derivs(0.7 * seed)
    terms = external_terms(MODEL, ExternalForces(tuple(F_L), tuple(F_Q)))
    G = closed_loop_jets(MODEL, GAINS, x, v, q, wL, R, (0.1, -0.2, 0.3), delta, P, terms)
    F = np.array(G.F.get(0))
    RD = np.array(attitude.mat_vec(R, delta))
    m_Q, m_L, m_T, g, ell = MODEL.m_Q, MODEL.m_L, MODEL.m_T, MODEL.g, MODEL.cable_length
    qv, wv = np.array(q), np.array(wL)
    e3 = np.array([0.0, 0.0, 1.0])
    tot = F + RD + F_Q  # (3'), (5'): the true forces
    vdot = g * e3 + ((qv @ (tot + F_L) - m_Q * ell * wv @ wv) * qv + (m_T / m_L) * (F_L - (qv @ F_L) * qv)) / m_T
    wdot = -_cross(qv, tot - (m_Q / m_L) * F_L) / (m_Q * ell)
    np.testing.assert_allclose(wdot, G.u.get(0), atol=1e-12)
    np.testing.assert_allclose(vdot, G.v.d.get(0), atol=1e-12)
    Fc_star = np.array(G.Fc.get(0))
    np.testing.assert_allclose(vdot, g * e3 + qv * (qv @ Fc_star) / m_T + F_L / m_L, atol=1e-12)
    seed_law = closed_loop_jets(MODEL, GAINS, x, v, q, wL, R, (0.1, -0.2, 0.3), delta, P)
    assert np.linalg.norm(np.array(seed_law.F.get(0)) - F) > 0.05  # the estimates do act


def test_that_the_drag_jet_matches_finite_differences_of_the_drag_force():
    c = 0.03
    u0, u1, u2 = np.array([1.2, -0.4, 0.1]), np.array([0.3, 0.8, -0.2]), np.array([-0.5, 0.1, 0.2])
    U = jet.VConst([tuple(u0), tuple(u1), tuple(u2)])  # u(t) = u0 + u1 t + u2 t²
    D = jet.drag(U, jet.SConst([-c]))

    def f(t):
        return np.array(drag_force(c, u0 + u1 * t + u2 * t * t, (0.0, 0.0, 0.0)))

    h = 1e-4
    np.testing.assert_allclose(D.get(0), f(0.0), rtol=1e-12)
    np.testing.assert_allclose(D.derivative(1), (f(h) - f(-h)) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(D.derivative(2), (f(h) - 2 * f(0.0) + f(-h)) / h**2, rtol=1e-4)


def test_that_a_drag_model_changes_the_forces_derivatives_but_not_their_value():
    """Order 0 of F_c* and of v̇_L is the estimate's; the drag model adds only derivatives (which
    reach F itself through the cable feedforward q̇^d, q̈^d)."""
    x, v, q, wL, R = _case(np.random.default_rng(4))
    ext = ExternalForces((0.03, -0.02, 0.0), (0.01, 0.0, 0.0))
    drag = DragModel(0.02, 0.01, (1.5, -0.8, 0.0))
    vQ = tuple(np.array(v) - MODEL.cable_length * np.cross(wL, q))
    P = lissajous_derivs(1.0)
    args = (MODEL, GAINS, x, v, q, wL, R, (0.1, 0.0, 0.2), (0.0, 0.0, 0.0), P)
    plain = closed_loop_jets(*args, external_terms(MODEL, ext))
    dragged = closed_loop_jets(*args, external_terms(MODEL, ext, drag, v, vQ), drag.leaves())
    np.testing.assert_allclose(plain.Fc.get(0), dragged.Fc.get(0), atol=1e-12)
    np.testing.assert_allclose(plain.v.d.get(0), dragged.v.d.get(0), atol=1e-12)
    assert np.linalg.norm(np.subtract(plain.Fc.get(1), dragged.Fc.get(1))) > 1e-3
    assert np.linalg.norm(np.subtract(plain.F.get(0), dragged.F.get(0))) > 1e-4


def test_that_the_load_force_across_the_cable_is_recovered_from_the_observers_bias():
    """b_L = (q·(X + F_L)/m_T) q + Π⊥F_L/m_L (module docstring): whatever X along q."""
    q = np.array([0.1, -0.2, 1.0])
    q /= np.linalg.norm(q)
    F_L, X = np.array([0.04, -0.03, 0.02]), np.array([0.3, 0.1, -0.5])
    perp = F_L - (q @ F_L) * q
    b_L = (q @ (X + F_L)) / MODEL.m_T * q + perp / MODEL.m_L
    np.testing.assert_allclose(load_force_across(MODEL, tuple(q), tuple(b_L)), perp, atol=1e-15)


def test_that_the_disturbance_bound_is_looser_along_the_thrust_axis():
    assert _project_delta((0.0, 0.0, 0.8), 0.5, 1.0) == (0.0, 0.0, 0.8)
    assert _project_delta((0.0, 0.0, 1.8), 0.5, 1.0) == (0.0, 0.0, 1.0)
    x, y, z = _project_delta((0.6, 0.8, 0.2), 0.5, 1.0)
    assert math.hypot(x, y) == pytest.approx(0.5) and z == 0.2
    n = np.linalg.norm(_project_delta((0.0, 0.0, 0.8), 0.5, None))  # the seed's ball
    assert n == pytest.approx(0.5)


def test_that_the_vehicle_drag_coefficient_adapts_only_with_a_drag_model_and_stays_in_bounds():
    from types import SimpleNamespace
    gains = SlungLoadGains(**{**{f: getattr(GAINS, f) for f in GAINS.__slots__}, "g_c": 5.0, "c_max": 0.05})
    s = ControlState(0.0, np.array([0.3, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
                     np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))
    ref = SimpleNamespace(p_ned_derivs=np.array([(0.0, 0.0, -1.0)] + [(0.0, 0.0, 0.0)] * 6), yaw_derivs=np.zeros(7))
    ctrl = SlungLoadController(MODEL, gains, drag_model=True)
    for _ in range(200):
        ctrl.update(s, ref, 0.01, None, DragModel(0.0, 0.0, (0.0, 0.0, 0.0)))
    assert 0.0 <= ctrl._c_Q <= 0.05
    plain = SlungLoadController(MODEL, gains)
    with pytest.raises(ValueError, match="drag_model"):
        plain.update(s, ref, 0.01, None, DragModel(0.0, 0.0, (0.0, 0.0, 0.0)))


def test_that_the_saturated_pd_is_the_seeds_for_small_errors_and_bounded_for_large_ones():
    sat = SlungLoadGains(**{**{f: getattr(GAINS, f) for f in GAINS.__slots__}, "e_x_max": 0.5, "e_v_max": 1.0})
    P = lissajous_derivs(0.3)
    R = tuple(tuple(r) for r in np.eye(3).tolist())
    m_T, g = MODEL.m_T, MODEL.g
    ff = m_T * (np.array(P[2]) - g * np.array([0.0, 0.0, 1.0]))  # F_c with zero errors
    for err, bound_rel in ((0.01, 1e-3), (5.0, None)):
        x = tuple(np.array(P[0]) + err * np.array([0.6, 0.8, 0.0]))  # horizontal errors: saturated
        v = tuple(np.array(P[1]) + err * np.array([0.6, -0.8, 0.0]))
        args = (x, v, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), P)
        lin = np.array(closed_loop_jets(MODEL, GAINS, *args).Fc.get(0)) - ff
        out = np.array(closed_loop_jets(MODEL, sat, *args).Fc.get(0)) - ff
        if bound_rel is not None:  # 1 cm: the seed's PD to a relative 1e-3
            np.testing.assert_allclose(out, lin, rtol=bound_rel, atol=1e-5)
        else:  # 5 m: bounded by m_T (k_x s_x + k_v s_v) across
            assert np.linalg.norm(out) <= m_T * (GAINS.k_x * 0.5 + GAINS.k_v * 1.0) + 1e-12
            assert np.linalg.norm(lin) > 5 * np.linalg.norm(out)
    # a vertical error is not saturated: thrust, not tilt, flies it
    x = tuple(np.array(P[0]) + np.array([0.0, 0.0, 2.0]))
    args = (x, tuple(P[1]), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), R, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), P)
    np.testing.assert_allclose(closed_loop_jets(MODEL, sat, *args).Fc.get(0),
                               closed_loop_jets(MODEL, GAINS, *args).Fc.get(0), rtol=1e-12)


def test_that_the_compiled_saturated_law_equals_the_interpreted_one():
    from types import SimpleNamespace
    sat = SlungLoadGains(**{**{f: getattr(GAINS, f) for f in GAINS.__slots__}, "e_x_max": 0.3, "e_v_max": 0.5})
    rng = np.random.default_rng(8)
    fast, slow = SlungLoadController(MODEL, sat), SlungLoadController(MODEL, sat, compiled=False)
    for _ in range(10):
        x, v, q, wL, R = _case(rng)
        s = ControlState(0.0, np.array(x), np.array(v), np.array(q), np.array(wL), np.array(R), np.zeros(3),
                         np.zeros(3), np.zeros(3))
        ref = SimpleNamespace(p_ned_derivs=np.array(lissajous_derivs(rng.uniform(0, 20))), yaw_derivs=np.zeros(7))
        a, b = fast.update(s, ref, 0.01), slow.update(s, ref, 0.01)
        np.testing.assert_allclose(a.F_ned, b.F_ned, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.omega_d_frd, b.omega_d_frd, rtol=1e-10, atol=1e-10)
