"""`beaconbot view FILE.rrd`: open a recording (e.g. an episode's episode.rrd) in the rerun
viewer. The viewer is the `rerun` executable installed with rerun-sdk; it needs a display
(on a headless machine, copy the file and open it elsewhere, or use `--web`)."""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from beaconbot.errors import BeaconbotError


class ViewError(BeaconbotError):
    pass


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("view", help="open a .rrd recording in the rerun viewer",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot view out/gates/episode.rrd")
    p.add_argument("file", type=Path, help="recording (.rrd)")
    p.add_argument("--web", action="store_true",
                   help="serve the web viewer instead of opening a native window")
    p.add_argument("--print-command", action="store_true",
                   help="check the file and print the viewer command instead of running it")
    return p


def run(args) -> int:
    from beaconbot.io.recording import (
        RecordingFileError,
        check_recording,
        viewer_command,
    )

    try:
        check_recording(args.file)
    except RecordingFileError as err:
        raise ViewError(str(err)) from None
    cmd = viewer_command(args.file)
    if args.web:
        cmd.insert(-1, "--web-viewer")
    if args.print_command:
        print(" ".join(cmd))
        return 0
    try:
        return subprocess.call(cmd)
    except OSError as err:
        raise ViewError(f"cannot start the rerun viewer {cmd[0]}: {err.strerror}") from None
