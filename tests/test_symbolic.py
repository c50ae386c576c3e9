"""The sympy derivation from the acceleration energy against the implemented equations."""

import numpy as np
import pytest
import sympy as sp

from beaconbot.params import RobotParams
from beaconbot.reference import body_accelerations
from beaconbot.reference.symbolic import derive, lumped


@pytest.fixture(scope="module")
def d():
    return derive()


def _random_body(rng):
    return dict(m_c=rng.uniform(1, 4), b_c=rng.uniform(0, 0.1), I_c=rng.uniform(0.01, 0.05),
                m_w=rng.uniform(0.05, 0.3), J=rng.uniform(0, 1e-3), J_d=rng.uniform(0, 5e-4),
                rho=rng.uniform(0.02, 0.06), l=rng.uniform(0.15, 0.3), c=rng.uniform(0, 5e-3))


def test_derived_equations_equal_implementation_to_machine_precision(d):
    rng = np.random.default_rng(42)
    sym = d.symbols
    args = [sym[k] for k in ("m_c", "b_c", "I_c", "m_w", "J", "J_d", "rho", "l", "c",
                             "v", "omega", "tau_l", "tau_r")]
    f = sp.lambdify(args, [d.dv, d.domega], "numpy")
    for _ in range(20):
        body = _random_body(rng)
        v, om, tl, tr = rng.normal(size=4)
        m, b, i_z = lumped(body["m_c"], body["b_c"], body["I_c"], body["m_w"], body["J_d"],
                           body["l"])
        p = RobotParams(m=m, b=b, i_z=i_z, rho=body["rho"], l=body["l"], j_w=body["J"],
                        c_w=body["c"], R=1.0, L=1e-3, k_t=0.01, k_e=0.01, gear=10.0)
        got = body_accelerations(v, om, tl, tr, p)
        want = f(*[body[k] for k in ("m_c", "b_c", "I_c", "m_w", "J", "J_d", "rho", "l", "c")],
                 v, om, tl, tr)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_derivation_reduces_to_paper_12_without_wheel_inertia(d):
    s = d.symbols
    m, b, i_z = sp.symbols("m b i_z", positive=True)
    zero = {s["J"]: 0, s["c"]: 0, s["m_w"]: 0, s["J_d"]: 0}
    lump = {s["m_c"]: m, s["b_c"]: b, s["I_c"]: i_z - m * b**2}
    dv = sp.simplify(d.dv.subs(zero).subs(lump))
    dom = sp.simplify(d.domega.subs(zero).subs(lump))
    v, om, tl, tr, rho, l = s["v"], s["omega"], s["tau_l"], s["tau_r"], s["rho"], s["l"]
    assert sp.simplify(dv - (-b * om**2 + (tl + tr) / (rho * m))) == 0
    assert sp.simplify(dom - (b * m * om * v / i_z + l / (2 * rho * i_z) * (tr - tl))) == 0


def test_chassis_acceleration_energy_is_papers_first_expression(d):
    """The paper's S before substituting (7) is right (errata 5 is about the second one)."""
    s = d.symbols
    xdd, ydd, phid, phidd, phi = s["xdd"], s["ydd"], s["phid"], s["phidd"], s["phi"]
    m, b, I_c = s["m_c"], s["b_c"], s["I_c"]
    i_z = I_c + m * b**2   # errata 6: the inertia in S is about O'
    paper = (sp.Rational(1, 2) * ((phid**4 + phidd**2) * i_z + m * (xdd**2 + ydd**2))
             + b * m * (xdd * (phidd * sp.sin(phi) + phid**2 * sp.cos(phi))
                        + ydd * (phid**2 * sp.sin(phi) - phidd * sp.cos(phi))))
    assert sp.simplify(d.S_chassis_world - paper) == 0
    # and the split of i_z between I_xx and I_yy (the free k) does not enter S
    assert s["k"] not in d.S_chassis_world.free_symbols
