"""The heap planner (task `heap`): touch every lit beacon once, in any order.

The order over the beacons the robot knows of is re-planned every REPLAN_S
(`tours.plan_order`: exhaustive up to 8 beacons, else a 2-opt / or-opt local search
from the previous order, on path length plus HEAP_TURN_COST per radian of heading
change; incremental in a large heap: at most HEAP_REPLAN_TRIES beacons looked from, the
near end of the tour first, moves saving less than HEAP_MIN_GAIN ignored), with hysteresis: the current target is kept unless the new plan is clearly
better (range estimates wander; a target flip-flop costs more than a slightly worse
order). Up to EXACT_UP_TO known beacons the choice is made every step; above, at the
re-plans only (each step would otherwise cost two tours' worth of arithmetic). A beacon believed touched
but seen lit again was not touched after all."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.tours import EXACT_UP_TO, plan_order, tour_cost
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.planning.base import Planner

#: m of path charged per radian of heading change when ordering a heap: part of the time a
#: turn costs (turning in place at omega_max costs v_max/omega_max = 0.175 m/rad; most
#: turning happens on the move). Small enough that the chosen path stays within 5% of
#: the shortest order (tests/test_closed_loop.py).
HEAP_TURN_COST = 0.08
#: m: the least saving for which a re-plan changes the order (`tours.plan_order`): below
#: the range estimates' wander between re-plans (centimetres), so a smaller saving is
#: noise -- and chasing such moves through a large heap was most of a re-plan's cost.
#: Exhaustive orders (up to EXACT_UP_TO beacons) are not affected.
HEAP_MIN_GAIN = 0.005
#: a re-plan looks from at most this many beacons (`tours.plan_order`'s max_tries), the
#: tour's near end first: a heap of hundreds re-planned in full every REPLAN_S took most
#: of the run; the next re-plan goes on from this one's order
HEAP_REPLAN_TRIES = 60


@dataclass
class HeapPlanner(Planner):
    ACTIVE_AVOIDS_OTHERS = False
    _order: list = field(default_factory=list)
    _replan_at: float = -1.0
    _pick: int = -1

    def targets(self) -> list[int]:
        return [i for i in range(len(self.scenario.beacons)) if i not in self.touched]

    def _goal_step(self, t: float, est: Estimates):
        # the targets (untouched) as this step began, that it knows of: one numpy pass
        untouched = np.ones(len(self.scenario.beacons), bool)
        untouched[list(self.touched)] = False
        for i in list(self.touched):      # seen lit again: it was not touched after all
            if est.last_seen[i] > self.touched_at.get(i, -math.inf) + 0.3:
                self.touched.discard(i)
        known = np.flatnonzero(np.asarray(est.known, bool) & untouched).tolist()
        if not known:          # nothing left that it knows of: look around
            return self._search()
        i = self._choose(t, known, est.mean[known])
        self.target = i
        r = self._touch(i, est, t)
        if r == "done":
            self.touched.add(i)
            self.touched_at[i] = t
            self.back_until = t + self.BACK_UP_S
            return self._step(t, est)
        return r

    def _choose(self, t: float, known: list[int], pts) -> int:
        """The next target among the known untouched beacons (positions pts)."""
        if (len(known) > EXACT_UP_TO and t < self._replan_at and self.target in known
                and self._pick in known):
            return self._pick     # a big heap's choice is revisited at its re-plans only
        where = {j: k for k, j in enumerate(known)}
        replan = t >= self._replan_at or self.target not in where
        if replan:
            # from the last order: a re-plan of a big heap improves it, not starts anew
            start = [where[j] for j in self._order if j in where]
            self._order = [known[k] for k in plan_order(pts, turn_radius=HEAP_TURN_COST,
                                                         start=start, min_gain=HEAP_MIN_GAIN,
                                                         max_tries=HEAP_REPLAN_TRIES)]
            self._replan_at = t + self.REPLAN_S
        planned = set(self._order)
        order = [where[j] for j in self._order if j in where]
        order += [k for k in range(len(known)) if known[k] not in planned]
        i = known[order[0]]
        # hysteresis: keep the current target unless the new plan is clearly better
        cur = self.target
        if cur in where and cur != i:
            rest = [where[cur]] + [k for k in order if known[k] != cur]
            if tour_cost(pts, rest, turn_radius=HEAP_TURN_COST) < 1.15 * tour_cost(
                    pts, order, turn_radius=HEAP_TURN_COST):
                i = cur
        self._pick = i
        return i

    def active_targets(self, t: float, known):
        """Active sensing drives to the current target (to touch it)."""
        if t < self.back_until or t < self.hold_until:
            return None
        i = self.target
        if i < 0 or not known[i] or i in self.touched:
            return None
        return (i,), True


__all__ = ["HeapPlanner", "HEAP_TURN_COST"]
