"""The filters a run keeps for its record only, run beside it in a worker process.

`beaconbot run` records, beside the driving filter, the estimates of other filters of
every beacon (the paper's, the EKF, the UKF, the batch estimator, ...). None of them
steers the robot, and on a long run they cost more than the rest of the robot's computer
together, so they need not hold up the closed loop: with an `AsideFilters` the robot's
`bank.FilterBank` runs its driving filter only and hands each update's inputs (the
bearings and the odometry transitions read out for them, `FilterBank._inputs`) to a
worker process, where a `FilterBank` of the other names (`drive=False`) applies them
(`FilterBank.apply`) while the simulation goes on. The filters of one name never read
another's, so the worker's numbers are the in-process bank's bit for bit; the episode's
record joins the rows back in their places (`episode.record.Recorder.merge`), so the
files are the same bytes either way (tests/test_aside.py).

The worker is `python -m beaconbot.onboard.estimation.aside FD` (`beaconbot.workers`: a
socket pair, a session of its own, so the terminal's signals reach only the run),
started with the bank and stopped by `close` (or when the run's process ends and the
socket closes); a bank whose worker cannot be started runs every filter itself.
"""

from __future__ import annotations

import os
import subprocess
import sys
from multiprocessing.connection import Connection

from beaconbot import workers


class AsideFilters:
    """The record's filters in a worker process (see the module docstring): the robot's
    bank `open`s it and `send`s each update's inputs (BATCH to a message); the record
    `take`s the rows that are ready (one list of rows per update, in order) and at the
    end `finish`es (every row, and the filters' rejected bearings)."""

    #: updates sent to the worker in one message: one pickling and one write for several
    #: (the record joins their rows when they come; it needs them all only at the end).
    #: A message costs the loop a few hundred microseconds whatever its size, so 50
    #: (10 s of a 5 Hz camera) rather than a handful
    BATCH = 50

    def __init__(self):
        self.names: tuple[str, ...] = ()
        self._conn: Connection | None = None
        self._proc: subprocess.Popen | None = None
        self._sent = self._got = 0
        self._steps: list = []          # updates not yet sent

    @property
    def opened(self) -> bool:
        return self._conn is not None

    def open(self, spec: dict, names) -> None:
        """Start the worker with a `FilterBank(**spec)` of the filters `names` (OSError:
        it could not be started, and the aside stays closed)."""
        if self._conn is not None:
            raise RuntimeError("AsideFilters: already open (one bank per aside)")
        self._conn, self._proc = workers.start("beaconbot.onboard.estimation.aside")
        self._conn.send(("open", spec))
        self.names = tuple(names)

    def send(self, step: tuple) -> None:
        """One update's inputs (`FilterBank._inputs`), sent with the next BATCH-1."""
        self._steps.append(step)
        if len(self._steps) >= self.BATCH:
            self._flush()

    def _flush(self) -> None:
        if self._steps:
            self._conn.send(("steps", self._steps))
            self._sent += len(self._steps)
            self._steps = []

    def take(self, wait: bool = False) -> list[list]:
        """The rows of the updates done since the last take, one list per update, in
        order (wait: of every update so far, those not yet sent sent first)."""
        if wait:
            self._flush()
        out = []
        while self._got < self._sent and (wait or self._conn.poll()):
            rows = self._recv("rows")
            out.extend(rows)
            self._got += len(rows)
        return out

    def finish(self) -> tuple[list[list], dict]:
        """(the rows not yet taken, every update's; {reason: bearings} the filters
        rejected so far). The worker keeps running (a record can be taken mid-run)."""
        rows = self.take(wait=True)
        self._conn.send(("report", None))
        return rows, self._recv("report")

    def close(self) -> None:
        """Stop the worker."""
        if self._conn is None:
            return
        workers.stop(self._conn, self._proc)
        self._conn = None

    def _recv(self, kind: str):
        try:
            what, value = self._conn.recv()
        except EOFError:
            raise RuntimeError("the record's filter worker ended unexpectedly") from None
        if what == "error":
            raise RuntimeError(f"the record's filter worker failed:\n{value}")
        assert what == kind, (what, kind)
        return value


def serve(conn: Connection) -> None:
    """The worker's loop: open a bank, apply steps, report, until closed."""
    from beaconbot.onboard.estimation.bank import FilterBank

    bank = []

    def handle(what: str, value) -> bool:
        if what == "open":
            bank.append(FilterBank(**value))
        elif what == "steps":
            conn.send(("rows", [bank[0].apply(*step) for step in value]))
        elif what == "report":
            conn.send(("report", bank[0].report()["rejected"]))
        else:
            return False
        return True

    workers.serve(conn, handle)


if __name__ == "__main__":
    serve(Connection(int(sys.argv[1])))
    os._exit(0)
