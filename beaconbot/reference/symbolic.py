"""Symbolic derivation of the equations of motion from the acceleration energy (Gibbs-Appell).

We re-derive the paper's (9)-(12) and extend them, without trusting the paper's algebra:

* the chassis is a planar rigid body with mass m_c, centre of mass at (-b_c, 0) in the body
  frame and inertia I_c about its own centre of mass. Its acceleration energy is the paper's
  (10), S = 1/2 tr(T'' H T''^T), with the homogeneous transform T of (1) and the inertia
  matrix H of (11) built from first and second moments;
* each driven wheel is a 3-D rigid body of mass m_w at (0, +-l/2), spin inertia J about its
  axle and diametral inertia J_d. Its acceleration energy is
  S = 1/2 m_w |a_c|^2 + 1/2 alpha^T I alpha + alpha^T (Omega x I Omega) + (terms free of alpha),
  with Omega = phi' e_z + q' e_y and the (constant, axisymmetric) inertia tensor I written in
  the chassis-aligned frame;
* the constraints (7) eliminate x'', y'', phi'' in favour of q_r'', q_l'', and Appell's
  equations dS/dq_i'' = Q_i give the motion; Q_i = tau_i - c q_i' (motor torque at the wheel
  and viscous joint damping).

`derive()` returns the accelerations (v', omega') as sympy expressions in terms of the lumped
parameters; the tests check that they equal `beaconbot.reference.dynamics` to machine
precision and reduce to the paper's (12) when J = c = 0, and that the lumping
m = m_c + 2 m_w, m b = m_c b_c, i_z = I_c + m_c b_c^2 + 2 m_w (l/2)^2 + 2 J_d holds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp


@dataclass(frozen=True)
class Derivation:
    """Results of `derive()`: sympy expressions and the symbols they use."""

    S_chassis_world: sp.Expr   # chassis S in x'', y'', phi'' (the paper's first expression)
    S_generalized: sp.Expr     # total S in q_r'', q_l'' after substituting (7)
    dv: sp.Expr                # v'    in terms of v, omega, tau_l, tau_r and the parameters
    domega: sp.Expr            # omega'
    symbols: dict


def _cross(a, b):
    return sp.Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@lru_cache(maxsize=1)
def derive() -> Derivation:
    t = sp.symbols("t", real=True)
    m_c, b_c, I_c, m_w, J, J_d, rho, l, c = sp.symbols(
        "m_c b_c I_c m_w J J_d rho l c", positive=True)
    tau_l, tau_r, v, omega = sp.symbols("tau_l tau_r v omega", real=True)

    x, y, phi, q_r, q_l = (sp.Function(n, real=True)(t) for n in ("x", "y", "phi", "q_r", "q_l"))

    # --- chassis: the paper's (10)-(11), S = 1/2 tr(T'' H T''^T) --------------------
    T = sp.Matrix([[sp.cos(phi), -sp.sin(phi), x], [sp.sin(phi), sp.cos(phi), y], [0, 0, 1]])
    Tdd = T.diff(t, 2)
    # Second moments about O' of a planar body symmetric about X': I_xx = sum m x^2,
    # I_yy = sum m y^2, with I_xx + I_yy = I_c + m_c b_c^2 (the polar moment about O').
    # Only the sum enters S for planar motion; split it with a free symbol to show that.
    k = sp.symbols("k", real=True)
    I_O = I_c + m_c * b_c**2
    H = sp.Matrix([[k * I_O, 0, -m_c * b_c], [0, (1 - k) * I_O, 0], [-m_c * b_c, 0, m_c]])
    S_chassis = sp.simplify(sp.Rational(1, 2) * (Tdd * H * Tdd.T).trace())

    # --- wheels: translation + 3-D rotation in the chassis-aligned frame -------------
    R2 = sp.Matrix([[sp.cos(phi), -sp.sin(phi)], [sp.sin(phi), sp.cos(phi)]])
    S_wheels = 0
    for side, q in ((+1, q_l), (-1, q_r)):      # left wheel at +l/2 on Y', right at -l/2
        centre = sp.Matrix([x, y]) + R2 * sp.Matrix([0, side * l / 2])
        a_c = centre.diff(t, 2)
        Om = sp.Matrix([0, q.diff(t), phi.diff(t)])       # body-frame components
        # alpha: derivative of Omega in the world, expressed in the chassis frame
        # (the frame turns with phi' e_z, so add phi' e_z x Omega).
        alpha = Om.diff(t) + _cross(sp.Matrix([0, 0, phi.diff(t)]), Om)
        I_w = sp.diag(J_d, J, J_d)
        S_wheels += (sp.Rational(1, 2) * m_w * (a_c.T * a_c)[0]
                     + sp.Rational(1, 2) * (alpha.T * I_w * alpha)[0]
                     + (alpha.T * _cross(Om, I_w * Om))[0])

    # --- constraints (7): eliminate x, y, phi in favour of q_r, q_l ------------------
    qd_r, qd_l, qdd_r, qdd_l = sp.symbols("qd_r qd_l qdd_r qdd_l", real=True)
    phi_s, x_s, y_s = sp.symbols("phi_s x_s y_s", real=True)
    vel = rho / 2 * (qd_r + qd_l)
    acc = rho / 2 * (qdd_r + qdd_l)
    om = rho / l * (qd_r - qd_l)
    omd = rho / l * (qdd_r - qdd_l)
    subs = {
        x.diff(t, 2): acc * sp.cos(phi_s) - vel * om * sp.sin(phi_s),
        y.diff(t, 2): acc * sp.sin(phi_s) + vel * om * sp.cos(phi_s),
        x.diff(t): vel * sp.cos(phi_s), y.diff(t): vel * sp.sin(phi_s),
        phi.diff(t, 2): omd, phi.diff(t): om,
        q_r.diff(t, 2): qdd_r, q_l.diff(t, 2): qdd_l, q_r.diff(t): qd_r, q_l.diff(t): qd_l,
    }
    S_total = (S_chassis + S_wheels).subs(subs).subs({phi: phi_s, x: x_s, y: y_s})
    S_total = sp.expand(sp.simplify(S_total))

    # --- Appell: dS/dq_i'' = Q_i ----------------------------------------------------
    Q_r = tau_r - c * qd_r
    Q_l = tau_l - c * qd_l
    eqs = [sp.Eq(sp.diff(S_total, qdd_r), Q_r), sp.Eq(sp.diff(S_total, qdd_l), Q_l)]
    sol = sp.solve(eqs, [qdd_r, qdd_l], dict=True)[0]
    # back to (v, omega): q_r' = (v + omega l/2)/rho, q_l' = (v - omega l/2)/rho
    back = {qd_r: (v + omega * l / 2) / rho, qd_l: (v - omega * l / 2) / rho}
    dv = sp.simplify((rho / 2 * (sol[qdd_r] + sol[qdd_l])).subs(back))
    domega = sp.simplify((rho / l * (sol[qdd_r] - sol[qdd_l])).subs(back))

    # The chassis' S in the paper's first form: world accelerations x'', y'' and phi', phi''.
    xdd, ydd, phid, phidd = sp.symbols("xdd ydd phid phidd", real=True)
    Sc = sp.expand(S_chassis.subs({x.diff(t, 2): xdd, y.diff(t, 2): ydd, phi.diff(t, 2): phidd,
                                   phi.diff(t): phid}).subs({phi: phi_s}))
    return Derivation(
        S_chassis_world=Sc, S_generalized=S_total, dv=dv, domega=domega,
        symbols=dict(m_c=m_c, b_c=b_c, I_c=I_c, m_w=m_w, J=J, J_d=J_d, rho=rho, l=l, c=c,
                     tau_l=tau_l, tau_r=tau_r, v=v, omega=omega, k=k, qdd_r=qdd_r,
                     qdd_l=qdd_l, qd_r=qd_r, qd_l=qd_l, phi=phi_s, xdd=xdd, ydd=ydd,
                     phid=phid, phidd=phidd),
    )


def lumped(m_c, b_c, I_c, m_w, J_d, l):
    """The lumped parameters (m, b, i_z) of a chassis + two wheels, as the derivation uses
    them: m = m_c + 2 m_w; m b = m_c b_c (wheels on the axle); i_z about O'."""
    m = m_c + 2 * m_w
    return m, m_c * b_c / m, I_c + m_c * b_c**2 + 2 * m_w * (l / 2) ** 2 + 2 * J_d
