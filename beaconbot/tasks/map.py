"""Task `map`: explore the arena and map every beacon (world frame); done when the robot
says so. Success: every beacon in the robot's map (`map.csv`) and the median error within
MAP_TOLERANCE, without touching a beacon."""

from __future__ import annotations

import numpy as np

from beaconbot.tasks.base import Referee, TaskRules, dead_lamps, far_enough


class MapReferee(Referee):
    def _initial_lit(self) -> np.ndarray:
        return np.ones(self.n, bool)


class MapRules(TaskRules):
    referee_class = MapReferee
    LAYOUT_STREAM = 3
    MAP_TOLERANCE = 0.10      # m: the map succeeds when the median error is within this

    def quality(self, rec) -> dict | None:
        """The robot's map scored against the truth: how many beacons are in it, their
        median and largest world-position error (m); complete = all mapped and the median
        error within MAP_TOLERANCE."""
        if rec.map_rows is None:
            return None
        truth = np.array([b.pos for b in self.sc.beacons], float)
        err = [float(np.hypot(x - truth[i, 0], y - truth[i, 1]))
               for i, x, y, *_ in rec.map_rows]
        med = float(np.median(err)) if err else None
        return {"beacons": len(truth), "mapped": len(err),
                "median_error": None if med is None else round(med, 6),
                "max_error": round(max(err), 6) if err else None,
                "complete": bool(len(err) == len(truth) and med is not None
                                 and med <= self.MAP_TOLERANCE)}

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
                f"error {q['median_error']} m (tolerance {self.MAP_TOLERANCE} m)")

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


__all__ = ["MapRules", "MapReferee"]
