"""Random, valid task layouts for the seeded success-rate studies (`beaconbot layouts`).

Each generator draws from its own `np.random.Generator(seed)`, so a seed names a layout.
Layouts respect the scenario rules (no overlaps, the robot's start clear) and the
competition's geometry: gates 0.7-1.0 m wide, beacons at least 0.6 m apart.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.load import scenario_from_dict
from beaconbot.config.schema import Scenario

TASKS = ("gates", "snake", "heap", "map")


def _far_enough(p, pts, dmin):
    return all(math.dist(p, q) >= dmin for q in pts)


def _gates(rng) -> dict:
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
            if all(_far_enough(q, beacons, 0.6) and np.hypot(*q) > 0.6 for q in cand):
                break
        idx = list(range(len(beacons), len(beacons) + len(cand)))
        beacons += cand
        stages.append(idx)
        pos, heading = c, h
    return {"beacons": beacons, "stages": stages, "duration": 30.0 + 15.0 * len(stages)}


def _snake(rng) -> dict:
    beacons, stages = [], []
    n = int(rng.integers(3, 6))
    spacing = rng.uniform(1.3, 1.8)
    sway = rng.uniform(0.2, 0.4)
    w = rng.uniform(0.75, 0.95)
    for k in range(n):
        cx = 1.5 + k * spacing
        cy = sway * (1 if k % 2 else -1) + rng.uniform(-0.1, 0.1)
        beacons += [np.array([cx, cy - w / 2]), np.array([cx, cy + w / 2])]
        stages.append([2 * k, 2 * k + 1])
    return {"beacons": beacons, "stages": stages, "duration": 20.0 + 10.0 * n}


def _heap(rng) -> dict:
    n = int(rng.integers(4, 8))
    beacons = []
    while len(beacons) < n:
        p = rng.uniform([-1.0, -2.0], [3.5, 2.0])
        if np.hypot(*p) > 0.7 and _far_enough(p, beacons, 0.6):
            beacons.append(p)
    return {"beacons": beacons, "stages": [], "duration": 20.0 + 12.0 * n}


def _map(rng) -> dict:
    """Twelve beacons in a 6 m x 6 m arena around the start (the map task's arena)."""
    beacons = []
    while len(beacons) < 12:
        p = rng.uniform([-3.0, -3.0], [3.0, 3.0])
        if np.hypot(*p) > 0.7 and _far_enough(p, beacons, 0.6):
            beacons.append(p)
    return {"beacons": beacons, "stages": [], "duration": 120.0}


def random_layout(task: str, seed: int, *, camera: dict | None = None) -> Scenario:
    """A random scenario of `task` (gates | snake | heap | map) drawn from `seed`."""
    rng = np.random.default_rng([seed, TASKS.index(task)])
    lay = {"gates": _gates, "snake": _snake, "heap": _heap, "map": _map}[task](rng)
    doc = {
        "name": f"{task}-random-{seed}", "task": task, "duration": lay["duration"],
        "seed": int(seed),
        "robot": {"start": [0.0, 0.0, 0.0]},
        "camera": {"rate_hz": 5.0, "noise_deg": 0.5, "fov_deg": 90.0, "mode": "geometric",
                   **(camera or {})},
        "beacons": [{"pos": [round(float(p[0]), 4), round(float(p[1]), 4)]} for p in lay["beacons"]],
    }
    if lay["stages"]:
        doc["stages"] = [{"beacons": s} for s in lay["stages"]]
    return scenario_from_dict(doc, file=f"<random {task} layout, seed {seed}>")
