"""Truth vs model (DESIGN.md §9): the simulated plant's vehicle, load and cable.

``[plant.vehicle]``, ``[plant.load]`` and ``[plant.cable]`` hold *overrides* of keys of
``[vehicle]``, ``[load]`` and ``[cable]`` for the simulated plant only (``companion sim``,
``sim-bridge run``; read through ``sim_bridge.from_config.plant_params``). The controller,
observer and estimator keep the unprefixed sections as their model. A key the plant tables leave
out follows the model section, whichever layer set it; the tables layer per key like every
section (slungload_core.config). Each value is validated with the schema of its model key, and an
error names ``plant.<section>.<key>``.

One key of the model sections is refused in the plant tables: ``vehicle.hover_throttle`` is the
companion's thrust-curve calibration; the plant's thrust is ``max_thrust`` on ``thrust_curve``
(times ``impairments.thrust_gain``), so a plant "hover throttle" would have no effect.
"""

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from slungload_core.config_sections import CableConfig, LoadConfig, VehicleConfig
from slungload_core.config_spec import _SPEC, ConfigError, _coerce, _fmt, _got, _Invalid, _key, _Section, _suggest

PLANT_SECTIONS: tuple[str, ...] = ("vehicle", "load", "cable")
_CLASSES: dict[str, type[_Section]] = {"vehicle": VehicleConfig, "load": LoadConfig, "cable": CableConfig}
# Keys of the model sections that are no property of the plant (refused in [plant.*], with why).
_NOT_PLANT: dict[tuple[str, str], str] = {
    ("vehicle", "hover_throttle"):
        "not a property of the plant but the companion's thrust-curve calibration (the simulated "
        "plant's thrust is plant.vehicle.max_thrust on plant.vehicle.thrust_curve, times "
        "impairments.thrust_gain); set plant.vehicle.max_thrust instead",
}


@dataclass(frozen=True, slots=True, eq=False)
class PlantConfig:
    """The simulated plant's vehicle, load and cable: the model sections with the ``[plant.*]``
    overrides on top (equal to the model sections without them).

    overrides: ``{"vehicle": {toml_key: value}, "load": {...}, "cable": {...}}``, only the keys
    the ``[plant.*]`` tables set (read-only mappings of validated values).
    """
    vehicle: VehicleConfig
    load: LoadConfig
    cable: CableConfig
    overrides: Mapping[str, Mapping[str, object]]


def plant_keys(name: str) -> list[str]:
    """TOML keys a ``[plant.<name>]`` table accepts."""
    return [_key(f) for f in dataclasses.fields(_CLASSES[name]) if (name, _key(f)) not in _NOT_PLANT]


def check_plant_table(source: str | None, name: object, table: object) -> None:
    """ConfigError unless ``plant.<name>`` is one of the plant tables and a table."""
    where = f"{source}: " if source else ""
    if not isinstance(table, Mapping) and name not in PLANT_SECTIONS:
        raise ConfigError(f"{where}plant.{name}: [plant] holds only the tables "
                          f"{', '.join(f'[plant.{s}]' for s in PLANT_SECTIONS)}, got the key {name} = {_got(table)}")
    if name not in PLANT_SECTIONS:
        raise ConfigError(f"{where}unknown table [plant.{name}]{_suggest(str(name), PLANT_SECTIONS)} "
                          f"known: {', '.join(f'[plant.{s}]' for s in PLANT_SECTIONS)}")
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}plant.{name}: expected a table of [{name}] keys to override "
                          f"for the plant, got {_got(table)}")


def check_plant_key(source: str | None, name: str, key: str, keys: list[str]) -> None:
    """ConfigError unless ``key`` may be overridden in ``[plant.<name>]`` (keys: the model's)."""
    where = f"{source}: " if source else ""
    if key not in keys:
        raise ConfigError(f"{where}unknown key plant.{name}.{key}{_suggest(key, keys)} known in "
                          f"[plant.{name}] (as in [{name}]): {', '.join(plant_keys(name))}")
    why = _NOT_PLANT.get((name, key))
    if why:
        raise ConfigError(f"{where}plant.{name}.{key}: {why}")


def plant_config(model: Mapping[str, _Section], overrides: Mapping[str, Mapping[str, object]], *,
                 sources: Mapping[str, Mapping[str, str]] | None = None) -> PlantConfig:
    """The plant: each model section (``model["vehicle"]``, ...) with its overrides on top.

    overrides: ``{section: {toml_key: value}}`` (sections of PLANT_SECTIONS, any may be left
    out). sources: the file that set each override, for the error message. Raises ConfigError
    naming ``plant.<section>.<key>`` (and the file) for an unknown key or a bad value.
    """
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"plant_overrides: expected a mapping {{section: {{key: value}}}}, got {_got(overrides)}")
    for name, table in overrides.items():
        check_plant_table(None, name, table)
    sections: dict[str, Any] = {}  # vehicle / load / cable -> its dataclass
    kept: dict[str, Mapping[str, object]] = {}
    for name in PLANT_SECTIONS:
        fields = {_key(f): f for f in dataclasses.fields(_CLASSES[name])}
        values: dict[str, object] = {}
        for key, value in overrides.get(name, {}).items():
            source = (sources or {}).get(name, {}).get(key)
            check_plant_key(source, name, key, list(fields))
            spec = fields[key].metadata[_SPEC]
            try:
                values[key] = _coerce(spec, value)
            except _Invalid as exc:
                raise ConfigError(_fmt(source, f"plant.{name}", key, spec.expected(), str(exc))) from None
        sections[name] = dataclasses.replace(model[name], **{fields[k].name: v for k, v in values.items()})
        kept[name] = MappingProxyType(values)
    return PlantConfig(**sections, overrides=MappingProxyType(kept))
