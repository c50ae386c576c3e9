"""Task `gates`: a course of single beacons (touch them) and gates (drive between the two
posts: O' crosses the segment between them), in order; only the current stage is lit,
and touching a gate's post is a collision."""

from __future__ import annotations

import math

import numpy as np

from beaconbot.tasks.base import far_enough
from beaconbot.tasks.beacon import StagedRules, StageReferee


class GatesReferee(StageReferee):
    has_gates = True


class GatesRules(StagedRules):
    referee_class = GatesReferee
    LAYOUT_STREAM = 0

    @staticmethod
    def draw_layout(rng) -> dict:
        """3-5 stages 1.5-2.3 m apart along a wandering course (+-1 rad a stage), half
        single beacons and half gates 0.7-1.0 m wide across it; beacons 0.6 m apart and
        0.6 m from the start; 30 s plus 15 s a stage."""
        beacons, stages = [], []
        pos, heading = np.zeros(2), 0.0
        for k in range(int(rng.integers(3, 6))):
            for _ in range(200):
                h = heading + rng.uniform(-1.0, 1.0)
                dist = rng.uniform(1.5, 2.3)
                c = pos + dist * np.array([math.cos(h), math.sin(h)])
                if rng.random() < 0.5:   # a single beacon
                    cand = [c]
                else:                     # a gate across the direction of travel
                    w = rng.uniform(0.7, 1.0)
                    a = h + math.pi / 2 + rng.uniform(-0.5, 0.5)
                    off = 0.5 * w * np.array([math.cos(a), math.sin(a)])
                    cand = [c + off, c - off]
                if all(far_enough(q, beacons, 0.6) and np.hypot(*q) > 0.6 for q in cand):
                    break
            idx = list(range(len(beacons), len(beacons) + len(cand)))
            beacons += cand
            stages.append(idx)
            pos, heading = c, h
        return {"beacons": beacons, "stages": stages, "duration": 30.0 + 15.0 * len(stages)}


__all__ = ["GatesRules", "GatesReferee"]
