"""What the Foxglove scene and ``--live`` cost the control loop: interleaved SITL flights in three
arms, as ``companion bench --sitl`` flies them (paper-lab, circle, px4 via pymavlink, speed 1,
the companion on its own monotonic clock), on ports of their own:

- ``none``: no Foxglove scene at all (``companion.runtime.live.attach_scene`` replaced by a no-op
  for the flight: the flight log as it was before the scene went in);
- ``log``: the scene in the flight log, no live view (every flight now);
- ``live``: ``--live`` on ``live_port``; run a client (the Foxglove app, or any WebSocket client
  that subscribes to every channel) against it meanwhile, or nobody is served.

Each round flies the three arms in a rotated order; one JSON line per flight (exit, control-step
and mocap arrival -> sent p50/p99 [ms]) and a last line of medians per arm and their ratios.

    python -m slungload_tools.bench_live [ROUNDS] [TRACK_S] [LIVE_PORT]
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
from pathlib import Path

ARMS = ("none", "log", "live")
KEYS = ("compute_p50_ms", "compute_p99_ms", "arrival_to_send_p50_ms", "arrival_to_send_p99_ms")


def fly_arm(arm: str, duration_s: float, live_port: int) -> dict:
    import companion.runtime.live as live_mod
    from companion.runtime.flightlog import load_log
    from slungload_core.config import load_config, profile_path, trajectory_path
    from slungload_tools.sitl import SitlOptions, run_sitl

    real = live_mod.attach_scene
    if arm == "none":
        live_mod.attach_scene = lambda *a, **kw: None
    try:
        with tempfile.TemporaryDirectory() as d:
            dpath = Path(d) / "duration.toml"
            dpath.write_text(f"[trajectory]\nduration = {duration_s!r}\n", encoding="utf-8")
            cfg = load_config([profile_path("paper-lab"), trajectory_path("circle"), dpath])
            opts = SitlOptions(config_paths=(trajectory_path("circle"), dpath), autopilot="px4",
                               link_backend="pymavlink", speed=1.0, out_dir=Path(d) / "out",
                               mavlink_remote_port=15700, mavlink_bind_port=15740, zenoh_port=7700,
                               sim_clock=False, live_port=live_port if arm == "live" else None)
            m = run_sitl(cfg, opts)
            log = Path(d) / "out" / "flight.mcap"
            scene = load_log(log).counts.get("/scene", 0) if log.exists() else 0
    finally:
        live_mod.attach_scene = real
    t = m.get("timing", {})
    row = {"arm": arm, "exit": m["exit"], "scene_msgs": scene}
    for k in ("compute_s", "arrival_to_send_s"):
        if k in t:
            row[f"{k[:-2]}_p50_ms"] = round(t[k]["p50"] * 1e3, 3)
            row[f"{k[:-2]}_p99_ms"] = round(t[k]["p99"] * 1e3, 3)
    return row


def main(argv: list[str]) -> int:
    rounds = int(argv[0]) if argv else 5
    duration_s = float(argv[1]) if len(argv) > 1 else 20.0
    live_port = int(argv[2]) if len(argv) > 2 else 8799
    rows = []
    for k in range(rounds):
        for arm in ARMS[k % 3:] + ARMS[:k % 3]:
            row = {"round": k, **fly_arm(arm, duration_s, live_port)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    med = {}
    for arm in ARMS:
        ok = [r for r in rows if r["arm"] == arm and r["exit"] == "completed" and KEYS[1] in r]
        med[arm] = {k: statistics.median(r[k] for r in ok) for k in KEYS} if ok else {}
        med[arm]["flights"] = len(ok)
    ratios = {f"{a}/{b} {k}": round(med[a][k] / med[b][k], 3) for a, b in (("live", "log"), ("live", "none"),
              ("log", "none")) for k in (KEYS[1], KEYS[3]) if k in med[a] and k in med[b]}
    print(json.dumps({"medians": med, "ratios": ratios}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
