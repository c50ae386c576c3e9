"""The snake planner: a slalom of gates in order, all posts lit (task `snake`).

With identities the course card's gates are passed as `StagePlanner` passes any gate.
With anonymous bearings the tracker's "gates" binding (`onboard.tracking.binding`) hands
the planner the course direction (`Estimates.course`: the start heading), the course
axis offset, every confirmed track as an obstacle and, for a lone post, a point to look
at; while the next gate's posts are not both resolved the robot explores (`_explore`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.geometry import wrap_angle_float
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.planning.stages import StagePlanner


@dataclass
class SnakePlanner(StagePlanner):
    ONLY_STAGE_LIT = False      # every post is lit from the start

    def active_targets(self, t: float, known):
        """Active sensing does not drive the snake."""
        return None

    def _unresolved_gate(self, est: Estimates, a: int, b: int):
        if est.course is not None:
            return self._explore(est)
        return super()._unresolved_gate(est, a, b)

    EXPLORE_SPEED = 0.45   # speed scale while the next gate is not yet resolved
    #: m: while exploring, head for the course axis this far ahead (est.axis_offset; 0: off).
    #: The gates sit across the axis (TrackerEstimates.HALF_SIDE), so from near it the next
    #: gate's posts stay in view; 1.3 m off it a post can pass outside the 60 deg view
    #: before it is located. Snake, identities off, layouts 0-99 / 100-199: 71 / 71 of 100
    #: without, 74 / 72 with 3 m (72 on 0-99 with 1.5 m; 75 / 69 with 6 m): a small gain.
    AXIS_LOOKAHEAD = 3.0
    EXPLORE_MARGIN = 0.1   # m: clearance kept from a track's line of sight while exploring
    EXPLORE_NEAR = 0.5     # m: a track's range is taken as at least this (clearance angle)
    EXPLORE_MAX_TURN = math.radians(70)   # rad: farthest off the course direction
    #: m: a post this close to O' may be hit by the hull's rear corners (0.23 m from O')
    #: when the robot turns: then it does not
    SWING_RADIUS = 0.36

    def _explore(self, est: Estimates):
        """Anonymous snake, next gate not yet resolved (its posts' ranges are still poor):
        drive on slowly along the course direction (`est.course`, the slalom's direction:
        the start heading) -- turned aside just enough to keep every track's line of sight
        clear by the hull's half width plus EXPLORE_MARGIN at the track's estimated range (at
        least EXPLORE_NEAR). Moving across the posts' lines of sight gives the parallax
        their ranges need; turning in place would give none. (A weave of +-0.4 rad about
        the course direction, for more parallax, lowered success on 100 random layouts
        from 38 to 21.) With est.axis_offset the direction aimed at is turned towards the
        course axis (AXIS_LOOKAHEAD) and the clear direction nearest to it is taken.
        Called only with est.course set (the tracker's "gates" mode)."""
        obs = est.obstacles if est.obstacles is not None else np.zeros((0, 2))
        if len(obs) and np.hypot(obs[:, 0], obs[:, 1]).min() < self.SWING_RADIUS:
            # a post beside the hull: turning would swing the rear into it; drive on straight
            self.plan = (1, 1.0, 0.0, math.nan, math.nan)
            return 0.0, self.EXPLORE_SPEED
        if est.look is not None:
            # a lone post close by, its partner not in sight: turn in place to look where
            # the partner would be (bring that point well inside the view)
            brg = math.atan2(est.look[1], est.look[0] + self.camera_d)
            self.plan = (1, float(est.look[0]), float(est.look[1]), math.nan, math.nan)
            return brg, 0.0
        rel = est.course
        brg = np.arctan2(obs[:, 1], obs[:, 0]) - rel            # course-relative bearings
        rng = np.maximum(np.hypot(obs[:, 0], obs[:, 1]), self.EXPLORE_NEAR)
        half = np.arctan2(self.hull.half_width + BEACON_RADIUS + self.EXPLORE_MARGIN, rng)
        ahead = np.abs(brg) < math.pi / 2
        lo, hi = (brg - half)[ahead], (brg + half)[ahead]
        best = None
        x0 = 0.0
        if est.axis_offset is not None and self.AXIS_LOOKAHEAD > 0:
            x0 = -math.atan2(est.axis_offset, self.AXIS_LOOKAHEAD)
        for x in [x0, *lo.tolist(), *hi.tolist()]:
            if abs(x) > self.EXPLORE_MAX_TURN or np.any((lo < x - 1e-9) & (x + 1e-9 < hi)):
                continue
            if best is None or abs(x - x0) < abs(best - x0):
                best = x
        if best is None:
            return self._search()
        psi = wrap_angle_float(best + rel)
        self.plan = (1, math.cos(psi), math.sin(psi), math.nan, math.nan)
        return psi, self.EXPLORE_SPEED


__all__ = ["SnakePlanner"]
