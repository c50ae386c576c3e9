"""trajectory.csv formatted and written in a worker process beside the run.

Every control step adds a row of trajectory.csv, and each of its numbers is written as
`repr(float)`, the shortest string that reads back to it: a big-number digit search per
number that costs `beaconbot run` about as much as the rest of its outputs together (on
`fig6-spin`, 10 of the 14 million instructions a simulated second that the outputs add to
the run's process, callgrind). On a machine with a second core `io.outputs.EpisodeWriter`
therefore hands each block of rows, as their raw float64 bytes, to this worker
(`beaconbot.workers`), which formats them with the same %-format and writes them to the
file's own descriptor, shared with the run: the run's temporary file, which the run
flushes, syncs and renames into place only once the worker has written every block and
said so. The bytes are those of formatting in the run (tests/test_streaming.py); the
worker needs neither numpy nor the rest of beaconbot, so it starts in a tenth of a second.
"""

from __future__ import annotations

import os
import sys
from multiprocessing.connection import Connection

from beaconbot import workers


class TrajectoryWorker(workers.Worker):
    """Rows of one CSV (`fmt`: one row's %-format, every field a float) written by a worker
    into the open text file `fh` (its header already written by the caller, who writes
    nothing more). `write` a block, `close` at the end (every row on disk before it
    returns, or the worker's error raised), `abort` on an error. OSError from the
    constructor: no worker, format in the run."""

    label = "trajectory.csv's writer process"

    def __init__(self, fh, fmt: str):
        fh.flush()                      # the header first, through the shared descriptor
        self.width = fmt.count("%")
        super().__init__("beaconbot.io.trajectory_worker", fh.fileno())
        self.send(("open", fmt))
        self.rows = 0

    def write(self, rows) -> None:
        """A block of rows, (n, width) float64 (any numpy array of that shape)."""
        import numpy as np      # here, not above: the worker imports this module without it

        a = np.ascontiguousarray(rows, dtype=float)
        if a.size:
            if a.ndim != 2 or a.shape[1] != self.width:
                raise ValueError(f"rows of {self.width} numbers expected, got {a.shape}")
            self.send(("rows", a.tobytes()))
            self.rows += len(a)

    def close(self) -> None:
        """Wait until the worker has written every row sent (RuntimeError: it failed, or
        wrote another number of rows), then stop it."""
        n = self.last(("flush", None))
        if n != self.rows:
            raise RuntimeError(f"{self.label} wrote {n} rows of {self.rows}")

    def abort(self) -> None:
        """Stop the worker now (the run failed: its file is removed anyway)."""
        self._proc.kill()
        self.stop()


def serve(conn: Connection, fd: int) -> None:
    """The worker's loop: rows in, formatted text out to fd, until closed."""
    out = os.fdopen(fd, "w", encoding="utf-8", newline="\n", buffering=1 << 20)
    fmt, width, rows = "", 1, 0

    def handle(what: str, value) -> bool:
        nonlocal fmt, width, rows
        if what == "open":
            fmt, width = value, value.count("%")
        elif what == "rows":
            # the float64 bytes as Python floats, formatted as `estimate_csv.format_block`
            # formats an array's rows: the same numbers, the same text
            vals = memoryview(value).cast("d").tolist()
            n = len(vals) // width
            out.write((fmt * n) % tuple(vals))
            rows += n
        elif what == "flush":
            out.flush()
            conn.send(("flushed", rows))
        else:
            return False
        return True

    try:
        workers.serve(conn, handle)
    finally:
        out.close()


if __name__ == "__main__":
    serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
    os._exit(0)
