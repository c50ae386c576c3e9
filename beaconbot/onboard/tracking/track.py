"""The tracker's records: one `Track` per believed beacon, one `FrameResult` per frame.

A track holds its single-beacon filter (N = 1; mean (2,) m and covariance (2, 2) m^2 in
the body frame O'X'Y', X' forward, Y' left) and the bookkeeping the tracker's rules read.
Times s; counts in frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Track:
    """One track: its filter (N = 1) and its bookkeeping."""

    id: int
    filt: object
    born: float                 # s, time of the initiating bearing
    last_seen: float            # s, time of the last bearing assigned to it
    confirmed: bool = False
    hits: int = 1               # bearings assigned (the initiating one included)
    scans: int = 1              # in-view scans since birth (the initiating one included)
    misses: int = 0             # consecutive in-view misses
    confirmed_at: float | None = None
    in_view: bool = True        # predicted inside the field of view at the last frame
    since_hit: int = 0          # frames (any, in view or not) since its last bearing
    snap: object = None         # a copy of the filter from up to `jump_window` frames ago
    snap_age: int = 0           # frames since `snap` was taken
    reverts: int = 0            # times the track was put back to its snapshot (a jump)
    #: the true beacon index (-1: clutter) of its initiating bearing, when the caller gave
    #: `Tracker.update` identities (diagnostics, `associator.TruthAssociator`); else None
    source: int | None = None
    #: the frame's (screened) bearing column it was started from (`initiator`)
    origin: int | None = None

    @property
    def mean(self) -> np.ndarray:
        """(2,) m, body frame."""
        return self.filt.mean[0]

    @property
    def cov(self) -> np.ndarray:
        """(2, 2) m^2, body frame."""
        return self.filt.cov[0]


@dataclass
class FrameResult:
    """What `Tracker.update` did with one frame."""

    t: float
    assigned: dict = field(default_factory=dict)   # track id -> bearing index
    born: list = field(default_factory=list)       # new (tentative) track ids
    born_from: dict = field(default_factory=dict)  # new track id -> its bearing's index
    confirmed: list = field(default_factory=list)  # ids confirmed in this frame
    deleted: list = field(default_factory=list)    # ids deleted or pruned in this frame
    rejected: int = 0                              # bearings screened out (NaN, outside fov)


__all__ = ["Track", "FrameResult"]
