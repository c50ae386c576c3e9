"""The registries: every name a scenario or a command can use, and what it stands for.

Names meet classes here, and only here, as entry-point strings "module:Class" (resolved
by `resolve` when a part is built), so the scenario loader checks a name without
importing the part. A scenario may also give a user's own class as "module:Class"
wherever it names an autopilot, a filter or an associator: `resolve` imports it, and
`check_plugin` (used by the loader) refuses one that cannot be imported, before anything
runs.

- TASKS: per task, the world-side rules (`beaconbot.tasks.<name>`: referee, lower bound,
  failure text, reward, random layouts), the robot's planner
  (`beaconbot.onboard.planning.<module>`), and the facts the loader checks a scenario
  against (stages, laps, [motion], moving beacons, anonymous detections).
- FILTERS: the beacon filters (`beaconbot.onboard.estimation.filters`, the batch
  maximum-likelihood estimator `beaconbot.onboard.estimation.mle`), N rows each.
- AUTOPILOTS: the robot's computer as a whole: the paper's control system
  (`beaconbot.onboard.autopilot`, the default) and the racing autopilot
  (`beaconbot.onboard.racing`).
- ASSOCIATORS: the data associators of the anonymous-bearings tracker.
- FAULTS: world-side faults and camera reporters, in the order `summary.json` lists them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class TaskEntry:
    """What a task is made of, and what its scenarios must hold.

    rules, planner: "module:Class" of the referee-side rules and of the robot's planner.
    stages: "required" (a course card of stages) or "ignored"; stage_sizes: the beacon
    counts a stage may have (1: touch it, 2: drive between them); one_gate: exactly one
    two-beacon stage (figure eight); gates_checked: two-beacon stages must be passable
    gates; laps, motion, estimate: the task takes `laps`, a [motion] table, an [estimate]
    table; moving: "required" (a beacon with a velocity), "forbidden"; anonymous:
    `[camera] identities = false` is supported; goal: the task can be completed (not so
    for estimate and map, which run for their duration or until the robot is done);
    binding: how anonymous tracks are bound to the card's beacons
    (`onboard.tracking.binding`): "free" (any track is a target), "gates" (pairs of
    tracks as the next gate), "card" (matched to the card's nominal positions)."""

    rules: str
    planner: str
    stages: str = "ignored"
    stage_sizes: tuple[int, ...] = (1, 2)
    one_gate: bool = False
    gates_checked: bool = False
    laps: bool = False
    motion: bool = False
    estimate: bool = False
    moving: str = "forbidden"
    anonymous: bool = False
    goal: bool = True
    binding: str = "card"
    race: str | None = None


_T, _P, _R = "beaconbot.tasks.", "beaconbot.onboard.planning.", "beaconbot.onboard.racing.course:"
#: in the order `beaconbot --help` and error messages list them
TASKS: dict[str, TaskEntry] = {
    "estimate": TaskEntry(_T + "estimate:EstimateRules", _P + "estimate:EstimatePlanner",
                          motion=True, estimate=True, goal=False),
    "beacon": TaskEntry(_T + "beacon:BeaconRules", _P + "stages:StagePlanner", stages="required",
                        stage_sizes=(1,), race=_R + "RaceCourse"),
    "gates": TaskEntry(_T + "gates:GatesRules", _P + "stages:StagePlanner", stages="required",
                       gates_checked=True, race=_R + "RaceCourse"),
    "figure_eight": TaskEntry(_T + "figure_eight:FigureEightRules",
                              _P + "figure_eight:FigureEightPlanner", stages="required",
                              stage_sizes=(2,), one_gate=True, gates_checked=True, laps=True,
                              race=_R + "FigureEightCourse"),
    "snake": TaskEntry(_T + "snake:SnakeRules", _P + "snake:SnakePlanner", stages="required",
                       stage_sizes=(2,), gates_checked=True, anonymous=True, binding="gates",
                       race=_R + "SnakeCourse"),
    "heap": TaskEntry(_T + "heap:HeapRules", _P + "heap:HeapPlanner", anonymous=True,
                      binding="free", race=_R + "HeapCourse"),
    "moving_beacon": TaskEntry(_T + "moving_beacon:MovingBeaconRules",
                               _P + "moving:MovingBeaconPlanner", moving="required"),
    "map": TaskEntry(_T + "map:MapRules", _P + "map:MapPlanner", anonymous=True, goal=False),
}

_E = "beaconbot.onboard.estimation.filters:"
FILTERS: dict[str, str] = {"paper": _E + "PaperBatch", "ekf": _E + "EKFBatch",
                           "ukf": _E + "UKFBatch", "mpekf": _E + "MPEKFBatch",
                           "mle": "beaconbot.onboard.estimation.mle:MLEBatch"}

AUTOPILOTS: dict[str, str] = {"paper": "beaconbot.onboard.autopilot:Autopilot",
                               "racer": "beaconbot.onboard.racing.autopilot:Racer"}

ASSOCIATORS: dict[str, str] = {
    "gnn": "beaconbot.onboard.tracking.associator:GlobalNearestNeighbour"}

_F = "beaconbot.faults."
FAULTS: dict[str, str] = {
    "dropped_frames": _F + "camera:DroppedFrames",
    "drop_burst": _F + "camera:DropBursts",
    "bearing_outliers": _F + "camera:BearingOutliers",
    "latency": _F + "camera:Latency",
    "beacon_off": _F + "lamps:BeaconOff",
    "slip_patch": _F + "floor:SlipPatches",
    "saturation": _F + "drive:Saturation",
    "stuck_wheel": _F + "drive:StuckWheel",
}


def is_plugin(name: str) -> bool:
    """A user's class given as "module:Class" (not a registry name)."""
    return ":" in name


def resolve(entry: str):
    """The object an entry-point string "module:Class" names (importing the module)."""
    module, _, attr = entry.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def lookup(registry: dict[str, str], name: str):
    """The class a registry name or a plug-in "module:Class" stands for."""
    return resolve(name if is_plugin(name) else registry[name])


def check_plugin(name: str) -> str | None:
    """Why a plug-in "module:Class" cannot be used, or None if it can."""
    module, _, attr = name.partition(":")
    if not module or not attr:
        return f"{name!r} is not of the form \"module:Class\""
    try:
        resolve(name)
    except ImportError as err:
        return f"cannot import {module!r} ({err})"
    except AttributeError:
        return f"module {module!r} has no {attr!r}"
    return None
