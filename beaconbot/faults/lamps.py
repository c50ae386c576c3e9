"""A beacon's lamp dies: `[faults] beacon_off = [{beacon = i, t = s}]`.

From time t the lamp shows dark whatever the judges' state (it can no longer be seen, so
it can no longer be touched as a goal: the run reports which lamp died and when)."""

from __future__ import annotations

import numpy as np

from beaconbot.faults.base import Fault


class BeaconOff(Fault):
    def __init__(self, off: tuple[tuple[int, float], ...]):
        self.off = off

    @classmethod
    def build(cls, scenario, rng):
        return cls(scenario.faults.beacon_off) if scenario.faults.beacon_off else None

    def lamp_off_times(self, n_beacons: int) -> np.ndarray:
        t = np.full(n_beacons, np.inf)
        for i, tt in self.off:
            t[i] = tt
        return t

    def report(self, ctx):
        return [{"kind": "beacon_off", "beacon": int(i), "t": float(tt),
                 "happened": bool(tt <= ctx.t_end)} for i, tt in self.off]


__all__ = ["BeaconOff"]
