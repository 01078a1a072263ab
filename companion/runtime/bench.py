"""`companion bench`: the measurements behind the issue's timing claims (a benchmark, not a test).

What is timed, on this machine, with ``time.perf_counter_ns`` around each single call:
  * controller steps: the ``ControlState``/``RefJet``/dt inputs a real flight fed to
    ``SlungLoadController.update`` are recorded (a paper-lab Lissajous ``run_sim`` flight:
    defaults + configs/sim/paper-lab.toml + configs/trajectory/lissajous.toml), then replayed,
    in order, through fresh controllers: the rate law (the flown one), the torque law (8) and
    the quad-only baseline. The torque law and the baseline see the rate-law flight's states;
    their arithmetic does not depend on who flew them. If the flight recorded fewer steps than
    asked for, the recording is replayed again (controller reset at each pass).
  * the same flight, timed in place: controller, estimator and ``Predictor.predict`` calls as
    they happened inside the loop (caches shared with the plant; closer to deployment).
  * estimator: the flight's ``MocapFrame`` stream replayed through a fresh ``StateEstimator``
    built with the flight's arguments (synthetic Lissajous frames if the flight had none).
  * plant: ``Plant.step_rates`` (paper-lab impairments, rk2) and ``Plant.step_torque`` (rk4)
    at 1 kHz from hover, with a small sinusoidal rate / torque command.
  * trajectory: ``sample(t)`` of the paper-lab Lissajous at 100 Hz over its duration.
  * real-time factor: whole ``run_sim`` flights (60 s requested), flown duration / wall time
    as ``run_sim`` reports it; median, min, max and each run (the machines are shared).
Recording works by swapping ``make_controller``, ``StateEstimator`` and ``Predictor`` in
``companion.runtime.sim`` for timing wrappers for the duration of one flight (restored after).
Every helper returns plain floats in microseconds unless the key says otherwise.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from companion.config import Config, load_config, profile_path

REPO = Path(__file__).resolve().parents[2]
TRAJECTORY_FILE = REPO / "configs" / "trajectory" / "lissajous.toml"
PROFILE = "paper-lab"
_clock = time.perf_counter_ns


def bench_config(duration_s: float | None = None) -> Config:
    """defaults + paper-lab profile + Lissajous preset, optionally with another duration [s]."""
    overrides = {"trajectory": {"duration": float(duration_s)}} if duration_s is not None else None
    return load_config([profile_path(PROFILE), TRAJECTORY_FILE], overrides)


def percentiles_us(ns) -> dict:
    """``{"p50", "p90", "p99", "max"}`` [us] and ``"n"`` of per-call times given in [ns]."""
    arr = np.asarray(ns, dtype=float) / 1000.0
    if arr.size == 0:
        raise ValueError("percentiles_us: expected at least one timing, got none")
    p50, p90, p99 = np.percentile(arr, [50.0, 90.0, 99.0]).tolist()
    return {"p50": p50, "p90": p90, "p99": p99, "max": float(arr.max()), "n": int(arr.size)}


# --------------------------------------------------------------------------- recording a flight
@dataclass(frozen=True, slots=True)
class FlightRecording:
    """Inputs and in-loop call times [ns] of one paper-lab flight; see ``record_flight``."""

    cfg: Config
    steps: tuple  # ((ControlState, RefJet, dt [s]), ...) in call order
    frames: tuple  # (MocapFrame, ...) in delivery order
    estimator_kwargs: dict
    inflight_ns: dict  # label -> (ns per call, ...): controller, estimator, predictor, ...
    exit: str
    flown_s: float


@dataclass
class _Recorder:
    steps: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    estimator_kwargs: dict = field(default_factory=dict)
    ns: dict = field(default_factory=dict)  # label -> [ns per call]

    def timed(self, label: str, fn, *args):
        t0 = _clock()
        try:
            return fn(*args)
        finally:
            self.ns.setdefault(label, []).append(_clock() - t0)


class _Wrapper:
    """Delegates everything to ``inner``; subclasses time some methods."""

    def __init__(self, inner, rec: _Recorder) -> None:
        self._inner, self._rec = inner, rec

    def __getattr__(self, name):
        return getattr(self._inner, name)


class _TimedController(_Wrapper):
    def update(self, s, ref, dt):
        self._rec.steps.append((s, ref, dt))
        return self._rec.timed("controller", self._inner.update, s, ref, dt)


class _TimedEstimator(_Wrapper):
    def update(self, frame):
        self._rec.frames.append(frame)
        return self._rec.timed("estimator", self._inner.update, frame)


class _TimedPredictor(_Wrapper):
    """``runtime.predictor.Predictor`` (predict) or ``estimation.observer.ModelObserver``
    (predict, and correct on each frame): whichever the sim loop builds."""

    def predict(self, *args):
        return self._rec.timed("predictor", self._inner.predict, *args)

    def correct(self, *args):
        return self._rec.timed("observer_correct", self._inner.correct, *args)


@contextmanager
def _instrumented_sim():
    """Swap the sim loop's factories for timing wrappers; always restores them.

    ``make_controller`` must exist; ``StateEstimator`` and ``Predictor`` / ``ModelObserver``
    are wrapped when the loop has them (their timings are then reported).
    """
    from companion.runtime import sim

    if not hasattr(sim, "make_controller"):
        raise RuntimeError("bench: companion.runtime.sim no longer defines make_controller; "
                           "expected it (update companion/runtime/bench.py)")
    rec = _Recorder()
    orig = {n: getattr(sim, n) for n in ("make_controller", "StateEstimator", "Predictor",
                                         "ModelObserver") if hasattr(sim, n)}

    def make_controller(cfg, kind):
        return _TimedController(orig["make_controller"](cfg, kind), rec)

    def estimator(**kwargs):
        rec.estimator_kwargs = dict(kwargs)
        return _TimedEstimator(orig["StateEstimator"](**kwargs), rec)

    def predictor_factory(name):
        return lambda *args, **kwargs: _TimedPredictor(orig[name](*args, **kwargs), rec)

    sim.make_controller = make_controller
    if "StateEstimator" in orig:
        sim.StateEstimator = estimator
    for name in ("Predictor", "ModelObserver"):
        if name in orig:
            setattr(sim, name, predictor_factory(name))
    try:
        yield rec
    finally:
        for n, v in orig.items():
            setattr(sim, n, v)


def record_flight(duration_s: float = 60.0) -> FlightRecording:
    """Fly the paper-lab Lissajous for ``duration_s`` [s] and keep every controller input.

    The duration is raised to ``2 * trajectory.blend_time`` (the shortest valid flight) if less.
    """
    from companion.runtime.sim import run_sim

    cfg = bench_config(max(duration_s, 2.0 * bench_config().trajectory.blend_time))
    with _instrumented_sim() as rec:
        res = run_sim(cfg, controller="slungload", profile=PROFILE)
    if not rec.steps:
        raise RuntimeError("bench: the flight made no controller.update calls through "
                           "sim.make_controller; expected at least one (was sim.py restructured?)")
    return FlightRecording(
        cfg=cfg, steps=tuple(rec.steps), frames=tuple(rec.frames),
        estimator_kwargs=rec.estimator_kwargs,
        inflight_ns={k: tuple(v) for k, v in rec.ns.items()},
        exit=res.exit, flown_s=float(res.metrics["duration_s"]),
    )


# --------------------------------------------------------------------------- replayed timings
def _controller(cfg: Config, kind: str, law: str):
    from companion.control.slungload import SlungLoadController
    from companion.runtime.sim import make_controller, slungload_gains, vehicle_model

    if kind == "slungload":
        return SlungLoadController(vehicle_model(cfg), slungload_gains(cfg), law=law)
    if kind == "quad-only":
        if law != cfg.sim.control_law:
            raise ValueError(f"bench: quad-only timing uses the flight's law "
                             f"{cfg.sim.control_law!r}, got {law!r}")
        return make_controller(cfg, "quad-only")
    raise ValueError(f"bench: controller kind must be 'slungload' or 'quad-only', got {kind!r}")


def time_controller(n: int = 6000, *, recording: FlightRecording | None = None,
                    kind: str = "slungload", law: str = "rate", warmup: int = 100) -> dict:
    """Per-call ``update`` time [us] over ``n`` recorded flight steps (see module docstring).

    Without ``recording``, a flight just long enough for ``n`` steps is recorded first.
    Returns ``percentiles_us`` plus ``recorded_steps`` and ``passes`` over the recording.
    """
    if n < 1:
        raise ValueError(f"time_controller: n must be >= 1, got {n}")
    if recording is None:
        recording = record_flight(min(60.0, n / recording_rate_hz() + 1.0))
    steps = recording.steps
    warm = _controller(recording.cfg, kind, law)
    for s, ref, dt in steps[:warmup]:
        warm.update(s, ref, dt)
    ctrl = _controller(recording.cfg, kind, law)
    ns = [0] * n
    m = len(steps)
    for i in range(n):
        j = i % m
        if j == 0 and i:
            ctrl.reset()
        s, ref, dt = steps[j]
        t0 = _clock()
        ctrl.update(s, ref, dt)
        ns[i] = _clock() - t0
    return {**percentiles_us(ns), "recorded_steps": m, "passes": math.ceil(n / m)}


def recording_rate_hz() -> float:
    """Controller calls per second of the paper-lab flight (its control / mocap rate)."""
    cfg = bench_config()
    return cfg.impairments.mocap_rate if cfg.sim.mocap_triggered else cfg.sim.control_rate


def time_estimator(recording: FlightRecording | None = None, n: int | None = None) -> dict:
    """Per-call ``StateEstimator.update`` [us] on the flight's frames (or synthetic ones).

    ``n`` defaults to the number of frames; a longer ``n`` replays them again (estimator reset
    at each pass, since stamps must increase). Rejected frames are timed too.
    """
    from companion.estimation.estimator import StateEstimator
    from companion.estimation.types import BadSampleError

    if recording is not None and recording.frames:
        frames, kwargs = recording.frames, recording.estimator_kwargs
    else:
        from companion.estimation.benchmark import lissajous_stream

        frames, _ = lissajous_stream(duration_s=(n or 6000) / 100.0)
        kwargs = {"cable_length": 1.0}
    n = len(frames) if n is None else n
    est = StateEstimator(**kwargs)
    ns = [0] * n
    for i in range(n):
        j = i % len(frames)
        if j == 0 and i:
            est.reset()
        t0 = _clock()
        try:
            est.update(frames[j])
        except BadSampleError:
            pass
        ns[i] = _clock() - t0
    return percentiles_us(ns)


def time_trajectory(n: int = 6000, cfg: Config | None = None) -> dict:
    """Per-call ``Trajectory.sample(t)`` [us], t on a uniform grid over the flight."""
    from companion.trajectory import make_trajectory

    tc = (cfg or bench_config()).trajectory
    traj = make_trajectory(tc.kind, a=tc.a, b=tc.b, radius=tc.radius, omega=tc.omega,
                           altitude=tc.altitude, heading=tc.heading, duration=tc.duration,
                           blend_time=tc.blend_time)
    ts = [tc.duration * i / n for i in range(n)]
    ns = [0] * n
    for i, t in enumerate(ts):
        t0 = _clock()
        traj.sample(t)
        ns[i] = _clock() - t0
    return percentiles_us(ns)


def time_plant(n: int = 20000, *, path: str = "rates", integrator: str | None = None,
               cfg: Config | None = None) -> dict:
    """Per-call plant step [us] at 1 kHz with the paper-lab plant parameters, from hover.

    path ``"rates"`` (emulated rate loop + motors; default integrator rk2, the profile's) or
    ``"torque"`` (default rk4). Commands: 0.3 rad/s (rates) or 1e-5 N m (torque) sinusoids at
    0.5 Hz around hover thrust, so the attitude moves but the cable stays taut.
    """
    from companion.runtime.sim import plant_params
    from sim_bridge.plant.plant import Plant

    if path not in ("rates", "torque"):
        raise ValueError(f"time_plant: path must be 'rates' or 'torque', got {path!r}")
    integrator = integrator or ("rk2" if path == "rates" else "rk4")
    params = plant_params(cfg or bench_config())
    plant = Plant(params, Plant.hover_state(params, np.array([0.0, 0.0, -1.0])), integrator=integrator)
    dt = 1e-3
    f_hover = params.m_T * params.g / params.thrust_gain
    amp = 0.3 if path == "rates" else 1e-5
    cmds = [(amp * math.sin(math.pi * i * dt), amp * math.cos(math.pi * i * dt), 0.0) for i in range(n)]
    ns = [0] * n
    if path == "rates":
        u = params.throttle_for(f_hover)
        step = plant.step_rates
        for i in range(n):
            c = cmds[i]
            t0 = _clock()
            step(dt, c, u)
            ns[i] = _clock() - t0
    else:
        step = plant.step_torque
        for i in range(n):
            c = cmds[i]
            t0 = _clock()
            step(dt, f_hover, c)
            ns[i] = _clock() - t0
    if not plant.cable_taut:
        raise RuntimeError(f"time_plant: the cable went slack during the {path} benchmark; "
                           f"expected a taut hover (commands too large?)")
    return percentiles_us(ns)


def time_sim(duration_s: float = 60.0, runs: int = 3) -> dict:
    """Whole paper-lab Lissajous ``run_sim`` flights: real-time factor per run and summary.

    Returns ``median``, ``min``, ``max`` (flown s / wall s) and per-run lists ``runs``,
    ``wall_s``, ``flown_s``, ``exits``.
    """
    from companion.runtime.sim import run_sim

    cfg = bench_config(duration_s)
    rtf, wall, flown, exits = [], [], [], []
    for _ in range(runs):
        m = run_sim(cfg, controller="slungload", profile=PROFILE).metrics
        rtf.append(float(m["realtime_factor"]))
        wall.append(float(m["wall_s"]))
        flown.append(float(m["duration_s"]))
        exits.append(str(m["exit"]))
    return {"median": statistics.median(rtf), "min": min(rtf), "max": max(rtf), "runs": rtf,
            "wall_s": wall, "flown_s": flown, "exits": exits, "requested_s": float(duration_s)}


# --------------------------------------------------------------------------- machine and report
def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "--no-optional-locks", *args], cwd=REPO, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    """Where and when: platform, Python, numpy, CPU, core counts, load, UTC date, git commit."""
    commit = _git("rev-parse", "--short", "HEAD")
    status = _git("status", "--porcelain")
    return {
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": commit.strip() if commit else "unknown",
        "git_changed_files": len(status.splitlines()) if status is not None else -1,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpu_model": _cpu_model(),
        "nproc": os.cpu_count() or 0,
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0,
        "loadavg": [float(v) for v in os.getloadavg()],
    }


def _flat(prefix: str, stats: dict) -> dict:
    out = {f"{prefix}_us_{k}": float(stats[k]) for k in ("p50", "p90", "p99", "max")}
    out[f"{prefix}_calls"] = int(stats["n"])
    return out


def run_bench(progress: bool = False) -> dict:
    """Every measurement above on this machine (~30-60 s); progress lines to stderr if asked."""

    def say(msg: str) -> None:
        if progress:
            sys.stderr.write(f"companion bench: {msg}\n")
            sys.stderr.flush()

    wall0 = time.perf_counter()
    out = machine_info()
    say(f"{out['cpu_model']}, {out['nproc']} cores, load {out['loadavg']}, commit {out['git_commit']}")
    say("recording a 60 s paper-lab Lissajous flight (controller / estimator / predictor inputs)")
    rec = record_flight(60.0)
    out.update(record_flight_exit=rec.exit, record_flight_flown_s=rec.flown_s,
               controller_recorded_steps=len(rec.steps))
    if rec.exit != "completed":
        say(f"note: the recorded flight ended early ({rec.exit}); its steps are replayed again")
    for label, key in (("controller", "controller_step_inflight"), ("predictor", "predictor"),
                       ("observer_correct", "observer_correct_inflight"),
                       ("estimator", "estimator_update_inflight")):
        if rec.inflight_ns.get(label):
            out.update(_flat(key, percentiles_us(rec.inflight_ns[label])))
    n_ctrl = max(6000, len(rec.steps))
    for label, kind, law in (("controller_step", "slungload", "rate"),
                             ("controller_torque_step", "slungload", "torque"),
                             ("controller_quad_only_step", "quad-only", rec.cfg.sim.control_law)):
        say(f"timing {kind} {law} law over {n_ctrl} recorded steps")
        out.update(_flat(label, time_controller(n_ctrl, recording=rec, kind=kind, law=law)))
    say("timing estimator, trajectory sample")
    out.update(_flat("estimator_update", time_estimator(rec, n=max(6000, len(rec.frames)))))
    out.update(_flat("trajectory_sample", time_trajectory(6000, rec.cfg)))
    say("timing plant steps (20000 x step_rates rk2, 20000 x step_torque rk4)")
    out.update(_flat("plant_step", time_plant(20000, path="rates", integrator="rk2", cfg=rec.cfg)))
    out.update(_flat("plant_step_torque_rk4", time_plant(20000, path="torque", integrator="rk4",
                                                         cfg=rec.cfg)))
    say("3 x 60 s paper-lab Lissajous flights for the real-time factor")
    sim = time_sim(60.0, runs=3)
    out.update(sim_realtime_factor=sim["median"], sim_realtime_factor_min=sim["min"],
               sim_realtime_factor_max=sim["max"], sim_realtime_factor_runs=sim["runs"],
               sim_wall_s_runs=sim["wall_s"], sim_flown_s_runs=sim["flown_s"],
               sim_exit_runs=sim["exits"], sim_requested_s=sim["requested_s"])
    out["loadavg_end"] = [float(v) for v in os.getloadavg()]
    out["bench_wall_s"] = time.perf_counter() - wall0
    say(f"done in {out['bench_wall_s']:.1f} s")
    return out
