"""Loading the MJCF and resolving the names the robot model needs.

- `load_model(path)`: compile an MJCF file (default `models/scene.xml`) and check that the
  names of the interfaces exist (`chassis`, `left_wheel`, `right_wheel`, `left_motor`,
  `right_motor` as native dcmotors, `camera`): `check_model` resolves them once into a
  frozen `Ids`; anything missing is one `ModelError` line.

Frames: world z is vertical (the floor is the plane z = 0). The body frame is the paper's
O'X'Y': O' the midpoint of the two wheel-joint anchors, Y' from the right wheel to the
left wheel, X' = Y' x z forward. The heading phi is the angle of X' from world x,
counter-clockwise positive. Units SI. Together with `robot`, `extract`, `rollout` and
`world`, the `beaconbot.sim` package is the only code that touches raw mjModel / mjData.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco

from beaconbot.config.paths import MODELS_DIR
from beaconbot.errors import BeaconbotError

DEFAULT_SCENE = MODELS_DIR / "scene.xml"


CHASSIS = "chassis"


WHEEL_BODIES = ("left_wheel", "right_wheel")


WHEEL_JOINTS = ("left_wheel", "right_wheel")


MOTORS = ("left_motor", "right_motor")


CAMERA = "camera"


class ModelError(BeaconbotError):
    """An MJCF file is missing, does not compile, or lacks what the robot model needs."""

    def __init__(self, source: object, reason: str):
        self.source, self.reason = str(source), reason
        super().__init__(f"model {self.source}: {reason}")

    def line(self) -> str:
        return str(self).replace("\n", " ")


# --------------------------------------------------------------------------- loading
def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (default `models/scene.xml`) and check the required names.

    Raises ModelError (one line) for a missing file, an XML/compile error, or a model that
    lacks a required element or whose motors are not native dcmotors.
    """
    path = Path(DEFAULT_SCENE if path is None else path)
    if not path.is_file():
        raise ModelError(path, "file not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo reports XML and compile errors as ValueError
        msg = " ".join(str(exc).split())
        raise ModelError(path, f"does not compile: {msg}") from None
    check_model(model, source=path)
    return model


def load_model_from_string(xml: str, *, source: str = "<string>") -> mujoco.MjModel:
    """As `load_model`, for MJCF text (tests use small inline models)."""
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(source, f"does not compile: {' '.join(str(exc).split())}") from None
    check_model(model, source=source)
    return model


def _id(model, objtype, name: str, kind: str, source) -> int:
    i = mujoco.mj_name2id(model, objtype, name)
    if i < 0:
        raise ModelError(source, f"no {kind} named {name!r} (required by interfaces.md)")
    return i


@dataclass(frozen=True)
class Ids:
    """Resolved ids of the named elements (ints index model arrays)."""

    chassis: int
    wheel_bodies: tuple[int, int]      # (left, right)
    wheel_joints: tuple[int, int]
    wheel_qadr: tuple[int, int]        # qpos addresses of the wheel hinges
    wheel_dofadr: tuple[int, int]      # qvel addresses
    motors: tuple[int, int]
    motor_actadr: tuple[int, int]      # data.act addresses of the armature currents
    camera: int
    root_qadr: int                     # qpos address of the chassis free joint
    root_dofadr: int                   # qvel address of the chassis free joint


def check_model(model: mujoco.MjModel, *, source: object = "<model>") -> Ids:
    """Resolve and check the required names; returns their ids. Raises ModelError."""
    B, J, A = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
    chassis = _id(model, B, CHASSIS, "body", source)
    jnt = [k for k in range(model.njnt) if model.jnt_bodyid[k] == chassis]
    free = [k for k in jnt if model.jnt_type[k] == mujoco.mjtJoint.mjJNT_FREE]
    if not free:
        raise ModelError(source, f"body {CHASSIS!r} has no free joint")
    wb = tuple(_id(model, B, n, "body", source) for n in WHEEL_BODIES)
    wj = tuple(_id(model, J, n, "joint", source) for n in WHEEL_JOINTS)
    for name, j, b in zip(WHEEL_JOINTS, wj, wb):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(source, f"joint {name!r} must be a hinge")
        if model.jnt_bodyid[j] != b:
            raise ModelError(source, f"joint {name!r} must belong to body {name!r}")
        if model.body_parentid[b] != chassis:
            raise ModelError(source, f"body {name!r} must be a child of {CHASSIS!r}")
    act = tuple(_id(model, A, n, "actuator", source) for n in MOTORS)
    for name, a, j in zip(MOTORS, act, wj):
        if (model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_DCMOTOR
                or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_DCMOTOR):
            raise ModelError(source, f"actuator {name!r} must be a native <dcmotor> "
                                     "(ctrl = terminal voltage)")
        if (model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT
                or model.actuator_trnid[a][0] != j):
            raise ModelError(source, f"actuator {name!r} must drive joint "
                                     f"{WHEEL_JOINTS[MOTORS.index(name)]!r}")
    cam = _id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA, "camera", source)
    if model.cam_bodyid[cam] != chassis:
        raise ModelError(source, f"camera {CAMERA!r} must be mounted on {CHASSIS!r}")
    return Ids(
        chassis=chassis, wheel_bodies=wb, wheel_joints=wj,
        wheel_qadr=tuple(int(model.jnt_qposadr[j]) for j in wj),
        wheel_dofadr=tuple(int(model.jnt_dofadr[j]) for j in wj),
        motors=act,
        motor_actadr=tuple(int(model.actuator_actadr[a]) for a in act),
        camera=cam, root_qadr=int(model.jnt_qposadr[free[0]]),
        root_dofadr=int(model.jnt_dofadr[free[0]]),
    )


def wheel_geom(model, b: int, name: str, source) -> int:
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b
             and (model.geom_contype[g] or model.geom_conaffinity[g])]
    if len(geoms) != 1:
        raise ModelError(source, f"body {name!r} needs exactly one collision geom, "
                                 f"found {len(geoms)}")
    return geoms[0]
