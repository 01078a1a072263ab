"""`companion bench --sitl`: timing of the real-time app in two-process SITL flights at real
time (speed 1): mocap arrival → setpoint bytes sent, setpoint age when sent, control-step
compute time, link bytes/s against the budget — medians and p99 over whole flights.

Each flight is a `companion sitl` mission (paper-lab, circle, from the ground) through a
sim-bridge process on ports of its own, the companion on its own monotonic clock as in the arena
(not on the bridge's sim clock the tests use); the figures come from the flight's own timing
statistics (companion.runtime.timing), so they include the zenoh callback hand-over, the
estimator, observer, controller and the link's send, i.e. everything between a frame's
arrival and its setpoint's bytes leaving.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from slungload_core.config import load_config, profile_path, trajectory_path


def run_bench_sitl(progress: bool = False, *, duration_s: float = 30.0,
                   cases=(("px4", "pymavlink"), ("px4", "mavsdk"), ("ardupilot", "pymavlink")),
                   live: bool = False) -> dict:
    """``live``: each flight also serves the Foxglove live view (``--live``) on port 8790 + case."""
    from slungload_tools.bench import machine_info
    from slungload_tools.sitl import SitlOptions, run_sitl

    out = machine_info()
    flights = []
    for i, (autopilot, link) in enumerate(cases):
        if progress:
            sys.stderr.write(f"companion bench --sitl: {autopilot} via {link}, circle {duration_s:g} s at real time\n")
        with tempfile.TemporaryDirectory() as d:
            dpath = Path(d) / "duration.toml"
            dpath.write_text(f"[trajectory]\nduration = {duration_s!r}\n", encoding="utf-8")
            paths = [profile_path("paper-lab"), trajectory_path("circle"), dpath]
            cfg = load_config(paths)
            opts = SitlOptions(config_paths=(trajectory_path("circle"), dpath), autopilot=autopilot,
                               link_backend=link, speed=1.0, out_dir=Path(d) / "out",
                               mavlink_remote_port=14900 + 2 * i, mavlink_bind_port=14940 + 2 * i,
                               zenoh_port=7490 + i, bridge_params=("GUID_OPTIONS=8",) if autopilot == "ardupilot" else (),
                               sim_clock=False,  # as in the arena: the companion on its own monotonic clock
                               live_port=8790 + i if live else None)
            from companion.cli_common import Progress

            with Progress(f"bench --sitl {i + 1}/{len(cases)} {autopilot} via {link}", track_s=duration_s,
                          quiet=True) as line:  # the progress line on stderr (never per step)
                m = run_sitl(cfg, opts, say=line)
        t = m.get("timing", {})
        ls = m.get("link_stats", {})
        row = {"autopilot": autopilot, "link": link, "live": live, "exit": m["exit"], "load_rmse_m": m.get("load_rmse_m"),
               "steps": t.get("steps"), "sent": t.get("sent"), "overruns": t.get("overruns")}
        for k in ("compute_s", "arrival_to_send_s", "setpoint_age_s", "period_s"):
            if k in t:
                row[f"{k[:-2]}_p50_ms"] = t[k]["p50"] * 1e3
                row[f"{k[:-2]}_p99_ms"] = t[k]["p99"] * 1e3
                row[f"{k[:-2]}_max_ms"] = t[k]["max"] * 1e3
        row["link_bytes_per_s"] = (ls.get("bytes_out", 0) / m["duration_total_s"]) if m.get("duration_total_s") else None
        row["link_bytes_per_s_last"] = ls.get("bytes_per_s_out")
        row["link_budget_bytes_s"] = ls.get("budget_bytes_s")
        row["link_over_budget_s"] = ls.get("over_budget_s")
        row["bytes_estimated"] = ls.get("estimated_bytes")
        flights.append(row)
    out["sitl_flights"] = flights
    return out
