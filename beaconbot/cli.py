"""The `beaconbot` command line.

Each sub-command lives in `beaconbot.commands.<name>` with two functions:
`add_parser(subparsers)` declares its arguments and `run(args) -> int` does the work.
Bad input raises `BeaconbotError`; here it becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from beaconbot.errors import BeaconbotError

# Order is the order `beaconbot --help` lists them in.
COMMANDS = ["demo", "run", "play", "plot", "validate", "montecarlo", "layouts", "race", "view",
            "bench", "sweep"]

EPILOG = """examples:
  beaconbot demo                      the main job: reference models, validation, an episode
  beaconbot run scenarios/gates.toml --out out/gates
  beaconbot plot out/gates --out out/gates/figures
  beaconbot play scenarios/gates.toml --keyboard
  beaconbot validate --out out/validation
  beaconbot montecarlo scenarios/fig6-spin.toml --runs 500 --out out/mc
  beaconbot view out/gates/episode.rrd
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="beaconbot", description="Physics-validated simulation of a beacon-navigating "
        "two-wheel robot (Zenkevich & Nazarova, 2006) on MuJoCo.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bars or tables; errors still go to stderr")
    parser.add_argument("--version", action="version", version=f"beaconbot {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"beaconbot.commands.{name}")
        p = module.add_parser(sub)
        # -q also after the command name; SUPPRESS keeps the top-level value otherwise
        p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                       help="no progress bars or tables; errors still go to stderr")
        p.set_defaults(_run=module.run)
    return parser




def _version() -> str:
    """The installed package's version (pyproject.toml), or "unknown" from a bare tree."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("beaconbot")
    except PackageNotFoundError:
        return "unknown"


def printable(text: str) -> str:
    """One line a terminal shows as it is: control characters (newlines, carriage returns,
    escape sequences from a file's keys or names) escaped as \\xNN."""
    return "".join(c if c.isprintable() else f"\\x{ord(c):02x}" if ord(c) < 256
                   else f"\\u{ord(c):04x}" for c in text)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except BeaconbotError as err:
        print(f"beaconbot: error: {printable(err.line())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("beaconbot: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:          # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
