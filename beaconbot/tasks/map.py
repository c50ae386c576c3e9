"""Task `map`: explore the arena and map every beacon (world frame); done when the robot
says so. Success: every beacon in the robot's map (`map.csv`), the median error within
MAP_TOLERANCE, no beacon mapped twice and no point of the map where there is no beacon,
without touching a beacon. The map is scored without its labels (with anonymous lamps
they are the robot's own numbers): `score_map`, GOSPA among its figures."""

from __future__ import annotations

import numpy as np

from beaconbot.tasks.base import Referee, TaskRules, dead_lamps, far_enough


def score_map(truth, est, c: float) -> dict:
    """A map (est (M, 2) m, world frame, no labels needed) against the beacons (truth
    (B, 2)): the optimal assignment of map points to beacons (Hungarian, on distance)
    keeps the pairs closer than c as mapped beacons; an unassigned map point within c of
    a beacon is a duplicate (a lamp mapped twice), one farther from every beacon a ghost.
    GOSPA (p = 2, alpha = 2, cut-off c; Rahmathullah, Garcia-Fernandez and Svensson 2017):
    sqrt(sum of the assigned pairs' min(d, c)^2 + c^2 / 2 (missed + false points)), m."""
    from scipy.optimize import linear_sum_assignment
    B, M = len(truth), len(est)
    d = np.hypot(*(est[:, None, :] - truth[None, :, :]).transpose(2, 0, 1)) if M and B \
        else np.zeros((M, B))
    rows, cols = linear_sum_assignment(np.minimum(d, c) ** 2) if M and B else ([], [])
    pairs = [(i, j) for i, j in zip(rows, cols) if d[i, j] < c]
    err = [float(d[i, j]) for i, j in pairs]
    free = sorted(set(range(M)) - {i for i, _ in pairs})
    dup = sum(1 for i in free if B and d[i].min() < c)
    gospa2 = float(sum(e * e for e in err)) + 0.5 * c * c * ((B - len(pairs)) + (M - len(pairs)))
    return {"beacons": B, "mapped": len(pairs), "in_map": M,
            "median_error": round(float(np.median(err)), 6) if err else None,
            "max_error": round(max(err), 6) if err else None,
            "duplicates": dup, "ghosts": len(free) - dup,
            "gospa": round(float(np.sqrt(gospa2)), 6), "gospa_cutoff": c}


class MapReferee(Referee):
    def _initial_lit(self) -> np.ndarray:
        return np.ones(self.n, bool)


class MapRules(TaskRules):
    referee_class = MapReferee
    LAYOUT_STREAM = 3
    MAP_TOLERANCE = 0.10      # m: the map succeeds when the median error is within this

    GOSPA_C = 0.3             # m: GOSPA's cut-off (half the beacons' least spacing)

    def quality(self, rec) -> dict | None:
        """The robot's map scored against the truth (`score_map`): beacons mapped, their
        median and largest world-position error (m), duplicates, ghosts and GOSPA;
        complete = all mapped, the median error within MAP_TOLERANCE, no duplicate and no
        ghost."""
        if rec.map_rows is None:
            return None
        truth = np.array([b.pos for b in self.sc.beacons], float)
        q = score_map(truth, np.array([r[1:3] for r in rec.map_rows], float).reshape(-1, 2),
                      self.GOSPA_C)
        q["complete"] = bool(q["mapped"] == len(truth) and q["median_error"] is not None
                             and q["median_error"] <= self.MAP_TOLERANCE
                             and q["duplicates"] == 0 and q["ghosts"] == 0)
        return q

    def achieved(self, rec) -> bool:
        q = self.quality(rec)
        return q is not None and q["complete"]

    def finish_time(self, rec, success: bool, t_end: float) -> float | None:
        if rec.map_rows is None:
            return None
        return rec.map_time if (success and rec.map_time is not None) else (
            t_end if success else None)

    def shortfall(self, rec) -> str | None:
        q = self.quality(rec)
        if q is None:
            return "time limit reached" + dead_lamps(rec)
        return (f"map incomplete: {q['mapped']} of {q['beacons']} beacons mapped, median "
                f"error {q['median_error']} m (tolerance {self.MAP_TOLERANCE} m), "
                f"{q['duplicates']} duplicates, {q['ghosts']} ghosts")

    def summary_extra(self, rec) -> dict:
        q = self.quality(rec)
        return {} if q is None else {"map": q}

    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> None:
        return None

    def min_time_bound(self, hull, limits) -> None:
        return None

    @staticmethod
    def draw_layout(rng) -> dict:
        """Twelve beacons in a 6 m x 6 m arena around the start, 0.6 m apart and 0.7 m
        from it; 120 s."""
        beacons = []
        while len(beacons) < 12:
            p = rng.uniform([-3.0, -3.0], [3.0, 3.0])
            if np.hypot(*p) > 0.7 and far_enough(p, beacons, 0.6):
                beacons.append(p)
        return {"beacons": beacons, "stages": [], "duration": 120.0}


__all__ = ["MapRules", "MapReferee", "score_map"]
