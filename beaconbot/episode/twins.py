"""The batch engine's vectorised lanes for task `beacon`: `BeaconTwins`.

The same lane-set interface as `episode.batch.PerLane` (sense, act, actuate,
before_physics, after_step), with the world side and the robot of all N episodes as
numpy arrays: each episode's camera is its own `BearingSensor` (its own generator; lines
of sight from one `Batch.ray` call), the referee is `tasks.beacon.BeaconRefereeN` and the
robot `onboard.autopilot.AutopilotN`, the vectorised twins of the scalar parts beside
them in their modules. What numpy computes the scalar parts compute with `math`
(atan2, hypot: they round differently in the last bit) is computed with `math` element
by element, so every lane equals `run_episode` of its scenario and seed
(tests/test_batch.py); the UKF is the exception (its sums over the sigma points round
differently for N rows than for one: equal to ~1e-9, the same events).

Scope (`fits`): task beacon, geometric camera with identities; noise, field of view,
detection probability and dropped frames; the same camera and [control] for every lane
(layouts, starts and seeds differ). Latency, outliers and clutter, [faults], active
sensing and moving beacons run on `PerLane`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from beaconbot.config.load import ScenarioError
from beaconbot.config.schema import ControlConfig, RobotConfig
from beaconbot.episode.batch import LaneResult
from beaconbot.episode.record import TRAJECTORY_COLUMNS
from beaconbot.geometry import world_to_body
from beaconbot.onboard.autopilot import AutopilotN, Self
from beaconbot.sensors.camera import BearingSensor, time_slack
from beaconbot.sensors.observation import Bearing
from beaconbot.sim.physics import control_substeps
from beaconbot.tasks.beacon import BeaconRefereeN


def _why_not(sc) -> tuple[str, str] | None:
    """(key, reason) why scenario `sc` does not fit the twins, or None."""
    cam, cfg = sc.camera, ControlConfig(**sc.control)
    rules = [(sc.task != "beacon", "task", f"runs task \"beacon\", not {sc.task!r}"),
             (cam.mode != "geometric", "camera.mode", "needs the geometric camera"),
             (not cam.identities, "camera.identities", "needs bearings with identities"),
             (cam.latency_s > 0, "camera.latency_s", "has no latency"),
             (cam.outlier_probability > 0, "camera.outlier_probability",
              "has no outliers or clutter (no NIS gating)"),
             (cam.clutter_rate > 0, "camera.clutter_rate",
              "has no outliers or clutter (no NIS gating)"),
             (sc.faults.any, "faults", "injects no faults"),
             (cfg.active != "off", "control.active", "has no active sensing"),
             (not sc.stages, "stages", "needs stages")]
    for bad, key, why in rules:
        if bad:
            return key, why
    return None


def _common(sc):
    """What must be the same in every lane: all but the layout, start and seed."""
    return dataclasses.replace(sc, beacons=(), robot=RobotConfig(), seed=0, name="",
                               path="")


def _same(scenarios) -> bool:
    c0 = _common(scenarios[0])
    return all(_common(sc) == c0 for sc in scenarios[1:])


class BeaconTwins:
    """N episodes of task beacon as arrays (see the module docstring)."""

    @staticmethod
    def fits(scenarios) -> bool:
        return all(_why_not(sc) is None for sc in scenarios) and _same(scenarios)

    @staticmethod
    def check(scenarios) -> None:
        """Raise ScenarioError (one line) if the scenarios do not fit the twins."""
        for sc in scenarios:
            why = _why_not(sc)
            if why is not None:
                raise ScenarioError(sc.path, why[0], f"the batch twins {why[1]}; run it with "
                                    "the per-lane engine or `beaconbot run`")
        if not _same(scenarios):
            raise ScenarioError(scenarios[0].path, "(top level)", "the batch twins need the "
                                "same scenario in every lane but for layout, start and seed")

    def __init__(self, scenarios, physics, seeds, *, record_trajectory: bool = False,
                 record_ctrl: bool = False):
        sc = self.sc = scenarios[0]
        self.scenarios, self.seeds, self.physics = scenarios, list(seeds), physics
        cfg = ControlConfig(**sc.control)
        self.nsub, self.dt = control_substeps(sc, cfg, physics.model_raw)
        self.n_steps = np.array([int(math.floor(s.duration / self.dt + 1e-9))
                                 for s in scenarios])
        N, d = len(scenarios), physics.camera_d
        if cfg.filter == "ukf" and np.ptp(d) != 0:
            raise ScenarioError(sc.path, "control.filter", "the batch twins run ukf only when "
                                "every episode's camera offset is the same (same start heading)")
        self.sensors = [BearingSensor(dataclasses.replace(s.camera, offset_d=float(d[e])),
                                      np.random.default_rng(self.seeds[e]),
                                      occluder=physics.lane(e))
                        for e, s in enumerate(scenarios)]
        self._due_at = np.array([sen.next_due() for sen in self.sensors])   # s, per lane
        ids = physics.ids
        self._wq, self._wd = list(ids.wheel_qadr), list(ids.wheel_dofadr)
        self._mot, self._act = list(ids.motors), list(ids.motor_actadr)
        me = Self(physics.params, physics.world.hull, 0.0, self.dt, cfg)
        self.robot = AutopilotN(sc, me, d, physics.qpos[:, self._wq])
        self.referee = BeaconRefereeN(sc, physics.world.hull, N)
        self.bw = np.array([[b.pos for b in s.beacons] for s in scenarios], float)
        self.reason: list[str | None] = [None if n > 0 else "duration" for n in self.n_steps]
        self.k = 0
        self.k_last = np.zeros(N, int)
        self._pose_vel()
        self.final_pose = self.pose.copy()
        K = int(self.n_steps.max())
        self.traj = np.full((N, K + 1, len(TRAJECTORY_COLUMNS)), np.nan) if record_trajectory \
            else None
        self.ctrl_hist = np.full((N, K, 2), np.nan) if record_ctrl else None
        if self.traj is not None:
            self._record(np.ones(N, bool), 0.0)

    # ---- the lane-set interface (episode.batch)
    def sense(self, A: np.ndarray):
        t_now, p = self.k * self.dt, self.physics
        # BearingSensor.due of every lane at once: t_now + slack >= the lane's next_due
        due = np.flatnonzero(A & (t_now + time_slack(t_now) >= self._due_at)).tolist()
        p.cast_rays(due)
        got, frames = {}, np.zeros(len(self.sensors), int)
        for e in due:
            sen = self.sensors[e]
            lit = np.flatnonzero(self.referee.lit[e])
            f0, d0 = sen.frames, sen.dropped_frames
            meas = sen.step(t_now, world_to_body(self.bw[e, lit], self.pose[e]), lit.tolist())
            self._due_at[e] = sen.next_due()
            frames[e] = (sen.frames - f0) - (sen.dropped_frames - d0)
            if meas:
                got[e] = [Bearing(m.t, m.beacon, m.bearing) for m in meas]
        return t_now, p.qpos[:, self._wq].copy(), p.qvel[:, self._wd], got, frames

    def act(self, obs, A: np.ndarray):
        return self.robot.act(*obs, A)

    def actuate(self, act, A: np.ndarray) -> np.ndarray:
        u, quits = act
        A = A.copy()
        for e, why in quits.items():
            self.reason[e], A[e] = why, False
        rows = np.flatnonzero(A)
        self.physics.ctrl[rows[:, None], np.array(self._mot)[None, :]] = u[rows]
        if self.ctrl_hist is not None:
            self.ctrl_hist[rows, self.k] = u[rows]
        return A

    def before_physics(self, A: np.ndarray) -> None:
        """No faults in the twins' scope."""

    def after_step(self, A: np.ndarray) -> None:
        t_now, self.k = self.k * self.dt, self.k + 1
        t = self.k * self.dt
        pose, vel = self.pose, self.vel
        self._pose_vel()
        self.pose = np.where(A[:, None], self.pose, pose)
        self.vel = np.where(A[:, None], self.vel, vel)
        A = A & ~self._unstable(A, t_now, t)
        self.referee.update(t, self.bw, self.pose, A)
        self.k_last[A] = self.k
        self.final_pose[A] = self.pose[A]
        if self.traj is not None:
            self._record(A, t)
        done = A & np.isfinite(self.referee.finished_at)
        for e in np.flatnonzero(done).tolist():
            self.reason[e] = "completed"
        for e in np.flatnonzero(A & ~done & (self.k >= self.n_steps)).tolist():
            self.reason[e] = "duration"

    def running(self) -> np.ndarray:
        return np.array([r is None for r in self.reason])

    def stop_all(self, why: str) -> None:
        self.reason = [why if r is None else r for r in self.reason]

    # ---- the world's state
    def _pose_vel(self) -> None:
        """Robot.planar for every lane: pose (N, 3) (x, y, phi) and (v, omega) (N, 2) of
        O' from the free joint (plain-float atan2 / hypot, as the scalar path)."""
        p = self.physics
        qpos, qvel = p.qpos, p.qvel
        a, b = p.ids.root_qadr, p.ids.root_dofadr
        w, qx, qy, qz = qpos[:, a + 3], qpos[:, a + 4], qpos[:, a + 5], qpos[:, a + 6]
        fx, fy = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz)
        self.pose = np.stack([qpos[:, a], qpos[:, a + 1], _math_map(math.atan2, fy, fx)], -1)
        n = _math_map(math.hypot, fx, fy)
        v = (qvel[:, b] * fx + qvel[:, b + 1] * fy) / n
        rz0, rz1, rz2 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
        om = rz0 * qvel[:, b + 3] + rz1 * qvel[:, b + 4] + rz2 * qvel[:, b + 5]
        self.vel = np.stack([v, om], -1)

    def _unstable(self, A: np.ndarray, t_now: float, t: float) -> np.ndarray:
        """Robot.instability per lane: the lanes whose state went bad end (not recorded)."""
        bad = np.zeros_like(A)
        for e in np.flatnonzero(A & self.physics.suspect()).tolist():
            what = self.physics.lane(e).instability()
            if what is not None:
                bad[e] = True
                self.reason[e] = (f"unstable: the physics failed between t = {t_now:.3f} s "
                                  f"and {t:.3f} s ({what}); the record stops at the last "
                                  "good state")
        return bad

    def _record(self, rows: np.ndarray, t: float) -> None:
        p, k, tr = self.physics, self.k, self.traj
        lo, hi = p.robot.u_limits
        tr[rows, k, 0] = t
        tr[rows, k, 1:4] = self.pose[rows]
        tr[rows, k, 4:6] = self.vel[rows]
        tr[rows, k, 6:8] = np.minimum(np.maximum(p.ctrl[rows][:, self._mot], lo), hi)
        tr[rows, k, 8:10] = p.act[rows][:, self._act]

    def results(self) -> list[LaneResult]:
        r, out = self.referee, []
        for e, sc in enumerate(self.scenarios):
            t, mc, why = r.finished_at[e], r.min_clearance[e], self.reason[e]
            success = bool(np.isfinite(t) and r.collisions[e] == 0
                           and why in ("completed", "duration"))
            s = {"scenario": sc.name, "task": sc.task, "seed": self.seeds[e],
                 "success": success, "time": None if not math.isfinite(t) else round(float(t), 6),
                 "events": [{"t": round(et, 6), "kind": kind, "beacons": [b]}
                            for et, kind, b in r.events[e]],
                 "min_clearance": None if not math.isfinite(mc) else round(float(mc), 6),
                 "collisions": int(r.collisions[e]), "stop_reason": why,
                 "simulated_time": round(float(self.k_last[e] * self.dt), 6)}
            traj = None if self.traj is None else self.traj[e, :self.k_last[e] + 1]
            ctrl = None if self.ctrl_hist is None else self.ctrl_hist[e, :self.k_last[e]]
            out.append(LaneResult(sc, self.seeds[e], s, tuple(map(float, self.final_pose[e])),
                                  int(self.k_last[e]), traj=traj, ctrl=ctrl))
        return out


def _math_map(f, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """f (math.atan2 or math.hypot) element by element: the scalar path's rounding."""
    return np.fromiter(map(f, a.tolist(), b.tolist()), float, count=a.size).reshape(a.shape)


__all__ = ["BeaconTwins"]
