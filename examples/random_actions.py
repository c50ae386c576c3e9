"""A random-action loop on `beaconbot.make_env`: the dm_env interface, step by step.

Each step draws wheel-speed targets uniformly inside the action spec (rad/s, left and
right; the shipped wheel-speed loop turns them into voltages) and prints what a learning
agent would get back: the observation's fields, the reward and the discount. The episode
ends at the scenario's duration (discount 1: truncation) or when the task ends (discount
0); `env.summary()` is the same summary `beaconbot run` writes.

Run: .venv/bin/python examples/random_actions.py [SCENARIO] [SEED]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import beaconbot

ROOT = Path(__file__).resolve().parents[1]


def main(path: str = str(ROOT / "scenarios" / "heap.toml"), seed: str = "0",
         steps: int = 500) -> dict:
    env = beaconbot.make_env(path, action="wheel_speed")
    spec, rng = env.action_spec(), np.random.default_rng(int(seed))
    print("action:", spec.name, spec.minimum, spec.maximum)
    print("observation:", {k: v.shape for k, v in env.observation_spec().items()})
    ts, total, n = env.reset(), 0.0, 0
    while not ts.last() and n < steps:
        ts = env.step(rng.uniform(spec.minimum, spec.maximum))
        total, n = total + ts.reward, n + 1
        if ts.observation["frame_new"] and n % 50 == 0:
            b = ts.observation["bearings"]
            print(f"t = {float(ts.observation['time']):5.2f} s: {np.isfinite(b).sum()} "
                  f"beacons in view, reward so far {total:g}")
    s = env.summary()
    print(f"{n} steps, reward {total:g}, discount {ts.discount}; summary: success "
          f"{s['success']}, {len(s['events'])} events, stop reason {s['stop_reason']}")
    return s


if __name__ == "__main__":
    main(*sys.argv[1:3])
