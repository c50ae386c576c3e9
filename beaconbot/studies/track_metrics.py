"""Multi-target tracking metrics: GOSPA per time step, track breaks, identity switches,
false tracks.

GOSPA (Rahmathullah, Garcia-Fernandez & Svensson 2017) with alpha = 2, between the set X
of estimated positions (confirmed tracks) and the set Y of true positions, cut-off c (m)
and order p:

    d(X, Y) = ( min_gamma sum_{(i,j) in gamma} d(x_i, y_j)^p + c^p / 2 (|X| + |Y| - 2|gamma|) )^(1/p)

over partial assignments gamma whose pairs have d(x_i, y_j) < c. It splits into a
localisation part (assigned pairs), a missed part (c^p / 2 per unmatched truth) and a false
part (c^p / 2 per unmatched estimate). Defaults: c = 0.5 m (an error beyond half a metre
is as bad as a missed beacon at the arena's scale), p = 2 (so with no misses and no
false tracks GOSPA is the root of the summed squared errors).

Over a sequence, the GOSPA assignment at each step pairs tracks with truths:
- identity switch: a truth's assigned track id changes from one track to another (also
  across a gap in which it was unassigned);
- track break: a truth that was assigned at step k-1 is unassigned at step k (while it
  still exists);
- false tracks: confirmed track ids that were never assigned to any truth; also the number
  of unassigned estimates per step (`n_false` in each step's result).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class Gospa:
    distance: float       # m
    localisation: float   # sum of d^p over the assigned pairs (m^p)
    missed: int           # truths with no estimate
    false: int            # estimates with no truth
    pairs: list           # [(estimate index, truth index)]


def gospa(est, truth, *, c: float = 0.5, p: float = 2.0) -> Gospa:
    """GOSPA (alpha = 2) between estimates (n, 2) and truths (m, 2), in m."""
    X = np.asarray(est, float).reshape(-1, 2)
    Y = np.asarray(truth, float).reshape(-1, 2)
    n, m = len(X), len(Y)
    pairs, loc = [], 0.0
    if n and m:
        d = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=-1)
        cost = np.minimum(d, c) ** p
        r, k = linear_sum_assignment(cost)
        for i, j in zip(r, k):
            if d[i, j] < c:
                pairs.append((int(i), int(j)))
                loc += float(d[i, j] ** p)
    missed, false = m - len(pairs), n - len(pairs)
    total = loc + 0.5 * c ** p * (missed + false)
    return Gospa(total ** (1.0 / p), loc, missed, false, pairs)


@dataclass
class TrackScore:
    gospa: np.ndarray            # (K,) m per step
    missed: np.ndarray           # (K,) truths unmatched per step
    false: np.ndarray            # (K,) estimates unmatched per step
    switches: int                # identity switches
    breaks: int                  # track breaks
    false_tracks: list           # ids of confirmed tracks never matched to a truth
    assignment: list = field(default_factory=list)   # per step {truth id: track id}

    def summary(self) -> dict:
        g = self.gospa
        return {"gospa_mean": float(np.mean(g)) if len(g) else float("nan"),
                "gospa_median": float(np.median(g)) if len(g) else float("nan"),
                "gospa_final": float(g[-1]) if len(g) else float("nan"),
                "switches": self.switches, "breaks": self.breaks,
                "false_tracks": len(self.false_tracks),
                "missed_steps": int(np.count_nonzero(self.missed)),
                "false_steps": int(np.count_nonzero(self.false))}


def score_tracks(steps, *, c: float = 0.5, p: float = 2.0) -> TrackScore:
    """Score a sequence. steps: iterable of (track_ids (n,), track_means (n, 2),
    truth_ids (m,), truth_positions (m, 2)) per time step, all in one frame (body or
    world), m. Truth ids name the true beacons (so truths may come and go)."""
    g, mi, fa, assignment = [], [], [], []
    prev: dict = {}            # truth id -> track id at the previous step (or None)
    last: dict = {}            # truth id -> last track id ever assigned
    ever_matched: set = set()
    all_ids: set = set()
    switches = breaks = 0
    for tids, tmeans, yids, ypos in steps:
        tids = [int(i) for i in np.atleast_1d(tids)]
        yids = [int(i) for i in np.atleast_1d(yids)]
        all_ids.update(tids)
        r = gospa(tmeans, ypos, c=c, p=p)
        g.append(r.distance)
        mi.append(r.missed)
        fa.append(r.false)
        cur = {yids[j]: tids[i] for i, j in r.pairs}
        ever_matched.update(cur.values())
        for y in yids:
            now = cur.get(y)
            if now is not None and y in last and last[y] != now:
                switches += 1
            if now is None and prev.get(y) is not None:
                breaks += 1
            if now is not None:
                last[y] = now
        prev = {y: cur.get(y) for y in yids}
        assignment.append(cur)
    return TrackScore(np.array(g), np.array(mi), np.array(fa), switches, breaks,
                      sorted(all_ids - ever_matched), assignment)


__all__ = ["gospa", "Gospa", "score_tracks", "TrackScore"]
