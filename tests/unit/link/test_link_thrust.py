"""ThrustCurve: round trips, saturation, hover calibration, and the same numbers as the
in-process sim's throttle map."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.link.thrust import ThrustCurve


@pytest.mark.parametrize("kind", ["linear", "quadratic"])
@given(u=st.floats(0.0, 1.0))
def test_that_to_newtons_then_to_norm_returns_u(kind, u):
    c = ThrustCurve(kind, 6.0)
    assert c.to_norm(c.to_newtons(u)) == pytest.approx(u, abs=1e-12)


@pytest.mark.parametrize("kind", ["linear", "quadratic"])
@given(f=st.floats(0.0, 6.0))
def test_that_to_norm_then_to_newtons_returns_f_inside_the_range(kind, f):
    c = ThrustCurve(kind, 6.0)
    assert c.to_newtons(c.to_norm(f)) == pytest.approx(f, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("kind", ["linear", "quadratic"])
def test_that_demands_outside_the_range_saturate_and_say_so(kind):
    c = ThrustCurve(kind, 6.0)
    assert c.to_norm(-3.0) == 0.0 and c.to_norm(0.0) == 0.0 and c.saturated(-3.0)
    assert c.to_norm(6.0) == 1.0 and c.to_norm(1e6) == 1.0 and c.saturated(7.0)
    assert not c.saturated(3.0)
    assert c.to_newtons(1.5) == 6.0 and c.to_newtons(-0.5) == 0.0


def test_that_the_quadratic_curve_is_the_square_root_of_the_thrust_fraction():
    c = ThrustCurve("quadratic", 8.0)
    assert c.to_norm(2.0) == pytest.approx(0.5, abs=1e-15)
    assert ThrustCurve("linear", 8.0).to_norm(2.0) == pytest.approx(0.25, abs=1e-15)


@pytest.mark.parametrize("kind", ["linear", "quadratic"])
def test_that_the_hover_calibration_holds_the_mass_at_the_hover_throttle(kind):
    c = ThrustCurve.from_hover(0.41, 0.26, kind)
    assert c.to_norm(0.26 * 9.81) == pytest.approx(0.41, abs=1e-12)
    assert c.f_max_n == pytest.approx(0.26 * 9.81 / (0.41 ** 2 if kind == "quadratic" else 0.41))


@pytest.mark.parametrize("vehicle", [{}, {"hover_throttle": 0.45},
                                     {"hover_throttle": 0.45, "thrust_curve": "linear"},
                                     {"thrust_curve": "linear"}])
def test_that_from_config_gives_the_sims_throttle_map(vehicle):
    from companion.runtime.controller_setup import thrust_to_throttle
    from slungload_core.config import load_config
    cfg = load_config([], overrides={"vehicle": vehicle} if vehicle else None)
    c, sim = ThrustCurve.from_config(cfg), thrust_to_throttle(cfg)
    for f in (0.0, 0.3, 1.0, 2.5, 4.0, 5.9, 9.0):
        assert c.to_norm(f) == sim(f)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_that_non_finite_values_raise(bad):
    c = ThrustCurve()
    with pytest.raises(ValueError, match="to_norm"):
        c.to_norm(bad)
    with pytest.raises(ValueError, match="to_newtons"):
        c.to_newtons(bad)


@pytest.mark.parametrize("kw, field", [({"kind": "cubic"}, "kind"), ({"f_max_n": 0.0}, "f_max_n"),
                                       ({"f_max_n": math.nan}, "f_max_n"),
                                       ({"f_max_n": True}, "f_max_n")])
def test_that_bad_curves_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"ThrustCurve.{field}"):
        ThrustCurve(**kw)
    with pytest.raises(ValueError, match="hover_throttle"):
        ThrustCurve.from_hover(1.2, 0.26)
