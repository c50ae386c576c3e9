"""Random, valid task layouts for the seeded success-rate studies (`beaconbot layouts`).

Each generator draws from its own `np.random.Generator(seed)`, so a seed names a layout.
Layouts respect the scenario rules (no overlaps, the robot's start clear) and the
competition's geometry: gates 0.7-1.0 m wide, beacons at least 0.6 m apart.
"""

from __future__ import annotations

import numpy as np

from beaconbot.config.load import scenario_from_dict
from beaconbot.config.names import TASKS as TASK_ENTRIES
from beaconbot.config.names import resolve
from beaconbot.config.schema import Scenario

#: the tasks with random layouts (each task's generator is its rules' `draw_layout`, drawn
#: from the stream [seed, LAYOUT_STREAM]), in the registry's order
TASKS = tuple(t for t, e in TASK_ENTRIES.items() if resolve(e.rules).LAYOUT_STREAM is not None)


def random_layout(task: str, seed: int, *, camera: dict | None = None) -> Scenario:
    """A random scenario of `task` (one of TASKS) drawn from `seed`."""
    rules = resolve(TASK_ENTRIES[task].rules)
    lay = rules.draw_layout(np.random.default_rng([seed, rules.LAYOUT_STREAM]))
    laps = lay.get("laps")
    doc = {
        "name": f"{task}-random-{seed}", "task": task,
        "duration": lay["duration"] if lay["duration"] is not None else 35.0 * (laps or 1),
        "seed": int(seed),
        "robot": {"start": [0.0, 0.0, 0.0]},
        "camera": {"rate_hz": 5.0, "noise_deg": 0.5, "fov_deg": 90.0, "mode": "geometric",
                   **(camera or {})},
        "beacons": [{"pos": [round(float(p[0]), 4), round(float(p[1]), 4)]} for p in lay["beacons"]],
    }
    if laps is not None:
        doc["laps"] = laps
    if lay["stages"]:
        doc["stages"] = [{"beacons": s} for s in lay["stages"]]
    return scenario_from_dict(doc, file=f"<random {task} layout, seed {seed}>")
