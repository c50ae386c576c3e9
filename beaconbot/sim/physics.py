"""The episode's physics: a `dm_control.mujoco.Physics` over the arena of one scenario.

`Physics.for_scenario(scenario)` compiles the scene with the scenario's beacons
(`sim.world.build_world`) and wraps the model that is stepped -- the scene without the
beacons, `World.dynamics`; the camera looks into the whole arena through `sim.sight` --
and its data for dm_control, so the same
object serves `beaconbot.episode.Episode` and the dm_env environment of
`beaconbot.make_env`. Its named accessors are what the world side needs each step:
`sample` (the robot's state, plain floats), `instability`, `set_voltage`, `visible`
(line of sight from the camera to the lamps), `set_lit`, `move_beacons`, and for the
faults `tyre_xy`, `set_tyre_friction`, `seize_wheel`.

Two choices keep it bit-identical to a plain `mj_step` loop:
- `step(n)` is `mujoco.mj_step(model, data, n)`, never dm_control's "legacy" step (which
  ends with an extra `mj_step1`, so derived fields such as the camera position would be
  one substep fresher) and without its warnings-as-exceptions check: an unstable state
  is the episode's to report (`instability`), with the record kept up to the last good
  step.
- `reset()` places the robot at the scenario's start (`Robot.set_pose`: reset, pose,
  `mj_forward`) and `after_reset()` does nothing more, so a dm_env reset leaves exactly
  the state an `Episode` starts from.
Frames and units: `beaconbot.sim.model`.
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np

with warnings.catch_warnings():
    # dm_control probes OpenGL backends when imported; GLFW warns on a machine without a
    # display. Nothing here renders through dm_control (beaconbot.sim.render does).
    warnings.simplefilter("ignore")
    from dm_control.mujoco import Physics as _DMPhysics
    from dm_control.mujoco import index as _dm_index
    from dm_control.mujoco.engine import NamedIndexStructs as _Named
    from dm_control.mujoco.engine import action_spec as _ctrl_spec
    from dm_control.mujoco.wrapper import MjData, MjModel
    from dm_control.rl import control  # noqa: F401 (Task and Environment, for episode)

from beaconbot.config.load import ScenarioError
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.sim.extract import extract_params
from beaconbot.sim.limits import extract_limits
from beaconbot.sim.model import WHEEL_BODIES, wheel_geom
from beaconbot.sim.robot import Robot
from beaconbot.sim.sight import Sight
from beaconbot.sim.world import World, build_world

#: geom groups a sight ray sees: the beacons are in group 1 (sim.world), the floor in 0
_RAY_GROUPS = np.array([1, 1, 0, 0, 0, 0], np.uint8)


class RayOccluder:
    """Line of sight from the camera to each beacon's lamp with mj_ray (the robot's own
    body excluded): visible if the first thing the ray hits is that lamp."""

    def __init__(self, world: World, robot: Robot):
        self.w, self.r = world, robot
        self._geomid = np.zeros(1, np.int32)

    def visible(self, ids) -> np.ndarray:
        m, d = self.w.model, self.r.data      # the whole arena's (sim.sight), synced
        cam = d.cam_xpos[self.r.ids.camera]
        out = []
        for i in ids:
            g = self.w.lamp_geoms[i]
            vec = d.geom_xpos[g] - cam
            dist = mujoco.mj_ray(m, d, cam, vec, _RAY_GROUPS, 1, self.r.ids.chassis,
                                 self._geomid)
            out.append(dist < 0 or self._geomid[0] == g or dist >= 1.0 - 1e-6)
        return np.array(out, bool)


class Physics(_DMPhysics):
    """One episode's MuJoCo model and data, with the world side's named accessors."""

    @classmethod
    def for_scenario(cls, scenario: Scenario, scene=None) -> "Physics":
        """The arena of `scenario` (its beacons added to `scene`, default models/scene.xml;
        the skybox is compiled only for a pixels-mode camera), robot at its start pose."""
        world = build_world(scenario, scene, render=scenario.camera.mode == "pixels")
        physics = cls(MjData(MjModel(world.dynamics or world.model)))
        physics._attach(world, scenario.robot.start)
        physics.reset()
        return physics

    def _attach(self, world: World, start) -> None:
        self.world = world
        self.start = tuple(start)
        model = self.model_raw = world.dynamics or world.model     # what is stepped
        self.robot = Robot(model, self.data.ptr)
        self.params = extract_params(model, source=world.source)
        #: the robot's DriveLimits, from the model as built (before any fault acts)
        self.limits = extract_limits(model, source=world.source, params=self.params)
        self._m, self._d = model, self.data.ptr
        self.sight = Sight(world, self._d)
        #: the robot as the camera sees it: its poses in the whole arena's data
        self.seen_robot = Robot(world.model, self.sight.data)
        self._occluder = RayOccluder(world, self.seen_robot)
        self._held = False
        self._damping0 = model.dof_damping.copy()
        self._friction0 = model.geom_friction.copy()
        self._tyres = [wheel_geom(model, b, n, world.source)
                       for n, b in zip(WHEEL_BODIES, self.robot.ids.wheel_bodies)]

    # ---- dm_control's Physics interface
    def _reload_from_data(self, data) -> None:
        """dm_control's own, less its named indexing, which is built when `named` is first
        read: an indexer for every field of the model and the data is some 3 ms an
        episode (a twentieth of a short one), and the closed loop reads its arrays
        through `Robot`."""
        if not isinstance(data, MjData):
            raise TypeError(f"Expected wrapper.MjData. Got: {type(data)}.")
        self._data = data
        # (dm_control's pre-allocated arrays for its check of MuJoCo's warnings each step)
        self._warnings = self.data.warning.number
        self._warnings_before = np.empty_like(self._warnings)
        self._new_warnings = np.empty(dtype=bool, shape=(len(self._warnings),))
        with self._contexts_lock:
            if self._contexts:
                self._free_rendering_contexts()
        self.after_reset()
        self._named = None

    @property
    def named(self):
        """dm_control's named indexing (`physics.named.data.qpos["name"]`), built on
        first use."""
        if self._named is None:
            axes = _dm_index.make_axis_indexers(self.model)
            self._named = _Named(model=_dm_index.struct_indexer(self.model, "mjmodel", axes),
                                 data=_dm_index.struct_indexer(self.data, "mjdata", axes))
        return self._named

    def reset(self, keyframe_id=None) -> None:
        """Back to the episode's start: robot at rest at the start pose (x, y, heading),
        and the model fields faults change (joint damping, geom friction) as compiled."""
        if hasattr(self, "robot"):
            self._m.dof_damping[:] = self._damping0
            self._m.geom_friction[:] = self._friction0
            self.robot.set_pose(*self.start)

    def after_reset(self) -> None:
        """Nothing: `reset` already computed the start state (see the module docstring)."""

    def step(self, nstep: int = 1) -> None:
        """nstep physics steps of the model's timestep, as `mujoco.mj_step` -- none after
        `hold()` (the robot stopped before this step's physics)."""
        if self._held:
            self._held = False
            return
        self.sight.stepped()
        mujoco.mj_step(self._m, self._d, nstep)

    def hold(self) -> None:
        """The next `step()` does nothing: the episode ended before its physics (the robot
        gave up), and dm_control's Environment steps the physics regardless."""
        self._held = True

    # ---- the robot
    def sample(self) -> tuple:
        """`Robot.sample`: (x, y, phi, v, omega, u_l, u_r, i_l, i_r, w_l, w_r, q_l, q_r)."""
        return self.robot.sample()

    def instability(self) -> str | None:
        return self.robot.instability()

    def set_voltage(self, u_left: float, u_right: float) -> None:
        self.robot.set_voltage(u_left, u_right)

    def motor_spec(self):
        """dm_env BoundedArray of the motors' voltages (V), bounds from the MJCF ctrlrange
        (dm_control's `action_spec`)."""
        return _ctrl_spec(self)

    def camera_offset(self) -> float:
        """d (m): the camera's distance behind the axle midpoint (Robot.camera_offset)."""
        return self.robot.camera_offset()

    def tyre_friction_use(self) -> tuple[float, float]:
        return self.robot.tyre_friction_use()

    # ---- the arena
    def visible(self, ids) -> np.ndarray:
        """Line of sight to each beacon's lamp in `ids` (`RayOccluder.visible`): the
        camera's `Occluder` hook (sensors.camera)."""
        self.sight.sync()
        return self._occluder.visible(ids)

    def set_lit(self, lit: np.ndarray) -> None:
        """Colour the lamps: lit (B,) bool (what the pixel camera and the video see)."""
        self.world.set_lit(lit)

    def move_beacons(self, xy: np.ndarray) -> None:
        """Moving beacons: their world positions (B, 2) m (mocap bodies of the arena the
        camera sees; the physics has no beacons)."""
        self.sight.move_beacons(self.world.beacon_mocap, xy)

    def sync_sight(self) -> None:
        """The camera is about to look: the arena it sees takes the robot's poses."""
        self.sight.sync()

    # ---- what faults change
    def tyre_xy(self, wheel: int) -> tuple[float, float]:
        """World (x, y) m of a tyre's centre (0 left, 1 right), one substep behind the
        state, as after mj_step."""
        x, y = self._d.geom_xpos[self._tyres[wheel]][:2]
        return x, y

    def tyre_friction(self, wheel: int) -> float:
        return float(self._m.geom_friction[self._tyres[wheel], 0])

    def set_tyre_friction(self, wheel: int, mu: float) -> None:
        self._m.geom_friction[self._tyres[wheel], 0] = mu

    def seize_wheel(self, wheel: int, damping: float) -> None:
        """A huge viscous damping (N m s/rad) on a wheel's joint: it seizes."""
        self._m.dof_damping[self.robot.ids.wheel_dofadr[wheel]] = damping


def control_substeps(scenario: Scenario, cfg: ControlConfig, model) -> tuple[int, float]:
    """(physics steps per control step, control period dt in s) for `cfg.rate_hz` on the
    model's timestep; a rate whose period is not a whole number of timesteps is refused
    (dm_control's `compute_n_steps` rule, as one line naming the key)."""
    dt_phys = float(model.opt.timestep)
    nsub = max(1, int(round(1.0 / (cfg.rate_hz * dt_phys))))
    if abs(nsub * dt_phys * cfg.rate_hz - 1.0) > 1e-9:
        raise ScenarioError(scenario.path, "control.rate_hz",
                            f"the control period 1/{cfg.rate_hz:g} s must be a whole multiple "
                            f"of the physics timestep {dt_phys:g} s (e.g. 50, 100, 200, 250 Hz)")
    return nsub, nsub * dt_phys


__all__ = ["Physics", "RayOccluder", "control_substeps", "control"]
