"""The MJCF robot and beaconbot.sim: compiles, steps cleanly, names, parameter extraction."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from beaconbot import sim
from beaconbot.errors import BeaconbotError

ROOT = Path(__file__).resolve().parent.parent
SMALL = ROOT / "tests" / "data" / "small_robot.xml"
SCENES = sorted((ROOT / "models").glob("scene*.xml"))


@pytest.mark.parametrize("path", SCENES + [SMALL], ids=lambda p: p.name)
def test_scene_steps_with_random_ctrl_without_warnings(path):
    """Menagerie-style smoke test: random voltages inside ctrlrange, no data.warning."""
    model = sim.load_model(path)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for k in range(3000):
        if k % 50 == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.act))
    # the robot stays on the floor: the axle midpoint at about wheel height
    robot = sim.Robot(model, data)
    o, _, _ = robot.axle()
    assert abs(o[2] - sim.extract_params(model).rho) < 2e-3


def test_required_names_and_dcmotors():
    model = sim.load_model()
    ids = sim.check_model(model)
    assert model.jnt_type[model.body_jntadr[ids.chassis]] == mujoco.mjtJoint.mjJNT_FREE
    for a in ids.motors:
        assert model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_DCMOTOR
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_DCMOTOR
        assert model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_DCMOTOR
        assert tuple(model.actuator_ctrlrange[a]) == (-12.0, 12.0)
        assert model.actuator_armature[a] == 0.0       # rotor inertia sits on the joint
    # caster: frictionless (condim 1) and wins the contact parameters (priority)
    caster = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "caster")
    assert model.geom_condim[caster] == 1 and model.geom_priority[caster] > 0
    for name in ("left_tyre", "right_tyre"):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_shipped_parameters_are_a_plausible_competition_robot():
    p = sim.extract_params(sim.load_model())
    assert 2.0 <= p.m <= 4.0
    assert p.b > 0                                    # centre of mass behind the axle
    assert 1.0 <= p.no_load_speed <= 1.5              # m/s at 12 V
    assert p.i_z >= p.m * p.b**2
    # the reflected rotor dominates the wheel's own spin inertia
    model = sim.load_model()
    dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "left_wheel")]
    assert p.j_w > model.dof_armature[dof] > 0


def test_extraction_on_a_differently_sized_model():
    """Every number from tests/data/small_robot.xml, computed here by hand."""
    p = sim.extract_params(sim.load_model(SMALL))
    m_ch, m_bat, m_w = 0.5, 0.2, 0.03
    m = m_ch + m_bat + 2 * m_w
    com_x = (m_ch * -0.03 + m_bat * -0.05 + 2 * m_w * 0.001) / m
    i_bat = m_bat / 12 * (0.04**2 + 0.06**2)          # box 4 x 6 cm about the vertical
    i_z = (2e-3 + m_ch * 0.03**2                     # rotated inertial: its 2e-3 axis is z
           + i_bat + m_bat * 0.05**2
           + 2 * (5e-6 + m_w * (0.001**2 + 0.07**2)))
    assert p.m == pytest.approx(m, rel=1e-12)
    assert p.b == pytest.approx(-com_x, rel=1e-9)
    assert p.i_z == pytest.approx(i_z, rel=1e-9)
    assert p.rho == pytest.approx(0.025)
    assert p.l == pytest.approx(0.14)
    # spin inertia + offset-com parallel axis + motor-side armature * gear^2
    assert p.j_w == pytest.approx(9e-6 + m_w * 0.001**2 + 4e-8 * 50**2, rel=1e-9)
    assert p.c_w == pytest.approx(2e-4)
    assert (p.R, p.L, p.k_t, p.k_e, p.gear, p.u_max) == pytest.approx(
        (8.0, 5e-4, 0.006, 0.006, 50.0, 6.0))
    s = sim.extract_support(sim.load_model(SMALL))
    assert s.mu == pytest.approx(0.8)                 # the priority tyre's, not the floor's 0.5
    assert s.caster_x == pytest.approx(-0.09)
    assert s.h == pytest.approx(0.025 + (m_ch * 0.01) / m, rel=1e-9)


def test_the_mjcf_is_the_single_source_of_truth():
    """Edit the model (through MjSpec): the extracted parameters follow."""
    spec = mujoco.MjSpec.from_file(str(sim.DEFAULT_SCENE))
    base = sim.extract_params(spec.compile())
    spec.body("chassis").mass = spec.body("chassis").mass + 1.0
    for side in ("left", "right"):
        spec.joint(f"{side}_wheel").armature = 2 * spec.joint(f"{side}_wheel").armature
    p = sim.extract_params(spec.compile())
    assert p.m == pytest.approx(base.m + 1.0)
    arm = spec.joint("left_wheel").armature / 2
    assert p.j_w == pytest.approx(base.j_w + arm)


def test_accessors_forward_turn_and_pose():
    model = sim.load_model()
    robot = sim.Robot(model)
    mujoco.mj_forward(model, robot.data)
    assert robot.pose() == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    # the camera sits on the axis behind the axle and looks forward along +X'
    pos, rot = robot.camera_pose()
    o, ex, ey = robot.axle()
    assert (pos - o) @ ex < -0.05 and abs((pos - o) @ ey) < 1e-12
    assert -rot[:, 2] @ ex == pytest.approx(1.0, abs=1e-12)
    # positive voltage on both motors drives forward (+x)
    for _ in range(500):
        robot.set_voltage(6.0, 6.0)
        mujoco.mj_step(model, robot.data)
    x, y, phi = robot.pose()
    v, omega, v_lat = robot.body_velocity()
    w = robot.wheel_speeds()
    i = robot.currents()
    assert x > 0.05 and abs(y) < 1e-6 and abs(phi) < 1e-6
    assert v > 0 and abs(omega) < 1e-6 and abs(v_lat) < 1e-6
    p = sim.extract_params(model)
    assert v == pytest.approx(p.rho * w.mean(), rel=2e-3)      # rolling
    assert np.all(i > 0) and np.all(robot.voltages() == 6.0)
    # more voltage on the right wheel turns left (counter-clockwise)
    robot.set_pose(1.0, -2.0, 0.5)
    assert robot.pose() == pytest.approx([1.0, -2.0, 0.5], abs=1e-9)
    for _ in range(500):
        robot.set_voltage(2.0, 6.0)
        mujoco.mj_step(model, robot.data)
    assert robot.body_velocity()[1] > 0.5


def test_rollout_records_consistent_state():
    model = sim.load_model(SMALL)
    tr = sim.rollout(model, lambda t: (3.0 * min(t / 0.3, 1), 3.0 * min(t / 0.3, 1)), 0.5,
                    sample_dt=0.002)
    assert tr.t.shape == (251,) and tr.t[-1] == pytest.approx(0.5)
    assert tr.pose.shape == (3, 251) and tr.current.shape == (2, 251)
    assert np.all(np.diff(tr.pose[0]) >= -1e-6)      # settling pitch aside, forward
    assert np.nanmax(tr.friction_use) < 1
    with pytest.raises(ValueError):
        sim.rollout(model, lambda t: (0, 0), 0.1, sample_dt=0.0015)


def _xml_without(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize("old,new,needle", [
    ('<camera name="camera"', '<camera name="other"', "camera"),
    ('<body name="left_wheel"', '<body name="wheel_l"', "left_wheel"),
    ('<dcmotor name="left_motor" joint="left_wheel" resistance="8" motorconst="0.006"\n'
     '             inductance="0.0005 0" gear="50" armature="4e-8" ctrlrange="-6 6"/>',
     '<motor name="left_motor" joint="left_wheel" gear="50" ctrlrange="-6 6"/>', "dcmotor"),
])
def test_bad_models_raise_one_line_errors(old, new, needle):
    xml = _xml_without(SMALL.read_text(), old, new)
    with pytest.raises(sim.ModelError) as err:
        sim.load_model_from_string(xml, source="broken.xml")
    assert isinstance(err.value, BeaconbotError)
    line = err.value.line()
    assert "\n" not in line and needle in line and "broken.xml" in line


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(sim.ModelError, match="file not found"):
        sim.load_model(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='sphere'/></worldbody>")
    with pytest.raises(sim.ModelError, match="does not compile") as err:
        sim.load_model(bad)
    assert "\n" not in err.value.line()


def test_asymmetric_robot_is_rejected():
    xml = SMALL.read_text().replace('<body name="right_wheel" pos="0 -0.07 0">',
                                    '<body name="right_wheel" pos="0 -0.08 0">', 1)
    xml = xml.replace('<geom name="right_tyre" class="tyre" size="0.025"',
                      '<geom name="right_tyre" class="tyre" size="0.03"')
    model = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(sim.ModelError, match="wheel radius"):
        sim.extract_params(model)


def test_tyre_friction_use_reads_the_contact_forces_mujoco_gives():
    """With the shipped elliptic cones the tyres' friction use is read off efc_force; it
    equals, bit for bit, what mj_contactForce gives for each contact, while driving,
    turning hard and with one wheel lifted off the floor (NaN there)."""
    model = sim.load_model()
    robot = sim.Robot(model)
    robot.set_pose(0.0, 0.0, 0.0)
    seen, lifted = 0, False
    rng = np.random.default_rng(5)
    for k in range(600):
        robot.set_voltage(*rng.uniform(-12, 12, 2))
        if k == 550:                              # lift the robot: no tyre on the floor
            robot.data.qpos[2] += 0.05
        mujoco.mj_step(model, robot.data)
        if k % 7:
            continue
        fast = robot.tyre_friction_use()
        robot._elliptic = False                   # mj_contactForce, contact by contact
        slow = robot.tyre_friction_use()
        robot._elliptic = True
        assert np.array_equal(np.array(fast), np.array(slow), equal_nan=True), k
        seen += np.isfinite(fast).sum()
        lifted |= bool(np.isnan(fast).all())
    assert seen > 100 and lifted


def test_unsound_rows_is_instability_of_row_by_row():
    """The batch engine's screen (`Robot.unsound_rows`) marks exactly the rows where
    `instability_of` finds a warning or a non-finite state."""
    model = sim.load_model()
    robot = sim.Robot(model)
    rng = np.random.default_rng(2)
    n, nw = 64, len(robot.data.warning.number)
    warnings = (rng.random((n, nw)) < 0.02).astype(int) * rng.integers(1, 5, (n, nw))
    qpos = rng.normal(size=(n, model.nq))
    qvel = rng.normal(size=(n, model.nv))
    qpos[rng.random((n, model.nq)) < 0.05] = np.nan
    qvel[rng.random((n, model.nv)) < 0.05] = np.inf
    rows = robot.unsound_rows(warnings, qpos, qvel)
    each = [robot.instability_of(warnings[e].tolist(), qpos[e], qvel[e]) is not None
            for e in range(n)]
    assert rows.tolist() == each and 0 < rows.sum() < n
