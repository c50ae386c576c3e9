"""Drive faults: a sagging supply (`[faults] saturation = {u_max, t}`: the motor voltages
clamped to +-u_max V from time t) and a seized wheel (`stuck_wheel = {wheel, t}`: a huge
viscous damping on its joint from time t). The robot is not told: it may notice a stuck
wheel on its encoders (`onboard.control.watchdog`)."""

from __future__ import annotations

import numpy as np

from beaconbot.config.schema import WHEELS
from beaconbot.faults.base import Fault

#: viscous damping (N m s/rad) on a seized wheel's joint: the motor's 1.1 N m stall torque
#: turns it at ~0.05 rad/s (implicitfast integrates joint damping implicitly: stable)
STUCK_DAMPING = 20.0


class Saturation(Fault):
    def __init__(self, u_max: float, t0: float):
        self.u_max, self.t0 = u_max, t0
        self.clamped = 0                   # control steps at which a voltage was clamped

    @classmethod
    def build(cls, scenario, rng):
        fl = scenario.faults
        return cls(fl.u_max, fl.u_max_t) if fl.u_max is not None else None

    def actuate(self, t, u):
        if t < self.t0:
            return u
        uc = np.clip(u, -self.u_max, self.u_max)
        self.clamped += int(np.any(uc != np.asarray(u)))
        return uc

    def report(self, ctx):
        return [{"kind": "saturation", "u_max": self.u_max, "t": self.t0,
                 "clamped_steps": self.clamped}]


class StuckWheel(Fault):
    def __init__(self, wheel: str, t0: float):
        self.wheel, self.t0 = wheel, t0
        self.applied = False

    @classmethod
    def build(cls, scenario, rng):
        fl = scenario.faults
        return cls(fl.stuck_wheel, fl.stuck_t) if fl.stuck_wheel else None

    def before_physics(self, t, physics, dt):
        if not self.applied and t >= self.t0:
            physics.seize_wheel(WHEELS.index(self.wheel), STUCK_DAMPING)
            self.applied = True

    def report(self, ctx):
        return [{"kind": "stuck_wheel", "wheel": self.wheel, "t": self.t0,
                 "happened": self.applied,
                 "detected": ctx.stop_reason.startswith(f"{self.wheel} wheel stuck")}]


__all__ = ["Saturation", "StuckWheel", "STUCK_DAMPING"]
