"""The known problems of flying in a lab and what fixes each: one table (`HINTS`), so the
messages of the link's preflight, the CLI's refusals and `companion status` say the same
thing, and tests can enumerate them.

Each `Hint` has a ``problem`` and a ``fix`` template (``str.format`` fields), and, where the
fix depends on the autopilot, ``fix_px4`` / ``fix_ardupilot``. `hint_text(key, autopilot,
**fields)` is the sentence "<problem>: <fix>"; `fix_text` only the fix.

Sources of the parameter names: PX4 (COM_OF_LOSS_T, COM_OBL_RC_ACT, ``mavlink start``),
ArduPilot Copter (GUID_OPTIONS bit 3 "SetAttitudeTarget interprets Thrust As Thrust",
GUID_TIMEOUT, SERIALn_PROTOCOL = 2, ARMING_CHECK); DESIGN.md §6.
"""

from __future__ import annotations

from dataclasses import dataclass

GUID_THRUST_AS_THRUST = 8  # ArduPilot GUID_OPTIONS bit 3


@dataclass(frozen=True, slots=True)
class Hint:
    """A known problem and its fix; ``fix_px4`` / ``fix_ardupilot`` replace ``fix`` for that
    autopilot when given. Templates use ``str.format`` fields (`fields` lists them)."""

    key: str
    problem: str
    fix: str
    fix_px4: str = ""
    fix_ardupilot: str = ""

    def fields(self) -> set[str]:
        """The ``{name}`` fields of all templates."""
        import string

        out: set[str] = set()
        for t in (self.problem, self.fix, self.fix_px4, self.fix_ardupilot):
            out |= {f for _, f, _, _ in string.Formatter().parse(t) if f}
        return out


_STREAM_TO_US = ("PX4: `mavlink start -u <PX4 port> -o {port} -t <companion IP> -m onboard -r 4000` (the "
                 "companion listens on {port}); ArduPilot: SERIALn_PROTOCOL = 2 (MAVLink 2) and SERIALn_BAUD "
                 "= the link's baud on the port the companion is wired to, or `--out udp:<companion IP>:{port}` "
                 "for SITL / MAVProxy")

HINTS: dict[str, Hint] = {h.key: h for h in (
    Hint("no_heartbeat",
         "no autopilot heartbeat on {url} within {timeout:g} s",
         "check link.url = \"{url}\" (--url), that port {port} is the one the autopilot sends to, and that the "
         "autopilot streams MAVLink there: " + _STREAM_TO_US),
    Hint("heartbeat_lost",
         "no heartbeat from the vehicle for {age:.1f} s",
         "check the link ({url}) and that the autopilot is running and still streams to it: " + _STREAM_TO_US),
    Hint("bad_signature",
         "{bad} frames failed MAVLink 2 signing",
         "does the vehicle sign with the key in link.signing_key_file? (set the same 32-byte key on both "
         "sides, or signing_key_file = \"\" for an unsigned link)"),
    Hint("guid_options",
         "GUID_OPTIONS={value} makes ArduPilot read SET_ATTITUDE_TARGET thrust as a climb rate "
         "(0.5 = hold height), not as thrust",
         "set GUID_OPTIONS = {fixed} (bit 3 = 8, 'SetAttitudeTarget interprets Thrust As Thrust') and reboot "
         "the autopilot"),
    Hint("guid_options_unread",
         "cannot read GUID_OPTIONS ({error}), so it is unknown whether ArduPilot reads thrust as thrust",
         "fix the link and run preflight again (`companion status`); the parameter must have bit 3 set "
         "(GUID_OPTIONS = 8)"),
    Hint("px4_offboard_loss",
         "PX4 offboard loss: after COM_OF_LOSS_T = {loss_t} s without setpoints the vehicle does "
         "COM_OBL_RC_ACT = {action} ({action_name})",
         "for a lab flight set COM_OF_LOSS_T = 0.5 (s) and COM_OBL_RC_ACT = 4 (Land: needs no position "
         "estimate), as configs/px4-offboard.params does"),
    Hint("px4_offboard_loss_unread",
         "cannot read {name} ({error})",
         "check the link; PX4 must answer PARAM_REQUEST_READ (its offboard-loss failsafe is then unknown)"),
    Hint("px4_stream_first",
         "PX4 enters OFFBOARD only after setpoints at >= 2 Hz for > 1 s, but submit() has sent {streamed}",
         "keep calling submit() for {min_s:g} s, then retry (the companion's mission does this itself)"),
    Hint("vehicle_failsafe",
         "the vehicle's own failsafe took over",
         "see the vehicle's messages; on a lost setpoint stream PX4 waits COM_OF_LOSS_T, then does COM_OBL_RC_ACT "
         "(4 = Land), ArduPilot levels and holds after GUID_TIMEOUT s (configs/px4-offboard.params, "
         "configs/ardupilot-guided-nogps.parm); check the link (`companion status`)",
         fix_px4="see the vehicle's messages; on a lost setpoint stream PX4 waits COM_OF_LOSS_T, then does "
                 "COM_OBL_RC_ACT (4 = Land for a lab; configs/px4-offboard.params); check the link's budget "
                 "and loss (`companion status`)",
         fix_ardupilot="see the vehicle's messages; on a lost setpoint stream ArduPilot levels and holds after "
                       "GUID_TIMEOUT s (configs/ardupilot-guided-nogps.parm); check the link (`companion status`)"),
    Hint("mavsdk_px4_only",
         "the MAVSDK backend flies PX4 only, this vehicle is {autopilot}",
         "set link.backend = \"pymavlink\" (or --link pymavlink)"),
    Hint("no_mocap",
         "no mocap samples on {connect} (keys {key}) within {wait:g} s",
         "is `companion mocap-bridge` or the zenoh bridge (zenoh-bridge-ros2dds / rmw_zenoh) running and "
         "publishing there? mocap.connect = \"{connect}\", mocap.namespace = \"{namespace}\", "
         "mocap.key_style = \"{key_style}\""),
    Hint("wrong_body",
         "mocap body {body!r} (mocap.{which}) never arrived; the keys seen were: {seen}",
         "set mocap.{which} to the rigid-body name the mocap system publishes (one of: {bodies}), or rename "
         "the body in the mocap software"),
    Hint("wrong_key",
         "mocap body {body!r} arrives as {keys}, outside the key the input listens on ({listen})",
         "set mocap.namespace (now \"{namespace}\": the chunks before the body) and mocap.key_style (now "
         "\"{key_style}\") to the publisher's layout"),
    Hint("mocap_stale",
         "mocap body {body!r} arrives but its samples are rejected ({reasons})",
         "check the mocap clock and mocap.max_age = {max_age:g} s (stale), the frame setting mocap.frame = "
         "\"{frame}\", and that the body is tracked (not jumping)"),
    Hint("disarm_in_air",
         "the vehicle is in the air",
         "land first (the mission lands by itself; `companion run` lands on Ctrl-C), or `companion kill` to "
         "stop the motors in the air (it falls)"),
    Hint("arm_denied",
         "the vehicle refused to arm",
         "read the vehicle's reason (its STATUSTEXT above) and resolve it",
         fix_px4="read the vehicle's reason (\"Preflight Fail: ...\" above) and resolve it in QGroundControl; "
                 "PX4 always runs its checks for MAVLink arming",
         fix_ardupilot="read the vehicle's reason (\"PreArm: ...\" above) and resolve it; ARMING_CHECK selects the "
                       "checks (never 0 with a load hanging under the vehicle)"),
    Hint("refused",
         "the vehicle refused the command",
         "read its reason (the STATUSTEXT shown) and the vehicle's state (`companion status`)"),
    Hint("already_armed",
         "the vehicle is already armed",
         "nothing to do; `companion disarm` (on the ground) or `companion kill` (in the air) to stop"),
    Hint("no_ack",
         "no COMMAND_ACK from the vehicle",
         "check that the vehicle hears the companion too (a one-way link: PX4 `mavlink start -o` sends to us, "
         "but we must reach its -u port; ArduPilot: the same serial port both ways), and link.command_timeout"),
    Hint("not_confirmed",
         "the vehicle accepted, but its heartbeat did not show the change in time",
         "run `companion status` to see the vehicle's state; a slow link needs a longer link.command_timeout"),
    Hint("unsupported",
         "the vehicle does not support the command",
         "check the autopilot and its firmware (PX4 >= 1.14, ArduPilot Copter >= 4.3)"),
)}


def _hint(key: str) -> Hint:
    try:
        return HINTS[key]
    except KeyError:
        raise KeyError(f"hints: unknown hint {key!r} (known: {', '.join(sorted(HINTS))})") from None


def fix_text(key: str, autopilot: str | None = None, /, **fields: object) -> str:
    """The fix of hint ``key`` for ``autopilot`` ("px4", "ardupilot" or None) with ``fields``."""
    h = _hint(key)
    fix = (h.fix_px4 if autopilot == "px4" else h.fix_ardupilot if autopilot == "ardupilot" else "") or h.fix
    return fix.format(**fields)


def hint_text(key: str, autopilot: str | None = None, /, **fields: object) -> str:
    """"<problem>: <fix>" of hint ``key`` (`fix_text`)."""
    return f"{_hint(key).problem.format(**fields)}: {fix_text(key, autopilot, **fields)}"


PX4_OBL_ACTIONS = {0: "Position mode", 1: "Altitude mode", 2: "Manual", 3: "Return", 4: "Land", 5: "Hold",
                   6: "Terminate", 7: "Disarm"}  # COM_OBL_RC_ACT values (PX4 v1.14/v1.15)
