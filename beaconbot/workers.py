"""Worker processes beside a run: `python -m MODULE FD [FD...]` on one end of a socket
pair (multiprocessing's framed `Connection`: pickled messages), in a session of its own,
so that a Ctrl-C at the terminal reaches only the run, which then finishes its files and
stops its workers in order (a worker killed by the signal would die mid-message).

Used by the record's filter worker (`onboard.estimation.aside`) and by trajectory.csv's
writer (`io.trajectory_worker`). A worker that cannot be started raises OSError, and
its user does the work itself.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection


def spare_core() -> bool:
    """This machine has a second CPU for a worker to run on beside the run."""
    return (os.cpu_count() or 1) > 1


def start(module: str, *fds: int) -> tuple[Connection, subprocess.Popen]:
    """`python -m module CONN_FD *fds` started with the other end of a socket pair (and
    the file descriptors `fds`, inherited); returns (this end, the process)."""
    mine, theirs = socket.socketpair()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", module, str(theirs.fileno()), *map(str, fds)],
            pass_fds=(theirs.fileno(), *fds), stdin=subprocess.DEVNULL,
            start_new_session=True)
    except OSError:
        mine.close()
        raise
    finally:
        theirs.close()
    return Connection(mine.detach()), proc


def stop(conn: Connection, proc: subprocess.Popen, *, timeout: float = 10.0) -> None:
    """Tell the worker to end ("close"), close the connection and wait for it (killed
    after `timeout` s)."""
    with contextlib.suppress(OSError):
        conn.send(("close", None))
    conn.close()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class Worker:
    """A worker process of `module` (started with the descriptors `fds`) and this end of
    its connection, for a writer that sends and, at the end, asks once: `send` a message
    (RuntimeError if the worker has died), `last(request)`: the worker's answer to its
    last request, the worker then stopped (RuntimeError with the worker's traceback if it
    failed). `label` names it in those errors."""

    label = "a worker process"

    def __init__(self, module: str, *fds: int):
        self._conn, self._proc = start(module, *fds)

    def send(self, msg) -> None:
        try:
            self._conn.send(msg)
        except OSError:
            raise RuntimeError(f"{self.label} ended unexpectedly") from None

    def last(self, request):
        try:
            self.send(request)
            what, value = self._conn.recv()
        except (EOFError, OSError):
            raise RuntimeError(f"{self.label} ended unexpectedly") from None
        finally:
            self.stop()
        if what == "error":
            raise RuntimeError(f"{self.label} failed:\n{value}")
        return value

    def stop(self) -> None:
        stop(self._conn, self._proc)


def serve(conn: Connection, handle) -> None:
    """A worker's loop: each message (what, value) to `handle(what, value)`, until the run
    says "close", `handle` returns False, or the run's end closes the socket; an error is
    sent to the run as ("error", traceback), which raises it, and ends the worker. A run
    that closed its end while the worker was answering (an episode closed mid-batch)
    ends the worker quietly: nobody is left to read the answer or an error."""
    while True:
        try:
            what, value = conn.recv()
        except EOFError:
            return
        try:
            if what == "close" or handle(what, value) is False:
                return
        except (BrokenPipeError, ConnectionResetError):
            return
        except Exception:
            try:
                conn.send(("error", traceback.format_exc()))
            except OSError:
                pass
            return


__all__ = ["spare_core", "start", "stop", "serve", "Worker"]
