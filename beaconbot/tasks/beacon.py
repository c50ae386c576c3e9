"""Task `beacon`: drive to the lit beacon and touch it; it goes dark and the next stage's
beacon lights up. Stages in order, one beacon each; only the current stage's beacon is
lit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from beaconbot.config.schema import Beacon, RobotConfig, Scenario
from beaconbot.tasks.base import Referee, TaskRules, dead_lamps

#: random layouts (the batch engine's, `random_episode`): beacons uniform in area in an
#: annulus of this range (m) round the start, this far apart (m); the start uniform in
#: +- LAYOUT_START_JITTER m round the scenario's, its heading uniform in [-pi, pi)
LAYOUT_RANGE = (0.8, 3.0)
LAYOUT_SPACING = 0.8
LAYOUT_START_JITTER = 0.5


class StageReferee(Referee):
    """Stages in order; only the current stage's beacons are lit, and a stage of one
    beacon is done by touching it (beacon, gates)."""

    relights = True

    def meant_to_touch(self) -> np.ndarray:
        m = np.zeros(self.n, bool)
        if self.stage < len(self.sc.stages):
            st = self.sc.stages[self.stage].beacons
            if len(st) == 1:
                m[st[0]] = True
        return m


class StagedRules(TaskRules):
    """Rules of the tasks with a course card of stages (beacon, gates, snake)."""

    def shortfall(self, rec) -> str:
        r, sc = rec.referee, self.sc
        why = "time limit reached"
        if r.stage < len(sc.stages):
            why += (f" at stage {r.stage} of {len(sc.stages)} "
                    f"(beacons {list(sc.stages[r.stage].beacons)})")
        return why + dead_lamps(rec)


class BeaconRules(StagedRules):
    referee_class = StageReferee

    def random_episode(self, seed: int) -> Scenario:
        """This scenario with a random start and beacons, drawn from
        `np.random.default_rng([seed, 0xBEAC])` (a stream apart from the camera's): the
        start position uniform within +-LAYOUT_START_JITTER m of the scenario's, the start
        heading uniform in [-pi, pi), and each beacon uniform (in area) in the annulus
        LAYOUT_RANGE m round the start, at least LAYOUT_SPACING m from the others -- so
        every layout passes the scenario rules (no overlaps, start clear). Stages, camera
        and the rest are the scenario's."""
        sc = self.sc
        g = np.random.default_rng([seed, 0xBEAC])
        x0 = float(sc.robot.start[0] + g.uniform(-LAYOUT_START_JITTER, LAYOUT_START_JITTER))
        y0 = float(sc.robot.start[1] + g.uniform(-LAYOUT_START_JITTER, LAYOUT_START_JITTER))
        h0 = float(g.uniform(-math.pi, math.pi))
        pts: list[tuple[float, float]] = []
        lo, hi = LAYOUT_RANGE
        while len(pts) < len(sc.beacons):
            r = math.sqrt(g.uniform(lo * lo, hi * hi))
            a = g.uniform(-math.pi, math.pi)
            p = (round(x0 + r * math.cos(a), 6), round(y0 + r * math.sin(a), 6))
            if all(math.dist(p, q) >= LAYOUT_SPACING for q in pts):
                pts.append(p)
        return replace(sc, seed=int(seed), beacons=tuple(Beacon(pos=p) for p in pts),
                       robot=RobotConfig(start=(x0, y0, h0)))

__all__ = ["BeaconRules", "StageReferee", "StagedRules"]
