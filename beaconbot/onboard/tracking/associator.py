"""Data association: which bearing of a frame feeds which track (step 3 of `tracker`).

This module owns the choice among the hypotheses (`hypothesiser.Hypotheses`): each track
gets at most one bearing a frame and each bearing feeds at most one track; the bearings
left over may start tracks (`initiator.py` decides which do).

- `GlobalNearestNeighbour` (the default, registry name "gnn" in `beaconbot.config.names`):
  one `scipy.optimize.linear_sum_assignment` over the -2 log-likelihood costs, with miss
  and new/clutter dummies.
- `TruthAssociator` (diagnostics only, never a default): each bearing goes to its own
  beacon's track by the bearings' true identities, clutter is dropped -- what is left of
  a run's failures is then not the association's.

Rows are tracks (the tracker's order), columns the frame's screened bearings.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from beaconbot.onboard.tracking.hypothesiser import Hypotheses

_BIG = 1e9          # cost of a forbidden cell (a finite number keeps the problem feasible)


@dataclass
class Association:
    """An associator's answer for one frame.

    assigned: track row -> bearing column, in ascending row order; unassigned: the bearing
    columns that may start a track, ascending; new_known: the associator knows those to be
    new beacons' bearings (`TruthAssociator`), so the initiator starts a track from each
    without its exclusion rule (a guess that such a bearing is a missed track's own).
    """

    assigned: dict[int, int] = field(default_factory=dict)
    unassigned: list[int] = field(default_factory=list)
    new_known: bool = False


class Associator(Protocol):
    """The associator's role: one method. A plug-in named "module:Class" in a scenario's
    [control] associator has this method."""

    def associate(self, hypotheses: Hypotheses, tracks: Sequence,
                  identities: Sequence[int] | None = None) -> Association:
        """Assign the frame's D bearings to the T `tracks` (`hypotheses`: their (T, D)
        gates and costs). identities (D,): the bearings' true beacon indices (-1: clutter),
        for a privileged (diagnostic) associator only; None in normal runs."""
        ...


class GlobalNearestNeighbour:
    """Global nearest neighbour: the assignment of least total cost.

    One `linear_sum_assignment` over the square matrix (rows: T tracks + D "new/clutter"
    dummies, columns: D bearings + T "miss" dummies): track i <- bearing j costs
    `pair[i, j]` (gated pairs only), track i missed `miss` (its own miss column), bearing j
    unassigned `new` (its own dummy row), dummy x dummy 0. `identities` is ignored.
    """

    def associate(self, hypotheses: Hypotheses, tracks: Sequence,
                  identities: Sequence[int] | None = None) -> Association:
        """See `Associator.associate`."""
        gated = hypotheses.gated
        T, D = gated.shape
        assigned: dict[int, int] = {}
        if gated.any():
            C = np.full((T + D, D + T), _BIG)
            C[:T, :D] = np.where(gated, hypotheses.pair, _BIG)
            C[np.arange(T), D + np.arange(T)] = hypotheses.miss
            C[T + np.arange(D), np.arange(D)] = hypotheses.new
            C[T:, D:] = 0.0
            rows, cols = linear_sum_assignment(C)
            for r, c in zip(rows, cols):
                if r < T and c < D and gated[r, c]:
                    assigned[int(r)] = int(c)
        taken = set(assigned.values())
        return Association(assigned, [j for j in range(D) if j not in taken])


class TruthAssociator:
    """Association by the truth, for diagnostics (needs `identities`).

    Each bearing goes to the live track started from its own beacon's bearings (the
    track's `source`, set by the initiator from the identities), whatever the gate says;
    a beacon's bearing with no such track starts one (the first of that beacon's bearings
    in the frame); clutter (identity -1) is dropped. A track never takes another beacon's
    bearing. Confirmation, deletion and the jump check stay the tracker's own.
    """

    def associate(self, hypotheses: Hypotheses, tracks: Sequence,
                  identities: Sequence[int] | None = None) -> Association:
        """See `Associator.associate`."""
        if identities is None:
            raise ValueError("TruthAssociator needs the bearings' identities "
                             "(Tracker.update(t, bearings, identities))")
        row_of = {tr.source: i for i, tr in enumerate(tracks)
                  if tr.source is not None and tr.source >= 0}
        assigned: dict[int, int] = {}
        starts: dict[int, int] = {}               # beacon -> column starting its track
        for j, s in enumerate(int(s) for s in identities):
            if s < 0:
                continue                          # clutter
            i = row_of.get(s)
            if i is None:
                starts.setdefault(s, j)
            elif i not in assigned:
                assigned[i] = j
        return Association(dict(sorted(assigned.items())), sorted(starts.values()),
                           new_known=True)


__all__ = ["Association", "Associator", "GlobalNearestNeighbour", "TruthAssociator"]
