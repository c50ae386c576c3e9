"""What a scenario will cost before it runs: the memory its record needs and the disk its
outputs take, from its own numbers, checked against what this machine has.

An episode keeps, until its outputs are written, a row of 20 numbers per control step
(trajectory, wheels, heading error, plan, traction), the lamps' state per step and beacon
(moving beacons: their positions too), one row per reported bearing (beacons in view plus
clutter) and one per estimate (each recorded filter, each beacon in view, each frame),
and in pixels mode each frame's picture. The figures below are upper bounds of the mean
(every beacon in view, growth slack of the record's arrays included), not of the
worst draw. `check_affordable` refuses, naming the key that dominates, a scenario whose
record would not fit in the memory this machine has free, or whose outputs would not fit
on the output folder's disk; `describe` says in one line what a long run will take.

Nothing here runs the episode: it is arithmetic on the Scenario.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from beaconbot.config.checker import ScenarioError
from beaconbot.config.schema import ControlConfig, Scenario

#: bytes a control step keeps: 20 float64 of the record's step arrays, twice (the arrays
#: double as they grow)
STEP_BYTES = 2 * 20 * 8
#: bytes of one bearing row (4 float64) and one estimate row (10 float64)
BEARING_BYTES, ESTIMATE_BYTES = 4 * 8, 10 * 8
#: bytes of text per output row: trajectory.csv, measurements.csv, estimates.csv (their
#: longest rows, measured), plus the recording's share
STEP_TEXT, BEARING_TEXT, ESTIMATE_TEXT = 260, 90, 200
#: pixels mode: a 160 x 120 RGB picture a frame
PICTURE_BYTES = 160 * 120 * 3
#: share of the free memory a run may plan to use (the rest is the interpreter, MuJoCo,
#: the writers' buffers and the other programs)
MEMORY_SHARE = 0.8


@dataclass(frozen=True)
class Cost:
    """A scenario's size: control steps, camera frames, and bytes by what holds them."""

    steps: int
    frames: int
    memory: dict            # key of the scenario that drives it -> bytes
    disk: int               # bytes of the output files

    @property
    def memory_total(self) -> int:
        return int(sum(self.memory.values()))

    def dominant(self) -> str:
        """The scenario key whose part of the memory is largest."""
        return max(self.memory, key=self.memory.get)


def estimate_cost(sc: Scenario, *, filters: int | None = None) -> Cost:
    """The Cost of one episode of `sc`; filters: the estimators recorded besides the
    driving one (default: the scenario's [estimate] filters, else three)."""
    cfg = ControlConfig(**sc.control)
    steps = int(sc.duration * cfg.rate_hz) + 1
    frames = int(sc.duration * sc.camera.rate_hz) + 1
    B = len(sc.beacons)
    if filters is None:
        filters = len(sc.estimate.filters) if sc.estimate is not None else 3
    moving = any(b.velocity != (0.0, 0.0) for b in sc.beacons)
    bearings = frames * (B + sc.camera.clutter_rate)
    estimates = frames * B * (filters + 1)
    memory = {
        "duration": steps * STEP_BYTES,
        "beacons": steps * B * (1 + (16 if moving else 0)) + estimates * ESTIMATE_BYTES,
        "camera.clutter_rate": frames * sc.camera.clutter_rate * BEARING_BYTES,
        "camera.rate_hz": frames * B * BEARING_BYTES,
    }
    if sc.camera.mode == "pixels":
        memory["camera.mode"] = frames * PICTURE_BYTES
    disk = int(steps * STEP_TEXT + bearings * BEARING_TEXT + estimates * ESTIMATE_TEXT)
    return Cost(steps=steps, frames=frames, memory={k: int(v) for k, v in memory.items()},
                disk=disk)


def free_memory() -> int | None:
    """Bytes of memory this machine has available now (Linux: MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def check_affordable(sc: Scenario, out: Path | None = None, *,
                     filters: int | None = None) -> Cost:
    """Refuse (ScenarioError naming the dominant key) a scenario whose record would not
    fit in MEMORY_SHARE of the free memory, or whose outputs would not fit on the disk
    of `out` (its nearest existing folder); return its Cost."""
    cost = estimate_cost(sc, filters=filters)
    free = free_memory()
    need = cost.memory_total
    if free is not None and need > MEMORY_SHARE * free:
        key = cost.dominant()
        raise ScenarioError(sc.path, key, f"the run would keep about {_gib(need)} in memory "
                            f"({_gib(cost.memory[key])} of it from this key; "
                            f"{cost.steps:,} control steps, {cost.frames:,} frames), more than "
                            f"this machine can spare ({_gib(free)} free); "
                            + ("shorten it" if key == "duration" else
                               "lower it or shorten the duration"))
    if out is not None:
        base = Path(out).absolute()
        while not base.exists() and base != base.parent:
            base = base.parent
        try:
            room = shutil.disk_usage(base).free
        except OSError:
            room = None
        if room is not None and cost.disk > room:
            raise ScenarioError(sc.path, "duration", f"the outputs would take about "
                                f"{_gib(cost.disk)}, more than the {_gib(room)} free on "
                                f"the disk of {base}")
    return cost


def estimator_run_bytes(sc: Scenario) -> int:
    """Bytes one run of the estimator Monte Carlo keeps (`beaconbot montecarlo`): per
    frame and beacon, each filter's mean and covariance (6 float64), the bearing and the
    bound's information matrix (5 float64)."""
    frames = int(sc.duration * sc.camera.rate_hz) + 1
    filters = len(sc.estimate.filters) if sc.estimate is not None else 3
    return frames * len(sc.beacons) * 8 * (6 * filters + 5)


def check_runs_affordable(sc: Scenario, runs: int, *, per_run: int,
                          key: str = "--runs") -> None:
    """Refuse `runs` runs of `per_run` bytes each that would not fit in MEMORY_SHARE of
    the free memory (ScenarioError naming the flag)."""
    free = free_memory()
    need = runs * per_run
    if free is not None and need > MEMORY_SHARE * free:
        raise ScenarioError(sc.path, key, f"{runs:,} runs would keep about {_gib(need)} in "
                            f"memory ({_gib(per_run)} a run), more than this machine can "
                            f"spare ({_gib(free)} free); make fewer runs or shorten "
                            "the duration")


def describe(cost: Cost) -> str:
    """`N control steps, M frames, about X of memory and Y of files`."""
    return (f"{cost.steps:,} control steps, {cost.frames:,} camera frames, about "
            f"{_gib(cost.memory_total)} of memory and {_gib(cost.disk)} of files")


__all__ = ["Cost", "estimate_cost", "check_affordable", "check_runs_affordable",
           "estimator_run_bytes", "describe", "free_memory"]
