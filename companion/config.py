"""Configuration: TOML defaults + overlays -> validated, frozen dataclasses.

``configs/default.toml`` is the single source of truth for default *values*; the dataclasses
below have no defaults.  The *schema* (type, unit, allowed strings, range) is declared once,
in the field metadata of those dataclasses, and drives all validation -- of files, of
programmatic overrides, and of direct construction (``dataclasses.replace`` re-validates).

Layering (later wins, per key within a section; vectors are replaced whole, tables such as
``bridge.params`` merge per entry)::

    configs/default.toml  <-  paths[0]  <-  paths[1] ...  <-  overrides

Every problem raises :class:`ConfigError` naming the file and ``section.key`` with what was
expected and what arrived.  Nothing here ever writes a config file.

Units are SI unless the key carries a suffix (``_deg``, ``_hz``).  Vectors are read-only
``float64`` arrays of shape (3,): ``inertia`` is the diagonal of J [kg m^2] in FRD,
``disturbance_body`` and ``attachment_offset`` are FRD, ``wind`` is NED.
"""

import dataclasses
import difflib
import math
import numbers
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

CONFIG_DIR: Path = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_CONFIG_PATH: Path = CONFIG_DIR / "default.toml"
PROFILE_DIR: Path = CONFIG_DIR / "sim"

_G = 9.81  # [m/s^2] only for the hover-feasibility check below
_SPEC = "config_spec"
_OVERRIDES = "<overrides>"


class ConfigError(ValueError):
    """A config file, overlay or override is missing, malformed or out of range."""


# --------------------------------------------------------------------------- schema
@dataclass(frozen=True, slots=True)
class Spec:
    """Schema of one config key.

    kind: "float" | "int" | "bool" | "enum" | "vec" | "float_or_enum" | "str" | "table".
    lo/hi bound numbers, vector elements and table values (None = unbounded, ``*_open`` =
    strict); choices are the allowed strings; length is the vector length; distinct
    requires pairwise-distinct elements; key is the TOML name when it differs from the
    field name. "str": a string matching the regular expression ``pattern`` (described by
    ``what``). "table": a TOML table of entries NAME = number, NAME matching ``pattern``;
    stored as a read-only mapping, merged per entry across layers.
    """

    kind: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = True
    hi_open: bool = True
    choices: tuple[str, ...] = ()
    length: int = 0
    distinct: bool = False
    key: str | None = None
    pattern: str = ""
    what: str = ""

    def interval(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def expected(self) -> str:
        unit = f" [{self.unit}]" if self.unit else ""
        number = f"a finite number in {self.interval()}{unit}"
        strings = ", ".join(repr(c) for c in self.choices)
        return {
            "float": number,
            "int": f"an integer in {self.interval()}",
            "bool": "true or false",
            "enum": f"one of {strings}",
            "float_or_enum": f"{strings} or {number}",
            "vec": f"a list of {self.length} finite numbers in {self.interval()}{unit}"
                   + (", pairwise distinct" if self.distinct else ""),
            "str": f"a string, {self.what}",
            "table": f"a table of {self.what} = {number}",
        }[self.kind]


def _spec(kind: str, unit: str = "", rng: str = "(-inf, inf)", **kw: Any) -> Any:
    """A dataclass field carrying its Spec; rng is interval notation, e.g. "[0, 1)"."""
    left, right = rng.strip()[0], rng.strip()[-1]
    lo_txt, hi_txt = (t.strip() for t in rng.strip()[1:-1].split(","))
    lo = None if lo_txt == "-inf" else float(lo_txt)
    hi = None if hi_txt == "inf" else float(hi_txt)
    spec = Spec(kind, unit, lo, hi, left == "(", right == ")", **kw)
    return field(metadata={_SPEC: spec})


def _num(unit: str, rng: str) -> Any:
    return _spec("float", unit, rng)


def _vec(unit: str, rng: str = "(-inf, inf)", **kw: Any) -> Any:
    return _spec("vec", unit, rng, length=3, **kw)


def _enum(*choices: str) -> Any:
    return _spec("enum", choices=choices)


def _str(pattern: str, what: str) -> Any:
    return _spec("str", pattern=pattern, what=what)


def _table(unit: str, rng: str, pattern: str, what: str) -> Any:
    return _spec("table", unit, rng, pattern=pattern, what=what)


_POS, _NONNEG, _FRAC = "(0, inf)", "[0, inf)", "[0, 1)"


class _Invalid(Exception):
    """Internal: value does not match its Spec; args[0] describes what arrived, ``entry``
    the table entry at fault (None: the whole value)."""

    def __init__(self, got: str, entry: str | None = None) -> None:
        super().__init__(got)
        self.entry = entry


def _is_real(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _got(x: object) -> str:
    return f"{x!r} ({type(x).__name__})"


def _check_number(spec: Spec, x: object, what: str = "") -> float:
    if not _is_real(x):
        raise _Invalid(f"{what}{_got(x)}")
    v = float(x)  # type: ignore[arg-type]
    if (not math.isfinite(v)
            or (spec.lo is not None and (v < spec.lo or (spec.lo_open and v == spec.lo)))
            or (spec.hi is not None and (v > spec.hi or (spec.hi_open and v == spec.hi)))):
        raise _Invalid(f"{what}{v!r}")
    return v


def _coerce(spec: Spec, x: object) -> object:
    """Validate x against spec and return the stored form; raise _Invalid(what arrived)."""
    kind = spec.kind
    if kind == "float":
        return _check_number(spec, x)
    if kind == "int":
        if not isinstance(x, numbers.Integral) or isinstance(x, (bool, np.bool_)):
            raise _Invalid(_got(x))
        _check_number(spec, int(x))
        return int(x)
    if kind == "bool":
        if not isinstance(x, (bool, np.bool_)):
            raise _Invalid(_got(x))
        return bool(x)
    if kind in ("enum", "float_or_enum") and isinstance(x, str):
        if x not in spec.choices:
            raise _Invalid(_got(x))
        return x
    if kind == "enum":
        raise _Invalid(_got(x))
    if kind == "float_or_enum":
        return _check_number(spec, x)
    if kind == "str":
        if not isinstance(x, str) or not re.fullmatch(spec.pattern, x):
            raise _Invalid(_got(x))
        return x
    if kind == "table":
        if not isinstance(x, Mapping):
            raise _Invalid(_got(x))
        out = {}
        for name, v in x.items():
            if not isinstance(name, str) or not re.fullmatch(spec.pattern, name):
                raise _Invalid(f"the name {_got(name)}", entry=str(name))
            try:
                out[name] = _check_number(spec, v)
            except _Invalid as exc:
                raise _Invalid(str(exc), entry=name) from None
        return MappingProxyType(out)
    if isinstance(x, np.ndarray) and x.shape != (spec.length,):
        raise _Invalid(f"an array of shape {x.shape}")
    if not isinstance(x, (list, tuple, np.ndarray)):
        raise _Invalid(_got(x))
    items = x.tolist() if isinstance(x, np.ndarray) else list(x)
    if len(items) != spec.length:
        raise _Invalid(f"a list of length {len(items)}: {items!r}")
    values = [_check_number(spec, v, f"element [{i}] = ") for i, v in enumerate(items)]
    if spec.distinct and len(set(values)) != len(values):
        raise _Invalid(f"repeated elements {values!r}")
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


def _key(f: dataclasses.Field) -> str:
    return f.metadata[_SPEC].key or f.name


def _fmt(source: str | None, section: str, key: str, expected: str, got: str) -> str:
    where = f"{source}: " if source else ""
    return f"{where}{section}.{key}: expected {expected}, got {got}"


def _to_plain(v: object) -> object:
    if isinstance(v, np.ndarray):
        return v.tolist()
    return dict(v) if isinstance(v, Mapping) else v


def _entry_key(key: str, exc: "_Invalid") -> str:
    return key if exc.entry is None else f"{key}.{exc.entry}"


class _Section:
    """Base of the per-section dataclasses: validates every field against its Spec."""

    __slots__ = ()
    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            spec = f.metadata[_SPEC]
            try:
                value = _coerce(spec, getattr(self, f.name))
            except _Invalid as exc:
                raise ConfigError(_fmt(None, self.SECTION, _entry_key(_key(f), exc),
                                       spec.expected(), str(exc))) from None
            object.__setattr__(self, f.name, value)

    def to_dict(self) -> dict[str, object]:
        """Plain {toml_key: value} with vectors as lists (JSON/TOML friendly)."""
        return {_key(f): _to_plain(getattr(self, f.name))
                for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self.to_dict() == other.to_dict()  # type: ignore[attr-defined]

    __hash__ = None  # type: ignore[assignment]


def _section(name: str):
    def wrap(cls: type) -> type:
        cls.SECTION = name
        return dataclass(frozen=True, slots=True, eq=False)(cls)
    return wrap


# --------------------------------------------------------------------------- sections
@_section("vehicle")
class VehicleConfig(_Section):
    """Quadrotor (m_Q, J, geometry, actuators)."""
    mass: float = _num("kg", _POS)
    inertia: np.ndarray = _vec("kg m^2", _POS)  # diag(J), FRD
    arm_length: float = _num("m", _POS)
    max_thrust: float = _num("N", _POS)  # total, all motors at full throttle
    motor_time_constant: float = _num("s", "[0, 1]")  # 0 = ideal motors
    thrust_curve: str = _enum("linear", "quadratic")
    hover_throttle: float = _num("", _FRAC)  # 0 = derive from max_thrust
    yaw_moment_coeff: float = _num("m", _NONNEG)
    drag_coeff: float = _num("N/(m/s)^2", _NONNEG)


@_section("load")
class LoadConfig(_Section):
    """Point-mass load (m_L)."""
    mass: float = _num("kg", _POS)
    drag_coeff: float = _num("N/(m/s)^2", _NONNEG)


@_section("cable")
class CableConfig(_Section):
    """Massless cable of length l."""
    length: float = _num("m", _POS)


@_section("gains")
class GainsConfig(_Section):
    """Slung-load controller gains (seed paper symbols)."""
    k_x: float = _num("1/s^2", _POS)
    k_v: float = _num("1/s", _POS)
    k_q: float = _num("1/s^2", _POS)
    k_omega: float = _num("1/s", _POS)
    k_R: float = _num("1/s", _POS)
    k_omega_b: float = _num("1/s", _POS)
    p: float = _num("", "(1, 2)")
    lambda_: np.ndarray = _vec("", _POS, distinct=True, key="lambda")
    g_I: float = _num("N/m", _NONNEG)
    k_xI: float = _num("1/s", _NONNEG)
    k_qI: float = _num("1/s", _NONNEG)
    delta_max: float = _num("N", _NONNEG)
    force_floor: float = _num("N", _POS)
    delta_gate_x: float = _num("m", _NONNEG)  # 0 = no gate
    delta_gate_v: float = _num("m/s", _NONNEG)
    delta_gate_q: float = _num("rad", _NONNEG)  # 0 = no gate
    delta_gate_omega: float = _num("rad/s", _NONNEG)


@_section("quad_only")
class QuadOnlyConfig(_Section):
    """Geometric position controller of the vehicle alone (baseline)."""
    k_x: float = _num("1/s^2", _POS)
    k_v: float = _num("1/s", _POS)
    k_R: float = _num("1/s", _POS)
    k_omega_b: float = _num("1/s", _POS)
    k_i: float = _num("1/s^3", _NONNEG)
    i_max: float = _num("m s", _NONNEG)


@_section("trajectory")
class TrajectoryConfig(_Section):
    """Load reference trajectory."""
    kind: str = _enum("lissajous", "circle", "hover")
    a: float = _num("m", _NONNEG)
    b: float = _num("rad/s", _NONNEG)
    radius: float = _num("m", _NONNEG)
    omega: float = _num("rad/s", _NONNEG)
    altitude: float = _num("m", _POS)  # of the load, above the NED origin (z_ned = -altitude)
    heading: float | str = _spec("float_or_enum", "deg", "[-360, 360]",
                                 choices=("tangent",))
    duration: float = _num("s", _POS)
    blend_time: float = _num("s", _NONNEG)


@_section("impairments")
class ImpairmentsConfig(_Section):
    """Sensing, link, actuation and environment impairments of the simulated world."""
    mocap_rate: float = _num("Hz", _POS)
    mocap_pos_noise: float = _num("m", _NONNEG)
    mocap_att_noise_deg: float = _num("deg", _NONNEG)
    mocap_latency: float = _num("s", _NONNEG)
    mocap_latency_jitter: float = _num("s", _NONNEG)
    mocap_drop: float = _num("", _FRAC)
    link_rate: float = _num("Hz", _NONNEG)  # 0 = every control step
    link_latency: float = _num("s", _NONNEG)
    link_latency_jitter: float = _num("s", _NONNEG)
    link_loss: float = _num("", _FRAC)
    thrust_gain: float = _num("", "(0, 2]")
    battery_sag: float = _num("", _FRAC)  # thrust fraction lost per 120 s
    disturbance_body: np.ndarray = _vec("N")  # FRD
    attachment_offset: np.ndarray = _vec("m")  # FRD, from the CoM
    wind: np.ndarray = _vec("m/s")  # NED


@_section("autopilot")
class AutopilotConfig(_Section):
    """Emulated autopilot body-rate PID (units set by the plant's rate loop)."""
    rate_kp: np.ndarray = _vec("", _NONNEG)
    rate_ki: np.ndarray = _vec("", _NONNEG)
    rate_kd: np.ndarray = _vec("", _NONNEG)
    rate_i_limit: float = _num("", _NONNEG)
    idle_throttle: float = _num("", _FRAC)  # armed motors' floor; disarmed they stop


@_section("sim")
class SimConfig(_Section):
    """In-process simulation."""
    control_rate: float = _num("Hz", _POS)
    plant_rate: float = _num("Hz", _POS)
    control_law: str = _enum("rate", "torque")
    integrator: str = _enum("rk4", "rk2")
    mocap_triggered: bool = _spec("bool")
    start: str = _enum("offset", "hover")
    start_load_offset: float = _num("m", _NONNEG)
    start_tilt_deg: float = _num("deg", "[0, 90)")
    start_cable_deg: float = _num("deg", "[0, 90)")
    seed: int = _spec("int", rng=_NONNEG)


@_section("estimation")
class EstimationConfig(_Section):
    """State estimation from mocap samples."""
    source: str = _enum("truth", "mocap")
    vel_filter: str = _enum("kalman", "lowpass")
    lowpass_cutoff_hz: float = _num("Hz", _POS)
    accel_sigma: float = _num("m/s^2", _POS)


@_section("prediction")
class PredictionConfig(_Section):
    """Forward prediction over the known latencies."""
    enabled: bool = _spec("bool")
    horizon_extra: float = _num("s", _NONNEG)
    tau_omega: float = _num("s", _NONNEG)  # rate-loop stand-in
    alpha: float = _num("", "(0, 1]")
    beta: float = _num("", "[0, 1)")
    gamma: float = _num("", "[0, 1)")
    substep: float = _num("s", "(0, 0.02]")


@_section("world")
class WorldConfig(_Section):
    """Ground plane and contact of the simulated world."""
    ground: bool = _spec("bool")
    ground_z_ned: float = _num("m", "(-inf, inf)")
    ground_friction: float = _num("", _NONNEG)
    landing_gear_height: float = _num("m", _NONNEG)
    cable_restitution: float = _num("", "[0, 1)")


_LOOPBACK = r"(127\.0\.0\.1|localhost|\[::1\])"
_HOSTPORT = r"(udp://)?([A-Za-z0-9.\-]+|\[[0-9A-Fa-f:]+\]):[0-9]{1,5}"


@_section("bridge")
class BridgeConfig(_Section):
    """`sim-bridge run`: the emulated autopilot, its MAVLink endpoint and the zenoh session
    (command-line flags override these). Parameter names and stream names are checked
    against the personality's tables (`_check_bridge`)."""
    personality: str = _enum("px4", "ardupilot")
    start: str = _enum("hover", "landed")
    vehicles: int = _spec("int", rng="[1, 100]")
    namespace: str = _str(r"[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*",
                          "key-expression chunks of [A-Za-z0-9_-] joined by '/'")
    zenoh_listen: str = _str(r"(tcp|udp)/" + _LOOPBACK + r":[0-9]{1,5}",
                             "a loopback zenoh locator 'tcp/127.0.0.1:PORT'")
    mavlink_bind: str = _str(_HOSTPORT, "a UDP address 'host:port'")
    mavlink_remote: str = _str(f"({_HOSTPORT})?", "a UDP address 'host:port' or ''")
    link_scope: str = _enum("setpoints", "all")
    params: Mapping[str, float] = _table("", "(-inf, inf)", r"[A-Z][A-Z0-9_]{0,15}",
                                         "autopilot parameters NAME")
    telemetry_rates: Mapping[str, float] = _table("Hz", "[0, inf)", r"[A-Z][A-Z0-9_]*",
                                                  "MAVLink stream names MESSAGE")


_URL = r"(udpin|udpout|udp|tcp|tcpin):[^\s]+|serial:[^\s]+|/dev/[^\s]+|(udpin|udp|tcpout|tcp|serial)://[^\s]+"


@_section("link")
class LinkSection(_Section):
    """The companion's MAVLink link (companion.link.LinkConfig; DESIGN.md §6)."""
    backend: str = _enum("pymavlink", "mavsdk")
    url: str = _str(_URL, "a MAVLink URL like 'udpin:127.0.0.1:14540', 'tcp:127.0.0.1:5760' or '/dev/ttyUSB0'")
    baud: int = _spec("int", rng="[1, 10000000]")
    rate_hz: float = _num("Hz", "(0, 500]")
    latency: float = _num("s", "[0, 1]")
    budget_bytes_s: float = _num("B/s", "(0, inf)")
    signing_key_file: str = _str(r".*", "a path to a file of 64 hex digits, or '' (no signing)")
    command_timeout: float = _num("s", "(0, 60]")
    command_retries: int = _spec("int", rng="[0, 20]")
    source_system: int = _spec("int", rng="[0, 255]")
    target_system: int = _spec("int", rng="[0, 255]")


@_section("mocap")
class MocapSection(_Section):
    """Mocap input over zenoh (companion.mocap.input.MocapInputConfig; DESIGN.md §6)."""
    frame: str = _enum("enu", "ned")
    quad_body: str = _str(r"[A-Za-z0-9_\-]+", "a body name of [A-Za-z0-9_-]")
    load_body: str = _str(r"[A-Za-z0-9_\-]+", "a body name of [A-Za-z0-9_-]")
    namespace: str = _str(r"[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*", "key-expression chunks joined by '/'")
    connect: str = _str(r"(tcp|udp)/[^\s,]+:[0-9]{1,5}(,(tcp|udp)/[^\s,]+:[0-9]{1,5})*",
                        "zenoh endpoints 'tcp/HOST:PORT', comma-separated")
    mode: str = _enum("peer", "client", "router")
    allow_remote: bool = _spec("bool")
    max_age: float = _num("s", "(0, 1]")
    max_speed: float = _num("m/s", "(0, inf)")
    jump_margin: float = _num("m", "[0, inf)")
    latency_min: float = _num("s", "[0, 0.5)")


@_section("mission")
class MissionSection(_Section):
    """Flight sequence (companion.runtime.mission.MissionConfig)."""
    stream_before_s: float = _num("s", "[0, 10]")
    takeoff_lift_m: float = _num("m", "[0.02, 1]")
    climb_speed: float = _num("m/s", "(0, 2]")
    move_speed: float = _num("m/s", "(0, 3]")
    taut_ramp_s: float = _num("s", "(0, 5]")
    liftoff_settle_s: float = _num("s", "[0, 10]")
    handover_s: float = _num("s", "(0, 10]")
    release_s: float = _num("s", "(0, 10]")
    land_offset_m: float = _num("m", "[0, 5]")
    touchdown_hold_s: float = _num("s", "[0, 10]")
    recover_settle_s: float = _num("s", "[0, 5]")
    slack_timeout_s: float = _num("s", "[0, 5]")
    phase_timeout_s: float = _num("s", "(0, 600]")


@_section("safety")
class SafetySection(_Section):
    """Failsafes and limits (companion.runtime.mission.SafetyConfig)."""
    mocap_timeout_s: float = _num("s", "(0, 5]")
    land_after_s: float = _num("s", "[0, 60]")
    link_timeout_s: float = _num("s", "(0, 60]")
    vehicle_lost_s: float = _num("s", "(0, 60]")
    fence_min_ned: tuple[float, float, float] = _vec("m")
    fence_max_ned: tuple[float, float, float] = _vec("m")
    fence_margin_m: float = _num("m", "[0, inf)")
    max_tilt_deg: float = _num("deg", "(0, 90)")
    max_rate_rad_s: float = _num("rad/s", "(0, 20]")
    thrust_min_n: float = _num("N", "[0, inf)")
    thrust_max_n: float = _num("N", "(0, inf)")


@dataclass(frozen=True, slots=True, eq=False)
class Config:
    """The effective configuration: one frozen dataclass per TOML section."""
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

    def __post_init__(self) -> None:
        _check_consistency(self.vehicle, self.load, self.sim, None, self.trajectory)
        _check_bridge(self.bridge, None)

    def to_dict(self) -> dict[str, dict[str, object]]:
        """{section: {toml_key: value}}, vectors as lists: for logging the effective config."""
        return {f.name: getattr(self, f.name).to_dict() for f in dataclasses.fields(self)}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Config):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


SECTIONS: dict[str, type[_Section]] = {f.name: f.type for f in dataclasses.fields(Config)}


def _check_consistency(vehicle: VehicleConfig, load: LoadConfig, sim: SimConfig,
                       merged: "_Merged | None", trajectory: "TrajectoryConfig | None" = None) -> None:
    """Cross-key checks.  With merged (the loader's layers) the error names the file of the
    latest layer that set any of the keys involved."""
    weight = (vehicle.mass + load.mass) * _G
    problems = [
        (("vehicle", "max_thrust"), vehicle.max_thrust <= weight,
         f"more than the total weight (vehicle.mass + load.mass) * {_G} = {weight:.4g} N",
         vehicle.max_thrust, [("vehicle", "mass"), ("load", "mass")]),
        (("sim", "plant_rate"), sim.plant_rate < sim.control_rate,
         f">= sim.control_rate = {sim.control_rate:g} Hz", sim.plant_rate,
         [("sim", "control_rate")]),
    ]
    if trajectory is not None:
        problems.append((("trajectory", "duration"), trajectory.duration < 2.0 * trajectory.blend_time,
                         f">= 2 * trajectory.blend_time = {2.0 * trajectory.blend_time:g} s (start and stop blends)",
                         trajectory.duration, [("trajectory", "blend_time")]))
    for (section, key), bad, expected, got, involved in problems:
        if bad:
            source = None
            if merged:
                layers = [merged[s][k] for s, k in [(section, key)] + involved]
                source = max(layers, key=lambda entry: entry[2])[1]
            raise ConfigError(_fmt(source, section, key, expected, repr(got)))


def _check_bridge(bridge: BridgeConfig, merged: "_Merged | None") -> None:
    """bridge.params against the personality's parameter table (name, range, integer) and
    bridge.telemetry_rates against the emulated streams. The tables live with the emulated
    autopilot (sim_bridge.autopilot), imported only when there is something to check."""
    if not bridge.params and not bridge.telemetry_rates:
        return

    def where(key: str, entry: str, also: tuple[str, ...] = ()) -> str | None:
        if not merged:
            return None
        table = merged["bridge"][key][0]
        cands = [table.sources[entry]] if isinstance(table, _Table) else [merged["bridge"][key][1:]]
        cands += [merged["bridge"][k][1:] for k in also]
        return max(cands, key=lambda c: c[1])[0]

    if bridge.params:
        from sim_bridge.autopilot.core import param_table
        pers = bridge.personality
        defs = param_table(pers)
        for name, value in bridge.params.items():
            d = defs.get(name)
            if d is None:
                raise ConfigError(
                    f"{where('params', name, ('personality',)) or '<config>'}: bridge.params.{name}: "
                    f"expected a parameter of the {pers} personality{_suggest(name, list(defs))} "
                    f"known: {', '.join(defs)}; got {name!r}")
            if not d.accepts(value):
                raise ConfigError(_fmt(where("params", name, ("personality",)), "bridge",
                                       f"params.{name}", d.expected(), repr(value)))
    if bridge.telemetry_rates:
        from sim_bridge.autopilot.telemetry import DEFAULT_RATES
        for name in bridge.telemetry_rates:
            if name not in DEFAULT_RATES:
                raise ConfigError(
                    f"{where('telemetry_rates', name) or '<config>'}: bridge.telemetry_rates.{name}: "
                    f"expected one of the emulated streams{_suggest(name, list(DEFAULT_RATES))} "
                    f"{', '.join(DEFAULT_RATES)}; got {name!r}")


# --------------------------------------------------------------------------- loading
def available_profiles() -> list[str]:
    """Names of the simulation profiles in configs/sim/ (sorted)."""
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def profile_path(name: str) -> Path:
    """Path of configs/sim/<name>.toml; ConfigError listing the available profiles if absent."""
    path = PROFILE_DIR / f"{name}.toml"
    if not path.is_file():
        names = available_profiles()
        raise ConfigError(f"unknown profile {name!r}{_suggest(name, names)} available: "
                          f"{', '.join(names) or '(none)'} (in {PROFILE_DIR})")
    return path


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def _suggest(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


_Merged = dict[str, dict[str, tuple[object, str, int]]]  # section -> key -> (value, source, layer)


class _Table(dict):
    """A table value merged over layers; ``sources`` maps each entry to (source, layer)."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.sources: dict[str, tuple[str, int]] = {}


def _overlay(merged: _Merged, data: Mapping[str, object], source: str, layer: int) -> None:
    """Per-key merge of one layer into merged, rejecting unknown sections and keys."""
    for section, table in data.items():
        if not isinstance(table, Mapping):
            raise ConfigError(f"{source}: top-level key {section!r} is not a [section] table, "
                              f"got {_got(table)}")
        cls = SECTIONS.get(section)
        if cls is None:
            raise ConfigError(f"{source}: unknown section [{section}]"
                              f"{_suggest(section, list(SECTIONS))} "
                              f"known: {', '.join(SECTIONS)}")
        fields = {_key(f): f for f in dataclasses.fields(cls)}
        keys = list(fields)
        for key, value in table.items():
            if key not in keys:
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


def _build(merged: _Merged) -> Config:
    sections: dict[str, _Section] = {}
    default = str(DEFAULT_CONFIG_PATH)
    for section, cls in SECTIONS.items():
        table = merged.get(section, {})
        kwargs: dict[str, object] = {}
        for f in dataclasses.fields(cls):
            spec = f.metadata[_SPEC]
            key = _key(f)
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
        sections[section] = cls(**kwargs)
    _check_consistency(sections["vehicle"], sections["load"], sections["sim"], merged, sections["trajectory"])
    _check_bridge(sections["bridge"], merged)
    return Config(**sections)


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
    merged: _Merged = {}
    _overlay(merged, _read_toml(DEFAULT_CONFIG_PATH), str(DEFAULT_CONFIG_PATH), 0)
    for layer, p in enumerate(paths, start=1):
        path = Path(p)
        _overlay(merged, _read_toml(path), str(path), layer)
    if overrides:
        _overlay(merged, overrides, _OVERRIDES, len(paths) + 1)
    return _build(merged)

