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


#: the rows' formats: floats as repr (shortest round trip), the beacon as an integer, the
#: filter as its name -- the same bytes `_fmt` writes, formatted a block at a time
MEASUREMENT_FORMAT = "%r,%d,%r,%r\n"
ESTIMATE_FORMAT = "%r,%d,%s,%r,%r,%r,%r,%r,%r,%r\n"
#: rows formatted in one string
BLOCK = 4096


def format_block(fmt: str, rows: np.ndarray, names=None, str_col: int = 2) -> str:
    """Rows (n, width) of floats formatted with `fmt` (one row's %-format) in one
    operation; names: the strings column str_col holds the indices of."""
    if len(rows) == 0:
        return ""
    if names is None:
        return (fmt * len(rows)) % tuple(rows.ravel().tolist())
    vals = rows.tolist()
    for r in vals:
        r[str_col] = names[int(r[str_col])]
    return (fmt * len(rows)) % tuple(v for r in vals for v in r)


def write_table(path: Path, columns, fmt: str, rows: np.ndarray, names=None, *,
                sort: bool = True) -> Path:
    """A CSV of `rows` (n, width), header `columns`, sorted by the first column (time)
    stably (sort=False: as given), written a block at a time to a temporary file and
    renamed into place."""
    order = (np.argsort(rows[:, 0], kind="stable") if sort else np.arange(len(rows))) \
        if len(rows) else np.zeros(0, int)
    with atomic_open(path) as fh:
        fh.write(",".join(columns) + "\n")
        for i in range(0, len(order), BLOCK):
            fh.write(format_block(fmt, rows[order[i:i + BLOCK]], names))
    return path


def write_tables(out_dir: str | Path, measurements: np.ndarray, estimates: np.ndarray,
                 names, *, sort: bool = True) -> tuple[Path, Path]:
    """measurements.csv and estimates.csv from the record's tables as arrays (m, 4) and
    (e, 10) (the filter column an index into names), each sorted by time stably (the
    order of the record's rows where times tie; sort=False: as given)."""
    out = Path(out_dir)
    return (write_table(out / "measurements.csv", MEASUREMENT_COLUMNS, MEASUREMENT_FORMAT,
                        np.asarray(measurements, float).reshape(-1, 4), sort=sort),
            write_table(out / "estimates.csv", ESTIMATE_COLUMNS, ESTIMATE_FORMAT,
                        np.asarray(estimates, float).reshape(-1, 10), list(names), sort=sort))


def record_tables(rec) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(measurements (m, 4), estimates (e, 10) with the filter as an index into the names,
    the filter names) of an episode record, whose tables are `RowTable`s or lists of rows."""
    m, e = rec.measurements, rec.estimates
    ma = m.array() if hasattr(m, "array") else np.array(list(m), float).reshape(-1, 4)
    if hasattr(e, "array"):
        return ma, e.array(), list(e.names)
    names = list(dict.fromkeys(r[2] for r in e))
    ea = np.array([[r[0], r[1], names.index(r[2]), *r[3:]] for r in e], float).reshape(-1, 10)
    return ma, ea, names


def write_estimate_outputs(out_dir: str | Path, records: Iterable) -> tuple[Path, Path]:
    """Write measurements.csv and estimates.csv into out_dir.

    records: MeasurementRecord, camera.Measurement (treated as a MeasurementRecord) and
    EstimateRecord objects in any mix, in time order. Each file is written to a temporary
    name and renamed, so a crash never leaves a half-written file. Returns both paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meas, est, names = [], [], {}
    for r in records:
        if isinstance(r, (MeasurementRecord, Measurement)):
            meas.append(tuple(getattr(r, c) for c in MEASUREMENT_COLUMNS))
        elif isinstance(r, EstimateRecord):
            row = [getattr(r, c) for c in ESTIMATE_COLUMNS]
            row[2] = names.setdefault(row[2], len(names))
            est.append(row)
        else:
            raise TypeError(f"not an estimate-episode record: {type(r).__name__}")
    return write_tables(out, np.array(meas, float).reshape(-1, 4),
                        np.array(est, float).reshape(-1, 10), list(names), sort=False)
