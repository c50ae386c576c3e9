"""Task `estimate`: the robot runs its `[motion]` for the scenario's duration while its
filters estimate the beacons (the paper's Fig. 6). It succeeds when every beacon's final
estimate from the driving filter (`[control] filter`) lies within ESTIMATE_TOLERANCE of
its true range from the axle midpoint -- not merely because the duration was reached --
and nothing stopped the run."""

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
#: a beacon is located when its final estimate is within this fraction of its true range
ESTIMATE_TOLERANCE = 0.10


class EstimateReferee(Referee):
    judges_collisions = False

    def _initial_lit(self) -> np.ndarray:
        return np.ones(self.n, bool)


class EstimateRules(TaskRules):
    referee_class = EstimateReferee

    def located(self, rec, filter_name: str | None = None) -> list[tuple[int, float | None, float]]:
        """(beacon, final error of the driving filter -- or of `filter_name` -- (m; None:
        never estimated), true range (m)) per beacon, at the last estimate row of each."""
        name = filter_name or rec.control.filter
        last: dict[int, tuple] = {}
        for row in rec.estimates:
            if row[2] == name:
                last[row[1]] = row
        out = []
        for i, b in enumerate(self.sc.beacons):
            r = last.get(i)
            true_range = (math.hypot(r[8], r[9]) if r is not None else
                          math.hypot(b.pos[0] - self.sc.robot.start[0],
                                     b.pos[1] - self.sc.robot.start[1]))
            err = None if r is None else math.hypot(r[3] - r[8], r[4] - r[9])
            out.append((i, err, true_range))
        return out

    def achieved(self, rec) -> bool:
        return all(err is not None and err <= ESTIMATE_TOLERANCE * rng
                   for _, err, rng in self.located(rec))

    def finish_time(self, rec, success: bool, t_end: float) -> float | None:
        return t_end if success else None

    def shortfall(self, rec) -> str:
        bad = []
        for i, err, rng in self.located(rec):
            if err is None:
                bad.append(f"beacon {i} never estimated")
            elif err > ESTIMATE_TOLERANCE * rng:
                bad.append(f"beacon {i} estimated {err:.3g} m off ({100 * err / rng:.0f} % of "
                           f"its {rng:.3g} m range)")
        return (f"not located to {100 * ESTIMATE_TOLERANCE:.0f} % of range: "
                + "; ".join(bad))

    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> None:
        return None

    def min_time_bound(self, hull, limits) -> None:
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
