"""The validation suite: case files, traction flag, energy balance, verdict and exit codes."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from beaconbot import sim
from beaconbot.commands import validate as command
from beaconbot.errors import BeaconbotError
from beaconbot.studies import validate

ROOT = Path(__file__).resolve().parent.parent
SMALL = ROOT / "tests" / "data" / "small_robot.xml"

SHORT = """
duration = 1.5
sample_dt = 0.002
[tolerance]
position_frac = {pos}
heading_deg = 1.0
v_frac = 0.01
omega_frac = 0.01
current_frac = 0.05
energy_residual_frac = 0.02
[[case]]
name = "short_turn"
profile = "ramp"
left = 4.0
right = 8.0
ramp = 0.5
"""


def _run_command(argv) -> int:
    parser = argparse.ArgumentParser()
    command.add_parser(parser.add_subparsers())
    return command.run(parser.parse_args(["validate", *argv]))


def test_shipped_cases_load():
    suite = validate.load_cases()
    names = [c.name for c in suite.cases]
    assert len(names) == len(set(names)) >= 8
    assert {"straight", "turn", "spin", "chirp"} <= set(names)
    assert sum(c.expect == "slip" for c in suite.cases) >= 1
    for c in suite.cases:
        u = c.voltage()
        assert np.asarray(u(0.3)).shape == (2,)
        assert 8.0 <= c.duration <= 10.0
        if c.expect == "no-slip":                     # ramped from rest
            assert np.allclose(u(0.0), 0.0)


@pytest.mark.parametrize("text,key", [
    ('duration = 8\n[[case]]\nname = "a"\nprofile = "ramp"\nleft = 1\nright = 1\nwobble = 2\n',
     "wobble"),
    ('[[case]]\nname = "a"\nprofile = "zigzag"\n', "profile"),
    ('[[case]]\nname = "a"\nprofile = "sine"\nmean = 1\namp = [1, 1]\nfreq = 1\n', "mean"),
    ('[tolerance]\nheading_deg = -1\n[[case]]\nname = "a"\nprofile = "ramp"\nleft = 1\nright = 1\n',
     "heading_deg"),
    ('[[case]]\nname = "a"\nprofile = "ramp"\nleft = 1\nright = 1\nexpect = "maybe"\n', "expect"),
])
def test_bad_case_files_name_the_key(tmp_path, text, key):
    f = tmp_path / "cases.toml"
    f.write_text(text)
    with pytest.raises(validate.CaseError) as err:
        validate.load_cases(f)
    assert isinstance(err.value, BeaconbotError)
    assert key in err.value.line() and str(f) in err.value.line()


def test_missing_case_file(tmp_path):
    with pytest.raises(validate.CaseError, match="not found"):
        validate.load_cases(tmp_path / "none.toml")


def test_traction_budget_at_rest_is_the_static_load_split():
    model = sim.load_model()
    p, s = sim.extract_params(model), sim.extract_support(model)
    z = np.zeros(3)
    tr = validate.traction_budget(z, z, np.zeros((2, 3)), p, s)
    n_wheels = p.m * s.g * (1 - p.b / -s.caster_x)     # moments about the caster
    assert np.allclose(tr.normal.sum(axis=0), n_wheels)
    assert np.allclose(tr.use, 0.0) and not tr.exceeded
    # steady turn: lateral force = m v omega (centripetal), shifted to the outer wheel
    # (torques chosen so that (12) gives v' = omega' = 0)
    v, w = 0.5, 2.0
    t_sum = p.rho * (p.m * p.b * w**2 + 2 * p.c_w * v / p.rho**2)
    t_diff = 2 * p.rho / p.l * (-p.m * p.b * w * v + p.c_w * p.l**2 * w / (2 * p.rho**2))
    tau = np.array([[(t_sum - t_diff) / 2], [(t_sum + t_diff) / 2]])
    tr = validate.traction_budget(np.array([v]), np.array([w]), tau / (p.gear * p.k_t), p, s)
    assert tr.force_lat.sum() == pytest.approx(p.m * v * w)
    assert tr.force_long.sum() == pytest.approx(p.m * p.b * w**2)   # the com's centripetal pull
    assert tr.normal[1, 0] > tr.normal[0, 0]


def test_a_voltage_step_is_flagged_outside_the_no_slip_model():
    model = sim.load_model()
    p, s = sim.extract_params(model), sim.extract_support(model)
    step = validate.Case(name="step", description="", profile="ramp",
                         params=dict(left=12.0, right=12.0, ramp=0.0), duration=1.0,
                         expect="slip", tolerance=validate.Tolerance(),
                         tolerance_kinematic=validate.Tolerance())
    r = validate.run_case(step, model, p, s, sample_dt=0.002)
    assert r.metrics["traction"]["exceeded"] and r.metrics["traction"]["max_use"] > 2
    assert r.metrics["traction"]["first_exceeded"] < 0.05
    # MuJoCo agrees: the tyres slide and the wheels spin faster than the ground moves
    assert r.metrics["traction"]["mujoco_time_sliding"] > 0
    assert r.metrics["slip"]["longitudinal_max"] > 0.1
    assert r.passed                                   # expected to slip, and it does
    assert r.verdict == "reported"                    # its errors are shown, not checked
    # the same profile claimed to be within the no-slip model fails on the flag
    r2 = validate.run_case(step.__class__(**{**step.__dict__, "expect": "no-slip"}),
                           model, p, s, sample_dt=0.002)
    assert not r2.passed and any("traction budget exceeded" in m for m in r2.misses)
    assert r2.verdict == "FAIL"


def test_extended_model_matches_mujoco_on_the_small_robot():
    """The pipeline carries over to a different robot: parameters, references, tolerances."""
    model = sim.load_model(SMALL)
    p, s = sim.extract_params(model), sim.extract_support(model)
    case = validate.Case(name="small", description="", profile="sine",
                         params=dict(mean=[3.0, 3.0], amp=[-1.5, 1.5], freq=0.5,
                                     phase=[0.0, 0.0], ramp=0.5), duration=2.0,
                         expect="no-slip", tolerance=validate.Tolerance(
                             position_frac=0.005, heading_deg=1.0, v_frac=0.01, omega_frac=0.01,
                             energy_residual_frac=0.02),
                         tolerance_kinematic=validate.Tolerance(position_frac=0.005))
    r = validate.run_case(case, model, p, s, sample_dt=0.002)
    assert r.passed, r.misses
    # without wheel inertia the small robot's reference is clearly worse
    e = r.metrics["errors"]
    assert e["paper"]["position_max"] > 3 * e["extended"]["position_max"]
    en = r.metrics["energy"]
    assert abs(en["electrical_residual_frac"]) < 1e-3
    assert en["joule"] > 0 and en["kinetic"] > 0 and en["contact"] >= -1e-6


def test_command_passes_then_fails_on_an_impossible_tolerance(tmp_path):
    ok = tmp_path / "ok.toml"
    ok.write_text(SHORT.format(pos=0.005))
    out = tmp_path / "ok"
    assert _run_command(["--cases", str(ok), "--out", str(out), "--no-plots"]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["passed"] and data["cases"][0]["name"] == "short_turn"
    assert (out / "report.md").read_text().count("short_turn") >= 2

    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.format(pos=1e-9))
    out = tmp_path / "bad"
    assert _run_command(["--cases", str(bad), "--out", str(out), "--no-plots"]) == 1
    data = json.loads((out / "results.json").read_text())
    assert not data["passed"]
    assert any("position_frac" in m for m in data["cases"][0]["misses"])
    assert "FAIL" in (out / "report.md").read_text()


def test_command_bad_input_is_a_project_error(tmp_path):
    with pytest.raises(BeaconbotError):
        _run_command(["--cases", str(tmp_path / "missing.toml"), "--out", str(tmp_path)])
    ok = tmp_path / "ok.toml"
    ok.write_text(SHORT.format(pos=0.005))
    with pytest.raises(sim.ModelError):
        _run_command(["--cases", str(ok), "--model", str(tmp_path / "no.xml"),
                      "--out", str(tmp_path)])
    with pytest.raises(validate.CaseError, match="unknown case"):
        _run_command(["--cases", str(ok), "--case", "nope", "--out", str(tmp_path)])


def test_plots_are_legible(tmp_path):
    """The case plots are at least 1200 px wide (the report shows them at full width)."""
    from PIL import Image
    ok = tmp_path / "ok.toml"
    ok.write_text(SHORT.format(pos=0.005))
    out = tmp_path / "ok"
    assert _run_command(["--cases", str(ok), "--out", str(out)]) == 0
    width, height = Image.open(out / "case_short_turn.png").size
    assert width >= 1200 and height >= 400
    data = json.loads((out / "results.json").read_text())
    assert data["cases"][0]["verdict"] == "pass"
