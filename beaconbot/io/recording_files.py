"""Checking and opening recording files (`.rrd`): which entities a recording holds, whether
a path is a readable rerun recording, and the command that opens the viewer on it.

Used by `beaconbot view` and by the tests; rerun's reader is imported only when called.
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path


def read_entities(path) -> dict:
    """{entity_path: set of timeline names} of a recording (static-only entities map to an
    empty set), read with rerun's own reader. For tests and checks."""
    from rerun.chunk import RrdReader
    out: dict[str, set] = defaultdict(set)
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path].update(chunk.timeline_names)
    return dict(out)


class RecordingFileError(Exception):
    """A path that is not a readable rerun recording (wrapped by the command line)."""


def check_recording(path) -> int:
    """Number of recording stores in the .rrd at `path`; raises RecordingFileError if the
    file is missing or rerun cannot read it as a recording."""
    from rerun.chunk import RrdReader
    path = Path(path)
    if not path.is_file():
        raise RecordingFileError(f"{path}: no such file")
    try:
        n = len(RrdReader(path).recordings())
    except Exception as err:   # rerun raises plain exceptions for unreadable files
        raise RecordingFileError(f"{path}: not a rerun recording "
                                 f"({' '.join(str(err).split())[:120]})") from None
    if n == 0:
        raise RecordingFileError(f"{path}: holds no recording")
    return n


def viewer_command(path) -> list[str]:
    """The command that opens the rerun viewer (of the installed rerun-sdk's version) on
    `path`: the `rerun` executable next to this Python if there is one, else
    `python -m rerun`."""
    import shutil
    import sys
    exe = Path(sys.executable).with_name("rerun")
    if exe.is_file() and os.access(exe, os.X_OK):
        return [str(exe), str(path)]
    found = shutil.which("rerun")
    return [found, str(path)] if found else [sys.executable, "-m", "rerun", str(path)]


