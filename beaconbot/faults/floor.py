"""Low-friction floor patches: `[faults] slip_patches = [{min, max, friction}]`.

While a tyre's centre is over a patch (world frame, m), its friction is the patch's;
elsewhere the tyre's own (from the MJCF). Reported: when the robot first entered each
patch, and how long each wheel was on it (s)."""

from __future__ import annotations

import numpy as np

from beaconbot.faults.base import Fault


class SlipPatches(Fault):
    def __init__(self, patches):
        self.patches = patches
        self.time = np.zeros((len(patches), 2))      # s on each patch, per wheel
        self.first = [None] * len(patches)           # s, first entered
        self._mu = None                              # the tyres' own friction

    @classmethod
    def build(cls, scenario, rng):
        p = scenario.faults.slip_patches
        return cls(p) if p else None

    def before_physics(self, t, physics, dt):
        if self._mu is None:
            self._mu = [physics.tyre_friction(j) for j in (0, 1)]
        for j in (0, 1):
            x, y = physics.tyre_xy(j)
            mu = self._mu[j]
            for kp, patch in enumerate(self.patches):
                if patch.contains(x, y):
                    mu = patch.friction
                    self.time[kp, j] += dt
                    if self.first[kp] is None:
                        self.first[kp] = t
                    break
            physics.set_tyre_friction(j, mu)

    def report(self, ctx):
        return [{"kind": "slip_patch", "patch": kp, "friction": patch.friction,
                 "first_entered": None if self.first[kp] is None else round(self.first[kp], 6),
                 "wheel_time_s": [round(float(v), 6) for v in self.time[kp]]}
                for kp, patch in enumerate(self.patches)]


__all__ = ["SlipPatches"]
