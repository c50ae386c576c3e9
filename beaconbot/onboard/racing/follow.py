"""Following a planned path on the robot: a reference speed and yaw rate each step.

`Follower` holds a plan (a `raceline.path.Path` in the odometry frame and its speed
profile) sampled every FINE m, finds the robot's progress along it (the nearest sample
in a window ahead of the last), and returns the body velocity that holds it there:

    v     = the profile's speed a lag ahead (the wheel loop's delay) -- less with a
            heading error (cos e_th) or far off the path;
    omega = v kappa(s) - max(v, V_MIN) (K_Y e_y + K_TH sin e_th)

(the path's own turn, and a steer back onto it: e_y the lateral error, left positive,
e_th the heading error; the steer keeps acting at a crawl). A plan that starts with a
turn in place is turned first (`spin` mode: yaw rate bang-bang within the spin limits,
no forward speed), then followed. `Drive` then keeps the command within the robot's
limits -- the outer wheel at its top speed, the turn within the grip, the changes of
speed and yaw rate within the grip the turn leaves -- and returns the wheel-speed
references (16).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.params import DriveLimits
from beaconbot.raceline.path import SPIN, Path

FINE = 0.01               # m between the samples the follower projects on
K_Y, K_TH = 10.0, 5.0     # 1/m^2 (per m/s of speed), 1/m: the steer back onto the path
V_MIN = 0.25              # m/s: the steer's gains act as if at least this fast
LAG = 0.06                # s: the profile is read this far ahead (the wheel loop's delay)


class Follower:
    """A plan to follow (see the module docstring); `done` once its end is reached."""

    def __init__(self, lim: DriveLimits):
        self.lim = lim
        self.path: Path | None = None
        self.i = 0
        self.spin_to: float | None = None
        self.done = True
        self._omega = 0.0

    def set(self, path: Path, profile) -> None:
        """A new plan (a path starting at the robot's pose, and its speed profile)."""
        self.path, self.done, self.i = path, False, 0
        segs = list(path.segs)
        self.spin_to = None
        if segs and segs[0].kind == SPIN:
            self.spin_to = path.start[2] + segs[0].turn
        smp = path.sample(FINE, 0.05)
        keep = np.concatenate([[True], np.diff(smp.s) > 1e-9])      # spins: one sample
        self.s, self.x, self.y, self.th = smp.s[keep], smp.x[keep], smp.y[keep], smp.th[keep]
        k = np.where(np.isinf(smp.kappa), 0.0, smp.kappa)[keep]
        self.kappa = k
        self.v = np.interp(self.s, profile.s, profile.v)
        self.length = float(self.s[-1])

    @property
    def remaining(self) -> float:
        """m of the plan ahead of the robot."""
        return 0.0 if self.path is None else self.length - float(self.s[self.i])

    def __call__(self, pose, v_now: float, omega_now: float = 0.0) -> tuple[float, float]:
        """(v m/s, omega rad/s) to follow the plan from pose (x, y, heading), the robot
        at (v_now, omega_now)."""
        self._omega = omega_now
        if self.path is None or self.done:
            return 0.0, 0.0
        x, y, th = pose
        if self.spin_to is not None:
            err = math.remainder(self.spin_to - th, 2 * math.pi)
            if abs(err) < 0.05 and abs(self._omega) < 0.5:
                self.spin_to = None
            else:
                # decelerate to stop at the heading: omega^2 <= 2 alpha |err|
                w = min(self.lim.omega_spin, math.sqrt(2.0 * self.lim.alpha_spin * abs(err)))
                return 0.0, math.copysign(w, err)
        j1 = min(self.i + 60, len(self.s))
        d2 = (self.x[self.i:j1] - x) ** 2 + (self.y[self.i:j1] - y) ** 2
        self.i = i = self.i + int(np.argmin(d2))
        if i >= len(self.s) - 1:
            self.done = True
        tp = self.th[i]
        dx, dy = x - self.x[i], y - self.y[i]
        e_y = -math.sin(tp) * dx + math.cos(tp) * dy
        e_th = math.remainder(th - tp, 2 * math.pi)
        ahead = min(i + max(1, int(abs(v_now) * LAG / FINE)), len(self.s) - 1)
        v = float(self.v[ahead]) * max(0.0, math.cos(e_th)) / (1.0 + 4.0 * abs(e_y))
        g = max(v, V_MIN)
        omega = v * float(self.kappa[ahead]) - g * (K_Y * e_y + K_TH * math.sin(e_th))
        return v, omega


class Drive:
    """The body velocity commanded, kept within the limits (see the module docstring):
    the outer wheel at v_top; the centripetal acceleration |v omega| within the grip
    a_lat (a faster command is slowed, its curvature kept); the changes of speed (up to
    a_acc or a_brk) and of yaw rate (alpha_spin) scaled down together until each
    driven wheel's friction holds them with the turn (`grip`). lim: the limits to keep
    (`racing` scales the robot's down for margins); p: the robot's parameters (mass,
    inertia, b, track); dt: control period (s)."""

    def __init__(self, lim: DriveLimits, p, dt: float):
        self.lim, self.rho, self.dt = lim, p.rho, dt
        self.b, self.arm = p.b, p.i_z / (p.m * p.l)
        self.v = self.omega = 0.0
        self.a = self.alpha = 0.0          # the last step's accelerations (feed-forward)

    def grip(self, v: float, om: float, a: float, al: float) -> float:
        """The larger wheel's friction use per unit of its share of a_lat, with body
        accelerations a (m/s^2) and al (rad/s^2) at (v, om): each wheel pushes half of
        m (a + b om^2) along, plus or minus i_z al / l, and carries half of the sideways
        m (v om - b al) (quasi-static, per unit mass)."""
        lng = 0.5 * (a + self.b * om * om)
        lat = 0.5 * (v * om - self.b * al)
        d = self.arm * al
        return max(math.hypot(lng + d, lat), math.hypot(lng - d, lat)) / (0.5 * self.lim.a_lat)

    def __call__(self, v_t: float, om_t: float) -> tuple[float, float]:
        """Wheel-speed references (rad/s, left and right) towards (v_t, om_t)."""
        lim, dt = self.lim, self.dt
        half = 0.5 * lim.track
        top = lim.v_top
        f = 1.0
        if abs(v_t) + abs(om_t) * half > top:           # the outer wheel's top speed
            f = top / (abs(v_t) + abs(om_t) * half)
        if abs(v_t * om_t) * f * f > lim.a_lat:          # the grip, the curvature kept
            f = min(f, math.sqrt(lim.a_lat / abs(v_t * om_t)))
        v_t, om_t = v_t * f, om_t * f
        up = lim.accel(abs(self.v)) if abs(v_t) > abs(self.v) else lim.a_brk
        a = max(-up, min(up, (v_t - self.v) / dt))
        al = max(-lim.alpha_spin, min(lim.alpha_spin, (om_t - self.omega) / dt))
        s = 1.0
        for _ in range(8):                               # scale both down to the grip
            if self.grip(self.v, self.omega, s * a, s * al) <= 1.0:
                break
            s *= 0.6
        v, om = self.v + s * a * dt, self.omega + s * al * dt
        if abs(v) + abs(om) * half > top:
            om = math.copysign((top - abs(v)) / half, om)
        if abs(v * om) > lim.a_lat:
            v = math.copysign(lim.a_lat / abs(om), v)
        self.a, self.alpha = (v - self.v) / dt, (om - self.omega) / dt
        self.v, self.omega = v, om
        return (v - om * half) / self.rho, (v + om * half) / self.rho


__all__ = ["Follower", "Drive", "FINE"]
