"""Task `heap`: every beacon lit; touch each once, in any order; a touched beacon goes
dark. Brushing a dark one is not a collision (there is nothing else to collide with)."""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import plan_order, ranked_orders
from beaconbot.raceline.course import solve_any
from beaconbot.raceline.legs import touch_leg
from beaconbot.tasks.base import Referee, TaskRules, dead_lamps, far_enough

#: orders of the heap solved in full for the minimum-time bound
HEAP_ORDERS = 6


class HeapReferee(Referee):
    def _initial_lit(self) -> np.ndarray:
        return np.ones(self.n, bool)

    def meant_to_touch(self) -> np.ndarray:
        return self.lit.copy()

    def _goal_touched(self, t: float, i: int) -> None:
        self.lit[i] = False
        if not self.lit.any():
            self.finished_at = t


class HeapRules(TaskRules):
    referee_class = HeapReferee
    LAYOUT_STREAM = 2

    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> float:
        """The best order (exhaustive up to 8 beacons, else the planner's heuristic,
        which is then not a strict bound), each touch needing O' within `reach`."""
        sc = self.sc
        start = np.array(sc.robot.start[:2], float)
        pts = np.array([np.array(b.pos, float) for b in sc.beacons]) - start
        c, s_ = math.cos(sc.robot.start[2]), math.sin(sc.robot.start[2])
        body = np.stack([c * pts[:, 0] + s_ * pts[:, 1], -s_ * pts[:, 0] + c * pts[:, 1]], -1)
        order = plan_order(body)
        length, cur = 0.0, np.zeros(2)
        for k, i in enumerate(order):
            d = float(np.hypot(*(body[i] - cur)))
            length += max(0.0, d - (reach if k == 0 else 2 * reach))
            cur = body[i]
        return length / v_max

    def _min_time(self, hull, limits) -> float:
        """The fastest of the HEAP_ORDERS orders that rank best by path length and
        turning (`geometry.ranked_orders`: every order up to 8 beacons; the two fastest
        of a rough search solved in full); every beacon may be brushed (a lit one is a
        touch, a dark one done with)."""
        sc = self.sc
        pos = np.array([b.pos for b in sc.beacons], float)
        return solve_any([self._course([touch_leg(pos[i], hull, limits) for i in order], pos)
                          for order in ranked_orders(sc.robot.start, pos, HEAP_ORDERS)],
                         limits, hull, keep=2).time

    def shortfall(self, rec) -> str:
        return (f"time limit reached with {int(rec.referee.lit.sum())} beacon(s) not touched"
                + dead_lamps(rec))

    @staticmethod
    def draw_layout(rng) -> dict:
        """4-7 beacons in x in [-1, 3.5] m, y in [-2, 2] m, 0.6 m apart and 0.7 m from the
        start; 20 s plus 12 s a beacon."""
        n = int(rng.integers(4, 8))
        beacons = []
        while len(beacons) < n:
            p = rng.uniform([-1.0, -2.0], [3.5, 2.0])
            if np.hypot(*p) > 0.7 and far_enough(p, beacons, 0.6):
                beacons.append(p)
        return {"beacons": beacons, "stages": [], "duration": 20.0 + 12.0 * n}


__all__ = ["HeapRules", "HeapReferee"]
