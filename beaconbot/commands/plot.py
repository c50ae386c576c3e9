"""`beaconbot plot RUN_DIR --out DIR`: the PNG figures of a finished run (a folder that
`beaconbot run` wrote), into DIR:

  map.png         top-down map: the path (coloured by time), the hull, the beacons
                  (numbered; lit, touched), the events, each filter's last estimate
                  with its 95 % ellipse (clipped to the arena, "unbounded" beyond)
  signals.png     v, omega, motor voltages and currents against time, events marked
  estimation.png  each filter's estimation error per beacon with the CRLB (if the run
                  recorded estimates)
  frame.png       a frame of the run's episode.mp4 at --frame-time (if it has a video)

The beacons and the CRLB are read from the run's episode.rrd; without it they are left
out and a line says so."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from beaconbot.errors import BeaconbotError


class PlotError(BeaconbotError):
    pass


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("plot", help="PNG figures of a finished run (map, signals, estimation)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot plot out/gates --out out/gates/figures")
    p.add_argument("run_dir", type=Path, help="a folder beaconbot run wrote")
    p.add_argument("--out", type=Path, required=True, help="folder for the PNG files")
    p.add_argument("--dpi", type=int, default=100, help="resolution (default 100: 1000 x 660 px)")
    p.add_argument("--frame-time", type=float, default=None,
                   help="simulated time (s) of frame.png (default: a third of the run)")
    return p


def run(args) -> int:
    from beaconbot.io.files import OutputFolder
    from beaconbot.io.run_files import RunData

    if not 20 <= args.dpi <= 600:
        raise PlotError(f"--dpi: between 20 and 600, got {args.dpi}")
    if args.frame_time is not None and args.frame_time < 0:
        raise PlotError(f"--frame-time: must be >= 0, got {args.frame_time}")
    data = RunData.load(args.run_dir)
    OutputFolder(args.out).check()
    from beaconbot.io.figures import plot_run
    paths = plot_run(data, args.out, dpi=args.dpi, video=args.run_dir / "episode.mp4",
                     frame_time=args.frame_time)
    for note in data.notes:
        print(f"beaconbot: plot: {note}", file=sys.stderr)
    if not args.quiet:
        for p in paths:
            print(p)
    return 0
