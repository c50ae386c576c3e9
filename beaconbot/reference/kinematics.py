"""Kinematic model of the differential-drive platform, paper (4)-(6) and (16).

Pure functions with no MuJoCo import. Every function broadcasts: pass scalars, or arrays
whose FIRST axis is the state/input component and whose trailing axes are anything (for
example (3, N) for N robots at once).
"""

from __future__ import annotations

import numpy as np

from beaconbot.params import RobotParams

KINEMATIC_STATE = ("x", "y", "phi")  # m, m, rad: axle midpoint O' in the world, heading


def body_velocity(w_left, w_right, p: RobotParams):
    """(4) with v_i = rho * w_i: wheel speeds (rad/s) -> (v m/s, omega rad/s)."""
    v = 0.5 * p.rho * (w_right + w_left)
    omega = p.rho * (w_right - w_left) / p.l
    return v, omega


def wheel_speeds(v, omega, p: RobotParams):
    """(16): body velocity -> (w_left, w_right) in rad/s."""
    return (v - 0.5 * omega * p.l) / p.rho, (v + 0.5 * omega * p.l) / p.rho


def kinematic_rhs(t, s, w, p: RobotParams):
    """(6): d/dt (x, y, phi) for wheel speeds w = (w_left, w_right) in rad/s.

    `t` is unused (the model is autonomous given w) but kept for solve_ivp's signature.
    """
    x, y, phi = s[0], s[1], s[2]
    v, omega = body_velocity(w[0], w[1], p)
    return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi), omega + 0.0 * x))
