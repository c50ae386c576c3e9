"""A moving beacon: constant-velocity EKF in the robot's odometry frame (filterpy).

The body-frame filters assume a beacon fixed in the world (24). For the `moving_beacon`
task the beacon moves, so we estimate it where constant velocity is a good model: in the
odometry frame -- the world as the robot's wheel encoders integrate it (x_o, y_o, phi_o;
drift is small over a minute). State (X, Y, VX, VY): m, m, m/s, m/s in that frame;
white-acceleration process noise q (m^2/s^3). Measurement: the bearing alpha from the
camera at x' = -d on the body axis (errata 4),

    alpha = atan2(ry, rx + d),  (rx, ry) = R(-phi_o) ((X, Y) - (x_o, y_o)),

with an angle-aware residual. The planner uses the position predicted to the current time
and the velocity for interception.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from beaconbot.geometry import wrap_angle


def _rel(x, pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x[0] - pose[0], x[1] - pose[1]
    return c * dx + s * dy, -s * dx + c * dy, c, s


class MovingBeaconEKF:
    name = "cv-ekf"

    def __init__(self, alpha: float, pose, d: float, *, range0: float = 2.0,
                 sigma_range: float = 1.5, sigma_bearing: float = math.radians(3.0),
                 sigma_v: float = 0.3, q: float = 0.01):
        self.d, self.q = d, q
        self.ekf = ExtendedKalmanFilter(dim_x=4, dim_z=1)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        # prior point range0 from the camera along the bearing, in the odometry frame
        bx, by = range0 * math.cos(alpha) - d, range0 * math.sin(alpha)
        X = pose[0] + c * bx - s * by
        Y = pose[1] + s * bx + c * by
        self.ekf.x = np.array([X, Y, 0.0, 0.0])
        th = pose[2] + alpha
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        Pp = R @ np.diag([sigma_range**2, (range0 * sigma_bearing) ** 2]) @ R.T
        self.ekf.P = np.zeros((4, 4))
        self.ekf.P[:2, :2] = Pp
        self.ekf.P[2:, 2:] = np.eye(2) * sigma_v**2
        self.t = 0.0
        self.rejected = {"nan": 0, "gated": 0}

    def predict_to(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0:
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.q
        Q1 = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * q
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        self.ekf.F, self.ekf.Q = F, Q
        self.ekf.predict()
        self.t = t

    def _hx(self, x, pose):
        rx, ry, _, _ = _rel(x, pose)
        return np.array([math.atan2(ry, rx + self.d)])

    def _H(self, x, pose):
        rx, ry, c, s = _rel(x, pose)
        cx = rx + self.d
        r2 = cx * cx + ry * ry
        da_drx, da_dry = -ry / r2, cx / r2
        # d(rx, ry)/d(X, Y) = [[c, s], [-s, c]]
        return np.array([[da_drx * c - da_dry * s, da_drx * s + da_dry * c, 0.0, 0.0]])

    def update(self, t: float, alpha: float, sigma: float, pose) -> bool:
        if not math.isfinite(alpha):
            self.rejected["nan"] += 1
            return False
        self.predict_to(t)
        self.ekf.update(np.array([alpha]), self._H, self._hx, R=np.array([[sigma**2]]),
                        args=(pose,), hx_args=(pose,),
                        residual=lambda a, b: np.atleast_1d(wrap_angle(a - b)))
        return True

    def body_state(self, t: float, pose):
        """Position (2,) and velocity (2,) in the body frame at time t (no state change)."""
        x = self.ekf.x
        dt = max(0.0, t - self.t)
        X = (x[0] + x[2] * dt, x[1] + x[3] * dt)
        rx, ry, c, s = _rel(X, pose)
        return np.array([rx, ry]), np.array([c * x[2] + s * x[3], -s * x[2] + c * x[3]])
