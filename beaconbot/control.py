"""From a heading error to motor voltages: the steering law (36) and a wheel-speed loop.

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

The reference wheel speeds are rate-limited (acceleration limits) so the demanded
traction stays inside mu N: a voltage step would spin the wheels (see the validation
report's traction budget).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from beaconbot.params import RobotParams


@dataclass(frozen=True)
class ControlConfig:
    """Loop settings (SI). Defaults suit the shipped robot."""

    rate_hz: float = 100.0          # control rate (physics runs at the MJCF timestep)
    v_max: float = 0.7              # m/s, cruise speed v = rho omega_0
    omega_max: float = 4.0          # rad/s, turn-rate limit
    k_psi: float = 3.0              # 1/s, steering gain k in omega = k psi (36)
    accel_max: float = 1.5          # m/s^2, forward acceleration limit
    alpha_max: float = 12.0         # rad/s^2, yaw acceleration limit
    turn_in_place_deg: float = 60.0  # |psi| above this: slow down to turn (v -> 0)
    bandwidth: float = 30.0         # rad/s, wheel-speed loop bandwidth (sets Kp)
    filter: str = "mpekf"           # which estimator drives the robot (modified polar EKF)
    active: str = "off"             # active sensing: off | look | blend (active_control.py)
    active_weight: float = 10.0     # blend: nats per metre of progress toward the target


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


class Steering:
    """omega = k psi (36) with limits, and the forward speed schedule; rate-limited body
    velocity -> wheel-speed references (16)."""

    def __init__(self, p: RobotParams, cfg: ControlConfig, dt: float):
        self.p, self.cfg, self.dt = p, cfg, dt
        self.v = 0.0
        self.omega = 0.0
        # per-step constants (the config is frozen)
        self._turn_in_place = math.radians(cfg.turn_in_place_deg)
        self._dv, self._dw = cfg.accel_max * dt, cfg.alpha_max * dt

    def __call__(self, psi: float | None, v_scale: float = 1.0) -> tuple[float, float]:
        """psi (rad) the heading error, or None to stop; v_scale in [0, 1] slows down
        (e.g. near a target), v_scale < 0 reverses at that fraction of v_max (straight,
        psi ignored). Returns (w_left_ref, w_right_ref) in rad/s."""
        c = self.cfg
        if psi is None:
            v_t, om_t = 0.0, 0.0
        elif v_scale < 0:
            v_t, om_t = c.v_max * max(-1.0, v_scale), 0.0
        else:
            om_t = max(-c.omega_max, min(c.omega_max, c.k_psi * psi))
            # full speed when aligned, none when |psi| >= turn_in_place: turn first
            a = abs(psi) / self._turn_in_place
            v_t = c.v_max * max(0.0, 1.0 - a * a) * max(0.0, min(1.0, v_scale))
        dv, dw = self._dv, self._dw
        v = self.v = self.v + max(-dv, min(dv, v_t - self.v))
        om = self.omega = self.omega + max(-dw, min(dw, om_t - self.omega))
        p = self.p
        half = 0.5 * om * p.l
        return (v - half) / p.rho, (v + half) / p.rho
