"""The moving-beacon planner (task `moving_beacon`): chase the target beacon, aiming
where it will be (the moving-beacon filter's velocity, `onboard.estimation.moving`);
it is never believed touched -- the robot chases it until the judges say so."""

from __future__ import annotations

import math
from dataclasses import dataclass

from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.planning.stages import StagePlanner


@dataclass
class MovingBeaconPlanner(StagePlanner):
    ONLY_STAGE_LIT = False

    def targets(self) -> list[int]:
        sc = self.scenario
        return [sc.stages[0].beacons[0] if sc.stages else 0]

    def finished(self) -> bool:
        return bool(self.touched)

    def _touch(self, i: int, est: Estimates, t: float):
        p = est.mean[i]
        dist = math.hypot(p[0], p[1])
        return math.atan2(p[1], p[0]), max(0.5, min(1.0, (dist - self.reach) / 0.5))

    def _believed_touched(self, t: float, i: int) -> None:
        self.touched.add(i)

    def active_targets(self, t: float, known):
        """Active sensing does not drive the moving beacon."""
        return None


__all__ = ["MovingBeaconPlanner"]
