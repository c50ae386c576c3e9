"""The arena of one scenario as a MuJoCo model: the shipped scene plus the beacons.

Beacons are mocap bodies (so a moving beacon is moved by setting its mocap position) with
a post and a lamp at the camera's height, lit bright red or dark grey. They have no collision geometry: touching a
beacon is judged geometrically by the referee (`beaconbot.tasks`), from the robot's hull
footprint, so a grazing touch is never hidden by contact forces. A lit beacon's lamp is
bright red (what the pixel detector looks for); a dark one is grey.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from beaconbot.config.arena import BEACON_RADIUS, LAMP_HEIGHT, LAMP_RADIUS
from beaconbot.config.schema import Scenario
from beaconbot.geometry import Footprint
from beaconbot.sim.model import DEFAULT_SCENE, ModelError, check_model

LIT_RGBA = np.array([1.0, 0.05, 0.02, 1.0])


DARK_RGBA = np.array([0.35, 0.35, 0.38, 1.0])


POST_RGBA = np.array([0.8, 0.8, 0.8, 1.0])


@dataclass
class World:
    model: mujoco.MjModel         # the arena: scene, robot and beacons (sight, rendering)
    beacon_mocap: np.ndarray      # (B,) mocap index of each beacon
    lamp_geoms: np.ndarray        # (B,) geom id of each beacon's lamp
    post_geoms: np.ndarray        # (B,) geom id of each beacon's post
    hull: "Footprint"
    source: str
    #: the same scene without the beacons: what is stepped. The beacons have no collision
    #: and no joints, so the robot's motion is bit-identical in both models, while every
    #: mj_step of `model` pays for their kinematics (a 1000-beacon arena: 10x slower).
    #: Bodies, geoms, cameras and lights of the robot and the scene have the same ids in
    #: both (the beacons come last); `sim.sight.Sight` carries a state from one to the other.
    dynamics: mujoco.MjModel | None = None

    def set_lit(self, lit: np.ndarray) -> None:
        """Colour the lamps: lit (B,) bool."""
        self.model.geom_rgba[self.lamp_geoms] = np.where(np.asarray(lit)[:, None], LIT_RGBA,
                                                          DARK_RGBA)


def _footprint(model: mujoco.MjModel, data: mujoco.MjData, chassis: int) -> Footprint:
    """Rectangle bounding every geom of the robot (axis-aligned boxes of each geom in the
    chassis frame, with the robot at the origin heading +x)."""
    lo = np.array([np.inf, np.inf])
    hi = -lo
    o = data.xpos[chassis][:2]
    for g in range(model.ngeom):
        b = model.geom_bodyid[g]
        root = b
        while root != 0 and root != chassis:
            root = model.body_parentid[root]
        if root != chassis or model.geom_group[g] != 2:
            continue
        # bounding box of the geom: its aabb in its own frame, rotated to the world
        c, h = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + R @ c
        half = np.abs(R) @ h
        lo = np.minimum(lo, centre[:2] - half[:2] - o)
        hi = np.maximum(hi, centre[:2] + half[:2] - o)
    return Footprint(float(lo[0]), float(hi[0]), float(max(hi[1], -lo[1])))


def _compile(spec: mujoco.MjSpec, path: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as err:  # MuJoCo's compiler errors are plain exceptions
        raise ModelError(path, f"does not compile: {str(err).splitlines()[0]}") from None


def build_world(scenario: Scenario, scene: str | Path | None = None, *,
                render: bool = True) -> World:
    """Compile the scene with the scenario's beacons added. The robot is NOT placed here;
    `beaconbot.sim.robot.Robot.set_pose` does that.

    render=False: for a run that never renders, leave out the scene's skybox textures
    (MuJoCo generates them when it compiles: the shipped 512 x 3072 gradient is ~14 of the
    ~15 ms of the compile and 4.7 MB of the model). Nothing else changes: physics,
    geometry, names and ids of bodies, geoms, joints and actuators are the same."""
    path = Path(scene) if scene is not None else DEFAULT_SCENE
    if not path.is_file():
        raise ModelError(path, "no such file")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # MuJoCo's parser errors are plain exceptions
        raise ModelError(path, f"MJCF does not parse: {str(err).splitlines()[0]}") from None
    if not render:
        used = {name for mat in spec.materials for name in mat.textures if name}
        for tex in [t for t in spec.textures if t.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX
                    and t.name not in used]:
            spec.delete(tex)
    dynamics = _compile(spec, path)
    check_model(dynamics, source=path)
    for i, b in enumerate(scenario.beacons):
        body = spec.worldbody.add_body(name=f"beacon_{i}", pos=[b.pos[0], b.pos[1], 0.0],
                                       mocap=True)
        h = LAMP_HEIGHT - LAMP_RADIUS
        body.add_geom(name=f"beacon_{i}_post", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[BEACON_RADIUS * 0.4, h / 2, 0], pos=[0, 0, h / 2],
                      rgba=POST_RGBA, contype=0, conaffinity=0, group=1)
        body.add_geom(name=f"beacon_{i}_base", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[BEACON_RADIUS, 0.01, 0], pos=[0, 0, 0.01],
                      rgba=POST_RGBA, contype=0, conaffinity=0, group=1)
        body.add_geom(name=f"beacon_{i}_lamp", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[LAMP_RADIUS, 0, 0], pos=[0, 0, LAMP_HEIGHT],
                      rgba=DARK_RGBA, contype=0, conaffinity=0, group=1)
    model = _compile(spec, path)
    ids = check_model(model, source=path)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n = len(scenario.beacons)
    mocap = np.array([model.body_mocapid[model.body(f"beacon_{i}").id] for i in range(n)], int)
    lamps = np.array([model.geom(f"beacon_{i}_lamp").id for i in range(n)], int)
    posts = np.array([model.geom(f"beacon_{i}_post").id for i in range(n)], int)
    return World(model=model, beacon_mocap=mocap, lamp_geoms=lamps, post_geoms=posts,
                 hull=_footprint(model, data, ids.chassis), source=str(path),
                 dynamics=dynamics if n else model)
