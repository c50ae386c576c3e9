"""`beaconbot play SCENARIO`: drive the robot in MuJoCo's interactive viewer, through the
dm_env environment of the scenario (`beaconbot.make_env`).

By default the shipped autopilot drives (the environment's `default_policy()`, which is
what `beaconbot run` does, step for step). With --keyboard you drive in "twist" mode:
the arrow keys change the commanded forward speed v (up/down, by 0.05 m/s) and the turn
rate omega (left/right, by 0.25 rad/s), space stops; the wheel-speed loop turns the twist
into voltages. The simulation keeps to real time; the episode ends as `beaconbot run`'s
would (task done, a collision ends nothing, the duration), and its result is printed.

--viewer dm_control opens dm_control's viewer instead (autopilot only: it has its own
keys). Both need a display; on a machine without one use --headless (the same loop with
no viewer, as fast as it runs: keys can be scripted with --keys) or watch an episode in
a browser with `beaconbot run SCENARIO --out DIR --live web`."""

from __future__ import annotations

import argparse
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from beaconbot.errors import BeaconbotError

#: GLFW key codes (MuJoCo's viewer passes them to key_callback)
KEYS = {"up": 265, "down": 264, "left": 263, "right": 262, "space": 32}


class PlayError(BeaconbotError):
    pass


class KeyboardTwist:
    """A twist policy (v m/s, omega rad/s) steered by keys: `key(code)` changes it,
    `policy(timestep)` returns it, clipped to the action's bounds."""

    DV, DW = 0.05, 0.25

    def __init__(self, spec):
        self.lo, self.hi = np.asarray(spec.minimum, float), np.asarray(spec.maximum, float)
        self.twist = np.zeros(2)

    def key(self, code: int) -> None:
        step = {KEYS["up"]: (self.DV, 0.0), KEYS["down"]: (-self.DV, 0.0),
                KEYS["left"]: (0.0, self.DW), KEYS["right"]: (0.0, -self.DW)}
        if code == KEYS["space"]:
            self.twist[:] = 0.0
        elif code in step:
            self.twist = np.clip(self.twist + step[code], self.lo, self.hi)

    def __call__(self, timestep) -> np.ndarray:
        return self.twist.copy()


def parse_keys(text: str) -> list[tuple[float, int]]:
    """'up@0,left@1.5,space@3' -> [(0.0, code), ...] sorted by time (s)."""
    out = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, _, when = item.partition("@")
        if name not in KEYS:
            raise PlayError(f"--keys: {name!r} is not one of {', '.join(KEYS)}")
        try:
            t = float(when or 0.0)
        except ValueError:
            raise PlayError(f"--keys: {item!r}: the time after @ must be a number") from None
        out.append((t, KEYS[name]))
    return sorted(out, key=lambda x: x[0])


def play(env, policy, *, viewer=None, keys=(), keyboard=None, seconds=None,
         realtime: bool = True) -> dict:
    """Step `env` with `policy` to the end of the episode (or `seconds` simulated), the
    non-interactive entry point and the viewer's loop alike. viewer: a MuJoCo passive
    viewer (synced after every step; closing it stops); keys: (t, code) presses given to
    `keyboard` at their simulated times. Returns the episode's summary."""
    ts = env.reset()
    dt = env.task.dt
    pending = list(keys)
    wall0 = time.perf_counter()
    while not ts.last():
        t = env.task.t_now
        if seconds is not None and t >= seconds - 1e-9:
            break
        if viewer is not None and not viewer.is_running():
            break
        while pending and pending[0][0] <= t + 1e-9:
            keyboard.key(pending.pop(0)[1])
        action = policy(ts)
        with viewer.lock() if viewer is not None else nullcontext():
            ts = env.step(action)
        if viewer is not None:
            viewer.sync()
        if realtime:
            ahead = (t + dt) - (time.perf_counter() - wall0)
            if ahead > 0.001:
                time.sleep(ahead)
    return env.summary()


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("play", help="drive the robot in MuJoCo's viewer (autopilot or keyboard)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot play scenarios/gates.toml --keyboard")
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--keyboard", action="store_true",
                   help="drive with the arrow keys (twist mode) instead of the autopilot")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--viewer", choices=("mujoco", "dm_control"), default="mujoco",
                   help="MuJoCo's viewer (default) or dm_control's (autopilot only)")
    p.add_argument("--headless", action="store_true",
                   help="no viewer: run the same loop as fast as it goes and print the result")
    p.add_argument("--seconds", type=float, default=None,
                   help="stop after this much simulated time (default: the scenario's end)")
    p.add_argument("--keys", default="",
                   help="scripted key presses for --keyboard, e.g. 'up@0,up@0,left@2.5,space@6' "
                        "(names: up, down, left, right, space; @ simulated seconds)")
    return p


def run(args) -> int:
    from beaconbot.config.load import load_scenario
    from beaconbot.episode.env import make_env

    if args.seed is not None and args.seed < 0:
        raise PlayError(f"--seed: must be >= 0, got {args.seed}")
    if args.seconds is not None and args.seconds <= 0:
        raise PlayError(f"--seconds: must be > 0, got {args.seconds}")
    keys = parse_keys(args.keys)
    if keys and not args.keyboard:
        raise PlayError("--keys: only with --keyboard")
    if args.keyboard and args.viewer == "dm_control":
        raise PlayError("--viewer dm_control: the autopilot only (its viewer has its own "
                        "keys); drive with --keyboard in MuJoCo's viewer")
    from beaconbot.io.rerun_stream import has_display

    if not args.headless and not has_display():
        raise PlayError("no display here: use --headless, or watch an episode in a browser "
                        "with `beaconbot run SCENARIO --out DIR --live web`")
    sc = load_scenario(args.scenario)
    env = make_env(sc, seed=args.seed, action="twist" if args.keyboard else "wheel_speed")
    keyboard = KeyboardTwist(env.action_spec()) if args.keyboard else None
    policy = keyboard if keyboard is not None else env.default_policy()
    if args.headless:
        summary = play(env, policy, keys=keys, keyboard=keyboard, seconds=args.seconds,
                       realtime=False)
    elif args.viewer == "dm_control":
        from dm_control import viewer
        viewer.launch(env, policy=policy)
        summary = env.summary()
    else:
        _in_mujoco_viewer(env, policy, keyboard, keys, args.seconds, quiet=args.quiet)
        return 0
    if not args.quiet:
        _report(summary, "keyboard" if args.keyboard else "autopilot")
    return 0


def _in_mujoco_viewer(env, policy, keyboard, keys, seconds, *, quiet: bool) -> dict:
    import mujoco.viewer

    callback = keyboard.key if keyboard is not None else None
    try:
        view = mujoco.viewer.launch_passive(env.physics.model.ptr, env.physics.data.ptr,
                                            key_callback=callback)
    except Exception as err:       # no GLFW window: one line
        raise PlayError(f"cannot open MuJoCo's viewer ({' '.join(str(err).split())}); use "
                        "--headless") from None
    with view:
        summary = play(env, policy, viewer=view, keys=keys, keyboard=keyboard, seconds=seconds)
        if not quiet:
            _report(summary, "keyboard" if keyboard is not None else "autopilot")
        while view.is_running():      # leave the last state on screen until closed
            time.sleep(0.05)
    return summary


def _report(summary: dict, who: str) -> None:
    ok = "achieved" if summary["success"] else "not achieved"
    t = summary["time"]
    print(f"{summary['scenario']} ({who}): task {ok}" + (f" in {t:.2f} s" if t is not None else "")
          + f"; {len(summary['events'])} events, {summary['collisions']} collisions, "
          f"{summary['simulated_time']:g} s simulated ({summary['stop_reason']})")
