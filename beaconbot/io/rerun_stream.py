"""What every rerun recording of beaconbot shares: the timeline, the file written under a
temporary name, and a time series logged as columns.

The episode recording (`beaconbot.io.recording`) and the validation recording
(`beaconbot.io.validation_recording`) both write through `recording_file`; rerun is
imported by these recording modules of io/ and nowhere else in the package.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rerun as rr

from beaconbot.io.files import unique_temp

TIMELINE = "sim_time"


@contextmanager
def recording_file(path, application_id: str, recording_id, blueprint):
    """A rerun RecordingStream saving to `path` (its folder made), yielded to log into.

    Simulated time is the only timeline (rerun's wall-clock and tick timelines are off,
    so the same run gives the same content). The file is written under a temporary name
    and renamed into place once the stream is flushed and closed; on an error the
    stream is closed, nothing is renamed and the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = unique_temp(path)
    rs = rr.RecordingStream(application_id, recording_id=recording_id)
    rs.set_log_time_enabled(False)       # simulated time is the only timeline
    rs.set_log_tick_enabled(False)
    try:
        rs.save(tmp, default_blueprint=blueprint)
        yield rs
        rs.flush()
    except BaseException:
        rs.disconnect()
        tmp.unlink(missing_ok=True)      # a failed recording leaves no temporary file
        raise
    rs.disconnect()
    os.replace(tmp, path)


def log_series(rs, path, t, values, *, color=None, name=None):
    """One scalar time series at entity `path`: its style (static), then every (t (s),
    value) pair on the `sim_time` timeline in one send. Nothing for an empty series."""
    values = np.asarray(values, float)
    if len(values) == 0:
        return
    rs.log(path, rr.SeriesLines(colors=None if color is None else [color],
                                names=None if name is None else [name]), static=True)
    rs.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t, float))],
                    columns=rr.Scalars.columns(scalars=values))
