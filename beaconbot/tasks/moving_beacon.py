"""Task `moving_beacon`: touch the moving beacon of the first stage (or beacon 0)."""

from __future__ import annotations

import numpy as np

from beaconbot.geometry import touch_reach

from beaconbot.tasks.base import Referee, TaskRules, dead_lamps


class MovingBeaconReferee(Referee):
    def _initial_lit(self) -> np.ndarray:
        lit = np.zeros(self.n, bool)
        lit[self.target_of_moving()] = True
        return lit

    def meant_to_touch(self) -> np.ndarray:
        m = np.zeros(self.n, bool)
        m[self.target_of_moving()] = True
        return m

    def _goal_touched(self, t: float, i: int) -> None:
        self.finished_at = t


class MovingBeaconRules(TaskRules):
    referee_class = MovingBeaconReferee

    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> float:
        """The earliest t with |p0 + v_b t - start| - reach <= v_max t (bisection): the
        beacon's straight-line motion met at top speed."""
        sc = self.sc
        start = np.array(sc.robot.start[:2], float)
        b = sc.stages[0].beacons[0] if sc.stages else 0
        p0, vb = np.array(sc.beacons[b].pos, float), np.array(sc.beacons[b].velocity, float)
        lo, hi = 0.0, sc.duration
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.hypot(*(p0 + vb * mid - start)) - reach <= v_max * mid:
                hi = mid
            else:
                lo = mid
        return hi

    def _min_time(self, hull, limits) -> float:
        """The beacon's straight-line motion met at the top speed (`lower_bound` at
        limits.v_top; the acceleration left out)."""
        return self.lower_bound(touch_reach(hull), limits.v_top, limits.omega_spin)

    def shortfall(self, rec) -> str:
        return "time limit reached" + dead_lamps(rec)


__all__ = ["MovingBeaconRules", "MovingBeaconReferee"]
