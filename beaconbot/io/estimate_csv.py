"""measurements.csv and estimates.csv: their rows and their writer (interfaces.md).

`MeasurementRecord` (t, beacon, bearing, bearing_true) and `EstimateRecord` (t, beacon,
filter, x, y, p11, p12, p22, x_true, y_true: body frame, m and m^2) are written by
`write_estimate_outputs` with `repr(float)` numbers, so the same rows give the same
bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from beaconbot.io.files import atomic_open
from beaconbot.sensors.camera import Measurement

MEASUREMENT_COLUMNS = ("t", "beacon", "bearing", "bearing_true")


ESTIMATE_COLUMNS = ("t", "beacon", "filter", "x", "y", "p11", "p12", "p22", "x_true", "y_true")


@dataclass(frozen=True)
class MeasurementRecord:
    """A row of measurements.csv: capture time (s), beacon index (-1: unidentified),
    bearing as reported and its true value (rad, left positive from the optical axis)."""

    t: float
    beacon: int
    bearing: float
    bearing_true: float


@dataclass(frozen=True)
class EstimateRecord:
    """A row of estimates.csv: body-frame estimate (m), covariance (m^2), truth (m)."""

    t: float
    beacon: int
    filter: str
    x: float
    y: float
    p11: float
    p12: float
    p22: float
    x_true: float
    y_true: float

    @classmethod
    def of(cls, t: float, beacon: int, f, truth) -> "EstimateRecord":
        x, P = f.x, f.P
        return cls(t, beacon, f.name, float(x[0]), float(x[1]), float(P[0, 0]),
                   float(P[0, 1]), float(P[1, 1]), float(truth[0]), float(truth[1]))


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def write_estimate_outputs(out_dir: str | Path, records: Iterable) -> tuple[Path, Path]:
    """Write measurements.csv and estimates.csv into out_dir.

    records: MeasurementRecord, camera.Measurement (treated as a MeasurementRecord) and
    EstimateRecord objects in any mix, in time order. Each file is written to a temporary
    name and renamed, so a crash never leaves a half-written file. Returns both paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meas, est = [], []
    for r in records:
        if isinstance(r, (MeasurementRecord, Measurement)):
            meas.append(tuple(getattr(r, c) for c in MEASUREMENT_COLUMNS))
        elif isinstance(r, EstimateRecord):
            est.append(tuple(getattr(r, c) for c in ESTIMATE_COLUMNS))
        else:
            raise TypeError(f"not an estimate-episode record: {type(r).__name__}")
    paths = []
    for name, cols, rows in (("measurements.csv", MEASUREMENT_COLUMNS, meas),
                             ("estimates.csv", ESTIMATE_COLUMNS, est)):
        path = out / name
        with atomic_open(path) as fh:
            fh.write(",".join(cols) + "\n")
            for row in rows:
                fh.write(",".join(_fmt(v) for v in row) + "\n")
        paths.append(path)
    return paths[0], paths[1]
