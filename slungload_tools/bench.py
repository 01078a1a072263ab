"""`companion bench`: the measurements behind the issue's timing claims (a benchmark, not a test).

Timed on this machine with ``time.perf_counter_ns`` around each single call:
  * controllers: the (ControlState, RefJet, dt) inputs a real paper-lab Lissajous ``run_sim``
    flight (defaults + configs/sim/paper-lab.toml + configs/trajectory/lissajous.toml) fed to
    ``SlungLoadController.update`` are recorded, then replayed in order through fresh
    controllers: the rate law (flown), the torque law (8) and the quad-only baseline (same
    states: their arithmetic does not depend on who flew them), under the interpreter's
    default GC settings; a recording shorter than asked for is replayed again (reset first).
  * in flight: controller, estimator and predictor calls timed inside the loop (shared caches,
    the loop's own GC settings). The predictor is what the loop builds: ``ModelObserver``
    (predict; correct per frame) or the older ``Predictor``.
  * estimator: the flight's MocapFrames (as the estimator, or with prediction on the observer,
    received them) through a fresh ``StateEstimator`` built as sim.py builds it; plant:
    ``step_rates`` (paper-lab, rk2) and ``step_torque`` (rk4) at 1 kHz from hover;
    trajectory: ``sample(t)`` at 100 Hz over the flight.
  * real-time factor: whole 60 s ``run_sim`` flights, flown s / wall s as ``run_sim`` reports
    it; median, min, max and each run (the machines are shared and noisy).
Recording swaps ``make_controller``, ``StateEstimator`` and the predictor class in
``slungload_tools.sim`` for timing wrappers during one flight (always restored).
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from slungload_core.config import Config, load_config, profile_path, trajectory_path

if TYPE_CHECKING:
    from companion.estimation.types import MocapFrame

HERE = Path(__file__).resolve().parent  # git describes the checkout this runs from, if any
TRAJECTORY = "lissajous"
PROFILE = "paper-lab"
_clock = time.perf_counter_ns


def bench_config(duration_s: float | None = None) -> Config:
    """defaults + paper-lab profile + Lissajous preset, optionally with another duration [s]."""
    overrides = {"trajectory": {"duration": float(duration_s)}} if duration_s is not None else None
    return load_config([profile_path(PROFILE), trajectory_path(TRAJECTORY)], overrides)


def percentiles_us(ns) -> dict:
    """``{"p50", "p90", "p99", "max"}`` [us] and ``"n"`` of per-call times given in [ns]."""
    arr = np.asarray(ns, dtype=float) / 1000.0
    if arr.size == 0:
        raise ValueError("percentiles_us: expected at least one timing, got none")
    p50, p90, p99 = np.percentile(arr, [50.0, 90.0, 99.0]).tolist()
    return {"p50": p50, "p90": p90, "p99": p99, "max": float(arr.max()), "n": int(arr.size)}


@dataclass(frozen=True, slots=True)
class FlightRecording:
    """Inputs and in-loop call times [ns] of one paper-lab flight; see ``record_flight``."""

    cfg: Config
    steps: tuple  # ((ControlState, RefJet, dt [s]), ...) in call order
    frames: tuple  # (MocapFrame, ...) in delivery order
    frames_from: str  # "estimator" | "observer" (frames the ModelObserver corrected on) | "none"
    estimator_kwargs: dict
    inflight_ns: dict  # label -> (ns per call, ...): controller, estimator, predictor, ...
    exit: str
    flown_s: float


@dataclass
class _Recorder:
    args: dict = field(default_factory=dict)  # label -> [call args], for _KEEP_ARGS labels
    ns: dict = field(default_factory=dict)  # label -> [ns per call]
    estimator_kwargs: dict = field(default_factory=dict)


_KEEP_ARGS = ("controller", "estimator", "observer_correct")
_WRAPPED = {  # sim-module name -> {method: label}
    "make_controller": {"update": "controller"},
    "StateEstimator": {"update": "estimator"},
    "Predictor": {"predict": "predictor"},
    "ModelObserver": {"predict": "predictor", "correct": "observer_correct"},
}


class _Timed:
    """Delegates to ``inner``; the methods in ``labels`` are timed (args kept if asked)."""

    def __init__(self, inner, rec: _Recorder, labels: dict) -> None:
        self._inner, self._rec, self._labels = inner, rec, labels

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        label = self._labels.get(name)
        if label is None:
            return attr
        rec = self._rec
        ns = rec.ns.setdefault(label, [])
        kept = rec.args.setdefault(label, []) if label in _KEEP_ARGS else None

        def timed(*args):
            if kept is not None:
                kept.append(args)
            t0 = _clock()
            try:
                return attr(*args)
            finally:
                ns.append(_clock() - t0)

        return timed


@contextmanager
def _instrumented_sim():
    """Swap the sim loop's factories (those of ``_WRAPPED`` it has) for timing wrappers."""
    from slungload_tools import sim

    if not hasattr(sim, "make_controller"):
        raise RuntimeError("bench: slungload_tools.sim no longer defines make_controller; "
                           "expected it (update slungload_tools/bench.py)")
    rec = _Recorder()
    orig = {n: getattr(sim, n) for n in _WRAPPED if hasattr(sim, n)}

    def wrapped(name):
        def factory(*args, **kwargs):
            if name == "StateEstimator":
                rec.estimator_kwargs = dict(kwargs)
            return _Timed(orig[name](*args, **kwargs), rec, _WRAPPED[name])
        return factory

    for n in orig:
        setattr(sim, n, wrapped(n))
    try:
        yield rec
    finally:
        for n, v in orig.items():
            setattr(sim, n, v)


def record_flight(duration_s: float = 60.0) -> FlightRecording:
    """Fly the paper-lab Lissajous for ``duration_s`` [s] (at least ``2 * blend_time``, the
    shortest valid flight) and keep every controller and estimator input."""
    from slungload_tools.sim import run_sim

    cfg = bench_config(max(duration_s, 2.0 * bench_config().trajectory.blend_time))
    with _instrumented_sim() as rec:
        res = run_sim(cfg, controller="slungload", profile=PROFILE)
    steps = tuple(rec.args.get("controller", ()))
    if not steps:
        raise RuntimeError("bench: the flight made no controller.update calls through "
                           "sim.make_controller; expected at least one (was sim.py restructured?)")
    frames, kwargs, source = tuple(a[0] for a in rec.args.get("estimator", ())), rec.estimator_kwargs, "estimator"
    if not frames and rec.args.get("observer_correct"):  # prediction on: the observer had the frames
        from companion.estimation.types import MocapFrame

        frames, source = tuple(MocapFrame(*a[:4]) for a in rec.args["observer_correct"]), "observer"
        c, imp = cfg.estimation, cfg.impairments
        kwargs = dict(cable_length=cfg.cable.length, vel_filter=c.vel_filter, lowpass_cutoff_hz=c.lowpass_cutoff_hz,
                      accel_sigma=c.accel_sigma, pos_sigma=max(imp.mocap_pos_noise, 1e-4))  # as sim.py builds it
    return FlightRecording(cfg=cfg, steps=steps, frames=frames, frames_from=source if frames else "none",
                           estimator_kwargs=kwargs, inflight_ns={k: tuple(v) for k, v in rec.ns.items()},
                           exit=res.exit, flown_s=float(res.metrics["duration_s"]))


def _controller(cfg: Config, kind: str, law: str):
    """``sim.make_controller`` for ``kind`` with the attitude law ``law`` ("rate" | "torque")."""
    from slungload_tools.sim import make_controller

    return make_controller(replace(cfg, sim=replace(cfg.sim, control_law=law)), kind)


def _per_call_ns(fn, args_seq) -> list[int]:
    """``fn(*args)`` for each args, timed one call at a time [ns]."""
    ns: list[int] = []
    append = ns.append
    for args in args_seq:
        t0 = _clock()
        fn(*args)
        append(_clock() - t0)
    return ns


def _replayed_ns(obj, fn, items: tuple, n: int) -> tuple[list[int], int]:
    """``n`` timed calls over ``items`` in order, ``obj.reset()`` before each further pass."""
    ns: list[int] = []
    passes = 0
    while len(ns) < n:
        if passes:
            obj.reset()
        ns += _per_call_ns(fn, items[: n - len(ns)])
        passes += 1
    return ns, passes


def time_controller(n: int = 6000, *, recording: FlightRecording | None = None,
                    kind: str = "slungload", law: str = "rate", warmup: int = 100,
                    gc_off: bool = False) -> dict:
    """Per-call ``update`` time [us] over ``n`` recorded flight steps (see module docstring);
    without ``recording`` a flight long enough is recorded first. ``gc_off`` pauses the cyclic
    GC (how much of the tail is collection). ``percentiles_us`` + ``recorded_steps``, ``passes``."""
    if n < 1:
        raise ValueError(f"time_controller: n must be >= 1, got {n}")
    if recording is None:
        cfg = bench_config()
        rate = cfg.impairments.mocap_rate if cfg.sim.mocap_triggered else cfg.sim.control_rate
        recording = record_flight(min(60.0, n / rate + 1.0))
    # the slung-load law's steps carry the external forces and the drag model; the baseline has none
    steps = recording.steps if kind == "slungload" else tuple(a[:3] for a in recording.steps)
    warm = _controller(recording.cfg, kind, law)
    _per_call_ns(warm.update, steps[:warmup])
    ctrl = _controller(recording.cfg, kind, law)
    was_enabled = gc.isenabled()
    if gc_off:
        gc.disable()
    try:
        ns, passes = _replayed_ns(ctrl, ctrl.update, steps, n)
    finally:
        if was_enabled:
            gc.enable()
    return {**percentiles_us(ns), "recorded_steps": len(recording.steps), "passes": passes}


def time_estimator(recording: FlightRecording | None = None, n: int | None = None) -> dict:
    """Per-call ``StateEstimator.update`` [us] on the flight's frames (or synthetic ones); ``n``
    (default: all frames) beyond the frames replays them, reset first. Rejections are timed too."""
    from companion.estimation.estimator import StateEstimator
    from companion.estimation.types import BadSampleError

    if recording is not None and recording.frames:
        frames: Sequence[MocapFrame] = recording.frames
        kwargs = recording.estimator_kwargs
    else:
        from companion.estimation.benchmark import lissajous_stream

        frames, _ = lissajous_stream(duration_s=(n or 6000) / 100.0)
        kwargs = {"cable_length": 1.0}
    est = StateEstimator(**kwargs)

    def update(frame):
        try:
            est.update(frame)
        except BadSampleError:
            pass

    ns, _ = _replayed_ns(est, update, tuple((f,) for f in frames), len(frames) if n is None else n)
    return percentiles_us(ns)


def time_trajectory(n: int = 6000, cfg: Config | None = None) -> dict:
    """Per-call ``Trajectory.sample(t)`` [us], t on a uniform grid over the flight."""
    from companion.runtime.trajectory_config import trajectory_from_config

    cfg = cfg or bench_config()
    tc = cfg.trajectory
    traj = trajectory_from_config(cfg)
    return percentiles_us(_per_call_ns(traj.sample, [(tc.duration * i / n,) for i in range(n)]))


def time_plant(n: int = 20000, *, path: str = "rates", integrator: str | None = None,
               cfg: Config | None = None) -> dict:
    """Per-call plant step [us] at 1 kHz with the paper-lab plant parameters, from hover: path
    ``"rates"`` (rate loop + motors; default rk2, the profile's) or ``"torque"`` (default rk4),
    0.3 rad/s or 1e-5 N m sinusoids at 0.5 Hz around hover thrust (the cable stays taut)."""
    from sim_bridge.from_config import plant_params
    from sim_bridge.plant.plant import Plant

    if path not in ("rates", "torque"):
        raise ValueError(f"time_plant: path must be 'rates' or 'torque', got {path!r}")
    integrator = integrator or ("rk2" if path == "rates" else "rk4")
    # free flight: open loop, the battery sag sinks the vehicle ~16 m in 20 s, so no ground plane
    # (ground contact is another code path; with it the load landed and the cable went slack)
    params = dataclasses.replace(plant_params(cfg or bench_config()), ground_z_ned=None)
    plant = Plant(params, Plant.hover_state(params, np.array([0.0, 0.0, -1.0])), integrator=integrator)
    dt = 1e-3
    f_hover = params.m_T * params.g / params.thrust_gain
    amp = 0.3 if path == "rates" else 1e-5
    cmds = [(amp * math.sin(math.pi * i * dt), amp * math.cos(math.pi * i * dt), 0.0) for i in range(n)]
    if path == "rates":
        u = params.throttle_for(f_hover)
        ns = _per_call_ns(plant.step_rates, [(dt, c, u) for c in cmds])
    else:
        ns = _per_call_ns(plant.step_torque, [(dt, f_hover, c) for c in cmds])
    if not plant.cable_taut:
        raise RuntimeError(f"time_plant: the cable went slack during the {path} benchmark; "
                           f"expected a taut hover (commands too large?)")
    return percentiles_us(ns)


def time_sim(duration_s: float = 60.0, runs: int = 3) -> dict:
    """Whole paper-lab Lissajous ``run_sim`` flights: real-time factor (flown s / wall s)
    ``median``, ``min``, ``max``, and per-run lists ``runs``, ``wall_s``, ``flown_s``, ``exits``."""
    from slungload_tools.sim import run_sim

    cfg = bench_config(duration_s)
    rtf, rtf_cpu, wall, flown, exits = [], [], [], [], []
    for _ in range(runs):
        m = run_sim(cfg, controller="slungload", profile=PROFILE).metrics
        rtf.append(float(m["realtime_factor"]))
        rtf_cpu.append(float(m["duration_s"]) / float(m["cpu_s"]) if m["cpu_s"] > 0 else math.inf)
        wall.append(float(m["wall_s"]))
        flown.append(float(m["duration_s"]))
        exits.append(str(m["exit"]))
    return {"median": statistics.median(rtf), "min": min(rtf), "max": max(rtf), "runs": rtf,
            "cpu_median": statistics.median(rtf_cpu), "cpu_runs": rtf_cpu,
            "wall_s": wall, "flown_s": flown, "exits": exits, "requested_s": float(duration_s)}


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "--no-optional-locks", *args], cwd=HERE, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def _cpu_model() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    names = [ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")]
    return names[0] if names else (platform.processor() or "unknown")


def machine_info() -> dict:
    """Where and when: platform, Python, numpy, CPU, core counts, load, UTC date, git commit."""
    commit, status = _git("rev-parse", "--short", "HEAD"), _git("status", "--porcelain")
    return {
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": commit.strip() if commit else "unknown",
        "git_changed_files": len(status.splitlines()) if status is not None else -1,
        "platform": platform.platform(), "python": platform.python_version(),
        "numpy": np.__version__, "cpu_model": _cpu_model(), "nproc": os.cpu_count() or 0,
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0,
        "loadavg": [float(v) for v in os.getloadavg()],
    }


def _flat(prefix: str, stats: dict) -> dict:
    return {**{f"{prefix}_us_{k}": float(stats[k]) for k in ("p50", "p90", "p99", "max")},
            f"{prefix}_calls": int(stats["n"])}


FULL_SIZES = {"flight_s": 60.0, "sim_runs": 5, "controller_steps": 6000, "plant_steps": 20000}
QUICK_SIZES = {"flight_s": 8.0, "sim_runs": 1, "controller_steps": 300, "plant_steps": 500}
QUICK_ENV = "COMPANION_BENCH_QUICK"  # "1": `companion bench` at QUICK_SIZES (the end-to-end test)


def bench_sizes(**given) -> dict:
    """The run's sizes: FULL_SIZES (what BENCHMARKS.md quotes), or QUICK_SIZES when the
    environment has ``COMPANION_BENCH_QUICK=1``, with any keyword given (not None) on top."""
    env = os.environ.get(QUICK_ENV, "")
    if env not in ("", "0", "1"):
        raise ValueError(f"bench: {QUICK_ENV} expected '0' or '1', got {env!r}")
    sizes = dict(QUICK_SIZES if env == "1" else FULL_SIZES)
    sizes.update({k: v for k, v in given.items() if v is not None})
    return sizes


def run_bench(progress: bool = False, *, flight_s: float | None = None, sim_runs: int | None = None,
              controller_steps: int | None = None, plant_steps: int | None = None) -> dict:
    """Every measurement above; progress lines to stderr if asked. Keys:
    ``<what>_us_{p50,p90,p99,max}`` [us], ``<what>_calls``, ``sim_realtime_factor`` (median;
    ``_min``, ``_max``, ``_runs``), ``bench_sizes`` and ``machine_info()``. Sizes: `bench_sizes`
    (the keywords shrink the run for tests)."""
    sizes = bench_sizes(flight_s=flight_s, sim_runs=sim_runs, controller_steps=controller_steps,
                        plant_steps=plant_steps)
    flight_s, sim_runs = float(sizes["flight_s"]), int(sizes["sim_runs"])
    controller_steps, plant_steps = int(sizes["controller_steps"]), int(sizes["plant_steps"])

    from companion.cli_common import Progress

    ticker = Progress("bench", quiet=True).start()  # the progress line on stderr, also with --json

    def say(msg: str) -> None:
        ticker.stage(msg)
        if progress:
            sys.stderr.write(f"companion bench: {msg}\n")
            sys.stderr.flush()

    wall0 = time.perf_counter()
    out = machine_info()
    out["bench_sizes"] = sizes
    say(f"{out['cpu_model']}, {out['nproc']} cores, load {out['loadavg']}, commit {out['git_commit']}")
    say(f"recording a {flight_s:g} s paper-lab Lissajous flight (controller / estimator / predictor inputs)")
    rec = record_flight(flight_s)
    out.update(record_flight_exit=rec.exit, record_flight_flown_s=rec.flown_s,
               controller_recorded_steps=len(rec.steps))
    if rec.exit != "completed":
        say(f"note: the recorded flight ended early ({rec.exit}); its steps are replayed again")
    for label, key in (("controller", "controller_step_inflight"), ("predictor", "predictor"),
                       ("observer_correct", "observer_correct_inflight"),
                       ("estimator", "estimator_update_inflight")):
        if rec.inflight_ns.get(label):
            out.update(_flat(key, percentiles_us(rec.inflight_ns[label])))
    n_ctrl = max(controller_steps, len(rec.steps))
    for label, kind, law in (("controller_step", "slungload", "rate"),
                             ("controller_torque_step", "slungload", "torque"),
                             ("controller_quad_only_step", "quad-only", rec.cfg.sim.control_law)):
        say(f"timing {kind} {law} law over {n_ctrl} recorded steps")
        out.update(_flat(label, time_controller(n_ctrl, recording=rec, kind=kind, law=law)))
    out.update(_flat("controller_step_gc_off", time_controller(n_ctrl, recording=rec, gc_off=True)))
    say("timing estimator, trajectory sample")
    out.update(_flat("estimator_update", time_estimator(rec, n=max(controller_steps, len(rec.frames)))))
    out["estimator_frames"] = f"flight ({rec.frames_from})" if rec.frames else "synthetic Lissajous"
    out.update(_flat("trajectory_sample", time_trajectory(controller_steps, rec.cfg)))
    say(f"timing plant steps ({plant_steps} x step_rates rk2, {plant_steps} x step_torque rk4)")
    out.update(_flat("plant_step", time_plant(plant_steps, path="rates", integrator="rk2", cfg=rec.cfg)))
    out.update(_flat("plant_step_torque_rk4", time_plant(plant_steps, path="torque", integrator="rk4",
                                                         cfg=rec.cfg)))
    say(f"{sim_runs} x {flight_s:g} s paper-lab Lissajous flights for the real-time factor")
    sim = time_sim(flight_s, runs=sim_runs)
    out["sim_realtime_factor"] = sim["median"]
    for k, key in (("min", "realtime_factor_min"), ("max", "realtime_factor_max"), ("runs", "realtime_factor_runs"),
                   ("wall_s", "wall_s_runs"), ("flown_s", "flown_s_runs"), ("exits", "exit_runs"),
                   ("requested_s", "requested_s"), ("cpu_median", "realtime_factor_cpu"),
                   ("cpu_runs", "realtime_factor_cpu_runs")):
        out[f"sim_{key}"] = sim[k]
    out["loadavg_end"] = [float(v) for v in os.getloadavg()]
    out["bench_wall_s"] = time.perf_counter() - wall0
    ticker.stop()
    say(f"done in {out['bench_wall_s']:.1f} s")
    return out
