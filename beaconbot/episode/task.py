"""The world side of one episode: a `dm_control.rl.control.Task` over `sim.physics.Physics`.

`EpisodeTask` owns everything of an episode that is not the robot's computer: the camera
(`sensors.camera.BearingSensor`, its own seeded generator, line of sight through the
physics), the faults (`faults.FaultSet`), the referee of the task's rules
(`tasks.rules_for`), the lamps (the judges' lit state less dead lamps), moving beacons,
and the recorder. Each control step, in this order (`episode.loop.Episode.step`):

    observation(physics)      encoders + the camera's frames -> `Observation` (the truth
                              of each bearing stays here, in the record)
    actuate(action, physics)  telemetry into the record, faults between the voltages and
                              the motors, ctrl
    before_physics(physics)   faults that act on the physics (seized wheel, slip patches)
    [physics.step(nsub)]
    after_step(physics)       instability, moving beacons, referee, lamps, record; the
                              reason to stop, if any

and `finish(...)` makes the `EpisodeRecord`. The dm_env methods (specs, dict observation,
reward, termination) are `episode.env.EnvTask`'s, built on these.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import numpy as np

from beaconbot.config.cost import check_affordable
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.errors import BeaconbotError
from beaconbot.episode.record import EpisodeRecord, Recorder
from beaconbot.faults.base import FaultSet, ReportContext
from beaconbot.geometry import touch_reach, world_to_body
from beaconbot.sensors.camera import BearingSensor
from beaconbot.sensors.observation import NO_PLAN, Bearing, Observation
from beaconbot.sim.physics import control, control_substeps
from beaconbot.tasks import rules_for


class EpisodeTask(control.Task):
    """The world side of one episode of `scenario` on `physics` (see the module doc).

    seed: the camera's and the faults' streams (default the scenario's); control: the
    loop's settings (default the scenario's [control]); traction: record the tyres'
    friction use every 5th step (the recording's traction budget)."""

    def __init__(self, scenario: Scenario, physics, *, seed: int | None = None,
                 control: ControlConfig | None = None, aside=None):
        super().__init__()
        #: the record's extra filters in a worker (`onboard.estimation.aside`), or None
        self.aside = aside
        check_affordable(scenario)      # a record beyond this machine: refused, not begun
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or not 0 <= seed < 2**63):
            raise BeaconbotError(f"seed: must be an integer from 0 to 2**63 - 1, got {seed!r}")
        self.sc = scenario
        self.seed = scenario.seed if seed is None else int(seed)
        self.cfg = control or ControlConfig(**scenario.control)
        self.nsub, self.dt = control_substeps(scenario, self.cfg, physics.model_raw)
        self.n_steps = int(math.floor(scenario.duration / self.dt + 1e-9))
        self.rules = rules_for(scenario)
        self.initialize_episode(physics)

    # ---- set-up
    def initialize_episode(self, physics) -> None:
        """Everything at the start state `physics.reset()` left."""
        sc = self.sc
        self.physics = physics
        self.camera_d = physics.camera_offset()
        cam = dataclasses.replace(sc.camera, offset_d=self.camera_d)
        self.detector = None
        if cam.mode == "pixels":
            from beaconbot.sim.pixels import (
                PixelCamera,  # needs an OpenGL context (EGL)
            )
            self.detector = PixelCamera(physics.world, physics.seen_robot, fov_deg=cam.fov_deg,
                                        identities=cam.identities)
        self.sensor = BearingSensor(cam, np.random.default_rng(self.seed), occluder=physics,
                                    detector=self.detector)
        self.referee = self.rules.referee(physics.world.hull)
        self.faults = FaultSet(sc, self.seed)
        B = len(sc.beacons)
        self.off_at = self.faults.lamp_off_times(B)
        self.base = np.array([b.pos for b in sc.beacons], float).reshape(B, 2)
        self.vel = np.array([b.velocity for b in sc.beacons], float).reshape(B, 2)
        self.moving = bool(np.any(self.vel != 0))
        self.bw = self.base.copy()
        self.rec = Recorder(self.n_steps, self.bw, moving=self.moving,
                            traction=physics.tyre_friction_use)
        self.images: list = []
        self.k = 0                           # control steps done
        self.state = physics.sample()
        self.pose = self.state[:3]           # (x, y, heading) of O', plain floats
        self.shown = self.referee.lit & (self.off_at > 0.0)   # the lamps: lit, less dead
        self._n_events = 0
        self._next_off = float(self.off_at.min()) if B else math.inf
        physics.set_lit(self.shown)
        self.rec.step(0, 0.0, self.state, self.bw)
        self._psi_plan, self._done = NO_PLAN, False
        self.map_time: float | None = None

    def encoders(self) -> tuple[float, float]:
        """(q_left, q_right) rad: the wheel encoders now."""
        return self.state[11], self.state[12]

    @property
    def t_now(self) -> float:
        """s: the time of the state the robot senses and acts on this step."""
        return self.k * self.dt

    # ---- one control step
    def observation(self, physics) -> Observation:
        """What the robot senses now: its encoders and the camera's bearings that arrived
        (the faults' blackouts applied); the bearings are recorded here with their truth."""
        t_now, sensor = self.k * self.dt, self.sensor     # t_now without the property call
        if sensor.due(t_now):
            physics.sync_sight()
            lit_ids = np.flatnonzero(self.shown)
            f0, d0 = sensor.frames, sensor.dropped_frames
            meas = sensor.step(t_now, world_to_body(self.bw[lit_ids], self.pose),
                               lit_ids.tolist())
            frames = (sensor.frames - f0) - (sensor.dropped_frames - d0)
            if self.detector is not None and sensor.frames > f0:   # keep the onboard picture
                self.images.append((t_now, self.detector.last_image.copy()))
        else:
            meas, frames = [], 0
        meas, frames = self.faults.arrivals(t_now, meas, frames)
        self.faults.seen(meas)
        for m in meas:
            self.rec.measurements.append((m.t, m.beacon, m.bearing, m.bearing_true))
        s = self.state
        seen = tuple([Bearing(m.t, m.beacon, m.bearing) for m in meas]) if meas else ()
        return Observation(t_now, (s[11], s[12]), (s[9], s[10]), seen, frames)

    def actuate(self, action, physics) -> None:
        """The robot's action: its telemetry into the record (estimates with the truth
        beside them), the faults between its voltages and the motors, then ctrl."""
        tel = action.telemetry
        if tel.estimates:
            truth = world_to_body(self.bw, self.pose)
            rows = [(t, i, *row, truth[i, 0], truth[i, 1]) for t, i, *row in tel.estimates]
            if self._aside_open():      # the other filters' rows follow from the worker
                self.rec.hold(rows)
                self.rec.merge(self.aside.take(), len(self.aside.names))
            else:
                for row in rows:
                    self.rec.estimates.append(row)
        self._psi_plan = tel.psi_plan
        self._done = action.done
        u = self.faults.actuate(self.k * self.dt, action.u)
        physics.set_voltage(*u)

    def before_physics(self, physics) -> None:
        self.faults.before_physics(self.k * self.dt, physics, self.dt)

    def after_step(self, physics) -> str | None:
        """The new state judged and recorded; returns why the episode ends, or None."""
        k = self.k + 1
        t_now, t = self.k * self.dt, k * self.dt
        prev_pose = self.pose
        state = physics.sample()
        what = physics.instability()
        if what is not None:
            # the state after this step is garbage: keep the record up to the last good one
            return (f"unstable: the physics failed between t = {t_now:.3f} s and "
                    f"{t:.3f} s ({what}); the record stops at the last good state")
        self.state, self.pose = state, state[:3]
        if self.moving:
            self.bw = self.base + self.vel * t
            physics.move_beacons(self.bw)
        self.referee.update(t, self.bw, self.pose, prev_pose)
        self._lamps(k, t)
        self.rec.step(k, t, state, self.bw, self._psi_plan)
        self.k = k
        if self.referee.done:
            return "completed"
        if self._done:
            self.map_time = t                # the robot called its task done
            return "completed"
        return None

    def _lamps(self, k: int, t: float) -> None:
        """The lamps change only with a referee event or a dead lamp's time."""
        if len(self.referee.events) != self._n_events or t >= self._next_off:
            self._n_events = len(self.referee.events)
            later = self.off_at[self.off_at > t]
            self._next_off = float(later.min()) if len(later) else math.inf
            new_shown = self.referee.lit & (self.off_at > t)
            if not np.array_equal(new_shown, self.shown):
                self.physics.set_lit(new_shown)
                self.rec.lamps(k, self.shown)
            self.shown = new_shown

    # ---- the end
    def finish(self, stop_reason: str, robot: dict, *, wall_time: float = 0.0) -> EpisodeRecord:
        """The record of the episode so far. robot: the autopilot's report (rejected,
        reacquired, and optionally map, active)."""
        if self._aside_open():          # every row of the record's filters, and theirs
            rows, rejected = self.aside.finish()
            self.rec.merge(rows, len(self.aside.names))
            both = dict(robot["rejected"])
            for r, n in rejected.items():
                both[r] = both.get(r, 0) + n
            robot = dict(robot, rejected=both)
        sc = self.sc
        hull = self.physics.world.hull
        rec = EpisodeRecord(sc, self.seed, self.cfg, self.rec.traj, referee=self.referee,
                            camera_d=self.camera_d, rules=self.rules,
                            cruise=partial(self.rules.lower_bound, touch_reach(hull),
                                           self.cfg.v_max, self.cfg.omega_max),
                            bound=partial(self.rules.min_time_bound, hull,
                                          self.physics.limits))
        self.rec.close(rec, self.k, self.shown)
        rec.images = self.images
        rec.map_rows = robot.get("map")
        rec.map_time = self.map_time
        rec.stop_reason = stop_reason
        rec.rejected = robot["rejected"]
        t_end = float(rec.traj[-1, 0])
        fx = self.faults.report(ReportContext(t_end, stop_reason, self.sensor, robot))
        fx += [{"kind": "track_reacquired", "beacon": int(i), "t": round(tt, 6)}
               for i, tt in robot["reacquired"]]
        if stop_reason.startswith("unstable"):
            fx.append({"kind": "instability", "t": round(t_end, 6), "detail": stop_reason})
        rec.faults = fx
        rec.reacquired = len(robot["reacquired"])
        rec.active = robot.get("active")
        rec.wall_time = wall_time
        return rec

    def _aside_open(self) -> bool:
        return self.aside is not None and self.aside.opened

    def close(self) -> None:
        if self.detector is not None:
            self.detector.close()
        if self.aside is not None:
            self.aside.close()

    # ---- dm_control's Task interface (the dm_env views are episode.env.EnvTask's)
    def before_step(self, action, physics) -> None:
        raise NotImplementedError("step an EpisodeTask through episode.loop.Episode, or use "
                                  "beaconbot.make_env for the dm_env interface")

    def get_observation(self, physics):
        raise NotImplementedError("see episode.env.EnvTask")

    def get_reward(self, physics) -> float:
        raise NotImplementedError("see episode.env.EnvTask")

    def action_spec(self, physics):
        raise NotImplementedError("see episode.env.EnvTask")


__all__ = ["EpisodeTask"]
