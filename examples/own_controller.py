"""Your own controller on the dm_env interface: a bearing-chasing robot completes task
`beacon` through `beaconbot.make_env(..., action="twist")`.

The controller sees only the observation the environment specifies: the bearings of the
latest camera frame (rad, left positive; NaN for a beacon not seen) and the wheel
encoders. In task `beacon` only the current stage's beacon is lit, so the one finite
bearing is the target: turn towards it (omega = K * bearing) and drive on at a speed
that falls with the heading error; with nothing in view, turn in place to look for it.
A touched beacon goes dark and the next lights up, so the same rule finishes the course.

Run: .venv/bin/python examples/own_controller.py [SCENARIO]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import beaconbot

ROOT = Path(__file__).resolve().parents[1]
K = 2.5              # 1/s: turn rate per radian of bearing
V = 0.5              # m/s: cruise speed
SEARCH = 1.5         # rad/s: turning in place while nothing is in view


class BearingChaser:
    """policy(timestep) -> (v, omega) for action="twist"."""

    def __init__(self, action_spec):
        self.lo, self.hi = action_spec.minimum, action_spec.maximum
        self.last = None           # the last bearing seen (rad), kept between frames

    def __call__(self, timestep) -> np.ndarray:
        b = timestep.observation["bearings"]
        seen = b[np.isfinite(b)]
        if timestep.observation["frame_new"]:
            self.last = float(seen[0]) if len(seen) else None
        if self.last is None:
            v, om = 0.0, SEARCH
        else:
            v, om = V * max(0.0, math.cos(self.last)) ** 4, K * self.last
        return np.clip([v, om], self.lo, self.hi)


def main(path: str = str(ROOT / "scenarios" / "beacon.toml")) -> dict:
    env = beaconbot.make_env(path, action="twist")
    policy = BearingChaser(env.action_spec())
    ts, reward = env.reset(), 0.0
    while not ts.last():
        ts = env.step(policy(ts))
        reward += ts.reward
    summary = env.summary()
    print(f"{summary['scenario']}: success {summary['success']}, time {summary['time']} s, "
          f"reward {reward:g}, collisions {summary['collisions']}")
    return summary


if __name__ == "__main__":
    main(*sys.argv[1:2])
