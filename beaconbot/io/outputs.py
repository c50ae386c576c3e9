"""Writing an episode's files (interfaces.md, "Files an episode writes").

Every file is written to a temporary name in the same folder and renamed into place, so
a crash or a kill never leaves a half-written summary or CSV. Numbers are written with
`repr(float)` (shortest round-trip form), so the same record gives the same bytes; the
rows are formatted a block at a time (one %-format of a few thousand rows), not one
Python call per number.

Two ways to the same bytes:
- `write_episode(rec, out)`: the files of a finished record;
- `EpisodeWriter(out, episode)`: what `beaconbot run` uses. It writes trajectory.csv and
  the recording (`episode.rrd`, and optionally a live viewer beside it) while the episode
  runs, a block of control steps at a time, and lets the episode's recorder drop the
  rows it wrote, so a one-hour run holds a few thousand steps in memory, not 360,000;
  where there is a second core, trajectory.csv's rows are formatted and written by a
  worker process (`io.trajectory_worker`) and a file-only recording is encoded by
  another (`io.recording_worker`; the same bytes and content either way), else the rerun
  SDK encodes and writes each block on its own threads while the simulation goes on.
  The bearings' and estimates' tables (a row a camera frame, not a control step) and
  summary.json are written at the end.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np

from beaconbot import workers
from beaconbot.episode.record import TRAJECTORY_COLUMNS, EpisodeRecord
from beaconbot.io.estimate_csv import (  # noqa: F401  (EstimateRecord, MeasurementRecord: API)
    BLOCK,
    EstimateRecord,
    MeasurementRecord,
    format_block,
    record_tables,
    write_tables,
)
from beaconbot.io.files import atomic_open, atomic_write_text, strict_json
from beaconbot.io.trajectory_worker import TrajectoryWorker

#: every file `beaconbot run` may write into its --out folder (an earlier run's copies are
#: removed before a new run starts: the folder holds one run's outputs)
EPISODE_OUTPUTS = ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv",
                   "map.csv", "episode.rrd", "episode.mp4")
TRAJECTORY_FORMAT = ",".join(["%r"] * len(TRAJECTORY_COLUMNS)) + "\n"
TRAJECTORY_HEADER = ",".join(TRAJECTORY_COLUMNS) + "\n"


def trajectory_csv(rec: EpisodeRecord) -> str:
    """trajectory.csv of a record, as text."""
    return TRAJECTORY_HEADER + "".join(format_block(TRAJECTORY_FORMAT, rec.traj[i:i + BLOCK])
                                       for i in range(0, len(rec.traj), BLOCK))


def _write_rest(rec: EpisodeRecord, out: Path, extra_summary) -> dict:
    """measurements.csv, estimates.csv, map.csv (task map) and summary.json."""
    write_tables(out, *record_tables(rec))
    if rec.map_rows is not None:          # task map: the world-frame beacon map
        lines = ["beacon,x,y,p11,p12,p22"] + [",".join([str(r[0])] + [repr(v) for v in r[1:]])
                                            for r in rec.map_rows]
        atomic_write_text(out / "map.csv", "\n".join(lines) + "\n")
    summary = rec.summary()
    if extra_summary:
        summary.update(extra_summary)
    atomic_write_text(out / "summary.json", strict_json(summary, indent=2))
    return summary


def write_episode(rec: EpisodeRecord, out: Path, *, extra_summary: dict | None = None) -> dict:
    """Write summary.json, trajectory.csv, measurements.csv, estimates.csv (and map.csv)
    of a finished record into out; returns the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "trajectory.csv") as fh:
        fh.write(TRAJECTORY_HEADER)
        for i in range(0, len(rec.traj), BLOCK):
            fh.write(format_block(TRAJECTORY_FORMAT, rec.traj[i:i + BLOCK]))
    return _write_rest(rec, out, extra_summary)


@contextlib.contextmanager
def _aside(worker):
    """A recording worker as a context: closed (its file renamed into place) at a normal
    end, aborted (its file removed) on an error."""
    try:
        yield worker
    except BaseException:
        worker.abort()
        raise
    worker.close()


class EpisodeWriter:
    """The files of `beaconbot run`, written while `episode` (an `episode.loop.Episode`)
    runs; see the module docstring. Use it as a context manager (leaving it on an error
    removes the temporary files), call `poll()` after every control step and
    `finish(rec)` with the finished record.

    recording: write episode.rrd (world: the `sim.world.World`, for the hull and the
    camera's height); live: None, "spawn" or "web" (a viewer beside the file, see
    `io.rerun_stream.recording_file`); announce: callable(str) told the live address.
    With a live viewer, blocks are sent every `LIVE_EVERY` simulated s and the episode is
    paced to real time (`realtime=False`: as fast as it runs). keep_rows: leave every row
    in the record (for a video, which replays them all) instead of dropping those written.
    observe_tracks: draw the robot's tracker (anonymous detections) in the recording, as
    `recording.TrackObserver` samples it at every camera frame."""

    #: control steps a block (the recorder keeps the block before the current one too)
    BLOCK_STEPS = 4096
    LIVE_EVERY = 0.1
    #: the default of `recording` (the bench's "outputs" section switches it off to
    #: measure what the recording costs); last_recording_s: the last run's recording_s
    RECORDING = True
    last_recording_s = 0.0
    #: format and write trajectory.csv's rows in a worker process where there is a second
    #: core (`io.trajectory_worker`: the same bytes; the floats' repr off the loop)
    TRAJECTORY_ASIDE = True
    #: write a file-only recording in a worker process where there is a second core
    #: (`io.recording_worker`: the same content; its encoding off the loop)
    RECORDING_ASIDE = True

    def __init__(self, out, episode, *, recording: bool | None = None, world=None, live=None,
                 announce=None, realtime: bool = True, keep_rows: bool = False,
                 observe_tracks: bool = True):
        self.out, self.episode, self.task = Path(out), episode, episode.task
        self.live, self.realtime = live, realtime and live is not None
        self._stack = contextlib.ExitStack()          # trajectory.csv
        self._rrd_stack = contextlib.ExitStack()      # the recording
        self._traj = None
        self._rrd = None
        self.k_done = self.k_hist = 0        # rows written: [0, k_done); held from k_hist
        self._m_done = self._e_done = 0      # table rows sent to the recording
        self._every = (max(1, int(round(self.LIVE_EVERY / self.task.dt))) if live
                       else self.BLOCK_STEPS)
        self._wall0 = None
        self.recording_s = 0.0               # wall s spent in the recording's sends
        self._want_rrd = self.RECORDING if recording is None else recording
        self._world, self._announce = world, announce
        self.keep_rows = keep_rows
        self.observe_tracks = observe_tracks
        self._tracks = None
        self._rows: TrajectoryWorker | None = None     # trajectory.csv's worker, if any

    def __enter__(self) -> "EpisodeWriter":
        self.out.mkdir(parents=True, exist_ok=True)
        self._traj = self._stack.enter_context(atomic_open(self.out / "trajectory.csv"))
        self._traj.write(TRAJECTORY_HEADER)
        if self.TRAJECTORY_ASIDE and workers.spare_core():
            try:
                self._rows = TrajectoryWorker(self._traj, TRAJECTORY_FORMAT)
            except OSError:
                self._rows = None            # no worker: the rows are formatted here
        if self._want_rrd or self.live:
            self._open_recording()
        return self

    def _open_recording(self) -> None:
        from beaconbot.io import drawing
        from beaconbot.io.recording import open_writer, rid_of, writer_options
        from beaconbot.io.recording_blueprint import episode_blueprint
        from beaconbot.io.recording_worker import RecordingAside
        from beaconbot.io.rerun_stream import recording_file

        sc, task = self.task.sc, self.task
        box = drawing.arena_box([b.pos for b in sc.beacons] or np.zeros((0, 2)), sc.robot.start)
        path, rid = self.out / "episode.rrd", rid_of(sc, task.seed)
        name = f"{sc.name} seed {task.seed}"
        self._rrd = None
        if self.live is None and self.RECORDING_ASIDE and workers.spare_core():
            spec = dict(rid=rid, box=box, anonymous=not sc.camera.identities, name=name,
                        scenario=sc, options=writer_options(task, self._world, sc, task.dt,
                                                            task.camera_d))
            try:
                self._rrd = self._rrd_stack.enter_context(_aside(RecordingAside(path, spec)))
            except OSError:
                pass                         # no worker: the recording is written here
        if self._rrd is None:
            bp = episode_blueprint(box, anonymous=not sc.camera.identities)
            rs = self._rrd_stack.enter_context(recording_file(
                path, "beaconbot", rid, bp, live=self.live, announce=self._announce))
            rs.send_recording_name(name)
            self._rrd = open_writer(rs, task, self._world, sc, task.dt, task.camera_d)
        from beaconbot.io.recording import TrackObserver
        self._tracks = TrackObserver.of(self.episode) if self.observe_tracks else None

    def __exit__(self, *exc) -> None:
        if self._rows is not None and exc[0] is not None:
            self._rows.abort()
        try:
            self._rrd_stack.__exit__(*exc)
        finally:
            self._stack.__exit__(*exc)

    def poll(self) -> None:
        """After a control step: write a block once BLOCK_STEPS steps (live: LIVE_EVERY s)
        have gathered; with a live viewer, keep to real time."""
        k = self.task.k
        if self._tracks is not None:
            self._tracks.poll()
        if k - self.k_done >= self._every:
            self._drain()
        if self.realtime:
            now = time.perf_counter()
            if self._wall0 is None:
                self._wall0 = now - k * self.task.dt
            ahead = k * self.task.dt - (now - self._wall0)
            if ahead > 0.002:
                time.sleep(ahead)

    def _drain(self) -> None:
        """Rows [k_done, k1) of the recorder out to the files and the recording."""
        task, R = self.task, self.task.rec
        R.flush()
        k1 = R.rows_done
        R.lamps(k1, task.shown)
        w = R.window(self.k_hist, k1)
        self._write(w, self.k_hist, self.k_done, k1, events=task.referee.events,
                    images=task.images)
        if not self.keep_rows:
            R.drop_before(self.k_done)
        self.k_hist, self.k_done = self.k_done, k1

    def _write(self, w: dict, k_w: int, k0: int, k1: int, *, events, images) -> None:
        if k1 <= k0:
            return
        traj = w["traj"]
        rows = traj[k0 - k_w:k1 - k_w]
        if self._rows is not None:
            self._rows.write(rows)
        else:
            for i in range(0, len(rows), BLOCK):
                self._traj.write(format_block(TRAJECTORY_FORMAT, rows[i:i + BLOCK]))
        if self._rrd is None:
            return
        from beaconbot.io.recording import Steps
        t0 = time.perf_counter()
        R = self.task.rec
        meas = R.measurements.array(self._m_done)
        est = R.estimates.array(self._e_done)
        self._m_done += len(meas)
        self._e_done += len(est)
        steps = Steps(k_w, traj, w["lit"], w["psi"], w["plan"], w["wheels"], w["traction"],
                      w["bw"])
        self._rrd.block(steps, k0, k1, meas, est, R.estimates.names, events, images)
        if self._tracks is not None:
            self._rrd.tracks(self._tracks.take())
        self.recording_s += time.perf_counter() - t0

    def finish(self, rec: EpisodeRecord, *, extra_summary: dict | None = None) -> dict:
        """The rest of the rows (from the finished record), the tables, summary.json and
        the recording's end; returns the summary. Closes the files."""
        from beaconbot.io.recording import Steps
        n = rec.first_row + len(rec.traj)
        w = {"traj": rec.traj, "lit": Steps.of(rec).lit, "psi": rec.psi, "plan": rec.plan,
             "wheels": rec.wheels, "traction": rec.traction, "bw": rec.beacons_world}
        self._write(w, rec.first_row, self.k_done, n, events=rec.referee.events
                    if rec.referee is not None else [], images=getattr(rec, "images", []))
        self.k_done = n
        summary = _write_rest(rec, self.out, extra_summary)
        if self._rrd is not None:
            t0 = time.perf_counter()
            self._rrd.finish(Steps.of(rec), summary, rec.faults)
            self.recording_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        self._rrd_stack.close()              # the recording flushed and closed: part of it
        self.recording_s += time.perf_counter() - t0
        if self._rows is not None:       # (its last rows formatted there meanwhile)
            self._rows.close()           # every row written: the file may be renamed
            self._rows = None
        self._stack.close()
        EpisodeWriter.last_recording_s = self.recording_s
        return summary


__all__ = ["write_episode", "trajectory_csv", "EpisodeWriter", "EPISODE_OUTPUTS",
           "atomic_write_text"]
