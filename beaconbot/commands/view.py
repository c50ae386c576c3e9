"""`beaconbot view FILE.rrd`: open a recording (e.g. an episode's episode.rrd) in the rerun
viewer, the `rerun` executable installed with rerun-sdk. On a machine without a display
(no DISPLAY or WAYLAND_DISPLAY on Linux) it serves the web viewer instead, says so and
prints the address to open in a browser (Ctrl-C stops it); `--web` asks for that
anywhere."""

from __future__ import annotations

import argparse
import subprocess
import sys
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
    from beaconbot.io.rerun_stream import WEB_PORT, has_display, web_address

    cmd = viewer_command(args.file)
    web = args.web or not has_display()
    if web:
        cmd[-1:-1] = ["--web-viewer", "--web-viewer-port", str(WEB_PORT)]
    if web and not args.web:
        print(f"beaconbot: no display here: serving the web viewer instead; open "
              f"{web_address(WEB_PORT)} in a browser (Ctrl-C stops)", file=sys.stderr,
              flush=True)
    if args.print_command:
        print(" ".join(cmd))
        return 0
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 0
    except OSError as err:
        raise ViewError(f"cannot start the rerun viewer {cmd[0]}: {err.strerror}") from None

