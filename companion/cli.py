"""`companion` command line: argument parsing only.  The flight commands (companion.cli_flight)
run companion.runtime; the closed-loop tools' commands (companion.cli_tools) load
slungload_tools only when they run."""

from __future__ import annotations

import argparse
import sys

from companion import cli_flight, cli_goto, cli_tools
from companion.mocap_bridge import cli as mocap_bridge_cli
from slungload_core.config import ConfigError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="companion", description="Slung-load flight-control companion.")
    sub = p.add_subparsers(dest="cmd", required=True)
    cli_flight.add_commands(sub)
    cli_tools.add_commands(sub)
    mocap_bridge_cli.add_commands(sub)
    cli_goto.add_commands(sub)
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
