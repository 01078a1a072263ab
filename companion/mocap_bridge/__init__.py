"""`companion mocap-bridge`: a real mocap system (VICON, OptiTrack, Qualisys, VRPN, ... through
libmotioncapture, the ``motioncapture`` package of the ``[mocap]`` extra) -> the zenoh
PoseStamped keys the companion reads (DESIGN.md §6).

    worker (child process: motioncapture.connect, waitForNextFrame)
      -> source.MocapSource (spawns/kills the worker: connect timeout, stall, reconnect)
      -> publish.PosePublisher (CDR PoseStamped on <namespace>/<body>/pose)
      -> stats.BridgeStats (per-body rate, dropouts, timing; one line per report_s)
    cli: the command's arguments and loop.

Beside companion.runtime in the layers: uses companion.mocap and slungload_core only.
"""
