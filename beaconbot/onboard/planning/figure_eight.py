"""The figure-eight planner (task `figure_eight`): through the gate, round one post
(outside it), back to the near side, through the gate again, round the other post; the
waypoints are rebuilt from the estimates every step."""

from __future__ import annotations

import math
from dataclasses import dataclass

from beaconbot.onboard.guidance import psi_through_gate
from beaconbot.onboard.planning.stages import StagePlanner


@dataclass
class FigureEightPlanner(StagePlanner):
    ONLY_STAGE_LIT = False
    phase: str = "go"            # "go": to and through the gate; "loop": round a post
    passes: int = 0
    loop_side: int = 0           # 0: round the second post, 1: round the first
    cross_sign: float = 0.0      # which side of the gate line "through" leads to
    waypoint: int = 0

    def finished(self) -> bool:
        return False

    def active_targets(self, t: float, known):
        """Active sensing does not drive the figure eight."""
        return None

    def _gate_course(self, t, ra, rb, c, normal, side, along, crossed):
        return self._figure_eight(ra, rb, c, normal, side, crossed)

    def _figure_eight(self, ra, rb, c, normal, side, crossed):
        """Gate, then around one beacon (outside it), back to the near side, gate again,
        then around the other one. Waypoints are rebuilt from the estimates every step."""
        if crossed and self.phase == "go":
            if self.cross_sign == 0.0:
                self.cross_sign = math.copysign(1.0, side)    # O' is on the far side now
            self.phase, self.waypoint = "loop", 0
            self.loop_side = 1 - self.loop_side if self.passes else 0
            self.passes += 1
        cx, cy = float(c[0]), float(c[1])
        ra, rb = (float(ra[0]), float(ra[1])), (float(rb[0]), float(rb[1]))   # plain floats
        if self.phase == "go":
            abx, aby = rb[0] - ra[0], rb[1] - ra[1]
            along = -(cx * abx + cy * aby) / max(abx * abx + aby * aby, 1e-12)
            return self._through(ra, rb, c, along, self), 1.0
        nx, ny = float(normal[0]) * self.cross_sign, float(normal[1]) * self.cross_sign
        px, py = rb if self.loop_side == 0 else ra
        on = max(math.hypot(px - cx, py - cy), 1e-9)
        ox, oy = (px - cx) / on, (py - cy) / on
        # waypoints: outside the post on the far side, then outside it on the near side
        wps = [(px + 0.45 * ox + 0.35 * nx, py + 0.45 * oy + 0.35 * ny),
               (px + 0.55 * ox - 0.55 * nx, py + 0.55 * oy - 0.55 * ny)]
        w = wps[self.waypoint]
        if math.hypot(*w) < 0.2:
            self.waypoint += 1
            if self.waypoint >= len(wps):
                self.phase = "go"
                self._gate_prev_x = None
                return psi_through_gate(ra, rb), 1.0
            w = wps[self.waypoint]
        self.plan = (1, w[0], w[1], math.nan, math.nan)
        return math.atan2(w[1], w[0]), 1.0


__all__ = ["FigureEightPlanner"]
