"""What every ``companion`` command shares: the config layering of the command line, the
process exit code of a flight, and the one-line messages on stderr."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slungload_core.config import load_config, profile_path, trajectory_path


def say(msg: str) -> None:
    print(f"companion: {msg}", file=sys.stderr, flush=True)


def exit_code(exit_reason: str, code: int) -> int:
    """The process exit code of a flight: 0 only for ``completed`` (DESIGN.md §9), else the
    flight's own non-zero code (1 when it has none)."""
    return 0 if exit_reason == "completed" else (code or 1)


def config_paths(args: argparse.Namespace) -> list[Path]:
    """profile → trajectory preset → --config files (in order), over configs/default.toml."""
    paths: list[Path] = []
    if getattr(args, "profile", None):
        paths.append(profile_path(args.profile))
    if getattr(args, "trajectory", None):
        paths.append(trajectory_path(args.trajectory))
    paths.extend(Path(p) for p in args.config)
    return paths


def flight_config(args: argparse.Namespace, *, trajectory: str | None = None, duration: float | None = None):
    """The config of a flight command: a trajectory preset first, then the command's layers."""
    paths = config_paths(args)
    if trajectory:
        paths.insert(0, trajectory_path(trajectory))
    over = {"trajectory": {"duration": duration}} if duration is not None else {}
    return load_config(paths, over)
