"""`sim-bridge` console script: argument parsing only (the loop is sim_bridge.bridge).

    sim-bridge run [--config FILE]... [--profile NAME] [--vehicles N] [--speed X | --lockstep]
                   [--autopilot px4|ardupilot] [--fault KIND[=V]@T[:D]]... [--duration S]
                   [--start hover|landed] [--truth-dir DIR] [--namespace NS] [--seed N]
                   [--signing-key HEX] [--zenoh-listen LOC]... [--mavlink-bind-base PORT]
                   [--mavlink-remote-base PORT]

Configuration: configs/default.toml, then the profile, then each --config FILE; the
[bridge] section (personality, start, vehicles, namespace, zenoh_listen, mavlink_bind,
mavlink_remote, link_scope, params, telemetry_rates), impairments.link_* (the radio) and
sim.seed. A flag given on the command line overrides the file; a flag left out keeps it.
Numbers are checked by argparse (exit 2 naming the option): --speed 0 or 0.01..100,
--duration > 0 (inf allowed), --slip-after > 0 ms, --vehicles 1..100, --seed >= 0, the
MAVLink base ports 1..65435; NaN and inf (except --duration inf) are refused.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

SPEED_MIN, SPEED_MAX = 0.01, 100.0  # [x real time] the documented --speed range (0 = as fast as possible)


def _number(kind: type, lo: float, hi: float, *, lo_open: bool = False, also: tuple = (),
            what: str = "") -> Callable[[str], float]:
    """An argparse ``type`` for a number in [lo, hi] ((lo, hi] if `lo_open`) or one of `also`;
    NaN, a non-number and anything out of range is an argparse error naming the option."""
    def fmt(x: float) -> str:
        return str(x) if kind is int else f"{x:g}"

    rng = f"{'(' if lo_open else '['}{fmt(lo)}, {fmt(hi)}]"
    extra = "".join(f" or {fmt(a)}" for a in also)
    wanted = f"expected {'an integer' if kind is int else 'a number'} in {rng}{extra}{what}"

    def parse(text: str):
        try:
            v = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"{wanted}, got {text[:40]!r}") from None
        if v in also:
            return v
        if not (lo < v <= hi if lo_open else lo <= v <= hi):  # NaN fails both
            raise argparse.ArgumentTypeError(f"{wanted}, got {text[:40]!r}")
        return v

    return parse


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sim-bridge",
        description="Simulated slung-load quadrotor(s) for SITL: plant, emulated autopilot (PX4 or "
                    "ArduPilot), MAVLink on UDP 127.0.0.1:14580+i -> 14540+i, mocap on zenoh.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    r = sub.add_parser("run", help="run the SITL bridge until Ctrl-C (or --duration)")
    r.add_argument("--config", action="append", default=[], metavar="FILE", help="TOML overlay (repeatable)")
    r.add_argument("--profile", default="paper-lab", help="impairment profile from configs/sim/ (default paper-lab)")
    r.add_argument("--vehicles", type=_number(int, 1, 100), help="number of vehicles (ports and mocap names per vehicle; "
                                                "default bridge.vehicles)")
    pace = r.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=_number(float, SPEED_MIN, SPEED_MAX, also=(0.0,),
                                              what=" (0 = as fast as possible)"), default=1.0,
                      help=f"times real time, {SPEED_MIN:g}..{SPEED_MAX:g} (default 1; 0 = as fast as possible)")
    pace.add_argument("--lockstep", action="store_true",
                      help="after each mocap frame wait for the companion's setpoint (deterministic SITL)")
    r.add_argument("--slip-after", type=_number(float, 0.0, 1e6, lo_open=True), metavar="MS",
                   help="when the loop falls more than MS ms (wall) behind its pace, continue at pace from "
                        "there instead of catching up (for companions on <ns>/sim/clock)")
    r.add_argument("--autopilot", choices=["px4", "ardupilot"], help="personality (default bridge.personality)")
    r.add_argument("--params-file", action="append", default=[], metavar="FILE", type=Path,
                   help="autopilot parameter file (QGroundControl .params or Mission Planner .parm, repeatable): "
                        "the parameters the emulation has are applied over bridge.params, the others listed")
    r.add_argument("--fault", action="append", default=[], metavar="KIND[=V]@T[:D]",
                   help="inject a fault: mocap_blackout, load_occlusion, link_loss, thrust_loss=F, gust=FX,FY,FZ")
    r.add_argument("--duration", type=_number(float, 0.0, 1e9, lo_open=True, also=(math.inf,)),
                   default=math.inf, help="stop after S simulated seconds (> 0; default inf = until Ctrl-C)")
    r.add_argument("--start", choices=["hover", "landed"], help="start state (default bridge.start)")
    r.add_argument("--truth-dir", type=Path, help="write ground truth CSVs here (truth<i>.csv)")
    r.add_argument("--namespace", help="zenoh key prefix (default bridge.namespace)")
    r.add_argument("--zenoh-listen", action="append", metavar="LOCATOR",
                   help="zenoh listen endpoint (default bridge.zenoh_listen; loopback only)")
    r.add_argument("--mavlink-bind-base", type=_number(int, 1, 65435), metavar="PORT",
                   help="vehicle i sends from port PORT+i (default the port of bridge.mavlink_bind, 14580)")
    r.add_argument("--mavlink-remote-base", type=_number(int, 1, 65435), metavar="PORT",
                   help="vehicle i sends to port PORT+i (default the port of bridge.mavlink_remote, 14540)")
    r.add_argument("--seed", type=_number(int, 0, 2**63 - 1), help="random seed of the impairments (default sim.seed)")
    r.add_argument("--signing-key", metavar="HEX", help="MAVLink 2 signing key (64 hex digits)")
    return parser


def _with_param_files(cfg, paths: list[Path], args: argparse.Namespace):
    """``cfg`` with the emulated parameters of ``--params-file`` files over ``bridge.params``
    (later files win); prints what was applied and what the emulation does not have."""
    from sim_bridge.autopilot.core import param_table
    from sim_bridge.param_files import read_param_file, split_known
    from slungload_core.config import load_config

    personality = args.autopilot or cfg.bridge.personality
    table = param_table(personality)
    params = dict(cfg.bridge.params)
    for path in args.params_file:
        known, other = split_known(read_param_file(path), table)
        params.update(known)
        print(f"sim-bridge: {path}: {len(known)} parameters applied ({', '.join(known) or 'none'})"
              + (f"; {len(other)} not emulated by the {personality} personality, ignored: {', '.join(other)}"
                 if other else ""), file=sys.stderr)
    return load_config(paths, {"bridge": {"personality": personality, "params": params}})


def _run(args: argparse.Namespace) -> int:
    from sim_bridge.bridge import Bridge
    from sim_bridge.faults import FaultSpecError, parse_fault
    from sim_bridge.from_config import bridge_options, plant_params
    from sim_bridge.param_files import ParamFileError
    from slungload_core.config import ConfigError, load_config, profile_path

    try:
        cfg = load_config([profile_path(args.profile), *map(Path, args.config)])
        if args.params_file:
            cfg = _with_param_files(cfg, [profile_path(args.profile), *map(Path, args.config)], args)
        faults = tuple(parse_fault(f) for f in args.fault)
    except (ConfigError, FaultSpecError, ParamFileError) as exc:
        print(f"sim-bridge: {exc}", file=sys.stderr)
        return 2
    for name, port in (("--mavlink-bind-base", args.mavlink_bind_base),
                       ("--mavlink-remote-base", args.mavlink_remote_base)):
        if port is not None and not 0 < port < 65536 - 100:
            print(f"sim-bridge: {name}: expected a UDP port in 1..65435, got {port}", file=sys.stderr)
            return 2
    if args.vehicles is not None and not 1 <= args.vehicles <= 100:
        print(f"sim-bridge: --vehicles: expected 1..100, got {args.vehicles}", file=sys.stderr)
        return 2
    key = None
    if args.signing_key:
        try:
            key = bytes.fromhex(args.signing_key)
            if len(key) != 32:
                raise ValueError
        except ValueError:
            print("sim-bridge: --signing-key: expected 64 hex digits (32 bytes)", file=sys.stderr)
            return 2
    listen = tuple(args.zenoh_listen) if args.zenoh_listen else None
    bad = [loc for loc in listen or () if "127.0.0.1" not in loc and "localhost" not in loc and "[::1]" not in loc]
    if bad:
        print(f"sim-bridge: --zenoh-listen: loopback endpoints only, got {bad}", file=sys.stderr)
        return 2
    try:
        opts = bridge_options(
            cfg, vehicles=args.vehicles, personality=args.autopilot, speed=0.0 if args.lockstep else args.speed,
            lockstep=args.lockstep, duration=args.duration, faults=faults, namespace=args.namespace,
            zenoh_listen=listen, signing_key=key, truth_dir=args.truth_dir, start=args.start, seed=args.seed,
            mavlink_bind_base=args.mavlink_bind_base, mavlink_remote_base=args.mavlink_remote_base,
            slip_after=None if args.slip_after is None else args.slip_after / 1e3)
        bridge = Bridge(plant_params(cfg), cfg.impairments, opts, altitude=cfg.trajectory.altitude)
    except (ConfigError, FaultSpecError) as exc:
        print(f"sim-bridge: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:     # a personality refusing a parameter, a bad address
        print(f"sim-bridge: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:
        print(f"sim-bridge: cannot open a socket or session ({exc}); is another bridge running?", file=sys.stderr)
        return 1
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: bridge.stop())
    print(bridge.status_line(), file=sys.stderr, flush=True)
    summary = bridge.run()
    print(f"sim-bridge: stopped at t = {summary['sim_time_s']:.2f} s after {summary['wall_s']:.2f} s wall "
          f"(max lag {summary['behind_max_s'] * 1e3:.1f} ms)", file=sys.stderr)
    f = summary.get("faults")
    if f is not None:
        print(f"  faults: {f['received']} received, {f['applied']} applied, rejected {f['rejected'] or 'none'}",
              file=sys.stderr)
    sw = summary.get("battery_swaps")
    if sw and sw["received"]:
        print(f"  battery swaps: {sw['received']} received, {sw['applied']} applied, {sw['refused']} refused "
              f"(armed or in the air), {sw['malformed']} malformed", file=sys.stderr)
    for v in summary["vehicles"]:
        radio = "" if v["link_mean_delay_ms"] != v["link_mean_delay_ms"] else \
            f"; radio mean delay {v['link_mean_delay_ms']:.2f} ms"
        print(f"  vehicle {v['index']}: {v['mode']}, armed={v['armed']}, mocap {v['mocap_published']} published, "
              f"{v['mocap_dropped']} dropped; mavlink {v['mavlink']}{radio}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Parse argv (default sys.argv[1:]) and run the subcommand; return the exit status. An
    unexpected exception is one line and a crash report (in --truth-dir/crash, else the state
    dir), exit 70 (slungload_core.crash). Started by `companion sitl` (slungload_core.proc's
    marker): SIGTERM, i.e. a clean stop, when that parent dies or its stdin pipe closes."""
    from slungload_core.crash import run_main
    from slungload_core.proc import arm_from_env

    arm_from_env()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _build_parser().parse_args(argv)
    if args.command == "run":
        return run_main("sim-bridge", lambda: _run(args), argv, out_dir=args.truth_dir)
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
