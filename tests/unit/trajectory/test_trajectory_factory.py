"""make_trajectory argument validation: errors name the argument, expected vs got."""

from __future__ import annotations

import math
import re

import pytest

from companion.trajectory import DEFAULT_ALTITUDE_M, KINDS, make_trajectory

GOOD = dict(a=1.0, b=0.5, radius=0.75, omega=1.7, altitude=1.0, heading="tangent",
            duration=30.0, blend_time=3.0)


def _make(kind="lissajous", **overrides):
    return make_trajectory(kind, **{**GOOD, **overrides})


def test_that_an_unknown_kind_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"kind: expected one of hover, lissajous, circle, "
                                         r"got 'figure8'"):
        _make("figure8")


def test_that_duration_shorter_than_two_blends_is_rejected_with_both_numbers():
    with pytest.raises(ValueError, match=r"duration: expected >= 2 \* blend_time = 6.0 s, "
                                         r"got 5.9 s"):
        _make(duration=5.9)
    assert _make(duration=6.0).duration == 6.0  # exactly two blends, no cruise, is fine


@pytest.mark.parametrize(
    "name, bad",
    [
        (name, bad)
        for name in ("a", "b", "radius", "omega", "altitude", "duration", "blend_time")
        for bad in (math.nan, math.inf, -math.inf, "1.0", None, True)
        if not (name == "altitude" and bad is None)  # None = the per-kind default
    ],
)
def test_that_non_finite_or_non_numeric_values_name_the_argument(name, bad):
    with pytest.raises(ValueError, match=rf"^{name}: expected .*got {re.escape(repr(bad))}"):
        _make(**{name: bad})


@pytest.mark.parametrize(
    "kind, name, value, message",
    [
        ("lissajous", "a", 0.0, r"a: expected > 0 m, got 0.0"),
        ("lissajous", "a", -1.0, r"a: expected > 0 m, got -1.0"),
        ("lissajous", "b", 0.0, r"b: expected a nonzero rate \[rad/s\], got 0.0"),
        ("circle", "radius", -0.5, r"radius: expected > 0 m, got -0.5"),
        ("circle", "radius", 0.0, r"radius: expected > 0 m, got 0.0"),
        ("circle", "omega", 0.0, r"omega: expected a nonzero rate \[rad/s\], got 0.0"),
        ("hover", "altitude", 0.0, r"altitude: expected > 0 m, got 0.0"),
        ("circle", "altitude", -1.0, r"altitude: expected > 0 m, got -1.0"),
        ("hover", "blend_time", -2.0, r"blend_time: expected >= 0 s, got -2.0"),
        ("circle", "duration", -1.0, r"duration: expected > 0 s, got -1.0"),
        ("hover", "duration", 0.0, r"duration: expected > 0 s, got 0.0"),
    ],
)
def test_that_out_of_range_values_say_expected_and_got(kind, name, value, message):
    with pytest.raises(ValueError, match=message):
        _make(kind, **{name: value})


@pytest.mark.parametrize("kind", KINDS)
def test_that_parameters_are_checked_for_finiteness_for_every_kind(kind):
    with pytest.raises(ValueError, match="radius"):
        _make(kind, radius=math.nan)
    with pytest.raises(ValueError, match="b: expected a finite number"):
        _make(kind, b=math.inf)


def test_that_ranges_are_only_checked_where_the_kind_uses_the_argument():
    # a config for a hover or a circle may carry zeros for the other kinds' parameters
    _make("hover", a=0.0, b=0.0, radius=0.0, omega=0.0)
    _make("circle", a=0.0, b=0.0)
    _make("lissajous", radius=0.0, omega=0.0)


def test_that_a_lissajous_dipping_below_the_origin_is_rejected():
    with pytest.raises(ValueError, match=r"altitude: expected > a/4 = 0.5 m .*got 0.4 m"):
        _make(a=2.0, altitude=0.4)
    _make("circle", a=2.0, altitude=0.4)  # the circle doesn't use a


@pytest.mark.parametrize("heading", ["north", "Tangent", "", math.nan, math.inf, True, None,
                                     [0.0]])
def test_that_a_bad_heading_says_tangent_or_degrees(heading):
    with pytest.raises(ValueError, match=r"heading: expected 'tangent' or a finite number of "
                                         r"degrees, got"):
        _make(heading=heading)


def test_that_integer_arguments_are_accepted():
    traj = make_trajectory("circle", radius=1, omega=2, altitude=1, heading=90,
                           duration=20, blend_time=2)
    ref = traj.sample(5.0)
    assert ref.yaw_derivs[0] == pytest.approx(math.pi / 2, abs=1e-15)
    assert traj.duration == 20.0 and isinstance(traj.duration, float)


@pytest.mark.parametrize("kind", KINDS)
def test_that_altitude_defaults_per_kind(kind):
    traj = make_trajectory(kind, duration=20.0, blend_time=2.0)
    z0 = traj.sample(10.0).p_ned_derivs[0, 2]
    if kind == "lissajous":
        assert z0 == pytest.approx(-1.0 + 0.25 * math.cos(0.5 * 9.0), abs=1e-12)
    else:
        assert z0 == -DEFAULT_ALTITUDE_M[kind]
    assert DEFAULT_ALTITUDE_M == {"hover": 1.0, "lissajous": 1.0, "circle": 0.8}
