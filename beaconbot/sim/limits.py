"""The robot's physical limits on the floor, computed from the compiled MJCF.

`extract_limits(model) -> params.DriveLimits`: top speed, acceleration and braking,
lateral grip and the turn in place, from the reference parameters (`extract_params`:
mass, centre of mass b behind the axle, inertia, wheel radius, track, damping, the
dcmotor's R, K and gear, the supply) and the support (`extract_support`: tyre friction
mu, centre-of-mass height h, caster position c behind the axle, gravity). Nothing is
typed in by hand but the wheel-speed loop's headroom, a choice of the loop, not of the
robot (`LOOP_HEADROOM`).

The model (SI; quasi-static loads, rigid floor, a frictionless caster):
- Top speed. A wheel at speed w under u volts: gear K (u - K gear w) / R = c_w w, so
  at the supply u_max the free speed is v_free = rho gear K u_max / (R c_w + (gear K)^2);
  the loop keeps LOOP_HEADROOM of it in hand: v_top = (1 - LOOP_HEADROOM) v_free.
- Motor force. Both motors at u_max: F(v) = 2 (gear K (u_max - K gear v / rho) / R
  - c_w v / rho) / rho, on the effective mass m + 2 j_w / rho^2 (the rotors spin up too):
  a_motor = F(0) / m_eff, falling linearly to zero at v_free.
- Traction. The driven wheels carry N_w = m (g (c - b) -+ a h) / c (moments about the
  caster contact; accelerating moves load onto the caster, braking onto the wheels), and
  push at most mu N_w: a_acc = mu g (c - b) / (c + mu h), a_brk = mu g (c - b) / (c - mu h),
  and no harder than the caster stays down (a_brk <= g b / h).
- Grip. a_lat = mu g (c - b) / c, the static wheel load's friction per unit mass; a turn
  spends it as `DriveLimits.v_curve` says.
- Turn in place. Half of each wheel's grip mu N_w / 2 for the centre of mass circling O'
  at b (its pull m b omega^2 / 2 a wheel, and its centrifugal force at height h lifting
  load off the wheels: N_w = m (g (c - b) - b omega^2 h) / c), half for the yaw
  acceleration: omega_spin = min(2 v_top / l, sqrt(a_lat / (2 b (1 + mu h / c)))), and
  each wheel pushing i_z alpha / l along and carrying half the centre's sideways
  m b alpha: alpha_spin = (m a_lat / 4) / sqrt((i_z / l)^2 + (m b / 2)^2), no more than
  the motors' torque gives. (Measured on the shipped robot: a spin at omega_spin and
  alpha_spin keeps the odometry's heading within 0.5 deg over a turn; at 9 rad/s the
  wheels slip and it is 29 deg off.)
"""

from __future__ import annotations

import math

import mujoco

from beaconbot.params import DriveLimits
from beaconbot.sim.extract import extract_params, extract_support

#: fraction of the free speed the wheel-speed loop keeps in hand: its PI needs volts
#: above the back-EMF to correct a speed error at the top speed (about 0.6 V at 12 V)
LOOP_HEADROOM = 0.05


def extract_limits(model: mujoco.MjModel, *, source: object = "<model>",
                   params=None) -> DriveLimits:
    """The robot's `DriveLimits` from the compiled model (see the module docstring);
    params: its `extract_params` when the caller has them already."""
    p = params if params is not None else extract_params(model, source=source)
    s = extract_support(model, source=source)
    kg = p.k_t * p.gear
    w_free = kg * p.u_max / (p.R * p.c_w + kg * kg)
    v_free = p.rho * w_free
    v_top = (1.0 - LOOP_HEADROOM) * v_free
    a_motor = 2.0 * (kg * p.u_max / p.R) / p.rho / p.mass_eff
    c, b, h, mu, g = -s.caster_x, p.b, s.h, s.mu, s.g
    a_acc = mu * g * (c - b) / (c + mu * h)
    a_brk = mu * g * (c - b) / (c - mu * h) if c > mu * h else math.inf
    if h > 0:
        a_brk = min(a_brk, g * b / h)
    a_lat = mu * g * (c - b) / c
    omega_spin = 2.0 * v_top / p.l
    if b > 0:
        omega_spin = min(omega_spin, math.sqrt(a_lat / (2.0 * b * (1.0 + mu * h / c))))
    alpha_grip = 0.25 * p.m * a_lat / math.hypot(p.i_z / p.l, 0.5 * p.m * b)
    alpha_motor = a_motor * p.mass_eff * 0.5 * p.l / p.inertia_eff
    return DriveLimits(v_top=v_top, v_free=v_free, a_motor=a_motor, a_acc=min(a_acc, a_motor),
                       a_brk=a_brk, a_lat=a_lat, track=p.l, b=b, omega_spin=omega_spin,
                       alpha_spin=min(alpha_grip, alpha_motor))


__all__ = ["extract_limits", "LOOP_HEADROOM"]
