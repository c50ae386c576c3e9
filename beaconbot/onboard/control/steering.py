"""From a heading error to wheel-speed references: the steering law (36) and (16).

omega = k psi (36), limited to omega_max, with the forward speed schedule (full speed
when aligned, none when |psi| >= turn_in_place: turn first); the body velocity (v, omega)
is rate-limited (acceleration limits, so the demanded traction stays inside mu N: a
voltage step would spin the wheels, see the validation report's traction budget) and
turned into wheel-speed references by (16): w_L,R = (v -+ omega l / 2) / rho.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.schema import ControlConfig
from beaconbot.params import RobotParams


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

    def hold(self, v: float, omega: float) -> None:
        """Another motion (active sensing) drove the robot at (v, omega): the rate limiter
        continues from there."""
        self.v, self.omega = v, omega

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


class SteeringN:
    """`Steering`'s twin for N episodes: psi, v_scale (N,) arrays, stop (N,) bool (psi
    None), rows (N,) bool: the episodes that move (the others keep their state).
    Returns the wheel-speed references (N, 2)."""

    def __init__(self, p: RobotParams, cfg: ControlConfig, dt: float, n: int):
        self.p, self.cfg = p, cfg
        self.v, self.omega = np.zeros(n), np.zeros(n)
        self._tip = math.radians(cfg.turn_in_place_deg)
        self._dv, self._dw = cfg.accel_max * dt, cfg.alpha_max * dt

    def __call__(self, psi, v_scale, stop, rows) -> np.ndarray:
        c, p = self.cfg, self.p
        rev = ~stop & (v_scale < 0)
        om_t = np.maximum(-c.omega_max, np.minimum(c.omega_max, c.k_psi * psi))
        a = np.abs(psi) / self._tip
        v_t = c.v_max * np.maximum(0.0, 1.0 - a * a) * np.maximum(0.0, np.minimum(1.0, v_scale))
        v_t = np.where(rev, c.v_max * np.maximum(-1.0, v_scale), v_t)
        om_t = np.where(rev, 0.0, om_t)
        v_t, om_t = np.where(stop, 0.0, v_t), np.where(stop, 0.0, om_t)
        dv, dw = self._dv, self._dw
        self.v = np.where(rows, self.v + np.maximum(-dv, np.minimum(dv, v_t - self.v)), self.v)
        self.omega = np.where(rows, self.omega + np.maximum(-dw, np.minimum(dw, om_t - self.omega)),
                              self.omega)
        half = 0.5 * self.omega * p.l
        return np.stack([(self.v - half) / p.rho, (self.v + half) / p.rho], -1)
