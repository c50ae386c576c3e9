"""`beaconbot sweep SPEC [--out DIR] [--workers N] [--lanes N] [--ray ADDRESS]`:
closed-loop episodes over a grid or random sample of scenario parameters (see
beaconbot/studies/sweep.py for the SPEC format), in batches of lanes on a local process
pool or a Ray cluster; one table, DIR/sweep.csv, with the inputs of every run, and
DIR/sweep.json with the wall times. Exit status 0 when every run
achieved its task, 1 when one did not, 2 on bad input."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from beaconbot.errors import BeaconbotError
from beaconbot.studies.batched import LANES


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="parameter sweep of closed-loop episodes (sweep.csv)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot sweep scenarios/sweeps/noise.toml --out out/sweep")
    p.add_argument("spec", type=Path, help="sweep SPEC (TOML)")
    p.add_argument("--out", type=Path, default=Path("out/sweep"), help="output folder")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per CPU; 1: in this process)")
    p.add_argument("--lanes", type=int, default=None,
                   help=f"runs stepped together in one process (default {LANES}; 1: one at "
                   "a time); every run's row is the same")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run on a Ray cluster (e.g. auto or ray://host:10001); needs ray")
    return p


def run(args) -> int:
    from beaconbot.io.files import OutputFolder
    from beaconbot.studies.sweep import load_spec

    if args.workers is not None and args.workers < 1:
        raise BeaconbotError(f"--workers: must be >= 1, got {args.workers}")
    if args.lanes is not None and args.lanes < 1:
        raise BeaconbotError(f"--lanes: must be >= 1, got {args.lanes}")
    folder = OutputFolder(args.out, ("sweep.csv", "sweep.json")).check()
    spec = load_spec(args.spec)
    with folder:
        return _run(args, spec)


def _run(args, spec) -> int:
    from beaconbot.studies.sweep import run_sweep, write_sweep

    bar = None
    progress = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(spec.points), unit="run", leave=False)
        progress = bar.update
    t0 = time.perf_counter()
    try:
        results = run_sweep(spec, workers=args.workers, ray_address=args.ray, progress=progress,
                            lanes=args.lanes)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    path = write_sweep(spec, results, args.out, wall_s=wall,
                       backend=("ray" if args.ray else f"processes({args.workers or 'cpus'})")
                + f", lanes {args.lanes or LANES}")
    ok = sum(bool(r["row"].get("success")) for r in results)
    if not args.quiet:
        print(f"{len(results)} runs ({ok} succeeded) of {len(spec.names)} parameters in "
              f"{wall:.1f} s; wrote {path}")
    if ok < len(results):       # exit 1, as for `run`: some runs did not achieve the task
        print(f"beaconbot sweep: {len(results) - ok} of {len(results)} runs did not achieve "
              f"their task (see {path})", file=sys.stderr)
        return 1
    return 0
