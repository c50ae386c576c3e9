"""Writing an episode's files from its record (interfaces.md, "Files an episode writes").

Every file is written to a temporary name in the same folder and renamed into place, so
a crash or a kill never leaves a half-written summary or CSV. Numbers are written with
`repr(float)` (shortest round-trip form), so the same record gives the same bytes.
"""

from __future__ import annotations

from pathlib import Path

from beaconbot.episode.record import TRAJECTORY_COLUMNS, EpisodeRecord
from beaconbot.io.files import atomic_write_text, strict_json
from beaconbot.io.estimate_csv import (
    EstimateRecord,
    MeasurementRecord,
    write_estimate_outputs,
)


#: every file `beaconbot run` may write into its --out folder (an earlier run's copies are
#: removed before a new run starts: the folder holds one run's outputs)
EPISODE_OUTPUTS = ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv",
                   "map.csv", "episode.rrd", "episode.mp4")


def trajectory_csv(rec: EpisodeRecord) -> str:
    lines = [",".join(TRAJECTORY_COLUMNS)]
    for row in rec.traj:
        lines.append(",".join(repr(float(v)) for v in row))
    return "\n".join(lines) + "\n"


def write_episode(rec: EpisodeRecord, out: Path, *, extra_summary: dict | None = None) -> dict:
    """Write summary.json, trajectory.csv, measurements.csv, estimates.csv into out."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "trajectory.csv", trajectory_csv(rec))
    records = [MeasurementRecord(*m) for m in rec.measurements]
    records += [EstimateRecord(*e) for e in rec.estimates]
    records.sort(key=lambda r: r.t)   # stable: measurements before estimates at equal t
    write_estimate_outputs(out, records)
    if rec.map_rows is not None:          # task map: the world-frame beacon map
        lines = ["beacon,x,y,p11,p12,p22"] + [",".join([str(r[0])] + [repr(v) for v in r[1:]])
                                            for r in rec.map_rows]
        atomic_write_text(out / "map.csv", "\n".join(lines) + "\n")
    summary = rec.summary()
    if extra_summary:
        summary.update(extra_summary)
    atomic_write_text(out / "summary.json", strict_json(summary, indent=2))
    return summary
