"""Task `estimate`: no goal; the robot runs its `[motion]` for the scenario's duration
while its filters estimate the beacons (the paper's Fig. 6). It succeeds when it ran to
the end without a collision or a fault stopping it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from beaconbot.config.schema import Beacon
from beaconbot.tasks.base import Referee, TaskRules

#: random layouts (`random_episode`): each beacon at a uniform range (m) from the start
#: and a uniform bearing within +-LAYOUT_BEARING_DEG of the start heading
LAYOUT_RANGE = (1.0, 3.0)
LAYOUT_BEARING_DEG = 30.0


class EstimateReferee(Referee):
    judges_collisions = False

    def _initial_lit(self) -> np.ndarray:
        return np.ones(self.n, bool)


class EstimateRules(TaskRules):
    referee_class = EstimateReferee

    def achieved(self, rec) -> bool:
        return True

    def finish_time(self, rec, success: bool, t_end: float) -> float:
        return t_end

    def shortfall(self, rec) -> None:
        return None

    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> None:
        return None

    def random_episode(self, seed: int):
        """This scenario with every beacon at a uniform range in LAYOUT_RANGE from the
        start and a uniform bearing within +-LAYOUT_BEARING_DEG of the start heading,
        drawn from SeedSequence(seed, spawn_key=(1,)) (a stream apart from the camera's)."""
        sc = self.sc
        x0, y0, h0 = sc.robot.start
        g = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
        r = g.uniform(*LAYOUT_RANGE, len(sc.beacons))
        a = h0 + np.radians(g.uniform(-LAYOUT_BEARING_DEG, LAYOUT_BEARING_DEG, len(sc.beacons)))
        return replace(sc, seed=int(seed), beacons=tuple(
            Beacon(pos=(float(x0 + ri * math.cos(ai)), float(y0 + ri * math.sin(ai))))
            for ri, ai in zip(r, a)))


__all__ = ["EstimateRules", "EstimateReferee"]
