"""The reference models against closed-form results a robotics engineer would check by hand."""

import numpy as np
import pytest

from beaconbot.params import example_params
from beaconbot.reference import (
    full_jacobian,
    full_rhs,
    kinematic_rhs,
    kinetic_energy,
    paper_rhs,
    platform_rhs,
    simulate,
    simulate_kinematic,
    wheel_speeds,
)


@pytest.fixture
def p():
    return example_params()


def test_platform_reduces_exactly_to_paper_12(p):
    """With j_w = c_w = 0 the extended platform model IS (12), written out literally."""
    q = p.paper()
    rng = np.random.default_rng(0)
    s = rng.normal(size=(5, 50))
    tau = rng.normal(size=(2, 50))
    x, y, phi, v, om = s
    tl, tr = tau
    eq12 = np.stack([v * np.cos(phi), v * np.sin(phi), om,
                     -q.b * om**2 + (tl + tr) / (q.rho * q.m),
                     q.b * q.m * om * v / q.i_z + q.l / (2 * q.rho * q.i_z) * (tr - tl)])
    np.testing.assert_allclose(platform_rhs(0, s, tau, q), eq12, rtol=1e-14, atol=1e-14)
    # and the extension really changes something when the wheels have inertia
    assert not np.allclose(platform_rhs(0, s, tau, p), eq12)


def test_functions_vectorise_over_trailing_axes(p):
    rng = np.random.default_rng(1)
    s = rng.normal(size=(7, 4, 3))
    u = rng.normal(size=(2, 4, 3))
    batched = full_rhs(0, s, u, p)
    one = full_rhs(0, s[:, 2, 1], u[:, 2, 1], p)
    assert batched.shape == (7, 4, 3)
    np.testing.assert_allclose(batched[:, 2, 1], one, rtol=1e-15)
    assert kinematic_rhs(0, s[:3], u, p).shape == (3, 4, 3)


def test_steady_straight_speed_no_load(p):
    """v = rho U / (K i) with no load (no damping): (13) with I = 0 at steady state."""
    q = p.replace(c_w=0.0)
    U = 6.0
    r = simulate(q, lambda t: (U, U), 3.0)
    assert r.v[-1] == pytest.approx(q.rho * U / (q.k_e * q.gear), rel=1e-6)
    assert abs(r.omega[-1]) < 1e-9 and abs(r.y[-1]) < 1e-9
    assert np.all(np.abs(r.current[:, -1]) < 1e-5)


def test_mechanical_time_constant_of_straight_response(p):
    """With L -> 0 the straight-line response to a voltage step is first order with
    tau_m = m_eff R rho^2 / (2 (k i)^2 + 2 c R) ... here c = 0: tau_m = m_eff R rho^2 / (2 k^2 i^2).
    At t = tau_m the speed is 1 - 1/e of its final value."""
    q = p.replace(c_w=0.0, L=1e-7)
    tau_m = q.mass_eff * q.R * q.rho**2 / (2 * q.k_t * q.k_e * q.gear**2)
    U = 5.0
    r = simulate(q, lambda t: (U, U), 6 * tau_m, t_eval=np.array([tau_m, 6 * tau_m]))
    v_inf = q.rho * U / (q.k_e * q.gear)
    assert r.v[0] / v_inf == pytest.approx(1 - np.exp(-1), abs=2e-4)


def test_steady_turning_radius_for_unequal_voltages(p):
    """Constant unequal voltages, b = 0, no damping: at steady state no torque is needed,
    so each wheel runs at its no-load speed w_i = U_i / (k_e i) and the turning radius is
    (l/2)(U_r + U_l)/(U_r - U_l)."""
    q = p.replace(c_w=0.0, b=0.0)
    Ul, Ur = 4.0, 6.0
    r = simulate(q, lambda t: (Ul, Ur), 4.0)
    assert r.v[-1] / r.omega[-1] == pytest.approx(q.l / 2 * (Ur + Ul) / (Ur - Ul), rel=1e-6)
    wl, wr = wheel_speeds(r.v[-1], r.omega[-1], q)
    assert (wl, wr) == pytest.approx((Ul / (q.k_e * q.gear), Ur / (q.k_e * q.gear)), rel=1e-6)


def test_kinetic_energy_is_conserved_without_input_or_damping(p):
    q = p.replace(c_w=0.0)
    s0 = np.zeros(5)
    s0[3], s0[4] = 0.7, 2.5  # moving and turning, coasting with no torque
    from scipy.integrate import solve_ivp
    sol = solve_ivp(lambda t, s: platform_rhs(t, s, (0.0, 0.0), q), (0, 5), s0,
                    rtol=1e-11, atol=1e-12, t_eval=np.linspace(0, 5, 50))
    T = kinetic_energy(sol.y[3], sol.y[4], q)
    assert np.max(np.abs(T / T[0] - 1)) < 1e-8
    # b != 0 really couples v and omega: the motion is not a trivial circle
    assert np.ptp(sol.y[3]) > 1e-3


def test_corrected_paper_system_equals_full_model(p):
    """(15) with errata 1 and 2 applied, state tau = K I, is the same system as full_rhs."""
    q = p.replace(k_e=p.k_t)
    rng = np.random.default_rng(3)
    s = rng.normal(size=(7, 20))
    u = rng.normal(size=(2, 20)) * 5
    f = full_rhs(0, s, u, q)
    paper_state = np.vstack([s[:5], q.k_t * s[6], q.k_t * s[5]])   # tau_r, tau_l
    g = paper_rhs(0, paper_state, u, q)
    np.testing.assert_allclose(g[:5], f[:5], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g[5], q.k_t * f[6], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(g[6], q.k_t * f[5], rtol=1e-12, atol=1e-9)


def test_kinematic_integration_matches_closed_form_circle(p):
    t = np.linspace(0, 5, 5001)
    wl = np.full_like(t, 10.0)
    wr = np.full_like(t, 14.0)
    pose = simulate_kinematic(p, t, wl, wr)
    v, om = p.rho * 12.0, p.rho * 4.0 / p.l
    x_exact = v / om * np.sin(om * t)
    y_exact = v / om * (1 - np.cos(om * t))
    assert np.max(np.hypot(pose[0] - x_exact, pose[1] - y_exact)) < 1e-6


def test_analytic_jacobian_matches_finite_differences(p):
    rng = np.random.default_rng(5)
    for _ in range(5):
        s = rng.normal(size=7)
        u = rng.normal(size=2)
        J = full_jacobian(0, s, p)
        h = 1e-6
        fd = np.stack([(full_rhs(0, s + h * e, u, p) - full_rhs(0, s - h * e, u, p)) / (2 * h)
                       for e in np.eye(7)], axis=1)
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-4)
