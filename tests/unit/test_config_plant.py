"""slungload_core.config: the [plant.vehicle] / [plant.load] / [plant.cable] overrides (DESIGN.md §9,
truth vs model) -- per-key layering over the model sections, errors that name plant.<section>.<key>
and the file, the plant's own hover check, to_dict round trip."""

import dataclasses
import json

import pytest

from slungload_core.config import load_config, profile_path
from tests.unit.test_config import raises, write


def test_that_without_plant_tables_the_plant_is_the_model():
    for c in (load_config(), load_config([profile_path("paper-lab")])):
        assert c.plant.vehicle == c.vehicle and c.plant.load == c.load and c.plant.cable == c.cable
        assert {s: dict(o) for s, o in c.plant_overrides.items()} == {"vehicle": {}, "load": {}, "cable": {}}
        assert c.to_dict()["plant"] == {"vehicle": {}, "load": {}, "cable": {}}


def test_that_one_plant_key_overrides_the_plant_only(tmp_path):
    c = load_config([write(tmp_path, "[plant.vehicle]\nmass = 0.252\n")])
    assert c.plant.vehicle.mass == 0.252 and c.vehicle.mass == 0.21
    assert dataclasses.replace(c.plant.vehicle, mass=0.21) == c.vehicle   # nothing else moved
    assert c.plant.load == c.load and c.plant.cable == c.cable
    assert dict(c.plant_overrides["vehicle"]) == {"mass": 0.252}


def test_that_each_plant_table_reaches_its_section(tmp_path):
    c = load_config([write(tmp_path, "[plant.vehicle]\ninertia = [4e-4, 4e-4, 7e-4]\ndrag_coeff = 0.01\n"
                                     "[plant.load]\nmass = 0.065\ndrag_coeff = 0.01\n"
                                     "[plant.cable]\nlength = 0.55\n")])
    assert c.plant.vehicle.inertia.tolist() == [4e-4, 4e-4, 7e-4] and c.plant.vehicle.drag_coeff == 0.01
    assert (c.plant.load.mass, c.plant.load.drag_coeff, c.plant.cable.length) == (0.065, 0.01, 0.55)
    assert (c.vehicle.drag_coeff, c.load.mass, c.load.drag_coeff, c.cable.length) == (0.0, 0.05, 0.0, 0.5)
    assert not c.plant.vehicle.inertia.flags.writeable


def test_that_plant_tables_layer_per_key_and_inherit_later_model_values(tmp_path):
    a = write(tmp_path, "[plant.vehicle]\nmass = 0.252\n[plant.load]\nmass = 0.04\n", "a.toml")
    b = write(tmp_path, "[vehicle]\ndrag_coeff = 0.02\narm_length = 0.12\n"
                        "[plant.vehicle]\narm_length = 0.13\n[plant.load]\nmass = 0.06\n", "b.toml")
    c = load_config([a, b])
    v = c.plant.vehicle
    assert v.mass == 0.252                          # a's override survives b (per key)
    assert v.arm_length == 0.13                     # b's override
    assert v.drag_coeff == 0.02                     # not overridden: follows [vehicle] of layer b
    assert c.plant.load.mass == 0.06                # later override wins
    assert (c.vehicle.mass, c.vehicle.arm_length, c.load.mass) == (0.21, 0.12, 0.05)
    c = load_config([a], overrides={"plant": {"vehicle": {"mass": 0.19}}, "vehicle": {"mass": 0.2}})
    assert (c.plant.vehicle.mass, c.vehicle.mass) == (0.19, 0.2)


def test_that_the_flat_section_form_works_in_overrides():
    c = load_config(overrides={"plant.load": {"drag_coeff": 0.01}})
    assert c.plant.load.drag_coeff == 0.01 and c.load.drag_coeff == 0.0


def test_that_an_unknown_plant_key_is_named_with_the_closest(tmp_path):
    path = write(tmp_path, "[plant.vehicle]\nmas = 0.25\n")
    with raises(rf"^{path}: unknown key plant\.vehicle\.mas; did you mean 'mass'\? known in \[plant\.vehicle\]"):
        load_config([path])
    with raises(r"<overrides>: unknown key plant\.cable\.lenght; did you mean 'length'\?"):
        load_config(overrides={"plant": {"cable": {"lenght": 0.5}}})


def test_that_an_unknown_plant_table_is_named(tmp_path):
    path = write(tmp_path, "[plant.vehicel]\nmass = 0.25\n")
    with raises(rf"^{path}: unknown table \[plant\.vehicel\]; did you mean 'vehicle'\?"):
        load_config([path])
    with raises(r"plant\.mass: \[plant\] holds only the tables \[plant\.vehicle\], \[plant\.load\], "
                r"\[plant\.cable\], got the key mass = 0\.25"):
        load_config([write(tmp_path, "[plant]\nmass = 0.25\n", "b.toml")])


@pytest.mark.parametrize("toml, message", [
    ("[plant.vehicle]\nmass = -0.2", r"plant\.vehicle\.mass: expected a finite number in \(0, inf\) \[kg\], got -0\.2"),
    ("[plant.vehicle]\ninertia = [1e-4, 1e-4]",
     r"plant\.vehicle\.inertia: expected a list of 3 finite numbers in \(0, inf\) \[kg m\^2\], got a list of length 2"),
    ("[plant.vehicle]\nthrust_curve = \"cubic\"", r"plant\.vehicle\.thrust_curve: expected one of 'linear', 'quadratic'"),
    ("[plant.vehicle]\nmotor_time_constant = 2.0", r"plant\.vehicle\.motor_time_constant: expected a finite number in \[0, 1\]"),
    ("[plant.load]\ndrag_coeff = -0.01", r"plant\.load\.drag_coeff: expected a finite number in \[0, inf\)"),
    ("[plant.cable]\nlength = \"long\"", r"plant\.cable\.length: expected a finite number in \(0, inf\) \[m\], got 'long'"),
])
def test_that_a_bad_plant_value_names_the_file_and_the_key(tmp_path, toml, message):
    path = write(tmp_path, toml + "\n")
    with raises(rf"^{path}: {message}"):
        load_config([path])


def test_that_hover_throttle_is_refused_for_the_plant_with_the_reason():
    with raises(r"plant\.vehicle\.hover_throttle: not a property of the plant .* set plant\.vehicle\.max_thrust"):
        load_config(overrides={"plant": {"vehicle": {"hover_throttle": 0.45}}})


def test_that_the_plant_must_hover_and_the_error_names_the_layer_that_broke_it(tmp_path):
    heavy = write(tmp_path, "[plant.vehicle]\nmass = 0.6\n", "heavy.toml")
    with raises(rf"^{heavy}: plant\.vehicle\.max_thrust: expected more than the total weight "
                r"\(plant\.vehicle\.mass \+ plant\.load\.mass\) \* 9\.81 = 6\.377 N, got 6\.0"):
        load_config([heavy])
    weak = write(tmp_path, "[vehicle]\nmax_thrust = 5.0\n", "weak.toml")     # the model still hovers
    mild = write(tmp_path, "[plant.vehicle]\nmass = 0.48\n", "mild.toml")   # 5.2 N: < 6 N, > 5 N
    assert load_config([mild]).plant.vehicle.mass == 0.48
    with raises(rf"^{weak}: plant\.vehicle\.max_thrust: .* got 5\.0"):
        load_config([mild, weak])      # the plant inherits the weaker model motors, set last
    assert load_config([mild, weak, write(tmp_path, "[plant.vehicle]\nmax_thrust = 7.0\n", "c.toml")])


def test_that_to_dict_records_the_overrides_and_round_trips(tmp_path):
    c = load_config([profile_path("paper-lab"),
                     write(tmp_path, "[plant.vehicle]\nmass = 0.252\ninertia = [4e-4, 4e-4, 7e-4]\n"
                                     "[plant.load]\ndrag_coeff = 0.01\n")])
    d = c.to_dict()
    json.dumps(d)
    assert d["plant"] == {"vehicle": {"mass": 0.252, "inertia": [4e-4, 4e-4, 7e-4]},
                          "load": {"drag_coeff": 0.01}, "cable": {}}
    assert d["vehicle"]["mass"] == 0.21
    back = load_config(overrides=d)
    assert back == c and back.plant.vehicle.mass == 0.252
    assert c != load_config([profile_path("paper-lab")])         # the plant counts in equality


def test_that_replace_keeps_the_overrides_and_moves_inherited_plant_keys():
    c = load_config(overrides={"plant": {"vehicle": {"mass": 0.252}}})
    c2 = dataclasses.replace(c, vehicle=dataclasses.replace(c.vehicle, drag_coeff=0.03, mass=0.2))
    assert (c2.plant.vehicle.mass, c2.plant.vehicle.drag_coeff, c2.vehicle.mass) == (0.252, 0.03, 0.2)
    c3 = dataclasses.replace(c, plant_overrides={"cable": {"length": 0.6}})
    assert (c3.plant.vehicle.mass, c3.plant.cable.length) == (0.21, 0.6)
    with raises(r"^plant\.cable\.length: expected a finite number in \(0, inf\) \[m\], got 0\.0$"):
        dataclasses.replace(c, plant_overrides={"cable": {"length": 0.0}})
    with raises(r"unknown key plant\.load\.masss"):
        dataclasses.replace(c, plant_overrides={"load": {"masss": 0.1}})
    with pytest.raises(TypeError):
        c.plant_overrides["vehicle"]["mass"] = 0.3  # type: ignore[index]


def test_that_the_commented_example_in_default_toml_is_a_valid_overlay(tmp_path):
    from slungload_core.config import DEFAULT_CONFIG_PATH

    lines = DEFAULT_CONFIG_PATH.read_text().splitlines()
    start = lines.index(next(ln for ln in lines if ln.startswith("# [plant.vehicle]")))
    example = []
    for ln in lines[start:]:
        if not ln.startswith("# "):
            break
        example.append(ln[2:])
    c = load_config([write(tmp_path, "\n".join(example) + "\n")])
    assert {s: set(o) for s, o in c.plant_overrides.items()} == {
        "vehicle": {"mass", "drag_coeff"}, "load": {"mass", "drag_coeff"}, "cable": {"length"}}
    assert c.plant.vehicle.mass == pytest.approx(1.2 * c.vehicle.mass)
    assert c.plant.load.mass == pytest.approx(1.3 * c.load.mass)
    assert c.plant.cable.length == pytest.approx(1.1 * c.cable.length)
