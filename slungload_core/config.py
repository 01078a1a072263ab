"""Configuration: TOML defaults + overlays -> validated, frozen dataclasses.

``configs/default.toml`` is the single source of truth for default *values*; the section
dataclasses (slungload_core.config_sections) have no defaults.  The *schema* (type, unit, allowed
strings, range) is declared once, in the field metadata of those dataclasses
(slungload_core.config_spec), and drives all validation -- of files, of programmatic overrides, and
of direct construction (``dataclasses.replace`` re-validates).

Layering (later wins, per key within a section; vectors are replaced whole, tables such as
``bridge.params`` merge per entry)::

    configs/default.toml  <-  paths[0]  <-  paths[1] ...  <-  overrides

Every problem raises :class:`ConfigError` naming the file and ``section.key`` with what was
expected and what arrived.  Nothing here ever writes a config file.

Truth vs model (DESIGN.md §9): ``[plant.vehicle]``, ``[plant.load]`` and ``[plant.cable]`` hold
*overrides* of keys of ``[vehicle]``, ``[load]``, ``[cable]`` for the simulated plant only
(``companion sim`` and ``sim-bridge run``, through ``sim_bridge.from_config.plant_params``;
slungload_core.config_plant, which also says why ``vehicle.hover_throttle`` is refused there); the
controller, observer and estimator read the unprefixed sections as their model.  They layer per
key like every section, and a key they leave out follows the model section (whichever layer set
it).  ``cfg.plant.vehicle`` / ``cfg.plant.load`` / ``cfg.plant.cable`` are the full, merged
plant sections (:class:`PlantConfig`); ``cfg.plant_overrides`` (and ``to_dict()["plant"]``) only
what the tables set.  Without them the plant equals the model.

Units are SI unless the key carries a suffix (``_deg``, ``_hz``).  Vectors are read-only
``float64`` arrays of shape (3,): ``inertia`` is the diagonal of J [kg m^2] in FRD,
``disturbance_body`` and ``attachment_offset`` are FRD, ``wind`` is NED.
"""

import dataclasses
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from slungload_core.config_plant import PLANT_SECTIONS, PlantConfig, check_plant_key, check_plant_table, plant_config
from slungload_core.config_sections import (
    AutopilotConfig,
    BridgeConfig,
    CableConfig,
    EstimationConfig,
    GainsConfig,
    ImpairmentsConfig,
    LinkSection,
    LiveSection,
    LoadConfig,
    MissionSection,
    MocapBridgeSection,
    MocapSection,
    PredictionConfig,
    QuadOnlyConfig,
    SafetySection,
    SimConfig,
    TrajectoryConfig,
    VehicleConfig,
    WorldConfig,
)
from slungload_core.config_spec import (
    _OVERRIDES,
    _SPEC,
    ConfigError,
    _coerce,
    _entry_key,
    _fmt,
    _got,
    _Invalid,
    _key,
    _Section,
    _suggest,
    _to_plain,
)
from slungload_core.endpoints import is_loopback_host, mavlink_url_host, parse_port, parse_zenoh_endpoint
from slungload_core.maths import G as _G  # [m/s^2] for the hover-feasibility check


def _config_dir() -> Path:
    """The shipped configs: package data ``slungload_core/configs`` in an installed wheel (read
    through importlib.resources; pyproject.toml maps the repo's top-level ``configs/`` there),
    the repo's ``configs/`` in a source checkout (tests, ``pip install -e``)."""
    packaged = resources.files("slungload_core") / "configs"
    if packaged.is_dir():
        if not isinstance(packaged, Path):  # a zip import: the loaders below need real files
            raise ConfigError(f"the shipped configs are not on the file system ({packaged}); "
                              "install slungload-companion unzipped")
        return packaged
    return Path(__file__).resolve().parent.parent / "configs"


CONFIG_DIR: Path = _config_dir()
DEFAULT_CONFIG_PATH: Path = CONFIG_DIR / "default.toml"
PROFILE_DIR: Path = CONFIG_DIR / "sim"
TRAJECTORY_DIR: Path = CONFIG_DIR / "trajectory"


@dataclass(frozen=True, slots=True, eq=False)
class Config:
    """The effective configuration: one frozen dataclass per TOML section, plus the simulated
    plant (``plant``: the vehicle, load and cable sections with ``plant_overrides`` on top;
    computed, so ``dataclasses.replace(cfg, vehicle=...)`` moves the plant's inherited keys too).
    """
    vehicle: VehicleConfig
    load: LoadConfig
    cable: CableConfig
    gains: GainsConfig
    quad_only: QuadOnlyConfig
    trajectory: TrajectoryConfig
    impairments: ImpairmentsConfig
    autopilot: AutopilotConfig
    sim: SimConfig
    estimation: EstimationConfig
    prediction: PredictionConfig
    world: WorldConfig
    bridge: BridgeConfig
    link: LinkSection
    mocap: MocapSection
    mission: MissionSection
    safety: SafetySection
    mocap_bridge: MocapBridgeSection
    live: LiveSection
    plant_overrides: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    sources: Mapping[tuple[str, ...], tuple[str, int]] = field(default_factory=dict, repr=False)
    plant: PlantConfig = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sections = {name: getattr(self, name) for name in SECTIONS}
        _check_consistency(sections, None)
        plant = plant_config({s: getattr(self, s) for s in PLANT_SECTIONS}, self.plant_overrides)
        _check_plant(plant, sections, None)
        object.__setattr__(self, "plant_overrides", plant.overrides)
        object.__setattr__(self, "plant", plant)

    def source_of(self, section: str, key: str, entry: str | None = None,
                  also: Sequence[str] = ()) -> str | None:
        """The file (or ``<overrides>``) of the latest layer that set ``section.key`` (the table
        entry ``entry`` of it, if given) or any key of ``also`` in the same section; None for a
        config built directly rather than loaded (``sources`` empty).  For checks made outside
        the loader, such as the simulator's parameter tables (sim_bridge.config_check)."""
        cands = [self.sources.get((section, key, entry)) if entry is not None else None]
        cands = [c for c in cands if c is not None] or [self.sources.get((section, key))]
        cands += [self.sources.get((section, k)) for k in also]
        found = [c for c in cands if c is not None]
        return max(found, key=lambda c: c[1])[0] if found else None

    def to_dict(self) -> dict[str, dict[str, object]]:
        """{section: {toml_key: value}}, vectors as lists: for logging the effective config.
        ``"plant"`` is ``{"vehicle": {...}, "load": {...}, "cable": {...}}`` with only the
        overrides (empty: plant = model); the dict loads back as overrides."""
        d: dict[str, dict[str, object]] = {name: getattr(self, name).to_dict() for name in SECTIONS}
        d["plant"] = {s: {k: _to_plain(v) for k, v in o.items()} for s, o in self.plant_overrides.items()}
        return d

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Config):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


SECTIONS: dict[str, type[_Section]] = {f.name: f.type for f in dataclasses.fields(Config)
                                        if isinstance(f.type, type) and issubclass(f.type, _Section)}


def _check_consistency(sections: Mapping[str, Any], merged: "_Merged | None") -> None:
    """Cross-key checks: whatever would otherwise fail (or mean nothing) at run time.  With
    merged (the loader's layers) the error names the file of the latest layer that set any of
    the keys involved."""
    vehicle, sim, trajectory = sections["vehicle"], sections["sim"], sections["trajectory"]
    problems = [
        _hover_problem(vehicle, sections["load"], ""),
        (("sim", "plant_rate"), sim.plant_rate < sim.control_rate,
         f">= sim.control_rate = {sim.control_rate:g} Hz", sim.plant_rate,
         [("sim", "control_rate")]),
        (("trajectory", "duration"), trajectory.duration < 2.0 * trajectory.blend_time,
         f">= 2 * trajectory.blend_time = {2.0 * trajectory.blend_time:g} s (start and stop blends)",
         trajectory.duration, [("trajectory", "blend_time")]),
    ]
    problems += _link_problems(sections["link"]) + _mocap_problems(sections["mocap"], sections["mocap_bridge"])
    problems += _safety_problems(sections["safety"]) + _bridge_problems(sections["bridge"], sections["world"])
    _raise_first(problems, merged)


def _link_problems(link: LinkSection) -> list:
    """link.url against link.allow_remote and link.backend, the key file against the backend
    (companion.link.LinkConfig refuses the same at run time)."""
    host = mavlink_url_host(link.url)  # parses: checked per key
    mavsdk_form = "://" in link.url
    return [
        (("link", "url"), host is not None and not link.allow_remote and not is_loopback_host(host),
         "a loopback host (127.0.0.1, localhost) unless link.allow_remote = true (a radio bridge on "
         "the LAN; an empty host or 0.0.0.0 listens on every interface)", link.url, [("link", "allow_remote")]),
        (("link", "url"), mavsdk_form and link.backend == "pymavlink",
         "a pymavlink URL (udpin:HOST:PORT, udpout:, tcp:, a serial device) with link.backend = "
         "'pymavlink' (MAVSDK URLs need link.backend = 'mavsdk')", link.url, [("link", "backend")]),
        (("link", "signing_key_file"), bool(link.signing_key_file) and link.backend == "mavsdk",
         "'' with link.backend = 'mavsdk' (MAVLink 2 signing is pymavlink only)", link.signing_key_file,
         [("link", "backend")]),
    ]


def _mocap_problems(mocap: MocapSection, bridge: MocapBridgeSection) -> list:
    """The mocap input's own consistency (companion.mocap.input.MocapInputConfig)."""
    def remote(text: str) -> bool:
        return any(not _zenoh_loopback(e) for e in text.split(","))
    return [
        (("mocap", "connect"), not mocap.allow_remote and remote(mocap.connect),
         "loopback endpoints (127.0.0.0/8, [::1]) unless mocap.allow_remote = true", mocap.connect,
         [("mocap", "allow_remote")]),
        (("mocap_bridge", "listen"), not mocap.allow_remote and remote(bridge.listen),
         "a loopback locator (127.0.0.0/8, [::1]) unless mocap.allow_remote = true", bridge.listen,
         [("mocap", "allow_remote")]),
        (("mocap", "load_body"), mocap.load_body == mocap.quad_body,
         f"a body name other than mocap.quad_body = {mocap.quad_body!r}", mocap.load_body,
         [("mocap", "quad_body")]),
        (("mocap", "latency_min"), mocap.latency_min >= mocap.max_age,
         f"< mocap.max_age = {mocap.max_age:g} s (every sample would be stale)", mocap.latency_min,
         [("mocap", "max_age")]),
    ]


def _zenoh_loopback(endpoint: str) -> bool:
    try:
        parse_zenoh_endpoint(endpoint, allow_remote=False)
        return True
    except ValueError:
        return False


def _safety_problems(safety: SafetySection) -> list:
    lo, hi = safety.fence_min_ned, safety.fence_max_ned
    problems: list[tuple] = [(("safety", "fence_min_ned"), lo[i] >= hi[i],
                 f"element [{i}] < safety.fence_max_ned[{i}] = {hi[i]:g} m (a fence box of positive size)",
                 [float(v) for v in lo], [("safety", "fence_max_ned")]) for i in range(3)]
    problems.append((("safety", "thrust_min_n"), safety.thrust_min_n >= safety.thrust_max_n,
                     f"< safety.thrust_max_n = {safety.thrust_max_n:g} N", safety.thrust_min_n,
                     [("safety", "thrust_max_n")]))
    return problems


def _bridge_problems(bridge: BridgeConfig, world: WorldConfig) -> list:
    """sim-bridge: vehicle i uses port + i of each address; a landed start needs a ground."""
    problems: list[tuple] = []
    for key in ("mavlink_bind", "mavlink_remote", "zenoh_listen"):
        address = getattr(bridge, key)
        port = parse_port(address.rpartition(":")[2], min_port=0) if address else 0
        problems.append((("bridge", "vehicles"), port + bridge.vehicles - 1 > 65535,
                         f"at most {65536 - port} (vehicle i uses bridge.{key} port {port} + i <= 65535)",
                         bridge.vehicles, [("bridge", key)]))
    problems.append((("bridge", "start"), bridge.start == "landed" and not world.ground,
                     "'hover' with world.ground = false (a landed start stands on the ground)", bridge.start,
                     [("world", "ground")]))
    return problems


def _hover_problem(vehicle: VehicleConfig, load: LoadConfig, prefix: str) -> tuple:
    """max_thrust > (m_Q + m_L) g, of the model (prefix "") or of the plant ("plant.")."""
    weight = (vehicle.mass + load.mass) * _G
    return ((f"{prefix}vehicle", "max_thrust"), vehicle.max_thrust <= weight,
            f"more than the total weight ({prefix}vehicle.mass + {prefix}load.mass) * {_G} = {weight:.4g} N",
            vehicle.max_thrust, [(f"{prefix}vehicle", "mass"), (f"{prefix}load", "mass")])


def _check_plant(plant: PlantConfig, sections: Mapping[str, Any], merged: "_Merged | None") -> None:
    """The plant's own cross-key checks: it must be able to hover (as the model must); a landed
    start (bridge.start) puts the attachment point 0 < h < cable length above the ground
    (sim_bridge.plant.equilibrium.landed_state; h = landing_gear_height - attachment_offset z,
    FRD, level)."""
    world, offset = sections["world"], sections["impairments"].attachment_offset
    h = world.landing_gear_height - float(offset[2])
    _raise_first([
        _hover_problem(plant.vehicle, plant.load, "plant."),
        (("world", "landing_gear_height"),
         sections["bridge"].start == "landed" and world.ground and not 0.0 < h < plant.cable.length,
         f"with bridge.start = 'landed', 0 < landing_gear_height - impairments.attachment_offset[2] "
         f"< plant.cable.length = {plant.cable.length:g} m (the attachment point above the ground, "
         f"the cable slack), got h = {h:.4g} m", world.landing_gear_height,
         [("impairments", "attachment_offset"), ("plant.cable", "length"), ("bridge", "start")]),
    ], merged)


def _raise_first(problems: list, merged: "_Merged | None") -> None:
    """ConfigError for the first problem whose flag is set.  With merged (the loader's layers)
    it names the file of the latest layer that set any of the keys involved; a plant key the
    [plant.*] tables leave out counts as its model key."""
    for (section, key), bad, expected, got, involved in problems:
        if bad:
            source = None
            if merged:
                layers = [_layer_of(merged, s, k) for s, k in [(section, key)] + involved]
                source = max(layers, key=lambda entry: entry[2])[1]
            raise ConfigError(_fmt(source, section, key, expected, repr(got)))


def _layer_of(merged: "_Merged", section: str, key: str) -> tuple[object, str, int]:
    entry = merged.get(section, {}).get(key)
    if entry is None and section.startswith("plant."):  # a plant key no table set: the model's
        return merged[section.removeprefix("plant.")][key]
    if entry is None:  # default.toml sets every key, so a loaded config has them all
        raise KeyError(f"{section}.{key} has no layer")
    return entry


# --------------------------------------------------------------------------- loading
def _names(folder: Path) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.toml"))


def _preset(folder: Path, what: str, name: str) -> Path:
    """folder/<name>.toml, or a ConfigError listing what folder holds."""
    path = folder / f"{name}.toml"
    if not path.is_file():
        names = _names(folder)
        raise ConfigError(f"unknown {what} {name!r}{_suggest(name, names)} available: "
                          f"{', '.join(names) or '(none)'} (in {folder})")
    return path


def available_profiles() -> list[str]:
    """Names of the simulation profiles in configs/sim/ (sorted)."""
    return _names(PROFILE_DIR)


def profile_path(name: str) -> Path:
    """Path of configs/sim/<name>.toml; ConfigError listing the available profiles if absent."""
    return _preset(PROFILE_DIR, "profile", name)


def available_trajectories() -> list[str]:
    """Names of the trajectory presets in configs/trajectory/ (sorted)."""
    return _names(TRAJECTORY_DIR)


def trajectory_path(name: str) -> Path:
    """Path of configs/trajectory/<name>.toml; ConfigError listing the presets if absent."""
    return _preset(TRAJECTORY_DIR, "trajectory", name)


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        with path.open("rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config file: {exc.strerror or exc}") from None
    return parse_toml(raw, str(path))


def parse_toml(raw: bytes, source: str) -> dict[str, Any]:
    """The tables of one TOML document (UTF-8 bytes); ConfigError naming source for anything
    that is not TOML: bad UTF-8, bad syntax, nesting too deep for the parser, an integer
    literal over Python's 4300-digit limit."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not UTF-8 text (TOML files are UTF-8): byte "
                          f"0x{raw[exc.start]:02x} at offset {exc.start}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: invalid TOML: arrays or tables nested too deeply "
                          f"for the parser (a config nests at most 2 levels)") from None
    except ValueError as exc:  # tomllib's int(): literals over sys.get_int_max_str_digits()
        raise ConfigError(f"{source}: invalid TOML: {str(exc).split(';')[0]}") from None


_Merged = dict[str, dict[str, tuple[object, str, int]]]  # section -> key -> (value, source, layer)


class _Table(dict):
    """A table value merged over layers; ``sources`` maps each entry to (source, layer)."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.sources: dict[str, tuple[str, int]] = {}


def _overlay(merged: _Merged, data: Mapping[str, object], source: str, layer: int) -> None:
    """Per-key merge of one layer into merged, rejecting unknown sections and keys.

    The plant tables come as ``{"plant": {"vehicle": {...}, ...}}`` (TOML ``[plant.vehicle]``)
    or, in overrides, as ``{"plant.vehicle": {...}}``; merged keeps them as sections
    ``"plant.vehicle"`` etc., per key like any other."""
    for section, table in data.items():
        if not isinstance(table, Mapping):
            raise ConfigError(f"{source}: top-level key {section!r} is not a [section] table, "
                              f"got {_got(table)}")
        if section == "plant":
            for name, sub in table.items():
                check_plant_table(source, name, sub)
                _overlay(merged, {f"plant.{name}": sub}, source, layer)
            continue
        plant = section.removeprefix("plant.") if section.startswith("plant.") else None
        cls = SECTIONS.get(plant if plant in PLANT_SECTIONS else section)
        if cls is None:
            known = [*SECTIONS, *(f"plant.{s}" for s in PLANT_SECTIONS)]
            raise ConfigError(f"{source}: unknown section [{section}]"
                              f"{_suggest(section, known)} "
                              f"known: {', '.join(known)}")
        fields = _fields_by_key(cls)
        keys = list(fields)
        for key, value in table.items():
            if plant is not None:
                check_plant_key(source, plant, key, keys)
            elif key not in keys:
                raise ConfigError(f"{source}: unknown key {section}.{key}"
                                  f"{_suggest(key, keys)} known in [{section}]: "
                                  f"{', '.join(keys)}")
            if fields[key].metadata[_SPEC].kind == "table" and isinstance(value, Mapping):
                prev = merged.get(section, {}).get(key)
                merged_table = _Table()
                if prev is not None and isinstance(prev[0], _Table):
                    merged_table.update(prev[0])
                    merged_table.sources.update(prev[0].sources)
                for name, v in value.items():
                    merged_table[name] = v
                    merged_table.sources[str(name)] = (source, layer)
                value = merged_table
            merged.setdefault(section, {})[key] = (value, source, layer)


_FIELDS_BY_KEY: dict[str, dict[str, dataclasses.Field]] = {}


def _fields_by_key(cls: type[_Section]) -> dict[str, dataclasses.Field]:
    """{toml_key: field} of a section class, in field order (computed once per class)."""
    name = cls.__qualname__
    if name not in _FIELDS_BY_KEY:
        _FIELDS_BY_KEY[name] = {_key(f): f for f in dataclasses.fields(cls)}
    return _FIELDS_BY_KEY[name]


def _build(merged: _Merged) -> Config:
    sections: dict[str, Any] = {}  # section name -> its dataclass (a different type per name)
    default = str(DEFAULT_CONFIG_PATH)
    for section, cls in SECTIONS.items():
        table = merged.get(section, {})
        kwargs: dict[str, object] = {}
        for key, f in _fields_by_key(cls).items():
            spec = f.metadata[_SPEC]
            if key not in table:
                raise ConfigError(f"{default}: missing key {section}.{key} "
                                  f"(expected {spec.expected()}); every key needs a default")
            value, source, _ = table[key]
            try:
                kwargs[f.name] = _coerce(spec, value)
            except _Invalid as exc:
                if exc.entry is not None and isinstance(value, _Table):
                    source = value.sources.get(exc.entry, (source, 0))[0]
                raise ConfigError(_fmt(source, section, _entry_key(key, exc), spec.expected(),
                                       str(exc))) from None
        sections[section] = _trusted(cls, kwargs)
    _check_consistency(sections, merged)
    tables = {name: merged.get(f"plant.{name}", {}) for name in PLANT_SECTIONS}
    plant = plant_config(sections, {n: {k: e[0] for k, e in t.items()} for n, t in tables.items()},
                         sources={n: {k: e[1] for k, e in t.items()} for n, t in tables.items()})
    _check_plant(plant, sections, merged)
    overrides = plant.overrides
    sources: dict[tuple[str, ...], tuple[str, int]] = {}
    for section, table in merged.items():
        for key, (value, source, layer) in table.items():
            sources[(section, key)] = (source, layer)
            if isinstance(value, _Table):
                sources.update({(section, key, name): src for name, src in value.sources.items()})
    return Config(**sections, plant_overrides=overrides, sources=MappingProxyType(sources))


def _trusted(cls: type[_Section], values: Mapping[str, object]) -> _Section:
    """cls with values already coerced by _build (each checked once, with its file in the
    error): the dataclass without its __post_init__, which would check them all again."""
    section = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(section, name, value)
    return section


def load_config(paths: Sequence[Path | str] = (),
                overrides: Mapping[str, Mapping[str, object]] | None = None) -> Config:
    """Load configs/default.toml, overlay each file of paths in order, then overrides.

    paths: TOML files (e.g. ``profile_path("paper-lab")``, user files); relative paths are
    relative to the current directory.  overrides: ``{section: {toml_key: value}}``, applied
    last (vectors as lists, tuples or arrays).  Raises ConfigError naming the file (or
    ``<overrides>``) and ``section.key``.
    """
    if isinstance(paths, (str, Path)):
        raise ConfigError(f"paths: expected a sequence of paths, got a single {_got(paths)}")
    return load_config_layers([(str(Path(p)), read_layer(p)) for p in paths], overrides)


_DEFAULT_CACHE: dict[tuple[str, int, int], _Merged] = {}


def _default_merged() -> _Merged:
    """default.toml as the loader's first layer, parsed and merged once per process while the
    file stays the same (path, mtime, size): a sweep's worker loads a config per case, and
    parsing it is ≈ 3 ms.  A copy of the two dict levels: the later layers replace entries,
    never change a value (a table merged over layers is a new _Table)."""
    st = DEFAULT_CONFIG_PATH.stat() if DEFAULT_CONFIG_PATH.is_file() else None
    if st is None:
        _read_toml(DEFAULT_CONFIG_PATH)  # its ConfigError
    assert st is not None
    key = (str(DEFAULT_CONFIG_PATH), st.st_mtime_ns, st.st_size)
    if key not in _DEFAULT_CACHE:
        merged: _Merged = {}
        _overlay(merged, _read_toml(DEFAULT_CONFIG_PATH), str(DEFAULT_CONFIG_PATH), 0)
        _DEFAULT_CACHE.clear()
        _DEFAULT_CACHE[key] = merged
    return {section: dict(table) for section, table in _DEFAULT_CACHE[key].items()}


def read_layer(path: Path | str) -> dict[str, Any]:
    """One config file's tables (ConfigError if it is missing or not TOML), for load_config_layers."""
    return _read_toml(Path(path))


def load_config_layers(layers: Sequence[tuple[str, Mapping[str, object]]],
                       overrides: Mapping[str, Mapping[str, object]] | None = None) -> Config:
    """``load_config`` from layers already read: ``(source, tables)`` pairs in order, the source
    (a file's name) naming the layer in errors.  A process without the files (a Dask worker,
    ``companion sweep --dask``) loads the same config from what ``read_layer`` read."""
    merged = _default_merged()
    for layer, (source, data) in enumerate(layers, start=1):
        _overlay(merged, data, source, layer)
    if overrides:
        _overlay(merged, overrides, _OVERRIDES, len(layers) + 1)
    return _build(merged)

