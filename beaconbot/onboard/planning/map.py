"""The map planner (task `map`): look around, then drive past each poorly known beacon
sideways for parallax, until every beacon found is known to MAP_GOOD; it then declares
the map done (`map_done`). The robot's map (`map.csv`) is its driving filters' estimates
placed in the world by dead reckoning (`onboard.estimation.bank.FilterBank.world_map`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.planning.base import Planner


@dataclass
class MapPlanner(Planner):
    NEEDS_COV = True
    MAKES_MAP = True
    _mapping: dict = field(default_factory=dict)

    def _goal_step(self, t: float, est: Estimates):
        return self._map(t, est)

    MAP_GOOD = 0.04        # m: a beacon counts as mapped when sqrt(trace P) is below this
    MAP_LOOK_PSI = 0.5     # rad: turn-in-place command of a look-around (k psi = 1.5 rad/s)
    MAP_LOOK_S = 4.6       # s: a full turn at that rate, with margin
    MAP_LOOK_EVERY = 20.0  # s between look-arounds while surveying
    MAP_PASS_OFFSET = 0.6  # m: pass a beacon at this lateral distance (parallax, no touch)

    def _map(self, t: float, est: Estimates):
        """Explore to map every beacon: look around (turn in place once) to find beacons,
        then drive past the nearest poorly known beacon at MAP_PASS_OFFSET to its side --
        sideways motion of the camera gives the parallax that fixes its range -- and look
        around again now and then. Done when every beacon found is known to MAP_GOOD and a
        look-around found no new one."""
        st = self._mapping
        n_known = int(np.count_nonzero(est.known))
        if t < st.get("look_until", -1.0):
            return self.MAP_LOOK_PSI, 0.0
        if "look_from" in st:                      # a look-around just ended
            st["new_in_look"] = n_known > st.pop("look_from")
        if "looked_at" not in st or t - st["looked_at"] > self.MAP_LOOK_EVERY:
            return self._map_look(t, n_known)
        cand = []
        for i in np.flatnonzero(est.known):
            sd = math.sqrt(max(float(np.trace(est.cov[i])), 0.0)) if est.cov is not None else 1.0
            if sd > self.MAP_GOOD:
                cand.append((math.hypot(*est.mean[i]), int(i)))
        if not cand:
            if n_known and st.get("new_in_look") is False:
                self.map_done = True             # a look found nothing new: all mapped
                return None, 0.0
            return self._map_look(t, n_known)    # look once more before calling it done
        i = st.get("target")
        if i is None or i not in [c[1] for c in cand]:
            i = min(cand)[1]
            st["target"] = i
        px, py = float(est.mean[i][0]), float(est.mean[i][1])
        r = max(math.hypot(px, py), 1e-9)
        side = -1.0 if py >= 0 else 1.0          # pass between the robot's line and the beacon
        wx, wy = px + side * self.MAP_PASS_OFFSET * (-py / r), py + side * self.MAP_PASS_OFFSET * (px / r)
        self.plan = (1, wx, wy, math.nan, math.nan)
        if math.hypot(wx, wy) < 0.3:
            st["target"] = None                  # passed it: the next one (or it again)
        psi = math.atan2(wy, wx)
        corr = self._steer_clear(est, psi)
        return psi + corr, (0.5 if corr else 1.0)      # slower while steering round a post

    def _steer_clear(self, est: Estimates, psi: float) -> float:
        """Explorer only: a heading correction (rad) away from known beacons in the swath
        the robot is about to sweep (it is not meant to touch any of them). Zero when the
        way is clear; at most 0.8 rad."""
        need = self.hull.half_width + BEACON_RADIUS + 0.12
        c, s = math.cos(psi), math.sin(psi)
        corr = 0.0
        for i in np.flatnonzero(est.known):
            px, py = float(est.mean[i][0]), float(est.mean[i][1])
            along, across = c * px + s * py, -s * px + c * py
            if -0.1 < along < 1.0 and abs(across) < need:
                corr += (-1.0 if across > 0 else 1.0) * 0.8 * (need - abs(across)) / need \
                    * (1.0 - max(along, 0.0) / 1.0)
        return max(-0.8, min(0.8, corr))

    def _map_look(self, t: float, n_known: int):
        st = self._mapping
        st["looked_at"] = t
        st["look_until"] = t + self.MAP_LOOK_S
        st["look_from"] = n_known
        return self.MAP_LOOK_PSI, 0.0


__all__ = ["MapPlanner"]
