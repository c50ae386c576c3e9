"""Named access to the robot's state in one (model, data) pair: `Robot`.

Pose of the axle midpoint O', heading, body-frame velocity (v, omega), lateral slip
speed, wheel speeds and angles, motor currents and voltages, the tyres' friction use, and
`set_voltage` / `set_pose`. The per-control-step reads (`Robot.sample`) are plain-float
fast paths over qpos / qvel / ctrl / act; `sample_of` gives the same numbers from
those arrays' rows, for the batch engine's lanes. Frames and units: `beaconbot.sim.model`.
"""

from __future__ import annotations

import functools
import math
import operator

import mujoco
import numpy as np

from beaconbot.sim.model import WHEEL_BODIES, ModelError, check_model, wheel_geom


# --------------------------------------------------------------------------- state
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
        # getters of the per-step values from qpos / qvel / ctrl / act as lists:
        # free joint x, y, w, qx, qy, qz (+ wheel angles); vx, vy, wx, wy, wz (+ wheel speeds)
        qa, va = self._qa, self._va
        self._q_of = operator.itemgetter(qa, qa + 1, qa + 3, qa + 4, qa + 5, qa + 6, *self._wq)
        self._v_of = operator.itemgetter(va, va + 1, va + 3, va + 4, va + 5, *self._wv)
        self._u_of = operator.itemgetter(*self._motors)
        self._i_of = operator.itemgetter(*self.ids.motor_actadr)

    @property
    def data(self) -> mujoco.MjData:
        """The MjData read and written."""
        return self._data

    @data.setter
    def data(self, d: mujoco.MjData) -> None:
        # every field access of an MjData builds a new numpy view: the per-step fast paths
        # keep one of each field they touch (views of d's buffers, valid for d's life)
        self._data = d
        self._qpos, self._qvel, self._ctrl, self._act = d.qpos, d.qvel, d.ctrl, d.act
        self._warnings = d.warning.number

    @property
    def u_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (2,) V: the motors' ctrlrange (+-inf where unlimited)."""
        return self._ulo, self._uhi

    @functools.cached_property
    def _fast(self) -> bool:
        """The per-step fast paths apply (`_chassis_frame_at_axle`); found on first use --
        a robot that is only placed and looked at (the camera's) never pays for it."""
        return self._chassis_frame_at_axle()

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
        return self.sample()[:5]

    def sample(self) -> tuple:
        """What the closed loop reads after each step, in one pass, as plain floats:
        `planar()` + `drive_state()` + `wheel_speeds_fast()` + `wheel_angles_fast()`, i.e.
        (x, y, phi, v, omega, u_left, u_right, i_left, i_right, w_left, w_right,
        q_left, q_right)."""
        if not self._fast:
            return (self.planar() + self.drive_state() + self.wheel_speeds_fast()
                    + self.wheel_angles_fast())
        return self.sample_of(self._qpos.tolist(), self._qvel.tolist(), self._ctrl.tolist(),
                              self._act.tolist())

    def sample_of(self, qpos: list, qvel: list, ctrl: list, act: list) -> tuple:
        """`sample` from the state fields given as lists (one MjData's, or one row of a
        mujoco.batch.Batch's bound arrays: the batch engine's lanes) -- the same plain-float
        arithmetic, so the same numbers bit for bit. Needs the shipped model's chassis
        frame (`_fast`)."""
        x, y, w, qx, qy, qz, ql, qr = self._q_of(qpos)
        vx, vy, wx, wy, wz, wl, wr = self._v_of(qvel)
        u0, u1 = self._u_of(ctrl)
        i0, i1 = self._i_of(act)
        (lo0, lo1), (hi0, hi1) = self._ulo_f, self._uhi_f
        # heading of the body x axis projected on the floor; v along it
        fx, fy = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz)
        n = math.hypot(fx, fy)
        # omega: world z component of the angular velocity, the third row of R times the
        # local angular velocity
        rz0, rz1, rz2 = 2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)
        return (x, y, math.atan2(fy, fx), (vx * fx + vy * fy) / n, rz0 * wx + rz1 * wy + rz2 * wz,
                min(max(u0, lo0), hi0), min(max(u1, lo1), hi1), i0, i1, wl, wr, ql, qr)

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
        return self.instability_of(self._warnings.tolist(), self._qpos, self._qvel)

    def instability_of(self, warnings: list, qpos, qvel) -> str | None:
        """`instability` from the warning counters and state fields given (one MjData's or
        one batch row's)."""
        if any(warnings):
            return ", ".join(mujoco.mjtWarning(i).name for i, n in enumerate(warnings) if n)
        # a NaN anywhere reaches the free joint within the step: two scalars suffice
        if not (math.isfinite(qpos[self._qa]) and math.isfinite(qvel[self._va])):
            return "non-finite state"
        return None

    def unsound_rows(self, warnings: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """`instability_of`'s test for N rows at once (the batch engine's lanes): (N,) bool,
        True where it would find something -- warnings (N, W) counters, qpos (N, nq), qvel
        (N, nv)."""
        return ((warnings != 0).any(1) | ~np.isfinite(qpos[:, self._qa])
                | ~np.isfinite(qvel[:, self._va]))

    def tyre_friction_use(self) -> tuple[float, float]:
        """(left, right): |tangential| / (mu * normal) of each tyre's floor contact -- the
        share of the friction budget in use (1 = sliding); NaN when the tyre is off the
        floor. Loops over the current contacts: call it at a modest rate."""
        if not hasattr(self, "_tyres"):
            self._tyres = {int(wheel_geom(self.model, b, nm, "<model>")): k
                           for k, (nm, b) in enumerate(zip(WHEEL_BODIES, self.ids.wheel_bodies))}
            self._f6 = np.zeros(6)
            # with elliptic cones a contact's force in its own frame (normal, then the
            # tangential components) is its efc_force rows, as mj_contactForce returns it
            self._elliptic = self.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        out = [math.nan, math.nan]
        d = self._data
        if not d.ncon:
            return out[0], out[1]
        tyres, con = self._tyres, d.contact      # all contacts' fields at once
        force = d.efc_force.tolist() if self._elliptic else None
        adr, dim, mu = con.efc_address.tolist(), con.dim.tolist(), None
        for c, (g1, g2) in enumerate(con.geom.tolist()):
            w = tyres.get(g1, tyres.get(g2))
            if w is None or adr[c] < 0:          # (no constraint: an excluded contact)
                continue
            if force is not None:                # normal, then up to two tangential
                f = force[adr[c]:adr[c] + min(dim[c], 3)]
                fn, ft1, ft2 = f + [0.0] * (3 - len(f))
            else:
                mujoco.mj_contactForce(self.model, d, c, self._f6)
                fn, ft1, ft2 = self._f6[:3].tolist()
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
        ctrl, (m0, m1) = self._ctrl, self._motors
        ctrl[m0] = u_left
        ctrl[m1] = u_right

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

    def camera_offset(self) -> float:
        """d (m): the camera's distance behind the axle midpoint along X' (errata 4), from
        the compiled model at the robot's current pose."""
        o, ex, _ = self.axle()
        pos, _ = self.camera_pose()
        return float(-(pos - o) @ ex)

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the camera in the world; the camera looks
        along its -z column, x to the right."""
        c = self.ids.camera
        return self.data.cam_xpos[c].copy(), self.data.cam_xmat[c].reshape(3, 3).copy()
