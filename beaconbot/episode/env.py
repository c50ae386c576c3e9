"""The episode as a dm_env environment, through dm_control: `make_env(scenario, ...)`.

`make_env` returns a `dm_control.rl.control.Environment` (so a `dm_env.Environment`)
over the same `sim.physics.Physics` and world side as `Episode`: `EnvTask` is
`EpisodeTask` with dm_control's Task views. Your agent is the robot's computer:

- action (`action=`): "voltage" -- the two terminal voltages (V, bounds from the MJCF
  `ctrlrange`); "wheel_speed" -- left and right wheel-speed targets (rad/s) through the
  shipped wheel-speed loop (PI + back-EMF feed-forward); "twist" -- (v m/s, omega rad/s)
  turned into wheel speeds by (16), through the same loop. Order: left then right, v then
  omega. The bounds of the last two are the no-load wheel speed at the supply voltage.
- observation (an OrderedDict of arrays): `time` (s), `wheel_angles` (rad) and
  `wheel_speeds` (rad/s) of the encoders, `frame_new` (a camera frame arrived this step),
  `frame_time` (s, capture time of the latest frame; NaN before the first) and `bearings`
  (rad, left positive, as in measurements.csv): with identities, shape (B,), the latest
  frame's bearing of each beacon, NaN where it was not detected; without, shape
  (B + EXTRA_DETECTIONS,), the latest frame's detections, NaN-padded (more are dropped and
  counted in `env.task.overflow`).
- reward: +1 for each goal touch, gate passed and lap, -1 for each collision
  (`tasks.base.REWARDS`); completion (the task done, or the robot calling it done, as the
  map), an unstable physics state and a robot that stops all end the episode with
  discount 0; the scenario's duration truncates it (discount 1). The number of steps is
  the scenario's, floor(duration / dt), as `beaconbot run` has it (dm_control's own time
  limit rounds differently, so it is not used).

`env.summary()` is the dict `beaconbot run` writes as summary.json for the episode so far
(`env.record()` the whole record, for `beaconbot.io.outputs.write_episode`).
`env.default_policy()` is the shipped autopilot as `policy(timestep) -> action`; stepping
the env with it reproduces `beaconbot run` of the same scenario and seed bit for bit. It
is privileged in two ways a user's policy need not be: it reads the task's full
observation of the step (`EnvTask.raw`: every bearing that arrived, in order, of which
the dict is a fixed-shape view) and posts its telemetry (estimates, plan) and its stop or
done to the task (`EnvTask.post`), for the record.
"""

from __future__ import annotations

import collections

import numpy as np
from dm_env import specs

from beaconbot.config.load import load_scenario
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.episode.loop import EMPTY_REPORT, build_autopilot, robot_facts
from beaconbot.episode.task import EpisodeTask
from beaconbot.errors import BeaconbotError
from beaconbot.onboard.control.motion import wheel_refs
from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.sensors.observation import Action
from beaconbot.sim.physics import Physics, control

ACTIONS = ("voltage", "wheel_speed", "twist")
#: anonymous bearings: room for this many detections beyond one a beacon
EXTRA_DETECTIONS = 16


class EnvTask(EpisodeTask):
    """`EpisodeTask` with dm_control's Task interface (see the module docstring)."""

    def __init__(self, scenario, physics, *, seed=None, control=None, action="wheel_speed"):
        if action not in ACTIONS:
            raise BeaconbotError(f"make_env: action: one of {', '.join(ACTIONS)}, got {action!r}")
        self.action = action
        super().__init__(scenario, physics, seed=seed, control=control)

    def initialize_episode(self, physics) -> None:
        super().initialize_episode(physics)
        p = physics.params
        self._wheels = WheelSpeedController(p, self.cfg.bandwidth, self.dt)
        self._w_max = p.u_max / (p.k_e * p.gear)       # rad/s, no-load at the supply
        B = len(self.sc.beacons)
        self._m = B if self.sc.camera.identities else B + EXTRA_DETECTIONS
        self._bearings = np.full(self._m, np.nan)
        self._frame_time, self._frame_new = np.nan, False
        self.raw = None                    # this step's full Observation
        self.overflow = 0                  # anonymous detections beyond the array
        self.reason: str | None = None     # why the episode ended (None: running)
        self._posted: Action | None = None
        self._report = None
        self._n_events, self._reward = 0, 0.0

    # ---- the agent's side of a step
    def post(self, action: Action, report=None) -> None:
        """A privileged policy's full action for the step about to be taken: its telemetry,
        stop and done go into the episode (its voltages come from the env's action);
        report: its `report()` for the record's end."""
        self._posted = action
        if report is not None:
            self._report = report

    def before_step(self, action, physics) -> None:
        a = np.asarray(action, float).reshape(2)
        u = self._voltages(float(a[0]), float(a[1]))
        posted, self._posted = self._posted, None
        act = Action(u) if posted is None else posted._replace(u=u)
        self._events0 = len(self.referee.events)
        self.actuate(act, physics)
        self._stopped = act.stop
        if act.stop:
            physics.hold()                 # the robot gave up before this step's physics
        else:
            self.before_physics(physics)

    def _voltages(self, a0: float, a1: float) -> tuple[float, float]:
        if self.action == "voltage":
            return a0, a1
        w = (self.state[9], self.state[10])
        if self.action == "twist":
            p = self.physics.params
            return self._wheels(wheel_refs(a0, a1, p.l, p.rho), w)
        return self._wheels((a0, a1), w)

    def after_step(self, physics) -> None:
        self.reason = self._stopped or super().after_step(physics)
        self._reward = self.rules.reward(self.referee.events[self._events0:])
        if self.reason is None and self.k >= self.n_steps:
            self.reason = "duration"

    def get_observation(self, physics):
        """The observation dict; the camera takes frames only while the episode runs (the
        last step senses nothing, as `beaconbot run`)."""
        if self.reason is None:
            self.raw = self.observation(physics)
            self._hold_bearings(self.raw)
        else:
            self._frame_new = False
        s = self.state
        return collections.OrderedDict(
            time=np.array(self.t_now), wheel_angles=np.array([s[11], s[12]]),
            wheel_speeds=np.array([s[9], s[10]]), frame_new=np.array(self._frame_new),
            frame_time=np.array(self._frame_time), bearings=self._bearings.copy())

    def _hold_bearings(self, obs) -> None:
        self._frame_new = bool(obs.frames or obs.bearings)
        if not self._frame_new:
            return
        self._bearings[:] = np.nan
        if obs.bearings:
            self._frame_time = max(b.t for b in obs.bearings)
        latest = [b for b in obs.bearings if b.t == self._frame_time]
        if self.sc.camera.identities:
            for b in latest:
                self._bearings[b.beacon] = b.bearing
        else:
            self.overflow += max(0, len(latest) - self._m)
            for j, b in enumerate(latest[:self._m]):
                self._bearings[j] = b.bearing

    def get_reward(self, physics) -> float:
        return self._reward

    def get_termination(self, physics):
        if self.reason is None:
            return None
        return 1.0 if self.reason == "duration" else 0.0

    def action_spec(self, physics):
        if self.action == "voltage":
            s = physics.motor_spec()
            return specs.BoundedArray((2,), float, s.minimum[:2], s.maximum[:2],
                                      name="u_left,u_right")
        w = self._w_max
        if self.action == "wheel_speed":
            return specs.BoundedArray((2,), float, [-w, -w], [w, w], name="w_left,w_right")
        p = physics.params
        v, om = p.rho * w, 2.0 * p.rho * w / p.l
        return specs.BoundedArray((2,), float, [-v, -om], [v, om], name="v,omega")

    def observation_spec(self, physics):
        return collections.OrderedDict(
            time=specs.Array((), float, "time"),
            wheel_angles=specs.Array((2,), float, "wheel_angles"),
            wheel_speeds=specs.Array((2,), float, "wheel_speeds"),
            frame_new=specs.Array((), bool, "frame_new"),
            frame_time=specs.Array((), float, "frame_time"),
            bearings=specs.Array((self._m,), float, "bearings"))

    def record(self):
        """The episode's record so far (stop reason "running" while it runs)."""
        report = self._report() if self._report is not None else dict(EMPTY_REPORT)
        return self.finish(self.reason or "running", report)


class BeaconEnv(control.Environment):
    """dm_control's Environment over an `EnvTask`, with the episode's summary and the
    shipped autopilot as a policy."""

    def summary(self) -> dict:
        """What `beaconbot run` writes as summary.json, for the episode so far."""
        return self.task.record().summary()

    def record(self):
        return self.task.record()

    def default_policy(self):
        """The shipped autopilot (`[control] autopilot`) as `policy(timestep) -> action`."""
        return DefaultPolicy(self)


class DefaultPolicy:
    """The scenario's autopilot driving `env` through its action space; rebuilt at the
    first step of every episode."""

    def __init__(self, env: BeaconEnv, filters=()):
        self.env, self.filters = env, tuple(filters)
        self.autopilot = None

    def __call__(self, timestep) -> np.ndarray:
        task = self.env.task
        if timestep.first() or self.autopilot is None:
            me = robot_facts(task.sc, task.physics, task, self.filters)
            self.autopilot = build_autopilot(task.sc, me)
            self.autopilot.reset(task.encoders())
        act = self.autopilot.act(task.raw)
        task.post(act, getattr(self.autopilot, "report", None))
        if task.action == "voltage":
            return np.array(act.u, float)
        if task.action == "wheel_speed":
            return np.array(act.telemetry.w_ref, float)
        return np.array(act.telemetry.twist, float)


def make_env(scenario, *, seed: int | None = None, action: str = "wheel_speed",
             control: ControlConfig | None = None, scene=None) -> BeaconEnv:
    """A dm_env environment of one episode of `scenario` (a path or a loaded Scenario);
    see the module docstring. seed: the camera's and faults' streams (default the
    scenario's); control, scene: as `run_episode`."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    physics = Physics.for_scenario(sc, scene)
    task = EnvTask(sc, physics, seed=seed, control=control, action=action)
    return BeaconEnv(physics, task, n_sub_steps=task.nsub, legacy_step=False)


__all__ = ["make_env", "BeaconEnv", "EnvTask", "DefaultPolicy", "ACTIONS"]
