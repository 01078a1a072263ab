"""The closed-loop tools' commands: ``companion sim``, ``bench``, ``plot`` and ``sitl``.

companion.cli_tools declares their arguments and loads this module only when one of them runs,
so the flight app never imports the tools (or matplotlib, or the simulator)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from companion.cli_common import Progress, config_paths, exit_code
from companion.cli_common import say as _say
from sim_bridge.config_check import check_bridge
from slungload_core.config import load_config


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
    from slungload_tools.sim import run_sim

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
    if args.out and res.log:  # no log: the plan check refused the flight (exit 'plan refused: ...')
        from slungload_tools.plots import write_plots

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
    from slungload_tools.bench import run_bench

    if args.sitl:
        from slungload_tools.bench_sitl import run_bench_sitl

        res = run_bench_sitl(progress=not args.json, duration_s=args.sitl_duration, live=args.live)
        print(json.dumps(res) if args.json else json.dumps(res, indent=2))
        return 0 if all(f["exit"] == "completed" for f in res["sitl_flights"]) else 1
    res = run_bench(progress=not args.json)
    print(json.dumps(res) if args.json else json.dumps(res, indent=2))
    return 0


def cmd_plot(args) -> int:
    from slungload_tools.logplot import plot_log

    try:
        paths = plot_log(Path(args.log), Path(args.out))
    except (FileNotFoundError, ValueError) as exc:
        _say(str(exc))
        return 2
    for p in paths:
        print(p)
    return 0


def cmd_sitl(args) -> int:
    from companion.runtime.live import live_port
    from slungload_tools.sitl import SitlOptions, run_sitl

    over: dict = {}
    if args.duration is not None:
        over.setdefault("trajectory", {})["duration"] = args.duration
    if args.seed is not None:
        over.setdefault("sim", {})["seed"] = args.seed
    paths = config_paths(args)
    cfg = load_config(paths, over)
    check_bridge(cfg)  # the bridge would refuse it too, after its start
    from companion.runtime.controller_setup import check_realtime

    check_realtime(cfg)  # an in-process profile (estimation.source = "truth") is refused at start
    out = Path(args.out)
    extra = [p for p in paths if p.parent.name != "sim"]  # the profile goes as --profile
    if args.duration is not None:
        out.mkdir(parents=True, exist_ok=True)
        dpath = out / "duration.toml"
        dpath.write_text(f"[trajectory]\nduration = {args.duration!r}\n", encoding="utf-8")
        extra.append(dpath)
    params = list(args.param)
    if args.autopilot == "ardupilot" and not any(p.startswith("GUID_OPTIONS=") for p in params) \
            and not args.no_guid_fix:
        params.append("GUID_OPTIONS=8")  # thrust as thrust: what the README tells arena users to set
    opts = SitlOptions(config_paths=tuple(extra), profile=args.profile, autopilot=args.autopilot,
                       link_backend=args.link, faults=tuple(args.fault), speed=args.speed, out_dir=out,
                       mavlink_remote_port=args.mavlink_port, mavlink_bind_port=args.mavlink_port + 40,
                       zenoh_port=args.zenoh_port, seed=cfg.sim.seed, bridge_params=tuple(params),
                       mocap_also=tuple(args.mocap_also), live_port=live_port(args, cfg))
    quiet = args.json
    say = Progress("sitl", track_s=cfg.trajectory.duration, quiet=quiet)  # the progress line also with --json
    say(f"sitl: {args.profile} / {cfg.trajectory.kind} / {args.autopilot} via {args.link}, speed {args.speed:g}x; "
        f"output in {out}")
    with say:
        m = run_sitl(cfg, opts, say=say)
    if args.plots and (out / "flight.mcap").exists():
        try:
            from slungload_tools.logplot import plot_log

            m["plots"] = [str(p) for p in plot_log(out / "flight.mcap", out)]
        except Exception as exc:  # noqa: BLE001 - plots must not hide the flight's result
            say(f"plots failed: {exc}")
    (out / "metrics.json").write_text(json.dumps(m, indent=1, default=str), encoding="utf-8")
    if quiet:
        print(json.dumps(m, default=str))
    else:
        _print_sitl(m)
    return exit_code(str(m.get("exit")), int(m.get("code", 1)))


def _print_sitl(m: dict) -> None:
    print(f"exit                 {m['exit']}")
    for key, label in (("mission_exit", "companion reported"), ("mission_end", "then the landing")):
        if key in m:
            print(f"  {label:19s}{m[key]}")
    if m.get("load_rmse_m") is not None:  # (None: an aborted flight with no ground truth in its track)
        print(f"load RMSE            {_num(m['load_rmse_m'], 100, '.2f')} cm  (track t >= {m['window_start_s']:g} s; "
              f"max {_num(m.get('load_max_err_m'), 100, '.2f')} cm)  vs the bridge's ground truth")
        print(f"vehicle RMSE         {_num(m.get('quad_rmse_m'), 100, '.2f')} cm   cable error RMS "
              f"{_num(m.get('cable_err_rms_rad'), 1, '.4f')} rad")
        print(f"disturbance est      {[round(v, 4) for v in m.get('disturbance_est_n') or []]} N (body)")
    elif m.get("note"):
        print(f"load RMSE            none: {m['note']}")
    t = m.get("timing")
    if t:
        c, a = t.get("compute_s") or {}, t.get("arrival_to_send_s") or {}
        print(f"control step         p50 {_num(c.get('p50'), 1e3, '.2f')} ms  p99 {_num(c.get('p99'), 1e3, '.2f')} ms")
        print(f"mocap -> sent        p50 {_num(a.get('p50'), 1e3, '.2f')} ms  p99 {_num(a.get('p99'), 1e3, '.2f')} ms")
    ls = m.get("link_stats")
    if ls:
        print(f"link                 {ls['sent']} setpoints, {ls['bytes_per_s_out']:.0f} B/s out "
              f"(budget {ls['budget_bytes_s']:.0f} B/s)")
    vf = m.get("vehicle_final")
    if vf:
        print(f"vehicle at the end   armed={vf['armed']} mode={vf['mode']} z={_num(vf.get('p_Q_d'), 1, '.3f')} m")
    for p in m.get("plots", []):
        print(f"plot                 {p}")
    print(f"wall                 {_num(m.get('wall_s'), 1, '.1f')} s")


def _num(x, scale: float, fmt: str) -> str:
    """``x * scale`` formatted, or ``?`` when the flight did not measure it (None, not a number)."""
    try:
        return format(float(x) * scale, fmt)
    except (TypeError, ValueError):
        return "?"
