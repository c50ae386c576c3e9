"""Many episodes' physics at once: `mujoco.batch.Batch` over one compiled arena.

`BatchPhysics(scenarios)` holds N episodes ("lanes") of scenarios with the same number of
beacons: one model is compiled (the first lane's arena) and each lane's beacons are
placed through its own `mocap_pos` -- the beacons are mocap bodies without collision, so
their layout does not touch the physics -- and each robot at its own start pose (as
`Robot.set_pose`: reset, free joint placed, forward). `step(lanes, n)` steps the lanes
given (finished ones stay frozen), bit-identical to `mj_step` on one MjData per lane.

`lane(e)` is a `LanePhysics`: the same named accessors as `sim.physics.Physics` over row
e of the batch's bound arrays, so the world side of an episode (`episode.task`) and its
faults run unchanged on a lane. Two places where equality with `Physics` is by argument,
not construction: lines of sight are cast for every lane that takes a frame at once
(`cast_rays`, by `Batch.ray`), which places the robot's own geoms (wheels, caster; the
chassis is excluded) at the current state where `mj_ray` sees them one substep earlier
-- this matters only for a ray grazing a wheel, and the lamps are at camera height; and
the tyres' friction use is not sampled (NaN: the batch writes no recording). Faults that
change the model (a seized wheel's damping, a slip patch's friction) write the lane's own
expanded copy of the field.
"""

from __future__ import annotations

import math

import mujoco
import mujoco.batch
import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.sim.extract import extract_params
from beaconbot.sim.limits import extract_limits
from beaconbot.sim.model import WHEEL_BODIES, check_model, wheel_geom
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import build_world

_RAY_GROUPS = np.array([1, 1, 0, 0, 0, 0], np.uint8)     # as sim.physics: beacons, floor
_NAN2 = (math.nan, math.nan)


class BatchPhysics:
    """N lanes of the same arena (see the module docstring). scenarios: one per lane, all
    with the same number of beacons; scene: the MJCF scene (default models/scene.xml);
    nthread: the Batch's threads (0: all CPUs)."""

    def __init__(self, scenarios, scene=None, *, nthread: int = 0):
        n_b = {len(sc.beacons) for sc in scenarios}
        if len(n_b) != 1:
            raise BeaconbotError("the batch needs lanes with the same number of beacons, "
                                 f"got {sorted(n_b)}")
        self.world = build_world(scenarios[0], scene, render=False)
        model = self.model_raw = self.world.model
        self.ids = check_model(model)
        self.params = extract_params(model, source=self.world.source)
        self.limits = extract_limits(model, source=self.world.source, params=self.params)
        self.robot = Robot(model)               # the accessors' layout, and a probe
        if not self.robot._fast:
            raise BeaconbotError("the batch needs the chassis frame at the axle midpoint "
                                 "(Robot.planar's fast path)")
        self.n = len(scenarios)
        self.batch = b = mujoco.batch.Batch(model, self.n, nthread)
        self.qpos, self.qvel = b.bind("qpos"), b.bind("qvel")
        self.ctrl, self.act, self.mocap = b.bind("ctrl"), b.bind("act"), b.bind("mocap_pos")
        self.cam_xpos, self.geom_xpos = b.bind("cam_xpos"), b.bind("geom_xpos")
        self.tyres = [wheel_geom(model, bd, nm, self.world.source)
                      for nm, bd in zip(WHEEL_BODIES, self.ids.wheel_bodies)]
        self.camera_d = self._start(scenarios)
        self.visibility: dict[int, np.ndarray] = {}
        self.lanes = [LanePhysics(self, e) for e in range(self.n)]

    def _start(self, scenarios) -> np.ndarray:
        """Reset every lane to its start pose and beacon layout; returns each lane's camera
        offset d (m), measured on its own start pose as `Physics` measures it."""
        b, a = self.batch, self.ids.root_qadr
        b.reset()
        d = np.empty(self.n)
        for e, sc in enumerate(scenarios):
            x, y, phi = sc.robot.start
            self.qpos[e, a:a + 2] = (x, y)
            self.qpos[e, a + 3:a + 7] = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
            self.mocap[e, self.world.beacon_mocap, :2] = np.array([bc.pos for bc in sc.beacons])
            self.robot.set_pose(x, y, phi)
            d[e] = self.robot.camera_offset()
        b.forward()
        return d

    def suspect(self) -> np.ndarray:
        """(N,) bool: the lanes where `LanePhysics.instability` may find something (a
        MuJoCo warning raised, or the free joint not finite) -- one numpy pass, so that
        the sound lanes need no call each."""
        return self.robot.unsound_rows(self.batch.warning[:, :, 1], self.qpos, self.qvel)

    def lane(self, e: int) -> "LanePhysics":
        return self.lanes[e]

    def cast_rays(self, lanes: list[int]) -> None:
        """Lines of sight from the camera to every lamp, for the lanes about to take a
        frame (`LanePhysics.visible` reads them), by one `Batch.ray` call."""
        self.visibility = {}
        if not lanes:
            return
        rows = np.array(lanes)
        lamps = self.world.lamp_geoms
        o = self.cam_xpos[rows, self.ids.camera]
        vec = self.geom_xpos[rows][:, lamps] - o[:, None, :]
        mask = np.zeros(self.n, bool)
        mask[rows] = True
        dist, gid = self.batch.ray(np.repeat(o[:, None, :], len(lamps), 1), vec, _RAY_GROUPS,
                                   True, self.ids.chassis, ids=mask)
        vis = (dist < 0) | (gid == lamps[None]) | (dist >= 1.0 - 1e-6)
        self.visibility = {e: vis[k] for k, e in enumerate(lanes)}

    def step(self, lanes: np.ndarray, nstep: int) -> None:
        """nstep physics steps of the lanes given ((N,) bool mask); the others stay frozen."""
        if lanes.any():
            self.batch.step(None if lanes.all() else lanes, nstep=nstep)

    def expanded(self, field: str) -> np.ndarray:
        """A model field with per-lane values (faults that change the model)."""
        return self.batch.expand(field)


class LanePhysics:
    """Lane e of a `BatchPhysics`, with `sim.physics.Physics`'s accessors (see there)."""

    def __init__(self, bp: BatchPhysics, e: int):
        self.bp, self.e = bp, e
        self.world, self.params, self.model_raw = bp.world, bp.params, bp.model_raw
        self.limits = bp.limits
        self.robot = bp.robot

    def sample(self) -> tuple:
        bp, e = self.bp, self.e
        return bp.robot.sample_of(bp.qpos[e].tolist(), bp.qvel[e].tolist(),
                                  bp.ctrl[e].tolist(), bp.act[e].tolist())

    def instability(self) -> str | None:
        bp, e = self.bp, self.e
        return bp.robot.instability_of(bp.batch.warning[e, :, 1].tolist(), bp.qpos[e],
                                       bp.qvel[e])

    def set_voltage(self, u_left: float, u_right: float) -> None:
        m0, m1 = self.bp.ids.motors
        self.bp.ctrl[self.e, m0] = u_left
        self.bp.ctrl[self.e, m1] = u_right

    def camera_offset(self) -> float:
        return float(self.bp.camera_d[self.e])

    def tyre_friction_use(self) -> tuple[float, float]:
        return _NAN2

    def visible(self, ids) -> np.ndarray:
        vis = self.bp.visibility.get(self.e)
        if vis is None:
            raise RuntimeError("sim.batch: a frame was taken on a step without rays")
        return vis[list(ids)]

    def set_lit(self, lit) -> None:
        """Nothing: a batch lane is never rendered."""

    def sync_sight(self) -> None:
        """Nothing: the batch steps the whole arena and casts its rays there."""

    def move_beacons(self, xy: np.ndarray) -> None:
        self.bp.mocap[self.e, self.world.beacon_mocap, :2] = xy

    def tyre_xy(self, wheel: int):
        x, y = self.bp.geom_xpos[self.e, self.bp.tyres[wheel]][:2]
        return x, y

    def tyre_friction(self, wheel: int) -> float:
        return float(self.model_raw.geom_friction[self.bp.tyres[wheel], 0])

    def set_tyre_friction(self, wheel: int, mu: float) -> None:
        self.bp.expanded("geom_friction")[self.e, self.bp.tyres[wheel], 0] = mu

    def seize_wheel(self, wheel: int, damping: float) -> None:
        self.bp.expanded("dof_damping")[self.e, self.bp.ids.wheel_dofadr[wheel]] = damping


__all__ = ["BatchPhysics", "LanePhysics"]
