"""Integrating the reference models with scipy's `solve_ivp`.

Tolerances: the motor's electrical time constant L/R (~0.25 ms for the shipped motor) is
two to three orders of magnitude below the mechanical one, so the system is stiff and we
use the implicit Radau method (with the analytic Jacobian `full_jacobian`) and
rtol = 1e-9, atol = 1e-10 (states are O(1) in SI units:
metres, radians, m/s, amperes). Halving both tolerances changes an 8 s trajectory by less
than 1e-8 m, far below the 1e-4..1e-3 m differences the validation suite resolves.
With L = 0 the current is algebraic and the 5-state platform model is integrated instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from beaconbot.params import RobotParams
from beaconbot.reference.dynamics import (
    clamp_voltage,
    full_jacobian,
    full_rhs,
    motor_current,
    platform_rhs,
    wheel_torque,
)
from beaconbot.reference.kinematics import wheel_speeds

RTOL = 1e-9
ATOL = 1e-10

VoltageFn = Callable[[float], "tuple[float, float] | np.ndarray"]


@dataclass(frozen=True)
class ReferenceResult:
    """A reference trajectory. `s` has shape (7, N) in FULL_STATE order
    (x, y, phi, v, omega, i_l, i_r); `u` (2, N) the clamped voltages (left, right)."""

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    model: str

    @property
    def x(self): return self.s[0]
    @property
    def y(self): return self.s[1]
    @property
    def phi(self): return self.s[2]
    @property
    def v(self): return self.s[3]
    @property
    def omega(self): return self.s[4]
    @property
    def current(self): return self.s[5:7]


def simulate(p: RobotParams, u_of_t: VoltageFn, t_end: float, *, s0=None, t_eval=None,
             model: str = "extended", rtol: float = RTOL, atol: float = ATOL) -> ReferenceResult:
    """Integrate the 7th-order robot + motor model from rest (or s0) for voltages u_of_t.

    model: "extended" -- wheels' spin inertia and joint damping as in `p`;
           "paper"    -- the paper's (12) + (15): `p.paper()` (no wheel inertia, no damping),
                         with errata 1-2 applied (otherwise the motors would be 30x weak).
    u_of_t(t) returns (u_left, u_right) in volts. s0 in FULL_STATE order (defaults to rest
    at the origin). t_eval: output times (defaults to 1 kHz).
    """
    if model not in ("extended", "paper"):
        raise ValueError(f"model must be 'extended' or 'paper', got {model!r}")
    if not (t_end > 0):
        raise ValueError(f"t_end must be > 0, got {t_end!r}")
    q = p if model == "extended" else p.paper()
    s0 = np.zeros(7) if s0 is None else np.asarray(s0, dtype=float)
    if t_eval is None:
        t_eval = np.linspace(0.0, t_end, int(round(t_end * 1000)) + 1)

    def volts(t):
        return clamp_voltage(np.asarray(u_of_t(t), dtype=float), q)

    if q.L > 0:
        sol = solve_ivp(lambda t, s: full_rhs(t, s, volts(t), q), (0.0, t_end), s0,
                        method="Radau", t_eval=t_eval, rtol=rtol, atol=atol,
                        jac=lambda t, s: full_jacobian(t, s, q))
        s = sol.y
    else:
        def rhs5(t, s):
            u = volts(t)
            w_l, w_r = wheel_speeds(s[3], s[4], q)
            tau = (wheel_torque(motor_current(w_l, u[0], q), q),
                   wheel_torque(motor_current(w_r, u[1], q), q))
            return platform_rhs(t, s, tau, q)
        sol = solve_ivp(rhs5, (0.0, t_end), s0[:5], method="Radau", t_eval=t_eval,
                        rtol=rtol, atol=atol)
        s5 = sol.y
        u = np.stack([volts(t) for t in sol.t], axis=1)
        w_l, w_r = wheel_speeds(s5[3], s5[4], q)
        s = np.vstack([s5, motor_current(w_l, u[0], q), motor_current(w_r, u[1], q)])
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    u = np.stack([volts(t) for t in sol.t], axis=1)
    return ReferenceResult(t=sol.t, s=s, u=u, model=model)


def simulate_kinematic(p: RobotParams, t: np.ndarray, w_left: np.ndarray, w_right: np.ndarray,
                       pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(6) fed with sampled wheel speeds (rad/s), e.g. MuJoCo's own: returns (3, N) poses.

    Integrates exactly for wheel speeds that are piecewise linear between samples, with
    the trapezoidal rule for phi and the midpoint heading for x, y (second order; at
    1 kHz sampling the error is ~1e-7 m over 10 s, far below what it is compared with).
    """
    v = 0.5 * p.rho * (w_right + w_left)
    omega = p.rho * (w_right - w_left) / p.l
    dt = np.diff(t)
    phi = pose0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * dt)])
    phi_mid = 0.5 * (phi[1:] + phi[:-1])
    v_mid = 0.5 * (v[1:] + v[:-1])
    x = pose0[0] + np.concatenate([[0.0], np.cumsum(v_mid * np.cos(phi_mid) * dt)])
    y = pose0[1] + np.concatenate([[0.0], np.cumsum(v_mid * np.sin(phi_mid) * dt)])
    return np.vstack([x, y, phi])
