"""A sweep spec (TOML) → the list of cases, each a config overlay flown like ``companion sim``.

    samples = 20                 # random axes drawn this many times (seeded numpy Generator)
    seeds = [0, 1]               # each case flown once per seed (sim.seed)
    rng_seed = 0                 # the Generator's seed (optional, default 0)
    timeout_s = 60.0             # per-case wall deadline [s] (optional, default 10 x duration, >= 30 s)
    [base]
    profile = "ideal"            # configs/sim/
    trajectory = "hover"         # configs/trajectory/
    config = ["my.toml"]         # overlays, in order, relative to the spec's folder
    duration = 12.0              # [s] trajectory.duration (optional)
    [axes."load.mass"]
    grid = [0.03, 0.05]          # or uniform = [lo, hi], normal = [mu, sigma],
                                 #    loguniform = [lo, hi], choice = [...]

Grid axes are crossed with each other and with the ``samples`` draws of the random axes
(all random axes drawn together per sample), then with the seeds.  A case's overlay holds
only its axis values and its seed; every case is validated through
``slungload_core.config.load_config`` before any flight, errors naming the axis."""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slungload_core.config import ConfigError, load_config, profile_path, trajectory_path

KINDS = ("grid", "uniform", "normal", "loguniform", "choice")
_TOP = {"samples", "seeds", "rng_seed", "timeout_s", "base", "axes"}
_BASE = {"profile", "trajectory", "config", "duration"}


class SpecError(ValueError):
    """A sweep spec that cannot run; the message names the file and the key."""


@dataclass(frozen=True)
class Case:
    """One flight: ``case_id``, the axis values (``{"section.key": value}``) and the seed."""

    case_id: str
    values: dict[str, Any]
    seed: int


@dataclass
class Spec:
    """A parsed spec; ``cases`` in a deterministic order (ids c00000, c00001, ...)."""

    path: Path
    profile: str | None
    trajectory: str | None
    config: list[Path]
    duration: float | None
    axes: dict[str, tuple[str, Any]]
    samples: int
    seeds: list[int]
    rng_seed: int
    timeout_s: float | None
    cases: list[Case] = field(default_factory=list)

    def base_paths(self) -> list[Path]:
        """profile → trajectory → base overlays, as ``companion sim`` layers them."""
        paths: list[Path] = []
        if self.profile:
            paths.append(profile_path(self.profile))
        if self.trajectory:
            paths.append(trajectory_path(self.trajectory))
        return paths + list(self.config)

    def overrides(self) -> dict[str, dict[str, object]]:
        """What ``companion sim --duration`` applies last."""
        return {"trajectory": {"duration": self.duration}} if self.duration is not None else {}

    def rerun_line(self, case_toml: Path) -> str:
        """The ``companion sim`` command that flies one case alone."""
        parts = ["companion sim"]
        if self.profile:
            parts.append(f"--profile {self.profile}")
        if self.trajectory:
            parts.append(f"--trajectory {self.trajectory}")
        parts += [f"--config {p}" for p in self.config] + [f"--config {case_toml}"]
        if self.duration is not None:
            parts.append(f"--duration {self.duration:g}")
        return " ".join(parts)


def _err(path: Path, key: str, msg: str) -> SpecError:
    return SpecError(f"{path}: {key}: {msg}")


def _plain(v: Any) -> Any:
    """numpy scalars → Python numbers (TOML and Parquet take those)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def load_spec(path: Path | str) -> Spec:
    """Parse and expand ``path``; raises SpecError naming the key (no config check yet)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise SpecError(f"{path}: no such sweep spec") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from exc
    for k in raw:
        if k not in _TOP:
            raise _err(path, k, f"unknown key (expected one of {', '.join(sorted(_TOP))})")
    base = raw.get("base", {})
    for k in base:
        if k not in _BASE:
            raise _err(path, f"base.{k}", f"unknown key (expected one of {', '.join(sorted(_BASE))})")
    config = base.get("config", [])
    if isinstance(config, str) or not isinstance(config, list):
        raise _err(path, "base.config", "expected a list of TOML files")
    cfg_paths = [(path.parent / c) if not Path(c).is_absolute() else Path(c) for c in config]
    duration = base.get("duration")
    if duration is not None and (not isinstance(duration, (int, float)) or duration <= 0):
        raise _err(path, "base.duration", f"expected a duration > 0 s, got {duration!r}")
    samples = raw.get("samples", 1)
    if not isinstance(samples, int) or samples < 1:
        raise _err(path, "samples", f"expected an integer >= 1, got {samples!r}")
    seeds = raw.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) for s in seeds):
        raise _err(path, "seeds", f"expected a non-empty list of integers, got {seeds!r}")
    timeout = raw.get("timeout_s")
    if timeout is not None and (not isinstance(timeout, (int, float)) or timeout <= 0):
        raise _err(path, "timeout_s", f"expected a time > 0 s, got {timeout!r}")
    axes: dict[str, tuple[str, Any]] = {}
    for name, table in raw.get("axes", {}).items():
        key = f'axes."{name}"'
        if "." not in name:
            raise _err(path, key, "expected a config key as section.key (e.g. load.mass)")
        if name == "sim.seed" or (name == "trajectory.duration" and duration is not None):
            raise _err(path, key, "set by the spec itself (seeds, base.duration)")
        if not isinstance(table, dict) or len(table) != 1 or next(iter(table)) not in KINDS:
            raise _err(path, key, f"expected exactly one of {', '.join(KINDS)}")
        kind, arg = next(iter(table.items()))
        if not isinstance(arg, list) or not arg:
            raise _err(path, f"{key}.{kind}", "expected a non-empty list")
        if kind in ("uniform", "normal", "loguniform"):
            if len(arg) != 2 or not all(isinstance(a, (int, float)) for a in arg):
                raise _err(path, f"{key}.{kind}", f"expected two numbers, got {arg!r}")
            lo, hi = float(arg[0]), float(arg[1])
            if kind == "uniform" and not lo < hi:
                raise _err(path, f"{key}.uniform", f"expected lo < hi, got {arg!r}")
            if kind == "loguniform" and not 0 < lo < hi:
                raise _err(path, f"{key}.loguniform", f"expected 0 < lo < hi, got {arg!r}")
            if kind == "normal" and not hi >= 0:
                raise _err(path, f"{key}.normal", f"expected sigma >= 0, got {arg!r}")
        axes[name] = (kind, arg)
    spec = Spec(path=path, profile=base.get("profile"), trajectory=base.get("trajectory"), config=cfg_paths,
                duration=float(duration) if duration is not None else None, axes=axes, samples=samples,
                seeds=list(seeds), rng_seed=int(raw.get("rng_seed", 0)),
                timeout_s=float(timeout) if timeout is not None else None)
    spec.cases = expand(spec)
    return spec


def expand(spec: Spec) -> list[Case]:
    """grid axes crossed × ``samples`` draws of the random axes × seeds, in that nesting."""
    rng = np.random.default_rng(spec.rng_seed)
    grid = [(k, a) for k, (kind, a) in spec.axes.items() if kind == "grid"]
    rand = [(k, kind, a) for k, (kind, a) in spec.axes.items() if kind != "grid"]
    draws: list[dict[str, Any]] = []
    n_draws = spec.samples if rand else 1
    cols: dict[str, list[Any]] = {}
    for k, kind, a in rand:  # one axis after the other: a column per axis, reproducible per seed
        if kind == "uniform":
            cols[k] = list(rng.uniform(a[0], a[1], n_draws))
        elif kind == "normal":
            cols[k] = list(rng.normal(a[0], a[1], n_draws))
        elif kind == "loguniform":
            cols[k] = list(np.exp(rng.uniform(math.log(a[0]), math.log(a[1]), n_draws)))
        else:
            cols[k] = [a[int(i)] for i in rng.integers(0, len(a), n_draws)]
    for i in range(n_draws):
        draws.append({k: _plain(cols[k][i]) for k, _, _ in rand})
    cases: list[Case] = []
    for combo in itertools.product(*(a for _, a in grid)):
        point = {k: _plain(v) for (k, _), v in zip(grid, combo, strict=True)}
        for d in draws:
            for seed in spec.seeds:
                cases.append(Case(f"c{len(cases):05d}", {**point, **d}, seed))
    return cases


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {v!r} as a TOML value")


def case_toml(case: Case) -> str:
    """The case's overlay: its axis values and ``sim.seed``, one table per section."""
    sections: dict[str, dict[str, Any]] = {}
    for name, v in case.values.items():
        section, key = name.rsplit(".", 1)
        sections.setdefault(section, {})[key] = v
    sections.setdefault("sim", {})["seed"] = case.seed
    lines = [f"# sweep case {case.case_id}"]
    for section, kv in sections.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in kv.items()]
    return "\n".join(lines) + "\n"


def write_cases(spec: Spec, cases_dir: Path) -> dict[str, float]:
    """Write ``cases_dir/<id>.toml`` for every case and validate each through load_config.

    Returns each case's flight duration [s].  Raises SpecError naming the case and its axes."""
    cases_dir.mkdir(parents=True, exist_ok=True)
    durations: dict[str, float] = {}
    for c in spec.cases:
        p = cases_dir / f"{c.case_id}.toml"
        p.write_text(case_toml(c))
        try:
            cfg = load_config([*spec.base_paths(), p], spec.overrides())
        except ConfigError as exc:
            axes = ", ".join(f"{k} = {v!r}" for k, v in c.values.items())
            raise SpecError(f"{spec.path}: case {c.case_id} ({axes}): {exc}") from exc
        durations[c.case_id] = float(cfg.trajectory.duration)
    return durations
