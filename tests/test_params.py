"""Bad parameters fail loudly, naming the parameter; nothing is clipped."""

import math

import pytest

from beaconbot.params import ParameterError, RobotParams, example_params


@pytest.mark.parametrize("name,value", [
    ("m", 0.0), ("m", -1.0), ("rho", 0.0), ("rho", -0.04), ("l", 0.0), ("l", -0.2),
    ("R", 0.0), ("R", -4.0), ("m", math.nan), ("rho", math.inf), ("L", -1e-3),
    ("j_w", -1e-4), ("c_w", math.nan), ("gear", 0.0), ("k_t", -0.01), ("b", -0.01),
])
def test_bad_parameter_is_rejected_by_name(name, value):
    with pytest.raises(ParameterError) as err:
        example_params().replace(**{name: value})
    assert err.value.name == name
    assert name in err.value.line()


def test_non_number_rejected():
    with pytest.raises(ParameterError, match="R"):
        example_params().replace(R="4")


def test_inertia_about_axle_must_contain_parallel_axis_share():
    # errata 6: i_z is about O', so it can never be below m b^2
    p = example_params()
    with pytest.raises(ParameterError, match="i_z"):
        p.replace(i_z=0.9 * p.m * p.b**2)


def test_paper_assumptions_drop_wheel_inertia_and_damping():
    p = example_params().paper()
    assert p.j_w == 0 and p.c_w == 0
    assert p.mass_eff == p.m and p.inertia_eff == p.i_z


def test_valid_parameters_are_kept_exactly():
    p = RobotParams(m=3.0, b=0.0, i_z=0.05, rho=0.03, l=0.2, R=2.0, L=0.0, k_t=0.02,
                    k_e=0.02, gear=20.0)
    assert (p.m, p.b, p.L) == (3.0, 0.0, 0.0)
