"""MAVLink link of the companion: setpoints out (SET_ATTITUDE_TARGET, <= 45 Hz, latest-wins),
commands with acks, telemetry in (DESIGN.md §6). Two backends behind one `Link` protocol:
`PymavlinkLink` (PX4 and ArduPilot, signing) and `MavsdkLink` (PX4 only); `open_link(cfg)`
picks by ``cfg.backend``.

    link = open_link(LinkConfig(url="udpin:127.0.0.1:14540", thrust_curve=curve))
    info = link.connect(10.0)
    problems = link.preflight()          # [] or sentences naming the fix
    link.arm(); ...stream submit() for > 1 s...; link.start_offboard()
    sent = link.submit(t, omega_frd, thrust_n)   # call every control step
    link.set_mode("land"); link.close()
"""

from companion.link.bucket import TokenBucket
from companion.link.config import LinkConfig
from companion.link.thrust import ThrustCurve
from companion.link.types import Link, LinkError, LinkStats, StatusText, VehicleInfo, VehicleStatus


def open_link(config: LinkConfig) -> Link:
    """A not yet connected link of the configured backend."""
    if config.backend == "mavsdk":
        from companion.link.mavsdk_link import MavsdkLink
        return MavsdkLink(config)
    from companion.link.pymavlink_link import PymavlinkLink
    return PymavlinkLink(config)


__all__ = ["Link", "LinkConfig", "LinkError", "LinkStats", "StatusText", "ThrustCurve",
           "TokenBucket", "VehicleInfo", "VehicleStatus", "open_link"]
