"""episode.rrd written by a worker process beside the run.

Encoding a block of control steps into rerun's columns (poses, trail, signals, rays,
estimates and their ellipses) is numpy and Python work that a file-only recording need not
do in the run's process: on a machine with a second core, `io.outputs.EpisodeWriter`
hands the `RecordingWriter` calls (`block`, `tracks`, `finish`, with the very arrays it
would pass) to this worker (`beaconbot.workers`), which owns the rerun stream and the
file -- written under a temporary name (the run's choice) and renamed into place when the
run closes it without an error, removed otherwise (an abort, even of a worker that died,
or the run's end without a close). The content is that of a recording written in the run
(tests/test_streaming.py compares it with one written from the finished record). A live
viewer (`run --live`) stays in the run's process, which also paces it.
"""

from __future__ import annotations

import contextlib
import os
import sys
from multiprocessing.connection import Connection

from beaconbot import workers
from beaconbot.io.files import unique_temp


class RecordingAside(workers.Worker):
    """A `RecordingWriter` of episode.rrd at `path` in a worker process (see the module
    docstring): spec = the recording's id ("rid"), arena box ("box"), "anonymous",
    "name", "scenario" and the writer's keywords ("options", `recording.writer_options`).
    OSError from the constructor: no worker, record in the run."""

    label = "the recording's writer process"

    def __init__(self, path, spec: dict):
        super().__init__("beaconbot.io.recording_worker")
        # named here, so that an abort removes it whatever became of the worker
        self._tmp = unique_temp(path)
        self.send(("open", (str(path), str(self._tmp), spec)))

    def block(self, *args) -> None:
        self.send(("block", args))

    def tracks(self, samples) -> None:
        self.send(("tracks", samples))

    def finish(self, *args) -> None:
        self.send(("finish", args))

    def close(self) -> None:
        """The recording flushed, closed and renamed into place (RuntimeError: the worker
        failed, with its traceback); the worker stopped."""
        self.last(("done", None))

    def abort(self) -> None:
        """The run failed: the worker removes its temporary file and ends."""
        with contextlib.suppress(OSError):
            self._conn.send(("abort", None))
        self.stop()
        self._tmp.unlink(missing_ok=True)


class _Aborted(Exception):
    """The run told its recording worker to give up (its temporary file is removed)."""


def serve(conn: Connection) -> None:
    """The worker's loop: open the stream, take the writer's calls, close or abort."""
    from beaconbot.io.recording import RecordingWriter
    from beaconbot.io.recording_blueprint import episode_blueprint
    from beaconbot.io.rerun_stream import recording_file

    stack = contextlib.ExitStack()
    writer = []

    def handle(what: str, value) -> bool:
        if what == "open":
            path, tmp, spec = value
            rs = stack.enter_context(recording_file(
                path, "beaconbot", spec["rid"],
                episode_blueprint(spec["box"], anonymous=spec["anonymous"]), tmp=tmp))
            rs.send_recording_name(spec["name"])
            writer.append(RecordingWriter(rs, spec["scenario"], **spec["options"]))
        elif what == "block":
            writer[0].block(*value)
        elif what == "tracks":
            writer[0].tracks(value)
        elif what == "finish":
            writer[0].finish(*value)
        elif what == "done":
            stack.close()                       # flushed, renamed into place
            conn.send(("closed", None))
        else:
            return False
        return True

    try:
        workers.serve(conn, handle)
    finally:          # anything but "done" before: the temporary file is removed
        stack.__exit__(_Aborted, _Aborted(), None)


if __name__ == "__main__":
    serve(Connection(int(sys.argv[1])))
    os._exit(0)
