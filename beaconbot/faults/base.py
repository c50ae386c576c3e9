"""What every fault is: an object with its own state, a few optional hooks, and a report.

The episode (`beaconbot.episode.task.EpisodeTask`) calls the hooks of every fault at fixed
points of the control step, as dm_control's composer calls its entities' hooks:

    arrivals(t, measurements, frames)  after the camera: what reaches the robot
    seen(measurements)                 the bearings the robot got (for counting)
    lamp_off_times(B)                  when lamps die (set-up)
    actuate(t, u)                      between the robot's voltages and the motors
    before_physics(t, physics, dt)     just before the physics step

and `report(ctx)` at the end, for `summary.json`'s "faults" list. A fault that needs
random numbers draws them from the faults' own generator (`rng`, seeded
[seed, 0xFA17]) at set-up, so adding a fault never shifts the camera's noise. Faults are
registered by name in `beaconbot.config.names.FAULTS`, whose order is the report's; each
class's `build(scenario, rng)` returns the fault, or None when the scenario has none.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from beaconbot.config.names import FAULTS, resolve


class ReportContext(NamedTuple):
    """What the reports read at the end: simulated time t_end (s), the stop reason, the
    camera (frames, dropped_frames) and the robot's own report (rejected, reacquired)."""

    t_end: float
    stop_reason: str
    sensor: object
    robot: dict


class Fault:
    """Base: every hook does nothing."""

    @classmethod
    def build(cls, scenario, rng: np.random.Generator) -> "Fault | None":
        raise NotImplementedError

    def arrivals(self, t: float, measurements: list, frames: int) -> tuple[list, int]:
        return measurements, frames

    def seen(self, measurements: list) -> None:
        pass

    def lamp_off_times(self, n_beacons: int) -> np.ndarray | None:
        return None

    def actuate(self, t: float, u):
        return u

    def before_physics(self, t: float, physics, dt: float) -> None:
        pass

    def report(self, ctx: ReportContext) -> list[dict]:
        return []


class FaultSet:
    """The scenario's faults, in registry order; calls a hook on every fault that has it
    (the hooks a fault does not override are skipped, so a run without faults pays for
    none)."""

    def __init__(self, scenario, seed: int):
        rng = np.random.default_rng([seed, 0xFA17])      # the faults' own stream
        built = (resolve(entry).build(scenario, rng) for entry in FAULTS.values())
        self.faults = [f for f in built if f is not None]
        self._arrivals = self._with("arrivals")
        self._seen = self._with("seen")
        self._actuate = self._with("actuate")
        self._before = self._with("before_physics")

    def _with(self, hook: str) -> list:
        return [getattr(f, hook) for f in self.faults
                if getattr(type(f), hook) is not getattr(Fault, hook)]

    def arrivals(self, t: float, measurements: list, frames: int) -> tuple[list, int]:
        for hook in self._arrivals:
            measurements, frames = hook(t, measurements, frames)
        return measurements, frames

    def seen(self, measurements: list) -> None:
        for hook in self._seen:
            hook(measurements)

    def lamp_off_times(self, n_beacons: int) -> np.ndarray:
        """(B,) s: when each lamp dies (inf: never)."""
        off = np.full(n_beacons, np.inf)
        for f in self.faults:
            t = f.lamp_off_times(n_beacons)
            if t is not None:
                off = np.minimum(off, t)
        return off

    def actuate(self, t: float, u):
        for hook in self._actuate:
            u = hook(t, u)
        return u

    def before_physics(self, t: float, physics, dt: float) -> None:
        for hook in self._before:
            hook(t, physics, dt)

    def report(self, ctx: ReportContext) -> list[dict]:
        return [entry for f in self.faults for entry in f.report(ctx)]


__all__ = ["Fault", "FaultSet", "ReportContext"]
