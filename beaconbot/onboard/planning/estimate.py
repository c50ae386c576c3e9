"""The estimate task's planner: the robot does not drive to anything; its motion is the
scenario's `[motion]` (open loop, or active sensing over every beacon it knows)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaconbot.onboard.planning.base import Planner


@dataclass
class EstimatePlanner(Planner):
    #: active sensing is the whole motion: no time caps, no hand-over to the guidance
    ACTIVE_HANDOVER = False

    def active_targets(self, t: float, known):
        """[motion] mode = "active": look at every beacon known so far, the whole run."""
        if t < self.back_until or t < self.hold_until:
            return None
        tg = tuple(int(i) for i in np.flatnonzero(known))
        return (tg, False) if tg else None


__all__ = ["EstimatePlanner"]
