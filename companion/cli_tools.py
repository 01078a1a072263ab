"""The closed-loop tools' commands (``companion sim``, ``bench``, ``plot``, ``sitl``): their
arguments, and a handler that imports the tools (slungload_tools.cli) only when one runs.

The flight app never imports the tools: they need the ``[sim]`` extra (matplotlib) and bring
the simulator (sim_bridge).  Without them the command says what to install and exits 2."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Callable

from companion.cli_flight import cfg_args, live_args
from slungload_core.config import available_trajectories

TOOLS = "slungload_tools.cli"
SIM_EXTRA = ("matplotlib", "sim_bridge", "slungload_tools")  # what `pip install slungload-companion[sim]` brings


def missing_tools() -> list[str]:
    """The modules of the ``[sim]`` extra that are not importable here."""
    return [m for m in SIM_EXTRA if importlib.util.find_spec(m) is None]


def tool(name: str, module: str = TOOLS) -> Callable[[argparse.Namespace], int]:
    """The handler ``<module>.<name>`` (default slungload_tools.cli), imported when the command runs."""

    def run(args: argparse.Namespace) -> int:
        missing = missing_tools()
        if missing:
            print(f"companion {args.cmd}: needs the simulator tools, missing {', '.join(missing)}; "
                  "install them with: pip install 'slungload-companion[sim]'", file=sys.stderr)
            return 2
        return getattr(importlib.import_module(module), name)(args)

    return run


def add_commands(sub) -> None:
    s = sub.add_parser("sim", help="in-process closed-loop simulated flight; prints metrics")
    s.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; applied in order after profile and trajectory)")
    s.add_argument("--trajectory", choices=available_trajectories(), help="trajectory preset (configs/trajectory/)")
    s.add_argument("--profile", help="simulation profile: theory, ideal, paper-lab (configs/sim/)")
    s.add_argument("--controller", choices=["slungload", "quad-only"], default="slungload")
    s.add_argument("--duration", type=float, help="flight length [s] (overrides trajectory.duration)")
    s.add_argument("--seed", type=int, help="random seed (noise, drops)")
    s.add_argument("--json", action="store_true", help="print one JSON object of metrics only")
    s.add_argument("--out", metavar="DIR", help="write PNG plots here")
    s.add_argument("--baseline", action="store_true", help="also fly the quad-only baseline and compare")
    s.set_defaults(func=tool("cmd_sim"))
    w = sub.add_parser("sweep", help="many sim flights over config axes -> results.parquet, summary.json")
    w.add_argument("spec", metavar="SPEC.toml", help="sweep spec (configs/sweeps/)")
    w.add_argument("--out", metavar="DIR", help="results folder (default out/sweep/<spec name>)")
    w.add_argument("--workers", type=int, help="parallel flights (default: every core)")
    w.add_argument("--dask", metavar="ADDRESS",
                   help="fly the cases on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT; "
                        "the [cluster] extra) instead of local processes")
    w.add_argument("--resume", action="store_true", help="fly only the cases without a result in DIR")
    w.add_argument("--json", action="store_true", help="print the summary as one JSON object only")
    w.set_defaults(func=tool("cmd_sweep", "slungload_tools.sweep.cli"))
    b = sub.add_parser("bench", help="controller / plant step timings and sim real-time factor")
    b.add_argument("--json", action="store_true")
    b.add_argument("--sitl", action="store_true",
                   help="time the real-time app in real-time two-process SITL flights instead")
    b.add_argument("--live", action="store_true", help="with --sitl: each flight also serves the live view")
    b.add_argument("--sitl-duration", type=float, default=30.0, help="track duration of each SITL flight [s]")
    b.set_defaults(func=tool("cmd_bench"))
    p = sub.add_parser("plot", help="PNG figures of a flight log")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=tool("cmd_plot"))
    s = sub.add_parser("sitl", help="fly the whole mission through a sim-bridge process; print metrics")
    cfg_args(s)
    s.add_argument("--profile", default="paper-lab", help="simulation profile (configs/sim/)")
    s.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    s.add_argument("--link", choices=["pymavlink", "mavsdk"], default="pymavlink")
    s.add_argument("--fault", action="append", default=[], metavar="KIND@T[:DURATION]",
                   help="sim-bridge fault (T in simulated seconds from the bridge's start)")
    s.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="autopilot parameter of the simulated vehicle")
    s.add_argument("--no-guid-fix", action="store_true",
                   help="ArduPilot: keep GUID_OPTIONS at its default (the companion must refuse to fly)")
    s.add_argument("--speed", type=float, default=1.0, help="times real time (bridge and companion clock)")
    s.add_argument("--seed", type=int)
    s.add_argument("--json", action="store_true", help="print one JSON object of metrics only")
    s.add_argument("--out", default="out/sitl", metavar="DIR", help="log, truth, plots (default out/sitl)")
    s.add_argument("--no-plots", dest="plots", action="store_false")
    s.add_argument("--mavlink-port", type=int, default=14540, help="companion's MAVLink port (bridge sends here)")
    s.add_argument("--zenoh-port", type=int, default=7447, help="bridge's zenoh listen port")
    s.add_argument("--mocap-also", action="append", default=[], metavar="LOCATOR",
                   help="also connect the mocap input to this zenoh endpoint (a second publisher)")
    live_args(s)
    s.set_defaults(func=tool("cmd_sitl"))
