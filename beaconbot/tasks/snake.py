"""Task `snake`: a slalom of gates, all posts lit from the start; pass the gates in order.
Touching any post is a collision."""

from __future__ import annotations

import numpy as np

from beaconbot.tasks.base import Referee
from beaconbot.tasks.beacon import StagedRules


class SnakeReferee(Referee):
    has_gates = True

    def _initial_lit(self) -> np.ndarray:
        lit = np.zeros(self.n, bool)
        for s in self.sc.stages:
            lit[list(s.beacons)] = True
        return lit


class SnakeRules(StagedRules):
    referee_class = SnakeReferee
    LAYOUT_STREAM = 1

    @staticmethod
    def draw_layout(rng) -> dict:
        """3-5 gates 0.75-0.95 m wide, 1.3-1.8 m apart along x from x = 1.5 m, centred
        alternately 0.2-0.4 m either side of the axis (+-0.1 m); 20 s plus 10 s a gate."""
        beacons, stages = [], []
        n = int(rng.integers(3, 6))
        spacing = rng.uniform(1.3, 1.8)
        sway = rng.uniform(0.2, 0.4)
        w = rng.uniform(0.75, 0.95)
        for k in range(n):
            cx = 1.5 + k * spacing
            cy = sway * (1 if k % 2 else -1) + rng.uniform(-0.1, 0.1)
            beacons += [np.array([cx, cy - w / 2]), np.array([cx, cy + w / 2])]
            stages.append([2 * k, 2 * k + 1])
        return {"beacons": beacons, "stages": stages, "duration": 20.0 + 10.0 * n}


__all__ = ["SnakeRules", "SnakeReferee"]
