"""slungload_core.config: defaults, overlays, overrides, validation errors that name the key."""

import dataclasses
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slungload_core import config as cfgmod
from slungload_core.config import ConfigError, load_config, profile_path


def write(tmp_path: Path, text: str, name: str = "overlay.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def load_bridge_config(paths, overrides=None):
    """What sim-bridge run does: the loader, then the emulated autopilot's tables."""
    from sim_bridge.config_check import check_bridge

    cfg = load_config(paths, overrides)
    check_bridge(cfg)
    return cfg


def raises(match: str):
    return pytest.raises(ConfigError, match=match)


# ----------------------------------------------------------------------------- defaults
def test_defaults_load_with_the_documented_values():
    import tomllib

    from slungload_core.config import DEFAULT_CONFIG_PATH

    raw = tomllib.loads(DEFAULT_CONFIG_PATH.read_text())
    c = load_config()
    as_dict = c.to_dict()
    for section, keys in raw.items():
        for key, value in keys.items():
            assert as_dict[section][key] == value, (section, key)
    assert isinstance(c.trajectory.heading, float)
    assert isinstance(c.sim.seed, int)
    # the defaults are an arena (issue #9): the estimated state, predicted over the latencies
    assert c.sim.mocap_triggered is True and c.estimation.source == "mocap" and c.prediction.enabled is True


def test_vectors_are_read_only_float_arrays():
    c = load_config()
    for arr in (c.vehicle.inertia, c.gains.lambda_, c.impairments.wind, c.autopilot.rate_kp):
        assert isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.shape == (3,)
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0


def test_config_is_frozen():
    c = load_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.vehicle.mass = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.sim = c.sim  # type: ignore[misc]


def test_default_toml_holds_every_schema_key_and_nothing_else():
    data = tomllib.loads(cfgmod.DEFAULT_CONFIG_PATH.read_text())
    expected = {s: {f.metadata["config_spec"].key or f.name for f in dataclasses.fields(cls)}
                for s, cls in cfgmod.SECTIONS.items()}
    assert {s: set(t) for s, t in data.items()} == expected


def test_every_default_key_has_a_unit_and_range_comment():
    for line in cfgmod.DEFAULT_CONFIG_PATH.read_text().splitlines():
        if re.match(r"^[A-Za-z_]+\s*=", line):
            assert re.search(r"#\s*\[[^\]]*\].*;\s*\S", line), f"no '[unit] ...; range': {line}"


def test_missing_default_key_is_an_error_naming_the_key(tmp_path, monkeypatch):
    text = cfgmod.DEFAULT_CONFIG_PATH.read_text().replace("arm_length = 0.11", "")
    monkeypatch.setattr(cfgmod, "DEFAULT_CONFIG_PATH", write(tmp_path, text, "default.toml"))
    with raises(r"default\.toml: missing key vehicle\.arm_length"):
        load_config()


def test_loading_never_writes_config_files():
    files = sorted(cfgmod.CONFIG_DIR.rglob("*.toml"))
    before = [(p.read_bytes(), p.stat().st_mtime_ns) for p in files]
    for name in cfgmod.available_profiles():
        load_config([profile_path(name)])
    assert [(p.read_bytes(), p.stat().st_mtime_ns) for p in files] == before


# ----------------------------------------------------------------------------- profiles
@pytest.mark.parametrize("path", sorted(p for p in cfgmod.CONFIG_DIR.rglob("*.toml")
                                         if p.relative_to(cfgmod.CONFIG_DIR).parts[0] != "sweeps"),
                         ids=lambda p: str(p.relative_to(cfgmod.CONFIG_DIR)))
def test_every_shipped_config_file_is_a_valid_overlay(path):
    load_config([path])


@pytest.mark.parametrize("path", sorted((cfgmod.CONFIG_DIR / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_sweep_spec_expands_into_valid_cases(path, tmp_path):
    """configs/sweeps/ holds `companion sweep` specs, not overlays: each expands, and every case's
    overlay loads over its base."""
    from slungload_tools.sweep.spec import load_spec, write_cases

    spec = load_spec(path)
    durations = write_cases(spec, tmp_path / "cases")
    assert len(durations) == len(spec.cases) >= 2 and all(d > 0 for d in durations.values())


def test_available_profiles():
    assert cfgmod.available_profiles() == ["ideal", "paper-lab", "theory"]


def test_theory_profile():
    c = load_config([profile_path("theory")])
    assert (c.sim.control_rate, c.sim.control_law, c.sim.integrator, c.sim.start) == \
        (1000.0, "torque", "rk4", "offset")
    assert c.vehicle.motor_time_constant == 0.0
    assert c.impairments.mocap_pos_noise == 0.0 and c.impairments.link_loss == 0.0


def test_ideal_profile():
    c = load_config([profile_path("ideal")])
    assert (c.sim.control_rate, c.sim.control_law, c.sim.start) == (100.0, "rate", "offset")
    assert c.vehicle.motor_time_constant == 0.0
    np.testing.assert_array_equal(c.impairments.disturbance_body, [0.02, -0.015, 0.01])


def test_paper_lab_profile():
    c = load_config([profile_path("paper-lab")])
    i = c.impairments
    assert (i.mocap_rate, i.mocap_pos_noise, i.mocap_att_noise_deg, i.mocap_latency,
            i.mocap_latency_jitter, i.mocap_drop) == (100.0, 0.0005, 0.2, 0.005, 0.001, 0.005)
    assert (i.link_rate, i.link_latency, i.link_latency_jitter, i.link_loss) == \
        (45.0, 0.010, 0.003, 0.005)
    assert (i.thrust_gain, i.battery_sag) == (0.9, 0.05)
    np.testing.assert_array_equal(i.disturbance_body, [0.02, -0.015, 0.0])
    np.testing.assert_array_equal(i.attachment_offset, [0.0, 0.0, 0.01])
    assert c.vehicle.motor_time_constant == 0.03
    assert c.sim.mocap_triggered is True and c.sim.start == "hover"
    assert c.estimation.source == "mocap" and c.prediction.enabled is True
    assert c.gains == load_config().gains  # profiles do not retune the controller


def test_unknown_profile_lists_the_available_ones():
    with raises(r"unknown profile 'paper_lab'; did you mean 'paper-lab'\? "
                r"available: ideal, paper-lab, theory"):
        profile_path("paper_lab")


# ----------------------------------------------------------------------------- layering
def test_overlays_merge_per_key_in_order_and_overrides_win(tmp_path):
    a = write(tmp_path, "[vehicle]\nmass = 0.3\narm_length = 0.2\n", "a.toml")
    b = write(tmp_path, "[vehicle]\nmass = 0.4\n", "b.toml")
    c = load_config([a, str(b)])
    assert (c.vehicle.mass, c.vehicle.arm_length, c.vehicle.max_thrust) == (0.4, 0.2, 6.0)
    c = load_config([a, b], overrides={"vehicle": {"mass": 0.5}, "gains": {"lambda": (1, 2, 3)}})
    assert c.vehicle.mass == 0.5 and c.vehicle.arm_length == 0.2
    np.testing.assert_array_equal(c.gains.lambda_, [1.0, 2.0, 3.0])


def test_vectors_are_replaced_whole_and_accept_arrays(tmp_path):
    c = load_config(overrides={"impairments": {"wind": np.array([1.0, 2.0, 3.0])}})
    np.testing.assert_array_equal(c.impairments.wind, [1.0, 2.0, 3.0])


def test_int_is_accepted_for_float():
    c = load_config(overrides={"cable": {"length": 1}})
    assert c.cable.length == 1.0 and isinstance(c.cable.length, float)


def test_heading_accepts_tangent_or_degrees():
    assert load_config(overrides={"trajectory": {"heading": "tangent"}}).trajectory.heading == \
        "tangent"
    assert load_config(overrides={"trajectory": {"heading": -90}}).trajectory.heading == -90.0


def test_to_dict_is_json_ready_and_round_trips():
    c = load_config([profile_path("ideal")])
    d = c.to_dict()
    json.dumps(d)
    assert d["gains"]["lambda"] == [1.0, 1.2, 1.4] and "lambda_" not in d["gains"]
    assert load_config(overrides=d) == c
    assert load_config() != c
    assert load_config([profile_path("paper-lab")]) == load_config()  # paper-lab names the defaults


def test_replace_revalidates():
    c = load_config()
    assert dataclasses.replace(c.vehicle, mass=0.3).mass == 0.3
    with raises(r"^vehicle\.mass: expected a finite number in \(0, inf\) \[kg\], got -0\.3$"):
        dataclasses.replace(c.vehicle, mass=-0.3)
    with raises(r"vehicle\.max_thrust: expected more than the total weight"):
        dataclasses.replace(c, vehicle=dataclasses.replace(c.vehicle, max_thrust=1.0))


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("toml, message", [
    ("[vehicle]\nmass = -1.0\n",
     r"vehicle\.mass: expected a finite number in \(0, inf\) \[kg\], got -1\.0$"),
    ("[vehicle]\nmass = \"heavy\"\n", r"vehicle\.mass: expected a finite number .*got 'heavy' \(str\)"),
    ("[vehicle]\nmass = true\n", r"vehicle\.mass: expected a finite number .*got True \(bool\)"),
    ("[vehicle]\nmass = nan\n", r"vehicle\.mass: expected a finite number .*got nan$"),
    ("[vehicle]\nmax_thrust = inf\n", r"vehicle\.max_thrust: expected a finite number .*got inf$"),
    ("[vehicle]\ninertia = [1e-4, 1e-4]\n",
     r"vehicle\.inertia: expected a list of 3 finite numbers in \(0, inf\) \[kg m\^2\], "
     r"got a list of length 2"),
    ("[vehicle]\ninertia = [1e-4, 0.0, 1e-4]\n", r"vehicle\.inertia: .*got element \[1\] = 0\.0"),
    ("[vehicle]\ninertia = [1e-4, \"x\", 1e-4]\n", r"vehicle\.inertia: .*got element \[1\] = 'x' \(str\)"),
    ("[vehicle]\ninertia = 1e-4\n", r"vehicle\.inertia: expected a list of 3 .*got 0\.0001 \(float\)"),
    ("[vehicle]\nthrust_curve = \"cubic\"\n",
     r"vehicle\.thrust_curve: expected one of 'linear', 'quadratic', got 'cubic' \(str\)"),
    ("[gains]\np = 2.0\n", r"gains\.p: expected a finite number in \(1, 2\), got 2\.0"),
    ("[gains]\nlambda = [1.0, 1.0, 1.4]\n", r"gains\.lambda: .*pairwise distinct, got repeated"),
    ("[impairments]\nmocap_drop = 1.0\n", r"impairments\.mocap_drop: expected .*\[0, 1\), got 1\.0"),
    ("[sim]\nseed = 1.0\n", r"sim\.seed: expected an integer in \[0, inf\), got 1\.0 \(float\)"),
    ("[sim]\nseed = -1\n", r"sim\.seed: expected an integer in \[0, inf\), got -1"),
    ("[sim]\nmocap_triggered = 1\n", r"sim\.mocap_triggered: expected true or false, got 1 \(int\)"),
    ("[trajectory]\nheading = \"north\"\n",
     r"trajectory\.heading: expected 'tangent' or a finite number in \[-360, 360\] \[deg\], "
     r"got 'north'"),
    ("[sim]\nplant_rate = 50.0\n", r"sim\.plant_rate: expected >= sim\.control_rate = 100 Hz"),
    ("[vehicle]\nmax_thrust = 2.0\n",
     r"vehicle\.max_thrust: expected more than the total weight .* = 2\.551 N, got 2\.0"),
])
def test_bad_values_name_file_key_expected_and_got(tmp_path, toml, message):
    path = write(tmp_path, toml)
    with raises("^" + re.escape(str(path)) + ": " + message):
        load_config([path])


def test_unknown_key_suggests_the_closest(tmp_path):
    path = write(tmp_path, "[gains]\nk_omgea = 3.0\n")
    with raises(re.escape(str(path)) + r": unknown key gains\.k_omgea; did you mean 'k_omega'\?"):
        load_config([path])


def test_unknown_section_suggests_the_closest(tmp_path):
    path = write(tmp_path, "[impairment]\nwind = [0, 0, 0]\n")
    with raises(re.escape(str(path)) + r": unknown section \[impairment\]; "
                r"did you mean 'impairments'\?"):
        load_config([path])


def test_top_level_key_is_not_a_section(tmp_path):
    path = write(tmp_path, "mass = 0.3\n")
    with raises(r"top-level key 'mass' is not a \[section\] table, got 0\.3 \(float\)"):
        load_config([path])


def test_lambda_underscore_is_not_the_toml_key():
    with raises(r"<overrides>: unknown key gains\.lambda_; did you mean 'lambda'\?"):
        load_config(overrides={"gains": {"lambda_": [1.0, 2.0, 3.0]}})


def test_override_errors_name_overrides():
    with raises(r"^<overrides>: cable\.length: expected a finite number in \(0, inf\) \[m\], "
                r"got 0\.0$"):
        load_config(overrides={"cable": {"length": 0}})


def test_missing_file_names_the_path(tmp_path):
    missing = tmp_path / "nope.toml"
    with raises("config file not found: " + re.escape(str(missing))):
        load_config([missing])


def test_invalid_toml_names_the_file(tmp_path):
    path = write(tmp_path, "[vehicle\nmass = 1\n")
    with raises(re.escape(str(path)) + ": invalid TOML"):
        load_config([path])


def test_consistency_errors_name_the_layer_that_broke_them(tmp_path):
    path = write(tmp_path, "[load]\nmass = 0.5\n")
    with raises("^" + re.escape(str(path)) + r": vehicle\.max_thrust: expected more than"):
        load_config([path])
    with raises(r"^<overrides>: sim\.plant_rate: expected >= sim\.control_rate = 2000 Hz"):
        load_config([path], overrides={"load": {"mass": 0.05}, "sim": {"control_rate": 2000}})


def test_a_single_path_string_is_rejected():
    with raises("expected a sequence of paths"):
        load_config("configs/sim/ideal.toml")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- [bridge]
def test_bridge_defaults_and_tables_are_read_only_mappings():
    b = load_config().bridge
    assert (b.personality, b.start, b.vehicles, b.namespace, b.link_scope) == \
        ("px4", "hover", 1, "mocap", "setpoints")
    assert (b.zenoh_listen, b.mavlink_bind, b.mavlink_remote) == \
        ("tcp/127.0.0.1:7447", "127.0.0.1:14580", "127.0.0.1:14540")
    assert dict(b.params) == {} and dict(b.telemetry_rates) == {}
    c = load_config(overrides={"bridge": {"params": {"COM_OF_LOSS_T": 2}}})
    with pytest.raises(TypeError):
        c.bridge.params["COM_OF_LOSS_T"] = 3.0  # type: ignore[index]
    assert c.bridge.params["COM_OF_LOSS_T"] == 2.0
    assert load_config(overrides=c.to_dict()) == c


def test_bridge_tables_merge_per_entry_across_layers(tmp_path):
    a = write(tmp_path, "[bridge]\nparams = { COM_OF_LOSS_T = 0.5, COM_OBL_RC_ACT = 4 }\n", "a.toml")
    b = write(tmp_path, "[bridge]\nparams = { COM_OBL_RC_ACT = 5 }\ntelemetry_rates = { ATTITUDE = 100 }\n",
              "b.toml")
    c = load_config([a, b])
    assert dict(c.bridge.params) == {"COM_OF_LOSS_T": 0.5, "COM_OBL_RC_ACT": 5.0}
    assert dict(c.bridge.telemetry_rates) == {"ATTITUDE": 100.0}


@pytest.mark.parametrize("toml, message", [
    ("[bridge]\nparams = { COM_OF_LOS_T = 1.0 }\n",
     r"bridge\.params\.COM_OF_LOS_T: expected a parameter of the px4 personality; "
     r"did you mean 'COM_OF_LOSS_T'\?"),
    ("[bridge]\nparams = { COM_OF_LOSS_T = 100 }\n",
     r"bridge\.params\.COM_OF_LOSS_T: expected a finite number in \[0, 60\] .*got 100\.0$"),
    ("[bridge]\npersonality = \"ardupilot\"\nparams = { GUID_OPTIONS = 8.5 }\n",
     r"bridge\.params\.GUID_OPTIONS: expected an integer in \[0, 255\] .*got 8\.5$"),
    ("[bridge]\nparams = { COM_OF_LOSS_T = \"1\" }\n",
     r"bridge\.params\.COM_OF_LOSS_T: expected a table of autopilot parameters NAME = a finite "
     r"number .*got '1' \(str\)"),
    ("[bridge]\nparams = { lower = 1 }\n", r"bridge\.params\.lower: expected a table .*got the name"),
    ("[bridge]\nparams = 3\n", r"bridge\.params: expected a table .*got 3 \(int\)"),
    ("[bridge]\ntelemetry_rates = { ATTITUDE = -1 }\n",
     r"bridge\.telemetry_rates\.ATTITUDE: expected a table of MAVLink stream names MESSAGE = a "
     r"finite number in \[0, inf\) \[Hz\], got -1\.0"),
    ("[bridge]\ntelemetry_rates = { VFR_HUD = 4 }\n",
     r"bridge\.telemetry_rates\.VFR_HUD: expected one of the emulated streams"),
    ("[bridge]\nnamespace = \"a b\"\n", r"bridge\.namespace: expected a string, key-expression"),
    ("[bridge]\nzenoh_listen = \"tcp/10.0.0.1:7447\"\n", r"bridge\.zenoh_listen: expected a string, a loopback"),
    ("[bridge]\nmavlink_bind = \"14580\"\n", r"bridge\.mavlink_bind: expected a string, a UDP address"),
    ("[bridge]\nvehicles = 0\n", r"bridge\.vehicles: expected an integer in \[1, 100\], got 0"),
    ("[bridge]\nlink_scope = \"uplink\"\n", r"bridge\.link_scope: expected one of 'setpoints', 'all'"),
])
def test_bad_bridge_values_name_file_key_expected_and_got(tmp_path, toml, message):
    path = write(tmp_path, toml)
    with raises("^" + re.escape(str(path)) + ": " + message):
        load_bridge_config([path])


def test_a_later_personality_change_is_blamed_for_parameters_it_does_not_have(tmp_path):
    a = write(tmp_path, "[bridge]\nparams = { COM_OF_LOSS_T = 0.5 }\n", "a.toml")
    b = write(tmp_path, "[bridge]\npersonality = \"ardupilot\"\n", "b.toml")
    with raises("^" + re.escape(str(b)) + r": bridge\.params\.COM_OF_LOSS_T: expected a parameter "
                r"of the ardupilot personality"):
        load_bridge_config([a, b])
    with raises(r"^<overrides>: bridge\.params\.GUID_TIMEOUT: expected a finite number in \[0\.1, 5\]"):
        load_bridge_config([b], overrides={"bridge": {"params": {"GUID_TIMEOUT": 0.0}}})
