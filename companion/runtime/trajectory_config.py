"""Config → Trajectory, the one entry point of every caller (`companion sim|run|track|sitl`,
the benchmarks): the pure builder ``companion.trajectory.trajectory_from_settings`` plus the
one piece of I/O it needs, reading ``trajectory.csv_file`` for kind ``"csv"``.

A relative ``csv_file`` is relative to the directory of the config file that set it
(``Config.source_of("trajectory", "csv_file")``); set by ``--set``-style overrides or by a
config built in code (no file), it is relative to the working directory.
"""

from __future__ import annotations

from pathlib import Path

from companion.trajectory import Trajectory, trajectory_from_settings
from slungload_core.config import Config, ConfigError


def csv_path(cfg: Config) -> Path:
    """Where ``trajectory.csv_file`` points (module doc); ConfigError if it is empty."""
    name = cfg.trajectory.csv_file
    if not name:
        raise ConfigError("trajectory.csv_file: kind 'csv' needs a CSV file of t, x, y, z[, yaw]; got ''")
    path = Path(name).expanduser()
    source = cfg.source_of("trajectory", "csv_file")
    if not path.is_absolute() and source is not None and not source.startswith("<"):
        path = Path(source).parent / path
    return path


def trajectory_from_config(cfg: Config) -> Trajectory:
    """The load reference of ``cfg`` (any kind).  A ConfigError (a ValueError: the CLI prints
    ``companion: config error: ...`` and exits 2) naming the key on bad settings, a bad CSV or an
    unreadable ``csv_file``."""
    tc = cfg.trajectory
    text = None
    if tc.kind == "csv":
        path = csv_path(cfg)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"trajectory.csv_file: cannot read {str(path)!r}: {e.strerror or e}") from None
        except UnicodeDecodeError as e:
            raise ConfigError(f"trajectory.csv_file: {str(path)!r} is not UTF-8 text: byte "
                              f"0x{e.object[e.start]:02x} at offset {e.start}") from None
    try:
        return trajectory_from_settings(tc, text)
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(str(e)) from None
