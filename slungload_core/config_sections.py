"""The config sections: one frozen dataclass per TOML section, the schema of each key in its
field metadata (slungload_core.config_spec); defaults live only in configs/default.toml."""

from collections.abc import Mapping

import numpy as np

from slungload_core import endpoints
from slungload_core.config_spec import (
    _FRAC,
    _NONNEG,
    _POS,
    _enum,
    _num,
    _rows,
    _Section,
    _section,
    _spec,
    _str,
    _table,
    _vec,
)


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
    delta_max_z: float = _num("N", _NONNEG)  # along the thrust axis (mass, thrust errors)
    e_x_max: float = _num("m", _NONNEG)  # saturated PD in (9); 0 = linear
    e_v_max: float = _num("m/s", _NONNEG)
    g_c: float = _num("N s/m^5", _NONNEG)  # vehicle drag-coefficient adaptation; 0 = off
    c_max: float = _num("N/(m/s)^2", _NONNEG)
    force_floor: float = _num("N", _POS)
    delta_gate_x: float = _num("m", _NONNEG)  # 0 = no gate
    delta_gate_v: float = _num("m/s", _NONNEG)
    delta_gate_q: float = _num("rad", _NONNEG)  # 0 = no gate
    delta_gate_omega: float = _num("rad/s", _NONNEG)
    delta_gate_hold_s: float = _num("s", _NONNEG)  # longest a gate holds (14); 0 = for ever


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
    kind: str = _enum("lissajous", "circle", "hover", "waypoints", "csv")
    a: float = _num("m", _NONNEG)
    b: float = _num("rad/s", _NONNEG)
    radius: float = _num("m", _NONNEG)
    omega: float = _num("rad/s", _NONNEG)
    altitude: float = _num("m", _POS)  # of the load, above the NED origin (z_ned = -altitude)
    heading: float | str = _spec("float_or_enum", "deg", "[-360, 360]",
                                 choices=("tangent",))
    duration: float = _num("s", "(0, 1e6]")  # (11.6 days: beyond it the plan's arithmetic overflows)
    blend_time: float = _num("s", _NONNEG)
    frame: str = _enum("ned", "enu")  # of waypoints and csv_file positions
    waypoints: tuple[tuple[float, ...], ...] = _rows("m", 3, 5, "x, y, z [m] in trajectory.frame, "
                                                     "then optional yaw [deg] and dwell [s], each in [-1e4, 1e4]",
                                                     rng="[-1e4, 1e4]")
    csv_file: str = _str(r".*", "a path to a CSV file of t, x, y, z[, yaw] (relative: to the config file), or ''")
    # of the load, for the time allocation of waypoints / csv; bounded so that the allocation's
    # powers of the segment times (h**7 .. h**9) stay finite
    max_speed: float = _num("m/s", "[0.001, 100]")
    max_accel: float = _num("m/s^2", "[0.001, 1000]")
    smoothness: str = _enum("snap", "crackle")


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
    predict_substep: float = _num("s", "(0, 0.02]")
    drag_fit: bool = _spec("bool")  # the load's drag and the wind fitted in flight, fed forward
    force_max: float = _num("N", _NONNEG)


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


def _port_of(address: str) -> None:
    """The port after the last ':' is in [1, 65535] (ValueError), '' allowed."""
    if address:
        endpoints.parse_port(address.rpartition(":")[2])


def _zenoh_endpoints(text: str) -> None:
    """Comma-separated zenoh connect endpoints (syntax and port; loopback: a cross-key check)."""
    for e in text.split(","):
        endpoints.parse_zenoh_endpoint(e, allow_remote=True, min_port=1)


def _zenoh_listen(text: str) -> None:
    endpoints.parse_zenoh_endpoint(text, allow_remote=True, min_port=0)


def _signing_key_file(text: str) -> None:
    if text:
        endpoints.read_signing_key(text)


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
                             "a loopback zenoh locator 'tcp/127.0.0.1:PORT'", _zenoh_listen)
    mavlink_bind: str = _str(_HOSTPORT, "a UDP address 'host:port'", _port_of)
    mavlink_remote: str = _str(f"({_HOSTPORT})?", "a UDP address 'host:port' or ''", _port_of)
    link_scope: str = _enum("setpoints", "all")
    params: Mapping[str, float] = _table("", "(-inf, inf)", r"[A-Z][A-Z0-9_]{0,15}",
                                         "autopilot parameters NAME")
    telemetry_rates: Mapping[str, float] = _table("Hz", "[0, inf)", r"[A-Z][A-Z0-9_]*",
                                                  "MAVLink stream names MESSAGE")




@_section("link")
class LinkSection(_Section):
    """The companion's MAVLink link (companion.link.LinkConfig; DESIGN.md §6)."""
    backend: str = _enum("pymavlink", "mavsdk")
    url: str = _str(r"\S+", "a MAVLink URL like 'udpin:127.0.0.1:14540', 'tcp:127.0.0.1:5760' or '/dev/ttyUSB0' "
                    "(slungload_core.endpoints; a host other than loopback needs link.allow_remote)",
                    endpoints.parse_mavlink_url)
    allow_remote: bool = _spec("bool")  # a non-loopback link.url: a radio bridge on the LAN
    baud: int = _spec("int", rng="[1, 10000000]")
    rate_hz: float = _num("Hz", "(0, 500]")
    latency: float = _num("s", "[0, 1]")
    budget_bytes_s: float = _num("B/s", "(0, inf)")
    signing_key_file: str = _str(r".*", "a path to an existing file of 64 hex digits, or '' (no signing)",
                                 _signing_key_file)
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
                        "zenoh endpoints 'tcp/IP:PORT' (an IP address, port 1..65535; loopback unless "
                        "mocap.allow_remote), comma-separated", _zenoh_endpoints)
    mode: str = _enum("peer", "client", "router")
    allow_remote: bool = _spec("bool")
    max_age: float = _num("s", "(0, 1]")
    max_speed: float = _num("m/s", "(0, inf)")
    jump_margin: float = _num("m", "[0, inf)")
    latency_min: float = _num("s", "[0, 0.5)")
    key_style: str = _enum("ros2dds", "rmw_zenoh", "named_poses", "rmw_zenoh_named_poses")
    domain_id: int = _spec("int", rng="[0, 232]")  # ROS_DOMAIN_ID of the rmw_zenoh key layouts
    system_latency: float = _num("s", "[0, 1)")  # companion mocap-bridge: capture -> receipt


@_section("mocap_bridge")
class MocapBridgeSection(_Section):
    """`companion mocap-bridge`: a mocap system (libmotioncapture) → zenoh PoseStamped."""
    system: str = _enum("vicon", "optitrack", "qualisys", "vrpn", "nokov", "fzmotion", "motionanalysis", "mock")
    host: str = _str(r"[^\s]*", "a host name or address of the mocap server, or '' (give --host)")
    quad_name: str = _str(r"[^\s]*", "the vehicle's rigid-body name in the mocap system, or '' (= mocap.quad_body)")
    load_name: str = _str(r"[^\s]*", "the load's rigid-body name in the mocap system, or '' (= mocap.load_body)")
    listen: str = _str(r"(tcp|udp)/[^\s,]+:[0-9]{1,5}", "a zenoh locator 'tcp/IP:PORT' (loopback unless "
                       "mocap.allow_remote)", _zenoh_listen)
    report_s: float = _num("s", "(0, 60]")
    reconnect_s: float = _num("s", "(0, 60]")
    stall_s: float = _num("s", "(0, 60]")
    connect_timeout_s: float = _num("s", "(0, 600]")


@_section("live")
class LiveSection(_Section):
    """`--live`: the Foxglove WebSocket view of a flight (127.0.0.1)."""
    port: int = _spec("int", rng="[1024, 65535]")
    rate_hz: float = _num("Hz", "(0, 100]")
    track_s: float = _num("s", "(0, 60]")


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
    reacquire_s: float = _num("s", "[0, 1]")
    rejoin_s: float = _num("s", "(0, 10]")
    slack_timeout_s: float = _num("s", "[0, 5]")
    phase_timeout_s: float = _num("s", "(0, 600]")


@_section("safety")
class SafetySection(_Section):
    """Failsafes and limits (companion.runtime.mission.SafetyConfig)."""
    mocap_timeout_s: float = _num("s", "(0, 5]")
    land_after_s: float = _num("s", "[0, 60]")
    blackout_coast_s: float = _num("s", "[0, 5]")
    occlusion_coast_s: float = _num("s", "[0, 10]")
    link_timeout_s: float = _num("s", "(0, 60]")
    vehicle_lost_s: float = _num("s", "(0, 60]")
    fence_min_ned: tuple[float, float, float] = _vec("m")
    fence_max_ned: tuple[float, float, float] = _vec("m")
    fence_margin_m: float = _num("m", "[0, inf)")
    max_tilt_deg: float = _num("deg", "(0, 90)")
    max_rate_rad_s: float = _num("rad/s", "(0, 20]")
    thrust_min_n: float = _num("N", "[0, inf)")
    thrust_max_n: float = _num("N", "(0, inf)")
    plan_check: bool = _spec("bool")  # the preflight plan check (companion.runtime.plan)
