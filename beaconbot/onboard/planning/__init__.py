"""The robot's planners, one per task (robot side): from its estimates to a heading error
and a speed scale (`planning.base.Planner`), registered in `beaconbot.config.names.TASKS`.

May import `onboard.belief`, `onboard.guidance`, `geometry`, `config` and numpy; never the
world side (physics, referee, faults) -- a planner knows the course card, never where the
beacons truly are. `planner_for(scenario, hull, fov_half, **kw)` builds a scenario's.
"""

from __future__ import annotations

from beaconbot.config.names import TASKS, resolve


def planner_for(scenario, hull, fov_half: float, **kw):
    """The scenario's task planner (see `planning.base.Planner` for the arguments)."""
    return resolve(TASKS[scenario.task].planner)(scenario, hull, fov_half, **kw)
