"""The reference model's parameters, computed from the compiled MJCF (one source of truth).

- `extract_params(model) -> RobotParams`: every parameter of the reference (Appell) model
  (masses, inertias, geometry, joint armature and damping, dcmotor R, L, K, gear).
- `extract_support(model) -> Support`: what the traction budget needs (friction
  coefficient, centre-of-mass height, caster position, gravity).
Frames and units: `beaconbot.sim.model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from beaconbot.params import RobotParams
from beaconbot.sim.model import (
    WHEEL_BODIES,
    WHEEL_JOINTS,
    ModelError,
    check_model,
    wheel_geom,
)


# --------------------------------------------------------------------------- parameters
def _kinematics(model: mujoco.MjModel) -> mujoco.MjData:
    """Data at qpos0 with positions and centres of mass computed (no dynamics)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data


def _subtree(model, root: int) -> list[int]:
    """Ids of the bodies in the subtree of `root`, root included."""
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
    o, ex, ey = _axle_frame(data, ids, source)
    m, com, b, i_z = _mass_properties(model, data, ids.chassis, o, ex)
    radii, jw, cw, l = _wheels(model, data, ids, ey, source)
    motor = [_motor(model, a) for a in ids.motors]
    rho = _same(source, "wheel radius", radii)
    j_w = _same(source, "wheel spin inertia", jw)
    c_w = _same(source, "wheel damping", cw)
    R, L, K, gear, u_max = _same(source, "motor parameters", motor)
    if abs(float((com - o) @ ey)) > 1e-6 * max(l, 1.0):
        raise ModelError(source, "the centre of mass must lie on the X' axis "
                                 "(paper assumption 2: a symmetric platform)")
    return RobotParams(m=m, b=b, i_z=float(i_z), rho=float(rho), l=l, j_w=float(j_w),
                       c_w=float(c_w), R=R, L=L, k_t=K, k_e=K, gear=gear, u_max=u_max)


def _axle_frame(data: mujoco.MjData, ids, source):
    """The axle frame (same construction as Robot.axle): O' (the midpoint of the wheel
    joints' anchors), X' forward and Y' to the left, horizontal unit vectors. Both
    wheel joints' axes must lie along the axle and point to the left."""
    zhat = np.array([0.0, 0.0, 1.0])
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
    return o, ex, ey


def _mass_properties(model, data, chassis: int, o, ex):
    """Mass m (kg), centre of mass (world), b = -(com - O') . X' (m) and i_z, the inertia
    of the chassis subtree about the vertical through O' (kg m^2)."""
    bodies = _subtree(model, chassis)
    m = float(model.body_subtreemass[chassis])
    com = data.subtree_com[chassis]
    b = float(-(com - o) @ ex)
    i_z = 0.0
    for k in bodies:
        r = data.xipos[k] - o
        i_z += _body_inertia_world(model, data, k)[2, 2] + model.body_mass[k] * (r[0]**2 + r[1]**2)
    return m, com, b, i_z


def _wheels(model, data, ids, ey, source):
    """Per wheel (left, right): rolling radius (m), spin inertia j_w (kg m^2) and damping
    c_w (N m s/rad) as in extract_params; and the track l between the wheels' collision
    geom centres along Y' (m)."""
    radii, centres, jw, cw = [], [], [], []
    for name, bw, j, a in zip(WHEEL_BODIES, ids.wheel_bodies, ids.wheel_joints, ids.motors):
        g = wheel_geom(model, bw, name, source)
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
    return radii, jw, cw, l


def _motor(model, a: int) -> tuple:
    """(R, L, K, gear, u_max) of the dcmotor actuator a (Ohm, H, N m/A = V s/rad, -, V)."""
    R, K = (float(v) for v in model.actuator_gainprm[a][:2])
    L = float(model.actuator_dynprm[a][0]) * R
    gear = float(model.actuator_gear[a][0])
    u_max = (float(np.max(np.abs(model.actuator_ctrlrange[a])))
             if model.actuator_ctrllimited[a] else 12.0)
    return (R, L, K, gear, u_max)


def _same(source, name, pair, rtol=1e-9):
    """The left value of a (left, right) pair, which must agree with the right one (the
    reference model assumes a symmetric robot)."""
    a0, a1 = pair
    if not np.allclose(a0, a1, rtol=rtol, atol=1e-15):
        raise ModelError(source, f"left and right {name} differ ({a0!r} vs {a1!r}); "
                                 "the reference model assumes a symmetric robot")
    return a0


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
        g = wheel_geom(model, bw, name, source)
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
