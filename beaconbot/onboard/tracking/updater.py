"""The tracks' update with their frame's bearing, or its miss (step 4 of `tracker`).

This module owns each track's filter update with the bearing the associator gave it and
the counts the confirmation and deletion rules read (`Track.hits`, `scans`, `misses`,
`since_hit`, `last_seen`, `in_view`). Bearings rad (left positive, at the camera x' = -d,
body frame O'X'Y'), times s.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np


class Updater(Protocol):
    """The updater's role: one method."""

    def update(self, tracks: Sequence, assigned: dict[int, int], bearings: np.ndarray,
               in_view: np.ndarray, t: float) -> dict[int, int]:
        """Update every track of the frame taken at t (s): track row i takes bearing
        `bearings[assigned[i]]` (rad), the others count a miss (an in-view scan only where
        in_view[i]). Returns {track id: bearing column} of the updated tracks, in row
        order."""
        ...


class BearingUpdater:
    """The filter's own bearing update (noise sigma, rad) and the hit/miss bookkeeping.

    A scan counts only while the track is predicted in view: out of view a miss is no
    evidence against it (its beacon cannot be seen), so it is neither counted towards
    M-of-N nor towards deletion; `since_hit` counts every frame.
    """

    def __init__(self, sigma: float):
        self.sigma = sigma

    def update(self, tracks: Sequence, assigned: dict[int, int], bearings: np.ndarray,
               in_view: np.ndarray, t: float) -> dict[int, int]:
        """See `Updater.update`."""
        out: dict[int, int] = {}
        for i, tr in enumerate(tracks):
            tr.in_view = bool(in_view[i])
            if i in assigned:
                tr.filt.update(bearings[assigned[i]], self.sigma)
                out[tr.id] = assigned[i]
                tr.last_seen = float(t)
                tr.hits += 1
                tr.scans += 1
                tr.misses = 0
                tr.since_hit = 0
                continue
            tr.since_hit += 1
            if in_view[i]:
                tr.scans += 1
                tr.misses += 1
        return out


__all__ = ["Updater", "BearingUpdater"]
