"""One test per item of docs/errata.md: each misprint of the paper confirmed or refuted."""

import numpy as np
import pytest
import sympy as sp

from beaconbot.onboard.guidance import (
    gate_circle_centre,
    gate_direction_vector,
    psi_through_gate,
)
from beaconbot.params import example_params
from beaconbot.reference import body_accelerations, paper_rhs, wheel_speeds
from beaconbot.reference.symbolic import derive


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _power_mismatch(p, errata, rng):
    """Electrical power converted by the back-EMF minus mechanical power (rate of kinetic
    energy + damping) at a random state. Zero for a physically consistent model."""
    s = rng.normal(size=7)
    s[5:] *= 0.01      # shaft torques of a few 10 mN m
    u = rng.normal(size=2) * 6
    f = paper_rhs(0, s, u, p, errata=errata)
    v, om, dv, dom = s[3], s[4], f[3], f[4]
    tau_r, tau_l = s[5], s[6]
    i_r, i_l = tau_r / p.k_t, tau_l / p.k_t
    w_l, w_r = wheel_speeds(v, om, p)      # the true wheel rates
    p_emf = p.k_e * p.gear * (w_l * i_l + w_r * i_r)
    p_mech = p.mass_eff * v * dv + p.inertia_eff * om * dom
    return abs(p_emf - p_mech) / max(abs(p_emf), 1e-12)


def test_errata_1_gear_on_torque_side():
    """Confirmed: only with the wheel torque i*K_M*I does the power the back-EMF takes out of
    the circuit equal the mechanical power at the wheels (a lossless gearbox)."""
    p = example_params().paper().replace(k_e=0.012, k_t=0.012)
    rng = np.random.default_rng(0)
    assert max(_power_mismatch(p, (1, 2), rng) for _ in range(20)) < 1e-9
    # without erratum 1 the wheels get 1/gear of the power the motor converts
    for _ in range(20):
        assert _power_mismatch(p, (2,), rng) == pytest.approx(1 - 1 / p.gear, rel=1e-9)


@pytest.mark.parametrize("rho", [0.03, 0.06])
def test_errata_2_missing_one_over_rho(rho):
    """Confirmed: without /rho the no-load steady speed (where the back-EMF equals U) is
    U/(K_w i) whatever the wheel radius -- a bigger wheel would not go faster, because
    (v -+ omega l/2) is a speed in m/s, not a wheel rate in rad/s. With /rho it is
    rho U/(K_w i). Steady state: tau = 0, so K_w i w_wheel = U."""
    from scipy.optimize import brentq
    p = example_params().paper().replace(rho=rho)
    U = 6.0
    for errata, want in (((1,), U / (p.k_e * p.gear)), ((1, 2), rho * U / (p.k_e * p.gear))):
        # torque-free straight motion: the tau' equation alone fixes v
        v = brentq(lambda v: paper_rhs(0, [0, 0, 0, v, 0, 0, 0], (U, U), p, errata=errata)[5],
                   0.0, 100.0, xtol=1e-14)
        assert v == pytest.approx(want, rel=1e-9)


def test_errata_3_gate_vector_second_term_multiplies_r_b():
    """Confirmed: from (38), u = 4 (r_A^2 - r_B^2) r_O needs r_B in the second term."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        r_o = gate_circle_centre(a, b)
        c = 0.5 * (a + b)
        # the circle passes through O' and C, and meets AB at C at a right angle:
        assert np.hypot(*r_o) == pytest.approx(np.hypot(*(r_o - c)), rel=1e-9)
        assert abs(_cross(r_o - c, a - b)) < 1e-9 * (1 + np.hypot(*r_o))
        u = gate_direction_vector(a, b)
        np.testing.assert_allclose(u, 4 * (a @ a - b @ b) * r_o, rtol=1e-9, atol=1e-9)
        s = a + b
        printed = (s @ (a - 3 * b)) * a + (s @ (3 * a - b)) * a
        # the printed vector is parallel to r_A, which is the centre only by accident
        assert abs(_cross(printed, r_o)) > 1e-6 * np.hypot(*printed) * np.hypot(*r_o)


def test_errata_3_degenerate_and_singular_gates_do_not_break():
    # |r_A| = |r_B|: drive straight at the midpoint, as the paper's limit says
    assert psi_through_gate([2.0, 1.0], [2.0, -1.0]) == pytest.approx(0.0)
    assert psi_through_gate([1.0, 2.0], [2.0, 1.0]) == pytest.approx(np.arctan2(1.5, 1.5))
    # gate beside / behind the robot: finite, turning towards it
    psi = psi_through_gate([-1.0, 2.0], [1.0, 2.0])     # gate to the left, AB along x
    assert np.isfinite(psi) and psi > 0
    psi = psi_through_gate([-2.0, 0.5], [-2.0, -0.3])   # behind
    assert np.isfinite(psi) and abs(psi) > np.pi / 2


def test_errata_4_camera_is_behind_the_axle_on_the_axis():
    """Confirmed: alpha = atan(y'/(x'+d)) and z = d sin(alpha) = -x' sin + y' cos hold for a
    camera at (x', y') = (-d, 0), not at (0, -d) as the text says."""
    d = 0.15
    rng = np.random.default_rng(2)
    beacons = rng.uniform([0.5, -2], [4, 2], size=(100, 2))
    for cam, should_hold in (((-d, 0.0), True), ((0.0, -d), False)):
        rel = beacons - np.array(cam)
        alpha = np.arctan2(rel[:, 1], rel[:, 0])           # true bearing from the camera
        lhs = d * np.sin(alpha)
        rhs = -beacons[:, 0] * np.sin(alpha) + beacons[:, 1] * np.cos(alpha)
        assert np.allclose(lhs, rhs, atol=1e-12) == should_hold
        assert np.allclose(alpha, np.arctan(beacons[:, 1] / (beacons[:, 0] + d))) == should_hold


def test_errata_5_second_acceleration_energy_lost_bm():
    """Confirmed: the paper's S after substituting (7) lacks b*m on its last two terms.
    What matters for Appell's equations is the q''-dependence: the derived S minus the
    paper's expression must be free of q_r'', q_l''. It is only when b*m is put back."""
    d = derive()
    s = d.symbols
    zero = {s["J"]: 0, s["c"]: 0, s["m_w"]: 0, s["J_d"]: 0}
    S = d.S_generalized.subs(zero)
    m, b, I_c, rho, l = s["m_c"], s["b_c"], s["I_c"], s["rho"], s["l"]
    qr, ql, qdr, qdl = s["qdd_r"], s["qdd_l"], s["qd_r"], s["qd_l"]
    i_z = I_c + m * b**2
    phid = rho / l * (qdr - qdl)
    phidd = rho / l * (qr - ql)

    def paper_S(factor):
        return (sp.Rational(1, 2) * ((phid**4 + phidd**2) * i_z + m * rho**2 / 4 * (qr + ql)**2)
                + factor * (rho / 2 * phid**2 * (qr + ql) - rho / 2 * phid * phidd * (qdr + qdl)))

    def depends_on_qdd(expr):
        e = sp.expand(expr)
        return sp.simplify(sp.diff(e, qr)) != 0 or sp.simplify(sp.diff(e, ql)) != 0

    assert depends_on_qdd(S - paper_S(1))            # as printed: wrong equations
    assert not depends_on_qdd(S - paper_S(b * m))    # with b m: the same equations


def test_errata_6_inertia_is_about_the_axle_midpoint():
    """Confirmed: (12) holds with i_z about O' (I_c + m b^2). Using the centre-of-mass
    inertia instead gives a different omega' whenever b != 0."""
    d = derive()
    s = d.symbols
    zero = {s["J"]: 0, s["c"]: 0, s["m_w"]: 0, s["J_d"]: 0}
    vals = {s["m_c"]: 2.5, s["b_c"]: 0.05, s["I_c"]: 0.03, s["rho"]: 0.04, s["l"]: 0.22,
            s["v"]: 0.8, s["omega"]: 1.3, s["tau_l"]: 0.1, s["tau_r"]: 0.3}
    want = float(d.domega.subs(zero).subs(vals))
    p = example_params().paper()
    about_o = p.replace(m=2.5, b=0.05, i_z=0.03 + 2.5 * 0.05**2, rho=0.04, l=0.22)
    _, got = body_accelerations(0.8, 1.3, 0.1, 0.3, about_o)
    assert got == pytest.approx(want, rel=1e-12)
    about_com = about_o.replace(i_z=0.03 + 1e-12)
    _, wrong = body_accelerations(0.8, 1.3, 0.1, 0.3, about_com)
    assert abs(wrong - want) > 1e-3 * abs(want)
