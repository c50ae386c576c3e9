"""`beaconbot bench [--out DIR] [--quick]`: the performance benchmark. Every figure is a
ratio of a reference measured in the same run (bare physics, real time, bare Batch
stepping, the performance targets); writes DIR/bench.json and prints a table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from beaconbot.errors import BeaconbotError


class BenchError(BeaconbotError):
    pass


def add_parser(sub) -> argparse.ArgumentParser:
    from beaconbot.studies.bench import SECTIONS

    p = sub.add_parser("bench", help="performance benchmark (writes bench.json)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot bench --out out/bench")
    p.add_argument("--out", type=Path, default=Path("out/bench"),
                   help="output folder (default out/bench)")
    p.add_argument("--quick", action="store_true",
                   help="small sizes (seconds): for tests and development")
    p.add_argument("--only", default=None,
                   help="comma-separated sections to run, of: " + ", ".join(SECTIONS))
    return p


def run(args) -> int:
    from beaconbot.studies.bench import SECTIONS, run_bench, table

    if args.out.exists() and not args.out.is_dir():
        raise BenchError(f"--out {args.out}: exists and is not a folder")
    sections = None
    if args.only:
        sections = [s.strip() for s in args.only.split(",") if s.strip()]
        bad = [s for s in sections if s not in SECTIONS]
        if bad:
            raise BenchError(f"--only: unknown section {bad[0]!r}; known: {', '.join(SECTIONS)}")
    log = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    from beaconbot.cli import main as command
    doc = run_bench(args.out, quick=args.quick, sections=sections, log=log, command=command)
    if not args.quiet:
        print(table(doc))
        print(f"wrote {args.out / 'bench.json'} ({doc['total_wall_s']:.0f} s)")
    failed = [n for n, s in doc["sections"].items() if "error" in s]
    return 1 if failed else 0
