"""A finished run, read back from the folder `beaconbot run` wrote (or taken from a
record): what the figures of `beaconbot plot` draw.

`RunData.load(folder)` reads summary.json, trajectory.csv, estimates.csv (and map.csv),
and from episode.rrd (with rerun's reader) what the CSVs do not hold: the beacons'
positions, which were ever lit and which were touched, the hull footprint, and the
CRLB series. Without episode.rrd the beacons and the bound are left out (`notes` says
so). `RunData.of_record(rec, world)` is the same from an `EpisodeRecord`.

Frames and units as in the files (interfaces.md): world frame, m, s, rad; estimates in
the body frame of the robot at their time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.io import drawing


class RunFolderError(BeaconbotError):
    """A folder that does not hold a finished run: which file, and why."""


@dataclass
class RunData:
    name: str
    seed: int
    summary: dict
    traj: np.ndarray                      # (n, 10) trajectory.csv
    estimates: list                       # rows of estimates.csv (filter names as str)
    beacons: np.ndarray                   # (B, 2) final positions (m, world)
    lit_ever: np.ndarray                  # (B,) bool
    touched: np.ndarray                   # (B,) bool
    beacon_paths: np.ndarray | None = None    # (m, B, 2) moving beacons' positions
    hull: np.ndarray | None = None        # (5, 2) closed hull footprint, body frame
    crlb: dict = field(default_factory=dict)  # beacon -> (t, bound m)
    map_rows: list | None = None
    notes: list = field(default_factory=list)

    @property
    def events(self) -> list:
        return list(self.summary.get("events", []))

    def box(self):
        """The arena box the recording draws in (beacons and start, `drawing.arena_box`)."""
        start = self.traj[0, 1:3] if len(self.traj) else np.zeros(2)
        pts = self.beacons if len(self.beacons) else np.zeros((0, 2))
        if self.beacon_paths is not None and len(self.beacon_paths):
            pts = self.beacon_paths[0]
        return drawing.arena_box(pts, start)

    # ------------------------------------------------------------------ readers
    @classmethod
    def load(cls, folder) -> "RunData":
        folder = Path(folder)
        if not folder.is_dir():
            raise RunFolderError(f"{folder}: no such folder")
        for name in ("summary.json", "trajectory.csv"):
            if not (folder / name).is_file():
                raise RunFolderError(f"{folder}: no {name} (not a folder `beaconbot run` wrote)")
        try:
            summary = json.loads((folder / "summary.json").read_text())
            traj = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
        except (ValueError, OSError) as err:
            raise RunFolderError(f"{folder}: cannot read it ({' '.join(str(err).split())})") \
                from None
        est = _read_estimates(folder / "estimates.csv")
        run = cls(str(summary.get("scenario")), int(summary.get("seed", 0)), summary, traj,
                  est, np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool),
                  map_rows=_read_map(folder / "map.csv"))
        rrd = folder / "episode.rrd"
        if rrd.is_file():
            _from_recording(run, rrd)
        else:
            run.notes.append(f"{rrd}: none, so no beacons and no CRLB are drawn")
        return run

    @classmethod
    def of_record(cls, rec, world=None) -> "RunData":
        bw = rec.beacons_world
        lit = rec.lit.any(axis=0) if rec.lit is not None and len(rec.lit) else \
            np.zeros(bw.shape[1], bool)
        touched = np.zeros(bw.shape[1], bool)
        for e in (rec.referee.events if rec.referee is not None else []):
            if e.kind == "touch":
                touched[list(e.beacons)] = True
        crlb = {}
        if len(bw) == 1:
            try:
                crlb = drawing.crlb_series(list(rec.estimates), rec.traj,
                                           rec.scenario.camera.filter_sigma, rec.camera_d)
            except (np.linalg.LinAlgError, ValueError):
                crlb = {}
        return cls(rec.scenario.name, rec.seed, rec.summary(), rec.traj, list(rec.estimates),
                   bw[-1], lit, touched, bw if len(bw) > 1 else None,
                   None if world is None else drawing.hull_polygon(world.hull), crlb,
                   rec.map_rows)


def _read_estimates(path: Path) -> list:
    if not path.is_file():
        return []
    rows = []
    with path.open() as fh:
        next(fh, None)
        for line in fh:
            p = line.rstrip("\n").split(",")
            rows.append((float(p[0]), int(p[1]), p[2], *(float(v) for v in p[3:])))
    return rows


def _read_map(path: Path):
    if not path.is_file():
        return None
    lines = path.read_text().splitlines()[1:]
    return [(int(r.split(",")[0]), *(float(v) for v in r.split(",")[1:])) for r in lines if r]


def _from_recording(run: RunData, path: Path) -> None:
    """Beacons (positions, ever lit, touched), hull and CRLB from the recording."""
    from beaconbot.io.recording_files import RecordingFileError, check_recording
    from beaconbot.io.recording_map import LIT_COLOR
    try:
        check_recording(path)
        from rerun.chunk import RrdReader
        chunks = list(RrdReader(path).stream())
    except (RecordingFileError, Exception) as err:   # rerun raises plain exceptions
        run.notes.append(f"{path}: unreadable ({' '.join(str(err).split())[:100]}), so no "
                         "beacons and no CRLB are drawn")
        return
    lit_rgba = int.from_bytes(bytes(LIT_COLOR + (255,)), "big")
    beacons, crlb = [], {}
    for c in chunks:
        rb = c.to_record_batch()
        names = rb.schema.names
        ent = c.entity_path
        if ent == "/world/beacons" and "Points3D:positions" in names:
            t = rb.column("sim_time").cast("int64").to_pylist()
            pos = rb.column("Points3D:positions").to_pylist()
            col = (rb.column("Points3D:colors").to_pylist() if "Points3D:colors" in names
                   else [None] * len(t))
            lab = (rb.column("Points3D:labels").to_pylist() if "Points3D:labels" in names
                   else [None] * len(t))
            beacons += [(ti, p, cl, lb) for ti, p, cl, lb in zip(t, pos, col, lab) if p]
        elif ent == "/world/robot/hull" and "LineStrips3D:strips" in names:
            run.hull = np.array(rb.column("LineStrips3D:strips").to_pylist()[0][0])[:, :2]
        elif ent.startswith("/errors/crlb/beacon_") and "Scalars:scalars" in names:
            b = int(ent.rsplit("_", 1)[1])
            t = np.array(rb.column("sim_time").cast("int64").to_pylist()) / 1e9
            v = np.array([x[0] for x in rb.column("Scalars:scalars").to_pylist()])
            t0, v0 = crlb.get(b, (np.zeros(0), np.zeros(0)))
            crlb[b] = (np.concatenate([t0, t]), np.concatenate([v0, v]))
    run.crlb = {b: (t[np.argsort(t, kind="stable")], v[np.argsort(t, kind="stable")])
                for b, (t, v) in crlb.items()}
    if not beacons:
        return
    beacons.sort(key=lambda r: r[0])
    pos = [np.array(p)[:, :2] for _, p, _, _ in beacons]
    run.beacons = pos[-1]
    if any(len(p) != len(pos[0]) for p in pos) or len(pos) < 2 or all(
            np.array_equal(p, pos[0]) for p in pos):
        run.beacon_paths = None
    else:
        run.beacon_paths = np.stack(pos)
    B = len(run.beacons)
    run.lit_ever = np.zeros(B, bool)
    for _, _, col, _ in beacons:
        if col is not None:
            run.lit_ever |= np.array(col[:B]) == lit_rgba
    last = beacons[-1][3]
    run.touched = np.array(["touched" in s for s in last]) if last else np.zeros(B, bool)


__all__ = ["RunData", "RunFolderError"]
