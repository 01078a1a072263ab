"""The flight log's record contract: topics (field names, kinds, units, frames), their JSON
Schemas, the debug-mode record check, and the JSON encoding of a record.

This table is the contract between the real-time loop (writer), Foxglove (reader of the JSON
Schemas) and ``companion plot``. World NED, body FRD, SI units, quaternions (w, x, y, z); ``t``
in seconds on the companion's monotonic clock. Any value may be ``None`` (JSON null) when it
does not apply or is not finite: the schemas still give one ``type`` per property, because
Foxglove's JSON Schema parser rejects type unions such as ``["number", "null"]``.

Kinds: ``number`` (float), ``integer``, ``boolean``, ``string``, ``vec3`` (3 floats),
``quat4`` (4 floats, w x y z).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping

import numpy as np

NS_PER_S = 1_000_000_000
NUM, INT, BOOL, STR, VEC3, QUAT = "number", "integer", "boolean", "string", "vec3", "quat4"

_T = ("t", NUM, "companion monotonic clock [s]")

TOPICS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "/state": (
        _T,
        ("phase", STR, "flight phase (idle, takeoff, track, land, hold, ...)"),
        ("p_L_ned", VEC3, "load position, NED [m]"),
        ("v_L_ned", VEC3, "load velocity, NED [m/s]"),
        ("p_Q_ned", VEC3, "vehicle position, NED [m]"),
        ("v_Q_ned", VEC3, "vehicle velocity, NED [m/s]"),
        ("q", VEC3, "cable direction quad → load, NED, unit [-]"),
        ("omega_L", VEC3, "cable angular velocity, NED [rad/s]"),
        ("quat_ned_frd", QUAT, "vehicle attitude FRD → NED, (w, x, y, z) [-]"),
        ("omega_frd", VEC3, "vehicle body rates, FRD [rad/s]"),
    ),
    "/reference": (
        _T,
        ("p_L_ref_ned", VEC3, "load reference position, NED [m]"),
        ("v_L_ref_ned", VEC3, "load reference velocity, NED [m/s]"),
        ("a_L_ref_ned", VEC3, "load reference acceleration, NED [m/s^2]"),
        ("yaw_ref", NUM, "heading reference [rad]"),
    ),
    "/control": (
        _T,
        ("phase", STR, "flight phase"),
        ("controller", STR, "slungload or quad-only"),
        ("thrust_n", NUM, "commanded thrust f [N]"),
        ("thrust_norm", NUM, "commanded thrust, normalised 0..1 [-]"),
        ("omega_cmd_frd", VEC3, "commanded body rates, FRD [rad/s]"),
        ("omega_d_frd", VEC3, "desired body rates (feed-forward), FRD [rad/s]"),
        ("q_d", VEC3, "desired cable direction, NED, unit [-]"),
        ("R_d_quat", QUAT, "desired attitude R_d as a quaternion FRD → NED (w, x, y, z) [-]"),
        ("delta_hat_frd", VEC3, "disturbance estimate, body FRD [N]"),
        ("f_load_ned", VEC3, "external force on the load fed forward (fitted drag), NED [N]"),
        ("f_vehicle_ned", VEC3, "external force on the vehicle fed forward (adapted drag), NED [N]"),
        ("drag_c_load", NUM, "fitted drag coefficient of the load [N/(m/s)^2]"),
        ("drag_c_vehicle", NUM, "adapted drag coefficient of the vehicle [N/(m/s)^2]"),
        ("wind_ned", VEC3, "fitted wind, NED [m/s]"),
        ("psi_att", NUM, "attitude error function Psi [-]"),
        ("e_x", VEC3, "load position error x_L - x_L^d, NED [m]"),
        ("e_q", VEC3, "cable direction error q^d x q, NED [-]"),
        ("taut", BOOL, "cable taut"),
    ),
    "/setpoint": (
        _T,
        ("seq", INT, "setpoint sequence number"),
        ("omega_frd", VEC3, "body rates sent, FRD [rad/s]"),
        ("thrust_norm", NUM, "thrust sent, normalised 0..1 [-]"),
        ("sent", BOOL, "bytes went out (false: rate-limited or link down)"),
        ("bytes", INT, "bytes sent [B]"),
    ),
    "/timing": (
        _T,
        ("compute_s", NUM, "control step compute time [s]"),
        ("arrival_to_send_s", NUM, "mocap frame arrival to setpoint sent [s]"),
        ("period_s", NUM, "time since the previous control step [s]"),
        ("overrun", BOOL, "step overran its period"),
        ("frame_age_s", NUM, "mocap frame age at control time (now - capture stamp) [s]"),
    ),
    "/mocap": (
        _T,
        ("stamp", NUM, "capture stamp [s]"),
        ("body", STR, "rigid body name"),
        ("p_ned", VEC3, "position, NED [m]"),
        ("quat_ned_frd", QUAT, "attitude FRD → NED (w, x, y, z) [-]"),
        ("accepted", BOOL, "passed validation"),
        ("reason", STR, "rejection reason (empty when accepted)"),
    ),
    "/vehicle": (
        _T,
        ("armed", BOOL, "vehicle armed"),
        ("mode", STR, "autopilot mode"),
        ("landed_state", INT, "MAVLink MAV_LANDED_STATE"),
        ("battery_v", NUM, "battery voltage [V]"),
        ("link_alive", BOOL, "heartbeats arriving"),
    ),
    "/event": (
        _T,
        ("kind", STR, "event kind (phase, failsafe, command, warning, ...)"),
        ("text", STR, "human-readable message"),
    ),
    "/truth": (
        _T,
        ("p_L_ned", VEC3, "true load position, NED [m] (simulator)"),
        ("p_Q_ned", VEC3, "true vehicle position, NED [m] (simulator)"),
        ("q", VEC3, "true cable direction, NED, unit [-] (simulator)"),
        ("delta_true_frd", VEC3, "true disturbance force, body FRD [N] (simulator)"),
    ),
}

# The Foxglove view's JSON topics (companion.runtime.foxglove_scene, decimated to [live] rate_hz): in
# the log only when the scene is attached (FlightLog.derive), and on the live server (--live).
SCENE_TOPICS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "/plots": (
        _T,
        ("phase", STR, "flight phase"),
        ("phase_index", INT, "flight phase as its index in mission_types.Phase (-1: unknown) [-]"),
        ("load_err_m", NUM, "load position error |x_L - x_L^d| [m]"),
        ("e_x_ned", VEC3, "load position error x_L - x_L^d, NED [m]"),
        ("cable_err_rad", NUM, "cable direction error, angle between q and q^d [rad]"),
        ("psi_att", NUM, "attitude error function Psi [-]"),
        ("thrust_n", NUM, "commanded thrust f [N]"),
        ("thrust_norm", NUM, "commanded thrust, normalised 0..1 [-]"),
        ("omega_frd", VEC3, "vehicle body rates, FRD [rad/s]"),
        ("omega_cmd_frd", VEC3, "commanded body rates, FRD [rad/s]"),
        ("taut", BOOL, "cable taut"),
    ),
    "/health": (
        _T,
        ("link_rate_hz", NUM, "setpoints sent per second over the last second [Hz]"),
        ("link_bytes_s", NUM, "setpoint bytes sent per second over the last second [B/s]"),
        ("link_budget_bytes_s", NUM, "the link's byte budget [B/s]"),
        ("link_budget_use", NUM, "link_bytes_s / link_budget_bytes_s [-]"),
        ("link_alive", BOOL, "autopilot heartbeats arriving"),
        ("armed", BOOL, "vehicle armed"),
        ("mocap_rate_hz", NUM, "control steps on a fresh mocap frame per second [Hz]"),
        ("mocap_age_ms", NUM, "mocap frame age at control time [ms]"),
        ("compute_ms", NUM, "control step compute time [ms]"),
        ("arrival_to_send_ms", NUM, "mocap frame arrival to setpoint sent [ms]"),
        ("overruns", INT, "control steps that overran their period so far [-]"),
    ),
}

_FIELDS: dict[str, dict[str, str]] = {
    topic: {name: kind for name, kind, _ in fields} for topic, fields in TOPICS.items()
}


def _property(kind: str, description: str) -> dict:
    if kind in (VEC3, QUAT):
        n = 3 if kind == VEC3 else 4
        return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n,
                "description": description}
    return {"type": kind, "description": description}


def topic_schema(topic: str) -> dict:
    """JSON Schema (draft 2020-12) of ``topic``'s messages (of ``TOPICS`` or ``SCENE_TOPICS``),
    titled ``companion.<Topic>``."""
    fields = TOPICS[topic] if topic in TOPICS else SCENE_TOPICS[topic]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "companion." + topic.strip("/").capitalize(),
        "description": f"companion flight log {topic}; null = not applicable or not finite",
        "type": "object",
        "properties": {name: _property(kind, desc) for name, kind, desc in fields},
    }


def _is_real(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _kind_ok(kind: str, v: object) -> bool:
    if v is None:
        return True
    if kind == NUM:
        return _is_real(v)
    if kind == INT:
        return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))
    if kind == BOOL:
        return isinstance(v, (bool, np.bool_))
    if kind == STR:
        return isinstance(v, str)
    n = 3 if kind == VEC3 else 4
    try:
        items = list(v)  # type: ignore[call-overload]
    except TypeError:
        return False
    return len(items) == n and all(x is None or _is_real(x) for x in items)


def check_record(topic: str, t: float, record: Mapping[str, object]) -> None:
    """Debug-mode check of one record against the table.

    Raises:
        ValueError: ``t`` not a finite number >= 0; a field missing or unknown (typo); a value
            of the wrong kind. The message names topic and field, expected and got.
    """
    if not (_is_real(t) and math.isfinite(t) and t >= 0.0):
        raise ValueError(f"{topic}: t: expected a finite number >= 0 [s], got {t!r}")
    fields = _FIELDS[topic]
    if not isinstance(record, Mapping):
        raise ValueError(f"{topic}: expected a mapping of fields, got {type(record).__name__}")
    unknown = [k for k in record if k not in fields]
    if unknown:
        raise ValueError(f"{topic}: unknown field(s) {', '.join(map(repr, unknown))}; "
                         f"expected {', '.join(fields)}")
    missing = [k for k in fields if k != "t" and k not in record]
    if missing:
        raise ValueError(f"{topic}: missing field(s) {', '.join(map(repr, missing))} "
                         "(use None when not applicable)")
    if "t" in record and record["t"] != t:
        raise ValueError(f"{topic}: field 't' = {record['t']!r} differs from write(t={t!r})")
    for name, value in record.items():
        kind = fields[name]
        if not _kind_ok(kind, value):
            raise ValueError(f"{topic}: field {name!r}: expected {kind} or None, got {value!r}")


# --- encoding --------------------------------------------------------------------------------


def plain(value: object) -> object:
    """JSON-ready copy: numpy → Python, tuples → lists, non-finite floats → None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return plain(value.item())
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    return value


def _numpy_default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"expected a JSON value, got {type(value).__name__}")


_encode = json.JSONEncoder(allow_nan=False, separators=(",", ":"), default=_numpy_default).encode


def encode_record(record: Mapping[str, object]) -> bytes:
    """Compact JSON of ``record``; NaN/inf become null (strict JSON, which Foxglove parses).

    Raises:
        TypeError: a value that has no JSON form.
    """
    try:
        return _encode(record).encode()
    except ValueError:  # a non-finite float somewhere: the slow path replaces it by null
        return _encode(plain(record)).encode()


def time_ns(t: object) -> int:
    """MCAP log time [ns] of ``t`` [s]; 0 for a time that is not a finite number >= 0."""
    if isinstance(t, numbers.Real) and math.isfinite(t) and float(t) >= 0.0:
        return int(round(float(t) * NS_PER_S))
    return 0
