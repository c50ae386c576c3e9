"""The tasks' rules, judged on ground truth (world side): one module per task (referee,
lower bound on the task time, success and failure text, dm_env reward, random layouts),
registered by name in `beaconbot.config.names.TASKS`; `tasks.base` holds what they share.

May import `config`, `geometry`, `errors` and numpy; never the robot's computer
(`onboard`: the planners that drive each task live there), the physics or the episode.
`rules_for(scenario)` builds a scenario's rules from the registry.
"""

from __future__ import annotations

from beaconbot.config.names import TASKS, resolve


def rules_for(scenario):
    """The scenario's task rules (`beaconbot.tasks.base.TaskRules`)."""
    return resolve(TASKS[scenario.task].rules)(scenario)
