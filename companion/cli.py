"""`companion` command line: argument parsing only; the work lives in companion.runtime."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from companion.config import ConfigError, load_config, profile_path

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


def trajectory_path(name: str) -> Path:
    path = CONFIG_DIR / "trajectory" / f"{name}.toml"
    if not path.is_file():
        names = sorted(p.stem for p in (CONFIG_DIR / "trajectory").glob("*.toml"))
        raise ConfigError(f"unknown trajectory {name!r}; available: {', '.join(names)}")
    return path


def config_paths(args: argparse.Namespace) -> list[Path]:
    """profile → trajectory preset → --config files (in order), over configs/default.toml."""
    paths: list[Path] = []
    if getattr(args, "profile", None):
        paths.append(profile_path(args.profile))
    if getattr(args, "trajectory", None):
        paths.append(trajectory_path(args.trajectory))
    paths.extend(Path(p) for p in args.config)
    return paths


def sim_config(args: argparse.Namespace):
    """default.toml → profile → trajectory preset → --config files (in order) → CLI flags."""
    overrides: dict[str, dict[str, object]] = {}
    if getattr(args, "duration", None) is not None:
        overrides.setdefault("trajectory", {})["duration"] = args.duration
    if getattr(args, "seed", None) is not None:
        overrides.setdefault("sim", {})["seed"] = args.seed
    return load_config(config_paths(args), overrides)


def _progress(t: float, duration: float) -> None:
    print(f"  sim t = {t:5.1f} / {duration:.1f} s", file=sys.stderr, flush=True)


def cmd_sim(args: argparse.Namespace) -> int:
    from companion.runtime.sim import run_sim

    cfg = sim_config(args)
    profile = args.profile or "custom"
    quiet = args.json
    if not quiet:
        print(f"companion sim: profile {profile}, trajectory {cfg.trajectory.kind}, controller "
              f"{args.controller}, {cfg.trajectory.duration:g} s, seed {cfg.sim.seed}", file=sys.stderr)
    res = run_sim(cfg, controller=args.controller, profile=profile, progress=None if quiet else _progress)
    metrics = dict(res.metrics)
    base = None
    if args.baseline and args.controller != "quad-only":
        if not quiet:
            print("companion sim: quad-only baseline on the same flight", file=sys.stderr)
        base = run_sim(cfg, controller="quad-only", profile=profile, progress=None if quiet else _progress)
        metrics["baseline"] = {k: v for k, v in base.metrics.items() if k != "counters"}
    if args.out:
        from companion.runtime.plots import write_plots

        log = dict(res.log)
        if base is not None:
            log["baseline_t"], log["baseline_p_L"] = base.log["t"], base.log["p_L"]
        title = f"{profile} / {cfg.trajectory.kind} / {args.controller} (seed {cfg.sim.seed})"
        paths = write_plots(log, Path(args.out), title=title, window_start_s=metrics["window_start_s"])
        metrics["plots"] = [str(p) for p in paths]
    if quiet:
        print(json.dumps(metrics))
    else:
        _print_summary(metrics)
    return 0 if res.exit == "completed" else 1


def _print_summary(m: dict) -> None:
    print(f"exit                 {m['exit']}")
    print(f"load RMSE            {m['load_rmse_m'] * 100:.2f} cm  (t >= {m['window_start_s']:g} s; max "
          f"{m['load_max_err_m'] * 100:.2f} cm)")
    if "baseline" in m:
        print(f"  quad-only baseline {m['baseline']['load_rmse_m'] * 100:.2f} cm")
    print(f"vehicle RMSE         {m['quad_rmse_m'] * 100:.2f} cm")
    print(f"cable error RMS      {m['cable_err_rms_rad']:.4f} rad")
    print(f"attitude Psi RMS     {m['attitude_psi_rms']:.3g}")
    print(f"disturbance true     {[round(v, 4) for v in m['disturbance_true_n']]} N (body)")
    print(f"disturbance estimate {[round(v, 4) for v in m['disturbance_est_n']]} N (body)")
    print(f"thrust saturation    {m['thrust_saturation_fraction'] * 100:.2f} %   max tilt {m['max_tilt_deg']:.1f} deg")
    print(f"wall                 {m['wall_s']:.2f} s   ({m['realtime_factor']:.1f}x real time)")
    for p in m.get("plots", []):
        print(f"plot                 {p}")
    print(json.dumps({k: v for k, v in m.items() if k not in ("plots",)}))


def cmd_bench(args: argparse.Namespace) -> int:
    from companion.runtime.bench import run_bench

    if args.sitl:
        from companion.runtime.bench_sitl import run_bench_sitl

        res = run_bench_sitl(progress=not args.json, duration_s=args.sitl_duration)
        print(json.dumps(res) if args.json else json.dumps(res, indent=2))
        return 0 if all(f["exit"] == "completed" for f in res["sitl_flights"]) else 1
    res = run_bench(progress=not args.json)
    print(json.dumps(res) if args.json else json.dumps(res, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="companion", description="Slung-load flight-control companion.")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sim", help="in-process closed-loop simulated flight; prints metrics")
    s.add_argument("--config", action="append", default=[], metavar="FILE",
                   help="TOML overlay (repeatable; applied in order after profile and trajectory)")
    s.add_argument("--trajectory", choices=["lissajous", "circle", "hover"], help="trajectory preset")
    s.add_argument("--profile", help="simulation profile: theory, ideal, paper-lab (configs/sim/)")
    s.add_argument("--controller", choices=["slungload", "quad-only"], default="slungload")
    s.add_argument("--duration", type=float, help="flight length [s] (overrides trajectory.duration)")
    s.add_argument("--seed", type=int, help="random seed (noise, drops)")
    s.add_argument("--json", action="store_true", help="print one JSON object of metrics only")
    s.add_argument("--out", metavar="DIR", help="write PNG plots here")
    s.add_argument("--baseline", action="store_true", help="also fly the quad-only baseline and compare")
    s.set_defaults(func=cmd_sim)
    b = sub.add_parser("bench", help="controller / plant step timings and sim real-time factor")
    b.add_argument("--json", action="store_true")
    b.add_argument("--sitl", action="store_true",
                   help="time the real-time app in real-time two-process SITL flights instead")
    b.add_argument("--sitl-duration", type=float, default=30.0, help="track duration of each SITL flight [s]")
    b.set_defaults(func=cmd_bench)
    from companion import cli_flight

    cli_flight.add_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"companion: config error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("companion: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
