"""From wheel-speed references to motor voltages: the wheel-speed loop.

The paper commands wheel SPEEDS, omega_R = omega_0 + omega_c, omega_L = omega_0 - omega_c,
so that v = rho omega_0 and omega = (2 rho / l) omega_c, with omega = k psi (36). Our
motors take VOLTS, so a wheel-speed controller closes the gap:

    U = k_e gear w_ref  (back-EMF feed-forward: the voltage that holds w_ref with no load)
      + Kp (w_ref - w) + Ki integral(w_ref - w)   (PI on the encoder speed),

clamped to the supply with conditional integration (anti-windup). Why this design: the
motor's electrical time constant L/R (0.25 ms) is far below the control period, so the
plant seen from the voltage is the first-order mechanical lag tau_m = m_eff R rho^2 /
(2 (k gear)^2) ~ 0.1 s with static gain 1/(k_e gear). The feed-forward removes the static
error at once, P sets the bandwidth (Kp/(k_e gear) + 1)/tau_m ~ 25-35 rad/s, well inside
the 100 Hz control rate, and I removes what load and damping leave. Gains are derived from
the robot's own parameters (`RobotParams`, read from the MJCF), not tuned per model.
"""

from __future__ import annotations

import numpy as np

from beaconbot.params import RobotParams


class WheelSpeedController:
    """PI + back-EMF feed-forward per wheel; inputs and outputs ordered (left, right)."""

    def __init__(self, p: RobotParams, bandwidth: float, dt: float):
        self.p, self.dt = p, dt
        tau_m = p.mass_eff * p.R * p.rho**2 / (2.0 * p.k_t * p.k_e * p.gear**2)
        gain = 1.0 / (p.k_e * p.gear)            # rad/s per volt, static
        self.kp = max(bandwidth * tau_m - 1.0, 0.0) / gain
        self.ki = self.kp / tau_m
        self.ff = p.k_e * p.gear
        self.integral = [0.0, 0.0]

    def reset(self) -> None:
        self.integral = [0.0, 0.0]

    def __call__(self, w_ref: tuple[float, float], w: tuple[float, float]) -> tuple[float, float]:
        u_max, dt, integral = self.p.u_max, self.dt, self.integral
        ff, kp, ki = self.ff, self.kp, self.ki
        (r0, r1), (w0, w1) = w_ref, w            # the two wheels written out (per step)
        e0, e1 = r0 - w0, r1 - w1
        u0 = ff * r0 + kp * e0 + ki * integral[0]
        u1 = ff * r1 + kp * e1 + ki * integral[1]
        # integrate only when not saturated
        if -u_max < u0 < u_max or (u0 >= u_max and e0 < 0) or (u0 <= -u_max and e0 > 0):
            integral[0] += e0 * dt
        if -u_max < u1 < u_max or (u1 >= u_max and e1 < 0) or (u1 <= -u_max and e1 > 0):
            integral[1] += e1 * dt
        return min(max(u0, -u_max), u_max), min(max(u1, -u_max), u_max)


class WheelSpeedControllerN:
    """`WheelSpeedController`'s twin for N episodes: w_ref, w (N, 2) rad/s, rows (N,)
    bool (the episodes that integrate). Returns the voltages (N, 2)."""

    def __init__(self, p: RobotParams, bandwidth: float, dt: float, n: int):
        ref = WheelSpeedController(p, bandwidth, dt)
        self.kp, self.ki, self.ff, self.u_max, self.dt = ref.kp, ref.ki, ref.ff, p.u_max, dt
        self.integral = np.zeros((n, 2))

    def __call__(self, w_ref: np.ndarray, w: np.ndarray, rows: np.ndarray) -> np.ndarray:
        u_max = self.u_max
        err = w_ref - w
        u = self.ff * w_ref + self.kp * err + self.ki * self.integral
        free = ((-u_max < u) & (u < u_max)) | ((u >= u_max) & (err < 0)) | \
            ((u <= -u_max) & (err > 0))
        self.integral = np.where(free & rows[:, None], self.integral + err * self.dt,
                                 self.integral)
        return np.minimum(np.maximum(u, -u_max), u_max)
