"""`sim-bridge` console script: argument parsing only.

Subcommands:
    run   start the SITL plant bridge (MAVLink vehicle endpoint + mocap publisher). Not yet
          available: it arrives with issue #3; for now it explains that and exits with 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

EXIT_NOT_IMPLEMENTED = 2


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sim-bridge",
        description="Simulated slung-load quadrotor (plant + emulated autopilot) for SITL.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    sub.add_parser("run", help="run the SITL bridge (arrives with issue #3)",
                   description="Run the SITL bridge: plant, emulated autopilot, MAVLink "
                               "endpoint and mocap publisher (arrives with issue #3).")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse argv (default sys.argv[1:]) and run the subcommand; return the exit status."""
    args = _build_parser().parse_args(argv)
    if args.command == "run":
        sys.stderr.write("sim-bridge run: the SITL bridge (MAVLink vehicle endpoint and mocap "
                         "publisher) arrives with issue #3; not available in this build. "
                         "For an in-process simulated flight use `companion sim`.\n")
        return EXIT_NOT_IMPLEMENTED
    return EXIT_NOT_IMPLEMENTED  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
