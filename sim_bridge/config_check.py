"""The ``[bridge]`` section against the emulated autopilot: ``bridge.params`` against the
personality's parameter table (name, range, integer) and ``bridge.telemetry_rates`` against the
emulated streams.

The shared loader (slungload_core.config) checks the section's shape; these tables live with
the emulated autopilot, so the check runs where the simulator is built (``bridge_options``,
``companion sitl``).  Errors name the file of the layer that set the entry, or that changed the
personality after it, like the loader's own."""

from __future__ import annotations

from slungload_core.config import Config, ConfigError
from slungload_core.config_spec import _fmt, _suggest


def check_bridge(cfg: Config) -> None:
    """Raise ConfigError for the first unknown or out-of-range parameter or stream of ``cfg.bridge``."""
    bridge = cfg.bridge
    if bridge.params:
        from sim_bridge.autopilot.core import param_table

        pers = bridge.personality
        defs = param_table(pers)
        for name, value in bridge.params.items():
            where = cfg.source_of("bridge", "params", name, also=("personality",)) or "<config>"
            d = defs.get(name)
            if d is None:
                raise ConfigError(
                    f"{where}: bridge.params.{name}: expected a parameter of the {pers} personality"
                    f"{_suggest(name, list(defs))} known: {', '.join(defs)}; got {name!r}")
            if not d.accepts(value):
                raise ConfigError(_fmt(where, "bridge", f"params.{name}", d.expected(), repr(value)))
    if bridge.telemetry_rates:
        from sim_bridge.autopilot.telemetry import DEFAULT_RATES, MAX_STREAM_HZ

        for name, hz in bridge.telemetry_rates.items():
            if name in DEFAULT_RATES and hz > MAX_STREAM_HZ:
                where = cfg.source_of("bridge", "telemetry_rates", name) or "<config>"
                raise ConfigError(_fmt(where, "bridge", f"telemetry_rates.{name}",
                                       f"a rate in [0, {MAX_STREAM_HZ:g}] Hz (the emulated autopilot's cap)", repr(hz)))
            if name not in DEFAULT_RATES:
                where = cfg.source_of("bridge", "telemetry_rates", name) or "<config>"
                raise ConfigError(
                    f"{where}: bridge.telemetry_rates.{name}: expected one of the emulated streams"
                    f"{_suggest(name, list(DEFAULT_RATES))} {', '.join(DEFAULT_RATES)}; got {name!r}")
