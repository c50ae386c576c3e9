"""The one module that touches MuJoCo's raw `mjModel` / `mjData` arrays.

Everything else in beaconbot goes through the named accessors here:

- `load_model(path)`: compile an MJCF file (default `models/scene.xml`) and check that the
  names of the interfaces document exist (`chassis`, `left_wheel`, `right_wheel`,
  `left_motor`, `right_motor` as native dcmotors, `camera`).
- `Robot(model, data)`: named state of the robot -- pose of the axle midpoint O', heading,
  body-frame velocity (v, omega), lateral slip speed, wheel speeds, motor currents -- and
  `set_voltage` for the two terminal voltages.
- `extract_params(model) -> RobotParams`: every parameter of the reference (Appell) model
  computed from the compiled model (masses, inertias, geometry, joint armature and
  damping, dcmotor R, L, K, gear). The MJCF is the single source of truth.
- `extract_support(model) -> Support`: what the traction budget needs (friction
  coefficient, centre-of-mass height, caster position, gravity).

Frames: world z is vertical (the floor is the plane z = 0). The body frame is the paper's
O'X'Y': O' the midpoint of the two wheel-joint anchors, Y' from the right wheel to the
left wheel, X' = Y' x z forward. The heading phi is the angle of X' from world x,
counter-clockwise positive. Units SI.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.params import RobotParams

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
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
    )


# --------------------------------------------------------------------------- state
def _planar_of(x, y, w, qx, qy, qz, vx, vy, wx, wy, wz) -> tuple:
    """(x, y, phi, v, omega) of the chassis frame origin from its free joint's qpos
    (x, y, ., w, qx, qy, qz) and qvel (vx, vy, ., wx, wy, wz), plain floats (see
    `Robot.planar`)."""
    # heading of the body x axis projected on the floor
    fx, fy = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz)
    phi = math.atan2(fy, fx)
    n = math.hypot(fx, fy)
    v = (vx * fx + vy * fy) / n
    # world z component of the angular velocity: third row of R times omega_local
    rz0, rz1, rz2 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
    om = rz0 * wx + rz1 * wy + rz2 * wz
    return x, y, phi, v, om


class Robot:
    """Named access to the robot's state in one (model, data) pair.

    Call after `mj_step`/`mj_forward` (positions use data.xanchor/xpos, which MuJoCo
    updates in the step's kinematics). All quantities are SI; frames as in the module
    docstring.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None):
        self.model = model
        self.data = mujoco.MjData(model) if data is None else data
        self.ids = check_model(model)
        self._vel6 = np.zeros(6)
        self._motors = list(self.ids.motors)
        lim = model.actuator_ctrllimited[self._motors].astype(bool)
        rng = model.actuator_ctrlrange[self._motors]
        self._ulo = np.where(lim, rng[:, 0], -np.inf)
        self._uhi = np.where(lim, rng[:, 1], np.inf)
        self._ulo_f, self._uhi_f = tuple(self._ulo.tolist()), tuple(self._uhi.tolist())
        # scalar addresses for the per-step fast paths
        self._qa = self.ids.root_qadr
        self._va = int(model.jnt_dofadr[model.body_jntadr[self.ids.chassis]])
        self._wq = tuple(int(a) for a in self.ids.wheel_qadr)
        self._wv = tuple(int(a) for a in self.ids.wheel_dofadr)
        self._fast = self._chassis_frame_at_axle()
        self._warn = (None, None)      # (data, its warning counters), see instability()
        # getters of the per-step values from qpos / qvel / ctrl / act as lists:
        # free joint x, y, w, qx, qy, qz (+ wheel angles); vx, vy, wx, wy, wz (+ wheel speeds)
        qa, va = self._qa, self._va
        self._q_of = operator.itemgetter(qa, qa + 1, qa + 3, qa + 4, qa + 5, qa + 6, *self._wq)
        self._v_of = operator.itemgetter(va, va + 1, va + 3, va + 4, va + 5, *self._wv)
        self._u_of = operator.itemgetter(*self._motors)
        self._i_of = operator.itemgetter(*self.ids.motor_actadr)

    def _chassis_frame_at_axle(self) -> bool:
        """True if the chassis frame origin is O' and its x axis is X' (the shipped model):
        then pose and body velocity come straight from the free joint's qpos/qvel."""
        d = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, d)
        jl, jr = self.ids.wheel_joints
        o = 0.5 * (d.xanchor[jl] + d.xanchor[jr])
        c = d.xpos[self.ids.chassis]
        R = d.xmat[self.ids.chassis].reshape(3, 3)
        e_y = d.xanchor[jl] - d.xanchor[jr]
        return bool(np.linalg.norm((c - o)[:2]) < 1e-9 and abs(R[0, 0] - 1) < 1e-9
                    and abs(e_y[0]) < 1e-9 and e_y[1] > 0)

    def planar(self) -> tuple[float, float, float, float, float]:
        """(x, y, phi, v, omega) of O' as plain floats -- the per-control-step fast path.

        For the shipped model the free joint's qpos/qvel give them directly (qvel[0:3]
        is the world linear velocity of the chassis origin = O', qvel[3:6] the angular
        velocity in the chassis frame); otherwise falls back to `pose`/`body_velocity`.
        """
        if not self._fast:
            x, y, phi = self.pose()
            v, om, _ = self.body_velocity()
            return float(x), float(y), float(phi), float(v), float(om)
        # one list each, plain floats (indexing numpy scalars one by one is slower)
        return _planar_of(*self._q_of(self.data.qpos.tolist())[:6],
                          *self._v_of(self.data.qvel.tolist())[:5])

    def sample(self) -> tuple:
        """What the closed loop reads after each step, in one pass, as plain floats:
        `planar()` + `drive_state()` + `wheel_speeds_fast()` + `wheel_angles_fast()`, i.e.
        (x, y, phi, v, omega, u_left, u_right, i_left, i_right, w_left, w_right,
        q_left, q_right)."""
        if not self._fast:
            return (self.planar() + self.drive_state() + self.wheel_speeds_fast()
                    + self.wheel_angles_fast())
        d = self.data
        x, y, w, qx, qy, qz, ql, qr = self._q_of(d.qpos.tolist())
        vx, vy, wx, wy, wz, wl, wr = self._v_of(d.qvel.tolist())
        u0, u1 = self._u_of(d.ctrl.tolist())
        (lo0, lo1), (hi0, hi1) = self._ulo_f, self._uhi_f
        return _planar_of(x, y, w, qx, qy, qz, vx, vy, wx, wy, wz) + (
            min(max(u0, lo0), hi0), min(max(u1, lo1), hi1)) + self._i_of(d.act.tolist()) + (
            wl, wr, ql, qr)

    def wheel_angles_fast(self) -> tuple[float, float]:
        """(q_left, q_right) as plain floats (rad)."""
        q = self.data.qpos
        return float(q[self._wq[0]]), float(q[self._wq[1]])

    def wheel_speeds_fast(self) -> tuple[float, float]:
        """(w_left, w_right) as plain floats (rad/s)."""
        v = self.data.qvel
        return float(v[self._wv[0]]), float(v[self._wv[1]])

    def instability(self) -> str | None:
        """None when the state is sound, else what is wrong: the names of the MuJoCo
        warnings raised, or "non-finite state"."""
        d = self.data
        if self._warn[0] is not d:        # d.warning.number builds a view each time: keep one
            self._warn = (d, d.warning.number)
        numbers = self._warn[1].tolist()
        if any(numbers):
            return ", ".join(mujoco.mjtWarning(i).name for i, n in enumerate(numbers) if n)
        # a NaN anywhere reaches the free joint within the step: two scalars suffice
        if not (math.isfinite(d.qpos[self._qa]) and math.isfinite(d.qvel[self._va])):
            return "non-finite state"
        return None

    def tyre_friction_use(self) -> tuple[float, float]:
        """(left, right): |tangential| / (mu * normal) of each tyre's floor contact -- the
        share of the friction budget in use (1 = sliding); NaN when the tyre is off the
        floor. Loops over the current contacts: call it at a modest rate."""
        if not hasattr(self, "_tyres"):
            self._tyres = {int(_wheel_geom(self.model, b, nm, "<model>")): k
                           for k, (nm, b) in enumerate(zip(WHEEL_BODIES, self.ids.wheel_bodies))}
            self._f6 = np.zeros(6)
        out = [math.nan, math.nan]
        d = self.data
        if not d.ncon:
            return out[0], out[1]
        tyres, f6 = self._tyres, self._f6
        con = d.contact                  # all contacts' fields at once (one wrapper each)
        mu = None
        for c, (g1, g2) in enumerate(con.geom.tolist()):
            w = tyres.get(g1, tyres.get(g2))
            if w is None:
                continue
            mujoco.mj_contactForce(self.model, d, c, f6)
            fn, ft1, ft2 = f6[:3].tolist()
            if fn > 0:
                if mu is None:
                    mu = con.friction[:, 0].tolist()
                out[w] = math.hypot(ft1, ft2) / (mu[c] * fn)
        return out[0], out[1]

    def drive_state(self) -> tuple[float, float, float, float]:
        """(u_left, u_right, i_left, i_right): terminal voltages after the ctrlrange clamp
        (V) and armature currents (A), as plain floats."""
        ctrl, act = self.data.ctrl, self.data.act
        m0, m1 = self._motors
        a0, a1 = self.ids.motor_actadr
        (lo0, lo1), (hi0, hi1) = self._ulo_f, self._uhi_f
        u0 = min(max(float(ctrl[m0]), lo0), hi0)
        u1 = min(max(float(ctrl[m1]), lo1), hi1)
        return u0, u1, float(act[a0]), float(act[a1])

    # ---- geometry of the axle
    def axle(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(O', e_x, e_y) in the world: axle midpoint (3,), forward (3,) and left (3,) units.

        e_y points from the right to the left wheel anchor projected on the floor, e_x =
        e_y x z (horizontal, forward).
        """
        jl, jr = self.ids.wheel_joints
        pl, pr = self.data.xanchor[jl], self.data.xanchor[jr]
        o = 0.5 * (pl + pr)
        dx, dy = pl[0] - pr[0], pl[1] - pr[1]
        n = math.hypot(dx, dy)
        return o, np.array([dy / n, -dx / n, 0.0]), np.array([dx / n, dy / n, 0.0])

    def pose(self) -> np.ndarray:
        """(x, y, phi): axle midpoint O' on the floor (m) and heading (rad, in (-pi, pi])."""
        o, ex, _ = self.axle()
        return np.array([o[0], o[1], math.atan2(ex[1], ex[0])])

    def heading(self) -> float:
        """phi (rad): angle of X' from world x, counter-clockwise positive."""
        return float(self.pose()[2])

    def body_velocity(self) -> np.ndarray:
        """(v, omega, v_lat): forward and lateral speed of O' in the body frame (m/s) and
        yaw rate about world z (rad/s). v_lat is the no-slip constraint's violation."""
        o, ex, ey = self.axle()
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_XBODY,
                                 self.ids.chassis, self._vel6, 0)
        wx, wy, wz, vx, vy, _ = self._vel6
        r = o - self.data.xpos[self.ids.chassis]
        vox = vx + wy * r[2] - wz * r[1]                    # v_O' = v_body + w x r
        voy = vy + wz * r[0] - wx * r[2]
        return np.array([vox * ex[0] + voy * ex[1], wz, vox * ey[0] + voy * ey[1]])

    def wheel_speeds(self) -> np.ndarray:
        """(w_left, w_right): wheel joint speeds (rad/s), positive = rolling forward."""
        return self.data.qvel[list(self.ids.wheel_dofadr)].copy()

    def wheel_angles(self) -> np.ndarray:
        """(q_left, q_right): wheel joint angles (rad)."""
        return self.data.qpos[list(self.ids.wheel_qadr)].copy()

    def currents(self) -> np.ndarray:
        """(i_left, i_right): armature currents (A), the dcmotors' activation states."""
        return self.data.act[list(self.ids.motor_actadr)].copy()

    def voltages(self) -> np.ndarray:
        """(u_left, u_right): terminal voltages after the ctrlrange clamp (V)."""
        u = self.data.ctrl[self._motors]
        return np.clip(u, self._ulo, self._uhi)

    def set_voltage(self, u_left: float, u_right: float) -> None:
        """Write the terminal voltages (V) of the left and right motor to data.ctrl."""
        self.data.ctrl[self.ids.motors[0]] = u_left
        self.data.ctrl[self.ids.motors[1]] = u_right

    def set_pose(self, x: float, y: float, phi: float) -> None:
        """Place the robot (axle midpoint at (x, y), heading phi) at rest and run mj_forward.

        Assumes the chassis frame origin lies above O' with its x axis forward, as in the
        shipped model (checked: raises ModelError otherwise).
        """
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        o, ex, _ = self.axle()
        c = self.data.xpos[self.ids.chassis]
        if np.linalg.norm((c - o)[:2]) > 1e-9 or abs(ex[0] - 1) > 1e-9:
            raise ModelError("<model>", "set_pose needs the chassis frame at the axle "
                                        "midpoint, heading +x")
        a = self.ids.root_qadr
        self.data.qpos[a:a + 2] = (x, y)
        self.data.qpos[a + 3:a + 7] = (math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2))
        mujoco.mj_forward(self.model, self.data)

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the camera in the world; the camera looks
        along its -z column, x to the right."""
        c = self.ids.camera
        return self.data.cam_xpos[c].copy(), self.data.cam_xmat[c].reshape(3, 3).copy()


# --------------------------------------------------------------------------- parameters
def _kinematics(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data


def _subtree(model, root: int) -> list[int]:
    out = []
    for b in range(model.nbody):
        k = b
        while k > 0 and k != root:
            k = model.body_parentid[k]
        if k == root:
            out.append(b)
    return out


def _body_inertia_world(model, data, b: int) -> np.ndarray:
    """3x3 inertia of body b about its own centre of mass, in world axes (kg m^2)."""
    r = data.ximat[b].reshape(3, 3)
    return r @ np.diag(model.body_inertia[b]) @ r.T


def _rolling_radius(model, data, g: int, axis: np.ndarray, source) -> float:
    """Radius of a wheel collision geom about the wheel axis (m): distance from the axle to
    the geom's lowest point, for spheres, cylinders and ellipsoids centred on the axle."""
    t = model.geom_type[g]
    size = model.geom_size[g]
    gr = data.geom_xmat[g].reshape(3, 3)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(size[0])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        if abs(abs(gr[:, 2] @ axis) - 1) > 1e-6:
            raise ModelError(source, "a cylinder wheel geom must be aligned with its joint axis")
        return float(size[0])
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        # semi-axis along world z (the wheel stands upright at qpos0)
        return float(np.sqrt(np.sum((gr.T @ np.array([0, 0, 1.0])) ** 2 * size ** 2)))
    raise ModelError(source, "wheel collision geom must be a sphere, cylinder or ellipsoid")


def _wheel_geom(model, b: int, name: str, source) -> int:
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b
             and (model.geom_contype[g] or model.geom_conaffinity[g])]
    if len(geoms) != 1:
        raise ModelError(source, f"body {name!r} needs exactly one collision geom, "
                                 f"found {len(geoms)}")
    return geoms[0]


def extract_params(model: mujoco.MjModel, *, source: object = "<model>") -> RobotParams:
    """Parameters of the reference model (12)+(13)-(15), computed from the compiled model.

    At the model's reference configuration qpos0 (robot upright, wheels on the axle):
      m    = subtree mass of `chassis` (chassis, wheels and everything attached), kg;
      b    = -(subtree centre of mass - O') . X'  (paper's assumption 2), m;
      i_z  = sum over the subtree of (body inertia about its com, zz in world axes)
             + m_k * horizontal distance(com_k, O')^2: inertia about the vertical through
             O' (errata 6), kg m^2;
      rho  = radius of the wheels' collision geoms, m;  l = distance between the wheels'
             collision-geom centres (the contact points), m;
      j_w  = wheel body inertia about the joint axis + joint armature
             + dcmotor armature * gear^2 (reflected rotor, if given on the motor), kg m^2;
      c_w  = joint damping + dcmotor damping * gear^2, N m s/rad;
      R, K = actuator_gainprm[:2];  L = actuator_dynprm[0] * R  (dynprm holds L/R);
      k_t = k_e = K (MuJoCo's dcmotor uses one constant);  gear = actuator_gear[0];
      u_max = the ctrlrange bound (12 V if unlimited).
    Both wheels and both motors must agree (the reference model is symmetric): raises
    ModelError otherwise.
    """
    ids = check_model(model, source=source)
    data = _kinematics(model)
    zhat = np.array([0.0, 0.0, 1.0])

    # Axle frame (same construction as Robot.axle)
    jl, jr = ids.wheel_joints
    pl, pr = data.xanchor[jl], data.xanchor[jr]
    o = 0.5 * (pl + pr)
    ey = np.array([(pl - pr)[0], (pl - pr)[1], 0.0])
    ey /= np.linalg.norm(ey)
    ex = np.cross(ey, zhat)
    for name, j in zip(WHEEL_JOINTS, ids.wheel_joints):
        ax = data.xaxis[j]
        if abs(abs(ax @ ey) - 1) > 1e-6:
            raise ModelError(source, f"joint {name!r} axis must lie along the axle")
        if ax @ ey < 0:
            raise ModelError(source, f"joint {name!r} axis must point to the left "
                                     "(positive rotation = rolling forward)")

    # Mass, centre of mass, inertia about the vertical through O'
    bodies = _subtree(model, ids.chassis)
    m = float(model.body_subtreemass[ids.chassis])
    com = data.subtree_com[ids.chassis]
    b = float(-(com - o) @ ex)
    i_z = 0.0
    for k in bodies:
        r = data.xipos[k] - o
        i_z += _body_inertia_world(model, data, k)[2, 2] + model.body_mass[k] * (r[0]**2 + r[1]**2)

    # Wheels: radius, track, spin inertia, damping
    radii, centres, jw, cw = [], [], [], []
    for name, bw, j, a in zip(WHEEL_BODIES, ids.wheel_bodies, ids.wheel_joints, ids.motors):
        g = _wheel_geom(model, bw, name, source)
        ax = data.xaxis[j]
        radii.append(_rolling_radius(model, data, g, ax, source))
        centres.append(data.geom_xpos[g].copy())
        r = data.xipos[bw] - data.xanchor[j]
        r_perp2 = float(r @ r - (r @ ax) ** 2)          # com off the axle: parallel axis
        gear = float(model.actuator_gear[a][0])
        jw.append(float(ax @ _body_inertia_world(model, data, bw) @ ax)
                  + model.body_mass[bw] * r_perp2
                  + float(model.dof_armature[model.jnt_dofadr[j]])
                  + float(model.actuator_armature[a]) * gear**2)
        cw.append(float(model.dof_damping[model.jnt_dofadr[j]])
                  + float(model.actuator_damping[a]) * gear**2)
    l = float(abs((centres[0] - centres[1]) @ ey))

    motor = []
    for a in ids.motors:
        R, K = (float(v) for v in model.actuator_gainprm[a][:2])
        L = float(model.actuator_dynprm[a][0]) * R
        gear = float(model.actuator_gear[a][0])
        u_max = (float(np.max(np.abs(model.actuator_ctrlrange[a])))
                 if model.actuator_ctrllimited[a] else 12.0)
        motor.append((R, L, K, gear, u_max))

    def same(name, pair, rtol=1e-9):
        a0, a1 = pair
        if not np.allclose(a0, a1, rtol=rtol, atol=1e-15):
            raise ModelError(source, f"left and right {name} differ ({a0!r} vs {a1!r}); "
                                     "the reference model assumes a symmetric robot")
        return a0

    rho = same("wheel radius", radii)
    j_w = same("wheel spin inertia", jw)
    c_w = same("wheel damping", cw)
    R, L, K, gear, u_max = same("motor parameters", motor)
    if abs(float((com - o) @ ey)) > 1e-6 * max(l, 1.0):
        raise ModelError(source, "the centre of mass must lie on the X' axis "
                                 "(paper assumption 2: a symmetric platform)")
    return RobotParams(m=m, b=b, i_z=float(i_z), rho=float(rho), l=l, j_w=float(j_w),
                       c_w=float(c_w), R=R, L=L, k_t=K, k_e=K, gear=gear, u_max=u_max)


@dataclass(frozen=True)
class Support:
    """What the traction budget needs, from the compiled model (SI).

    mu:      sliding friction coefficient of a tyre on the floor (as MuJoCo combines it);
    h:       height of the centre of mass above the floor, m;
    caster_x: X' coordinate of the caster contact (negative: behind the axle), m;
    g:       gravitational acceleration (positive), m/s^2.
    """

    mu: float
    h: float
    caster_x: float
    g: float


def extract_support(model: mujoco.MjModel, *, source: object = "<model>") -> Support:
    """Friction, centre-of-mass height and caster position (see `Support`).

    The floor is the lowest plane geom (world body); the caster is the chassis' collision
    geom whose lowest point touches the floor. The tyre/floor friction follows MuJoCo's
    rule: the geom with higher priority wins, equal priorities take the maximum.
    """
    ids = check_model(model, source=source)
    data = _kinematics(model)
    planes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    if not planes:
        raise ModelError(source, "no floor (plane geom) in the model")
    floor = min(planes, key=lambda g: data.geom_xpos[g][2])
    z0 = float(data.geom_xpos[floor][2])
    mus = []
    for name, bw in zip(WHEEL_BODIES, ids.wheel_bodies):
        g = _wheel_geom(model, bw, name, source)
        pw, pf = model.geom_priority[g], model.geom_priority[floor]
        fw, ff = model.geom_friction[g][0], model.geom_friction[floor][0]
        mus.append(float(fw if pw > pf else ff if pf > pw else max(fw, ff)))
    jl, jr = ids.wheel_joints
    o = 0.5 * (data.xanchor[jl] + data.xanchor[jr])
    ey = data.xanchor[jl] - data.xanchor[jr]
    ey = np.array([ey[0], ey[1], 0.0]) / np.linalg.norm(ey[:2])
    ex = np.cross(ey, [0.0, 0.0, 1.0])
    caster = None
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != ids.chassis or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
            continue
        if abs(data.geom_xpos[g][2] - model.geom_size[g][0] - z0) < 2e-3:
            caster = g
    if caster is None:
        raise ModelError(source, "no caster: a sphere collision geom on the chassis that "
                                 "touches the floor")
    g_acc = float(np.linalg.norm(model.opt.gravity))
    h = float(data.subtree_com[ids.chassis][2] - z0)
    return Support(mu=float(min(mus)), h=h, caster_x=float((data.geom_xpos[caster] - o) @ ex),
                   g=g_acc)


# --------------------------------------------------------------------------- rollouts
@dataclass(frozen=True)
class Trajectory:
    """A MuJoCo run sampled every `sample_dt` (arrays with N samples, SI units).

    t (N,) s; pose (3, N): x, y of O' (m) and heading phi (rad, unwrapped);
    v, omega, v_lat (N,): body-frame forward speed (m/s), yaw rate (rad/s) and lateral
    slip speed of O' (m/s); wheel_speed, current, voltage (2, N): (left, right) in rad/s,
    A and V (voltage = the clamped ctrl applied over the step that starts at t);
    energy (2, N): potential and kinetic energy (J, MuJoCo's mj_energyPos/Vel, armature
    included); friction_use (2, N): |tangential| / (mu * normal) of each tyre's contact
    force (NaN without contact; > 1 impossible, = 1 sliding); normal_force (2, N) N;
    constraint_power (N,): qfrc_constraint . qvel (W), the power of all contact forces
    (negative: the contacts dissipate energy by creep and slip).
    """

    t: np.ndarray
    pose: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    v_lat: np.ndarray
    wheel_speed: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    energy: np.ndarray
    friction_use: np.ndarray
    normal_force: np.ndarray
    constraint_power: np.ndarray
    timestep: float


def set_contact_timeconst(model: mujoco.MjModel, timeconst: float, dampratio: float = 1.0) -> None:
    """Set solref = (timeconst, dampratio) on the robot's priority contact geoms (tyres and
    caster), whose contact parameters win over the floor's. Mutates `model`."""
    ids = check_model(model)
    for g in range(model.ngeom):
        root = model.body_rootid[model.geom_bodyid[g]]
        if root == model.body_rootid[ids.chassis] and model.geom_priority[g] > 0:
            model.geom_solref[g] = (timeconst, dampratio)


def rollout(model: mujoco.MjModel, u_of_t, t_end: float, *, sample_dt: float | None = None,
            data: mujoco.MjData | None = None, hold: str = "midpoint") -> Trajectory:
    """Drive the robot open-loop with terminal voltages u_of_t(t) -> (u_left, u_right) V.

    Starts from `data` (default: a fresh reset, robot at rest in its model pose). Steps
    with the model's own timestep and integrator; records every sample_dt (default every
    step; must be an integer multiple of the timestep). hold="midpoint" applies u at the
    middle of each step (a second-order sample-and-hold, so comparisons against
    continuous-time references are not biased by half a step); "start" applies u(t_k),
    as a digital controller would.
    """
    dt = float(model.opt.timestep)
    every = 1 if sample_dt is None else int(round(sample_dt / dt))
    if every < 1 or abs(every * dt - (sample_dt or dt)) > 1e-9 * dt:
        raise ValueError(f"sample_dt {sample_dt} must be an integer multiple of the timestep {dt}")
    if hold not in ("midpoint", "start"):
        raise ValueError(f"hold must be 'midpoint' or 'start', got {hold!r}")
    n = int(round(t_end / dt))
    ns = n // every + 1
    flags = model.opt.enableflags
    model.opt.enableflags = flags | mujoco.mjtEnableBit.mjENBL_ENERGY
    try:
        robot = Robot(model, data)
        d = robot.data
        if data is None:
            mujoco.mj_resetData(model, d)
        tyres = {int(_wheel_geom(model, b, nm, "<model>")): k
                 for k, (nm, b) in enumerate(zip(WHEEL_BODIES, robot.ids.wheel_bodies))}
        out = {k: np.full((ns,) + s, np.nan) for k, s in
               dict(t=(), pose=(3,), vel=(3,), w=(2,), i=(2,), u=(2,), e=(2,), fu=(2,),
                    fn=(2,), pc=()).items()}
        f6 = np.zeros(6)
        off = 0.5 * dt if hold == "midpoint" else 0.0
        t0 = d.time
        for k in range(n + 1):
            mujoco.mj_step1(model, d)                 # positions, velocities, energy at t_k
            rec = k % every == 0
            if rec:
                j = k // every
                out["t"][j] = k * dt
                out["pose"][j] = robot.pose()
                out["vel"][j] = robot.body_velocity()
                out["w"][j] = robot.wheel_speeds()
                out["i"][j] = robot.currents()
                out["e"][j] = d.energy
            if k == n:
                break
            robot.set_voltage(*u_of_t(d.time - t0 + off))
            mujoco.mj_step2(model, d)                 # actuation, contact forces, integrate
            if rec:
                out["u"][j] = robot.voltages()
                out["pc"][j] = float(d.qfrc_constraint @ d.qvel)
                for c in range(d.ncon):
                    con = d.contact[c]
                    w = tyres.get(int(con.geom1), tyres.get(int(con.geom2)))
                    if w is None:
                        continue
                    mujoco.mj_contactForce(model, d, c, f6)
                    out["fn"][j, w] = f6[0]
                    if f6[0] > 0:
                        out["fu"][j, w] = math.hypot(f6[1], f6[2]) / (con.friction[0] * f6[0])
        out["u"][-1] = out["u"][-2] if ns > 1 else 0.0
        out["pc"][-1] = out["pc"][-2] if ns > 1 else 0.0
        pose = out["pose"].T.copy()
        pose[2] = np.unwrap(pose[2])
        return Trajectory(t=out["t"], pose=pose, v=out["vel"][:, 0].copy(),
                          omega=out["vel"][:, 1].copy(), v_lat=out["vel"][:, 2].copy(),
                          wheel_speed=out["w"].T.copy(), current=out["i"].T.copy(),
                          voltage=out["u"].T.copy(), energy=out["e"].T.copy(),
                          friction_use=out["fu"].T.copy(), normal_force=out["fn"].T.copy(),
                          constraint_power=out["pc"].copy(), timestep=dt)
    finally:
        model.opt.enableflags = flags
