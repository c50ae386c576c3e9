"""Gibbs-Appell dynamics of the platform and the DC-motor drive, paper (12)-(15).

State orders (first axis of every state array):

  PLATFORM_STATE = (x, y, phi, v, omega)             m, m, rad, m/s, rad/s
  FULL_STATE     = (x, y, phi, v, omega, i_l, i_r)   ... , A, A (armature currents)
  PAPER_STATE    = (x, y, phi, v, omega, tau_r, tau_l)  the paper's 7th-order system,
                   tau = motor shaft torque K_M I (N m), in the paper's own order

Inputs are always ordered (left, right): wheel torques in N m, terminal voltages in V.
Frames: x, y of the axle midpoint O' in the world; v and omega in the body frame
(X' forward, Y' left; omega positive counter-clockwise).

Pure numpy, no MuJoCo. All functions broadcast over trailing axes.

Equations (derived symbolically in `beaconbot.reference.symbolic`, which the tests compare
with these functions to machine precision):

  (m + 2 J/rho^2) v'   = -m b omega^2 + (tau_l + tau_r)/rho - 2 c v / rho^2
  (i_z + J l^2/(2 rho^2)) omega' = m b omega v + l (tau_r - tau_l)/(2 rho) - c l^2 omega/(2 rho^2)

with J = p.j_w (wheel spin inertia incl. reflected rotor) and c = p.c_w (joint damping).
With J = c = 0 this is exactly the paper's (12).

The motor (13)-(14) with the gear ratio on both sides (errata 1):
  L I' = U - R I - k_e * gear * w_wheel,    tau_wheel = gear * k_t * I,
and w_wheel from (16), divided by rho (errata 2).
"""

from __future__ import annotations

import numpy as np

from beaconbot.params import RobotParams
from beaconbot.reference.kinematics import wheel_speeds

PLATFORM_STATE = ("x", "y", "phi", "v", "omega")
FULL_STATE = ("x", "y", "phi", "v", "omega", "i_l", "i_r")
PAPER_STATE = ("x", "y", "phi", "v", "omega", "tau_r", "tau_l")


def body_accelerations(v, omega, tau_l, tau_r, p: RobotParams):
    """(12), extended: (v', omega') for wheel torques tau_l, tau_r (N m at the wheels)."""
    dv = (-p.m * p.b * omega**2 + (tau_l + tau_r) / p.rho
          - 2.0 * p.c_w * v / p.rho**2) / p.mass_eff
    domega = (p.m * p.b * omega * v + p.l * (tau_r - tau_l) / (2.0 * p.rho)
              - p.c_w * p.l**2 * omega / (2.0 * p.rho**2)) / p.inertia_eff
    return dv, domega


def platform_rhs(t, s, tau, p: RobotParams):
    """(12): d/dt (x, y, phi, v, omega) for wheel torques tau = (tau_l, tau_r) in N m.

    Reduces exactly to the paper's (12) when p.j_w = p.c_w = 0 (see `RobotParams.paper`).
    """
    x, y, phi, v, omega = s[0], s[1], s[2], s[3], s[4]
    dv, domega = body_accelerations(v, omega, tau[0], tau[1], p)
    return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi), omega, dv, domega))


def clamp_voltage(u, p: RobotParams):
    """Terminal voltage after the supply limit +-u_max (as MuJoCo's ctrlrange does)."""
    return np.clip(u, -p.u_max, p.u_max)


def motor_current_rate(i, w_wheel, u, p: RobotParams):
    """(13) with (14) and the gear on the back-EMF: dI/dt in A/s.

    Only defined for L > 0; with L = 0 the current is algebraic, see `motor_current`.
    """
    return (u - p.R * i - p.k_e * p.gear * w_wheel) / p.L


def motor_current(w_wheel, u, p: RobotParams):
    """Steady-state (L = 0) armature current in A: (U - k_e gear w) / R."""
    return (u - p.k_e * p.gear * w_wheel) / p.R


def wheel_torque(i, p: RobotParams):
    """(14) through the gearbox (errata 1): torque at the wheel, gear * k_t * I, in N m."""
    return p.gear * p.k_t * i


def full_rhs(t, s, u, p: RobotParams):
    """The closed 7th-order system: d/dt (x, y, phi, v, omega, i_l, i_r).

    u = (u_left, u_right) terminal voltages in V (clamped to +-u_max). Currents are the
    motor states (the paper uses tau = K_M I instead; `paper_rhs` keeps that form).
    Requires p.L > 0.
    """
    x, y, phi, v, omega, i_l, i_r = (s[k] for k in range(7))
    u_l, u_r = clamp_voltage(u[0], p), clamp_voltage(u[1], p)
    w_l, w_r = wheel_speeds(v, omega, p)
    dv, domega = body_accelerations(v, omega, wheel_torque(i_l, p), wheel_torque(i_r, p), p)
    di_l = motor_current_rate(i_l, w_l, u_l, p)
    di_r = motor_current_rate(i_r, w_r, u_r, p)
    return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi), omega,
                                        dv, domega, di_l, di_r))


def full_jacobian(t, s, p: RobotParams):
    """d(full_rhs)/ds, a (7, 7) matrix at one state s (for the implicit integrator).

    The voltage enters additively, so the Jacobian does not depend on u (away from the
    clamp, whose kinks have zero measure).
    """
    x, y, phi, v, omega, i_l, i_r = (float(s[k]) for k in range(7))
    M, I = p.mass_eff, p.inertia_eff
    gk = p.gear * p.k_t
    ge = p.gear * p.k_e
    J = np.zeros((7, 7))
    J[0, 2], J[0, 3] = -v * np.sin(phi), np.cos(phi)
    J[1, 2], J[1, 3] = v * np.cos(phi), np.sin(phi)
    J[2, 4] = 1.0
    J[3, 3] = -2.0 * p.c_w / (p.rho**2 * M)
    J[3, 4] = -2.0 * p.m * p.b * omega / M
    J[3, 5] = J[3, 6] = gk / (p.rho * M)
    J[4, 3] = p.m * p.b * omega / I
    J[4, 4] = (p.m * p.b * v - p.c_w * p.l**2 / (2.0 * p.rho**2)) / I
    J[4, 6] = p.l * gk / (2.0 * p.rho * I)
    J[4, 5] = -J[4, 6]
    J[5, 3] = J[6, 3] = -ge / (p.rho * p.L)
    J[5, 4] = ge * p.l / (2.0 * p.rho * p.L)
    J[6, 4] = -J[5, 4]
    J[5, 5] = J[6, 6] = -p.R / p.L
    return J


def paper_rhs(t, s, u, p: RobotParams, *, errata=(1, 2)):
    """The paper's 7th-order system in its own state (x, y, phi, v, omega, tau_r, tau_l).

    tau is the motor SHAFT torque K_M I. The paper's (15) reads
        tau' = -(R/L) tau - (K_M K_w i / L) * w_wheel + (K_M/L) U,
    the platform receives tau itself, and the closing system substitutes
    w_wheel = (v -+ omega l/2) -- without the 1/rho of (16).

    errata: which corrections of docs/errata.md to apply --
      1: the wheel receives i * tau (gearbox on the torque side too);
      2: w_wheel = (v -+ omega l/2) / rho.
    With both (the default) this equals `full_rhs` with tau = k_t I; errata=() is the
    system exactly as printed, so tests can show what each misprint does.
    The platform part uses the extended equations: pass p.paper() for the paper's (12).
    u = (u_left, u_right).
    """
    x, y, phi, v, omega, tau_r, tau_l = (s[k] for k in range(7))
    u_l, u_r = clamp_voltage(u[0], p), clamp_voltage(u[1], p)
    if 2 in errata:
        w_l, w_r = wheel_speeds(v, omega, p)
    else:
        w_l, w_r = v - 0.5 * omega * p.l, v + 0.5 * omega * p.l
    g = p.gear if 1 in errata else 1.0
    dv, domega = body_accelerations(v, omega, g * tau_l, g * tau_r, p)
    a = p.R / p.L
    c = p.k_t * p.k_e * p.gear / p.L
    dtau_l = -a * tau_l - c * w_l + p.k_t / p.L * u_l
    dtau_r = -a * tau_r - c * w_r + p.k_t / p.L * u_r
    return np.stack(np.broadcast_arrays(v * np.cos(phi), v * np.sin(phi), omega,
                                        dv, domega, dtau_r, dtau_l))


def kinetic_energy(v, omega, p: RobotParams):
    """J, kinetic energy of the rolling (no-slip) robot.

    The centre of mass at (-b, 0) moves with (v, -b omega) in the body frame, so the
    platform's share is 1/2 m (v^2 + b^2 omega^2) + 1/2 (i_z - m b^2) omega^2
    = 1/2 m v^2 + 1/2 i_z omega^2; the wheels' spin adds 1/2 j_w (w_l^2 + w_r^2). Together:
    T = 1/2 m_eff v^2 + 1/2 I_eff omega^2. With no torque and no damping dT/dt = 0 along
    (12): v * (-m b omega^2) + omega * (m b omega v) = 0.
    """
    return 0.5 * p.mass_eff * v**2 + 0.5 * p.inertia_eff * omega**2
