"""Wheel odometry: the encoders turned into the robot's motion, in the body frame.

Each control step the encoder angles give the exact arc of the step (25) (`encoder_step`)
and a point fixed in the world moves in the body frame by s <- R(-th) s + u. `Odometry`
accumulates that transition until the estimators take it (they are propagated only when
a bearing arrives: `pending`, `take`), and dead-reckons the pose in the start frame (the
odometry frame: x along the start heading). With camera latency it keeps the pose of
every step, so a bearing is applied in the frame the robot had when its frame was
captured (`capture_to_now`). Plain floats per step: the same IEEE operations as numpy's
element-wise float64 arithmetic, without its overhead on scalars.

`OdometryN` is its twin for N episodes at once (the batch engine), arrays of N rows.
Units: m, rad; frames as in `beaconbot.geometry`.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.onboard.estimation.core import compose_step, encoder_step, odometry_steps


class Odometry:
    """The robot's odometry (see the module docstring). rho, track: wheel radius and the
    distance between the wheels (m, from the compiled model); dt: the control period (s);
    history: keep every step's pose (camera latency)."""

    def __init__(self, rho: float, track: float, dt: float, *, history: bool = False):
        self.rho, self.track, self.dt = rho, track, dt
        self._hist = np.zeros((1024, 3)) if history else None
        self.reset((0.0, 0.0))

    def reset(self, wheel_angles) -> None:
        """Start: the encoders read wheel_angles (rad); pose and pending transition zero."""
        self.q_prev = tuple(wheel_angles)
        self.acc_th, self.au0, self.au1 = 0.0, 0.0, 0.0
        self.ox, self.oy, self.oth = 0.0, 0.0, 0.0
        self.k = 0

    def step(self, wheel_angles) -> None:
        """One control step: the encoders now read wheel_angles (rad, left and right)."""
        q, qp = wheel_angles, self.q_prev
        th, ds, ux, uy = encoder_step(self.rho * (q[0] - qp[0]), self.rho * (q[1] - qp[1]),
                                      self.track)
        self.q_prev = q
        self.au0, self.au1 = compose_step(self.au0, self.au1, th, ux, uy)
        self.acc_th += th
        oth = self.oth
        self.ox, self.oy, self.oth = (self.ox + ds * math.cos(oth + 0.5 * th),
                                      self.oy + ds * math.sin(oth + 0.5 * th), oth + th)
        if self._hist is not None:
            if self.k == len(self._hist):
                self._hist = np.concatenate([self._hist, np.zeros_like(self._hist)])
            self._hist[self.k] = (self.ox, self.oy, self.oth)
        self.k += 1

    @property
    def history(self) -> bool:
        """Every step's pose is kept (for `capture_to_now`)."""
        return self._hist is not None

    @property
    def pose(self) -> tuple[float, float, float]:
        """Dead-reckoned (x m, y m, heading rad) in the start frame."""
        return self.ox, self.oy, self.oth

    def rotation(self) -> np.ndarray:
        """Phi (2, 2) of the pending transition s <- Phi s + u."""
        c, s = math.cos(self.acc_th), math.sin(self.acc_th)
        return np.array([[c, s], [-s, c]])

    def pending(self) -> tuple[np.ndarray, np.ndarray]:
        """(Phi (2, 2), u (2,) m): the transition accumulated since the last `take`."""
        return self.rotation(), np.array([self.au0, self.au1])

    def take(self) -> None:
        """The estimators were propagated by `pending()`: start accumulating afresh."""
        self.acc_th, self.au0, self.au1 = 0.0, 0.0, 0.0

    def pose_at(self, t_cap: float) -> tuple[float, float, float]:
        """The dead-reckoned pose at time t_cap (s): the step's kept pose with history,
        else the pose now."""
        if self._hist is None:
            return self.pose
        j = min(max(int(round(t_cap / self.dt)), 0), self.k)
        return tuple(float(v) for v in self._hist[j]) if j < self.k else self.pose

    def capture_to_now(self, t_cap: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, u): body frame at capture time t_cap (s) -> body frame now, from the poses
        kept (history=True)."""
        j = min(max(int(round(t_cap / self.dt)), 0), self.k)
        xc, yc, thc = self._hist[j]
        xn, yn, thn = self.ox, self.oy, self.oth
        a = thn - thc
        c_, s_ = math.cos(a), math.sin(a)
        Phi = np.array([[c_, s_], [-s_, c_]])
        cn, sn = math.cos(thn), math.sin(thn)
        dx, dy = xc - xn, yc - yn
        return Phi, np.array([cn * dx + sn * dy, -sn * dx + cn * dy])


class OdometryN:
    """`Odometry` for N episodes (rows): the pending transition only (acc_th (N,),
    acc_u (N, 2)); no dead reckoning or history."""

    def __init__(self, rho: float, track: float, wheel_angles: np.ndarray):
        self.rho, self.track = rho, track
        self.q_prev = np.array(wheel_angles, float)
        n = len(self.q_prev)
        self.acc_th, self.acc_u = np.zeros(n), np.zeros((n, 2))

    def step(self, wheel_angles: np.ndarray) -> None:
        q = np.array(wheel_angles, float)
        ds_l = self.rho * (q[:, 0] - self.q_prev[:, 0])
        ds_r = self.rho * (q[:, 1] - self.q_prev[:, 1])
        self.q_prev = q
        th, self.acc_u = odometry_steps(ds_l, ds_r, self.track, self.acc_u)
        self.acc_th = self.acc_th + th

    def rotation(self) -> np.ndarray:
        """Phi (N, 2, 2) of the pending transitions."""
        c, s = np.cos(self.acc_th), np.sin(self.acc_th)
        return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)

    def take(self, rows: np.ndarray) -> None:
        """The rows (bool mask) were propagated: start accumulating afresh there."""
        self.acc_th = np.where(rows, 0.0, self.acc_th)
        self.acc_u = np.where(rows[:, None], 0.0, self.acc_u)


__all__ = ["Odometry", "OdometryN"]
