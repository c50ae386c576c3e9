"""Task `figure_eight`: one gate of two posts that stays lit; drive figure eights through
it: a lap is two passes of the gate in the same direction (round one post, then the
other); `laps` laps. Touching a post is a collision."""

from __future__ import annotations

import math

import numpy as np

from beaconbot.raceline.course import solve_any
from beaconbot.raceline.legs import figure_eight_legs
from beaconbot.tasks.base import BOUND_MARGIN, Event, Referee, TaskRules, dead_lamps


class FigureEightReferee(Referee):
    has_gates = True

    def __init__(self, scenario, hull):
        super().__init__(scenario, hull)
        self.streak = 0                        # passes in one direction in a row
        self._cross_dir = 0.0
        self.laps = 0

    def _gate_passed(self, t: float, st: list, direction: float) -> None:
        # Every pass of a figure eight goes the same way; a pass the other way (backing out
        # through the gate) starts the count again. Passes 1, 2, 3 of a streak are the
        # start, after the loop round one beacon, after the loop round the other: a lap is
        # two loops.
        self.streak = self.streak + 1 if direction == self._cross_dir else 1
        self._cross_dir = direction
        if self.streak > 1 and (self.streak - 1) % 2 == 0:
            self.laps += 1
            self.events.append(Event(t, "lap", st))
            if self.laps >= (self.sc.laps or 1):
                self.finished_at = t


class FigureEightRules(TaskRules):
    referee_class = FigureEightReferee
    LAYOUT_STREAM = 4

    def _extra_path(self, v_max: float, omega_max: float) -> float:
        """Each loop round a post is at least a circle of the turning radius
        v_max / omega_max (two loops a lap)."""
        r_turn = max(v_max / omega_max, 0.0)
        return (self.sc.laps or 1) * 2 * 2 * math.pi * r_turn

    def _min_time(self, hull, limits) -> float:
        """Through the gate, round one post and back through it, round the other and
        back, `laps` times (`raceline.legs.figure_eight_legs`), round either post first:
        the faster."""
        sc = self.sc
        pos = np.array([b.pos for b in sc.beacons], float)
        a, b = sc.stages[0].beacons
        return solve_any([self._course(figure_eight_legs(
            pos[a], pos[b], sc.laps or 1, hull, sc.robot.start[:2], tuple(range(len(pos))),
            first=first, margin=BOUND_MARGIN), pos) for first in (0, 1)], limits, hull).time

    def shortfall(self, rec) -> str:
        return (f"time limit reached after {rec.referee.laps} of {self.sc.laps} laps"
                + dead_lamps(rec))

    @staticmethod
    def draw_layout(rng) -> dict:
        """One gate 0.7-1.0 m wide, its centre 1.5-2.5 m ahead within +-0.3 rad of the
        start heading and square to the line from the start within +-0.3 rad; two laps
        (a random episode keeps the scenario's duration and laps)."""
        d, b = rng.uniform(1.5, 2.5), rng.uniform(-0.3, 0.3)
        w, a = rng.uniform(0.7, 1.0), b + math.pi / 2 + rng.uniform(-0.3, 0.3)
        cx, cy = d * math.cos(b), d * math.sin(b)
        ox, oy = 0.5 * w * math.cos(a), 0.5 * w * math.sin(a)
        return {"beacons": [(cx + ox, cy + oy), (cx - ox, cy - oy)], "stages": [[0, 1]],
                "duration": None, "laps": 2}


__all__ = ["FigureEightRules", "FigureEightReferee"]
