"""`companion` command line: argument parsing only.  The flight commands (companion.cli_flight)
run companion.runtime; the closed-loop tools' commands (companion.cli_tools) load
slungload_tools only when they run.

No traceback escapes: a config error is one line and exit 2, Ctrl-C outside a flight 130, any
other exception one line plus a crash report file, exit 70 (slungload_core.crash, whose
docstring has the table of exit codes)."""

from __future__ import annotations

import argparse
import sys

from companion import cli_flight, cli_goto, cli_tools
from companion.mocap_bridge import cli as mocap_bridge_cli
from slungload_core.config import ConfigError
from slungload_core.crash import run_main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="companion", description="Slung-load flight-control companion.")
    sub = p.add_subparsers(dest="cmd", required=True)
    cli_flight.add_commands(sub)
    cli_tools.add_commands(sub)
    mocap_bridge_cli.add_commands(sub)
    cli_goto.add_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)  # (argparse: a bad argument is its usage line and exit 2)

    def command() -> int:
        try:
            return args.func(args)
        except ConfigError as exc:
            print(f"companion: config error: {exc}", file=sys.stderr)
            return 2

    # the report goes to the command's --out folder (given or its default), else the state dir
    return run_main("companion", command, argv, out_dir=getattr(args, "out", None))


if __name__ == "__main__":
    sys.exit(main())
