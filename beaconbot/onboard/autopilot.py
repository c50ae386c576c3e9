"""The robot's computer: `Autopilot.act(observation) -> action`, the paper's control system.

Each control step, from what the robot senses (`sensors.observation.Observation`: wheel
encoders, the bearings that arrived):

    odometry   encoders -> the step's exact arc (25), pending transition, dead reckoning
    estimator  bearings -> per-beacon estimates (filter bank with identities, tracker and
               binding without), propagated by the pending odometry
    planner    estimates -> heading error psi and a speed scale (one planner per task)
    motion     psi -> wheel-speed references: steering law (36) + (16), active sensing,
               or the scenario's open-loop [motion]
    wheels     references + encoder speeds -> voltages (PI + back-EMF feed-forward)
    watchdog   a wheel that does not turn under drive: give up

and returns an `Action` (voltages, stop, done, telemetry for the record). Every part is
an object with its own state and one step method; `Autopilot.build` makes the shipped set
from a scenario and what the robot knows of itself (`Self`: parameters from the MJCF,
hull, camera offset, control period). Another autopilot is any class with `act` (and
optionally `report`): `[control] autopilot = "module:Class"` plugs it in.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.geometry import Footprint
from beaconbot.params import DriveLimits, RobotParams
from beaconbot.sensors.observation import Action, Observation, Telemetry

_NAN5 = (math.nan,) * 5


class Self(NamedTuple):
    """What the robot knows of itself: params (from the compiled MJCF), hull footprint,
    camera_d (m, behind the axle), dt (s, control period), control (the loop settings),
    filters (extra filter names to run for the record), limits (its `DriveLimits`, from
    the compiled MJCF; the racer needs them), aside (an `estimation.aside.AsideFilters`:
    the extra filters run there, in a worker process, and the robot runs only its
    driving one; None: all in the robot)."""

    params: RobotParams
    hull: Footprint
    camera_d: float
    dt: float
    control: ControlConfig
    filters: tuple[str, ...] = ()
    limits: DriveLimits | None = None
    aside: object = None


class Autopilot:
    """The shipped autopilot (the paper's control system; see the module docstring)."""

    def __init__(self, odometry, estimator, planner, steer, wheels, *, active=None,
                 open_loop=None, watchdog=None, start=(0.0, 0.0, 0.0)):
        self.odometry, self.estimator, self.planner = odometry, estimator, planner
        self.steer, self.wheels, self.active = steer, wheels, active
        self.open_loop, self.watchdog, self.start = open_loop, watchdog, tuple(start)

    @classmethod
    def build(cls, scenario: Scenario, me: Self) -> "Autopilot":
        """The shipped parts for `scenario` (see `onboard.build`)."""
        from beaconbot.onboard.build import build_parts
        return cls(**build_parts(scenario, me))

    def reset(self, wheel_angles) -> None:
        """The start: the encoders read wheel_angles (rad, left and right)."""
        self.odometry.reset(wheel_angles)

    def act(self, obs: Observation) -> Action:
        """One control step: what the robot senses -> what it does."""
        odo = self.odometry
        odo.step(obs.wheel_angles)
        rows = self.estimator.update(obs, odo)
        fresh = bool(obs.bearings)
        est = self.estimator.estimates(obs.t, odo, self.planner, fresh)
        psi, v_scale = self.planner.step(obs.t, est)
        self.estimator.after_plan(self.planner, est)
        plan = self.planner.plan
        psi_plan = (math.nan if psi is None else psi,) + (_NAN5 if plan is None else tuple(plan))
        w_ref, twist = self._motion(obs.t, psi, v_scale, fresh)
        u = self.wheels(w_ref, obs.wheel_speeds)
        stop = None if self.watchdog is None else self.watchdog(obs.t, w_ref, obs.wheel_speeds)
        return Action(u, stop, self.planner.map_done, Telemetry(psi_plan, rows, twist, w_ref))

    def _motion(self, t: float, psi, v_scale: float, fresh: bool):
        """(w_ref, (v, omega)): the open-loop motion, else active sensing if it takes the
        step, else the steering law."""
        if self.open_loop is not None:
            return self.open_loop(t)
        w_ref = None
        if self.active is not None:
            e = self.estimator
            w_ref = self.active(t, self.planner, e.drive, e.means, e.known,
                                self.odometry.acc_th, fresh, self.steer)
        if w_ref is None:
            w_ref = self.steer(psi, v_scale)
        return w_ref, (self.steer.v, self.steer.omega)

    def report(self) -> dict:
        """At the end: rejected bearings, track restarts, the map (task map), what active
        sensing did."""
        out = self.estimator.report()
        if self.planner.MAKES_MAP:
            out["map"] = self.estimator.world_map(self.odometry, self.start)
        if self.active is not None:
            out["active"] = self.active.stats()
        return out


class AutopilotN:
    """`Autopilot`'s twin for N episodes of task beacon (the batch engine's twins):
    odometry, the driving filter per beacon, the beacon planner, steering, wheel loop and
    watchdog, each the vectorised twin of its scalar part (beside it in its module).
    camera_d (N,): each episode's camera offset; wheel_angles (N, 2): the encoders' zero."""

    def __init__(self, scenario: Scenario, me: Self, camera_d, wheel_angles):
        import numpy as np

        from beaconbot.geometry import CameraGeometry
        from beaconbot.onboard.build import DEFAULT_PRIOR
        from beaconbot.onboard.control.steering import SteeringN
        from beaconbot.onboard.control.watchdog import StuckWatchN
        from beaconbot.onboard.control.wheels import WheelSpeedControllerN
        from beaconbot.onboard.estimation.bank import FilterBankN
        from beaconbot.onboard.odometry import OdometryN
        from beaconbot.onboard.planning.stages import BeaconPlannerN
        p, cfg, cam, n = me.params, me.control, scenario.camera, len(camera_d)
        self.odometry = OdometryN(p.rho, p.l, np.asarray(wheel_angles))
        self.bank = FilterBankN(n, len(scenario.beacons), cfg.filter, camera_d, cam.fov_deg,
                                cam.filter_sigma, DEFAULT_PRIOR)
        self.planner = BeaconPlannerN(scenario, me.hull,
                                      CameraGeometry(0.0, cam.fov_deg).half_fov, camera_d,
                                      v_cruise=cfg.v_max)
        self.steer = SteeringN(p, cfg, me.dt, n)
        self.wheels = WheelSpeedControllerN(p, cfg.bandwidth, me.dt, n)
        self.watchdog = StuckWatchN(n)

    def act(self, t: float, wheel_angles, wheel_speeds, got: dict, frames, A):
        """One control step of the episodes A (bool (N,)): encoders (N, 2), the bearings
        that arrived (episode -> bearings), frames (N,) arrived. Returns (u (N, 2) V,
        {episode: stop reason})."""
        self.odometry.step(wheel_angles)
        self.bank.update(t, got, frames, self.odometry)
        means = self.bank.moved_means(self.odometry)
        b = self.bank
        psi, v_scale, stop = self.planner.step(t, means, b.known, b.last_seen, b.missed, A)
        w_ref = self.steer(psi, v_scale, stop, A)
        u = self.wheels(w_ref, wheel_speeds, A)
        return u, self.watchdog(t, w_ref, wheel_speeds, A)


__all__ = ["Autopilot", "AutopilotN", "Self"]
