"""Bad input, faults, determinism and interruption (issue 9; table in docs/robustness.md).

Every bad input exits with status 2 and one line on stderr, no traceback, and writes no
output. Every fault is injected from the scenario's [faults] table (or [camera]); the run
reports it in summary.json and, where the task cannot be finished, says why."""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from beaconbot.cli import main
from beaconbot.config.load import parse_scenario
from beaconbot.io.outputs import write_episode
from beaconbot.episode.loop import run_episode

ROOT = Path(__file__).resolve().parents[1]
GATES = (ROOT / "scenarios" / "gates.toml").read_text()


def _sub(old: str, new: str, text: str = GATES) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def _faults(body: str, text: str = GATES) -> str:
    return text + "\n[faults]\n" + body + "\n"


# ----------------------------------------------------------------------- bad scenarios
BAD_SCENARIOS = {
    "syntax error": ("name = \n" + GATES.split("\n", 2)[2], "syntax"),
    "unclosed table header": (GATES + "\n[camera\n", "syntax"),
    "duplicate key": (_sub("seed = 1", "seed = 1\nseed = 2"), "syntax"),
    "unknown top-level key": (_sub("seed = 1", "seed = 1\ncolour = 1"), "colour"),
    "unknown task": (_sub('task = "gates"', 'task = "dance"'), "task"),
    "duration zero": (_sub("duration = 60.0", "duration = 0.0"), "duration"),
    "duration negative": (_sub("duration = 60.0", "duration = -5.0"), "duration"),
    "duration inf": (_sub("duration = 60.0", "duration = inf"), "duration"),
    "duration as string": (_sub("duration = 60.0", 'duration = "60"'), "duration"),
    "seed negative": (_sub("seed = 1", "seed = -1"), "seed"),
    "camera rate zero": (_sub("rate_hz = 5.0", "rate_hz = 0.0"), "camera.rate_hz"),
    "camera noise negative": (_sub("noise_deg = 0.5", "noise_deg = -1.0"), "camera.noise_deg"),
    "fov over 360": (_sub("fov_deg = 90.0", "fov_deg = 400.0"), "camera.fov_deg"),
    "camera mode unknown": (_sub('mode = "geometric"', 'mode = "lidar"'), "camera.mode"),
    "every frame dropped": (_sub("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 1.0"),
                            "camera.dropout_probability"),
    "outlier probability > 1": (_sub("fov_deg = 90.0", "fov_deg = 90.0\noutlier_probability = 2"),
                                "camera.outlier_probability"),
    "start is not 3 numbers": (_sub("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0]"), "robot.start"),
    "beacon far away": (_sub("pos = [2.0, 0.3]", "pos = [2000.0, 0.3]"), "beacons[0].pos"),
    "beacons overlap": (_sub("pos = [2.4, 3.6]", "pos = [2.2, 1.95]"), "beacons[3].pos"),
    "beacon on the start": (_sub("pos = [2.0, 0.3]", "pos = [0.1, 0.0]"), "beacons[0].pos"),
    "stage index out of range": (_sub("beacons = [4, 5]", "beacons = [4, 6]"), "stages[3].beacons[1]"),
    "stage with three beacons": (_sub("beacons = [4, 5]", "beacons = [3, 4, 5]"), "stages[3].beacons"),
    "gate narrower than the robot": (_sub("pos = [3.0, 1.9]", "pos = [2.45, 1.9]"), "stages[1].beacons"),
    "gate wider than the field": (_sub("pos = [3.0, 1.9]", "pos = [24.0, 1.9]"), "stages[1].beacons"),
    "gates task without stages": (GATES.split("[[stages]]")[0], "stages"),
    "no beacons": (GATES.split("[[beacons]]")[0], "beacons"),
    "control rate not a multiple of the timestep": (GATES + "\n[control]\nrate_hz = 300.0\n",
                                                    "control.rate_hz"),
    "unknown driving filter": (GATES + '\n[control]\nfilter = "kalman9"\n', "control.filter"),
    "unknown [faults] key": (_faults("earthquake = true"), "faults.earthquake"),
    "beacon_off index out of range": (_faults("beacon_off = [{beacon = 9, t = 1.0}]"),
                                      "faults.beacon_off[0].beacon"),
    "beacon_off after the end": (_faults("beacon_off = [{beacon = 0, t = 99.0}]"),
                                 "faults.beacon_off[0].t"),
    "drop burst without duration": (_faults("drop_bursts = [{t = 1.0}]"),
                                    "faults.drop_bursts[0].duration"),
    "slip patch inverted": (_faults("slip_patches = [{min = [1, 1], max = [0, 2], friction = 0.1}]"),
                            "faults.slip_patches[0].max"),
    "slip patch zero friction": (_faults("slip_patches = [{min = [0, 0], max = [1, 1], friction = 0}]"),
                                 "faults.slip_patches[0].friction"),
    "saturation negative voltage": (_faults("saturation = {u_max = -3.0}"),
                                    "faults.saturation.u_max"),
    "stuck wheel unknown": (_faults('stuck_wheel = {wheel = "middle", t = 1.0}'),
                            "faults.stuck_wheel.wheel"),
}


def _assert_one_clean_line(rc, err, out: Path):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("beaconbot: error: ")
    assert "Traceback" not in err
    # nothing half-written: the output folder was never filled
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("name", sorted(BAD_SCENARIOS))
def test_bad_scenario_exits_2_with_one_line(name, tmp_path, capsys):
    text, key = BAD_SCENARIOS[name]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    rc = main(["run", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    _assert_one_clean_line(rc, err, out)
    assert f"bad.toml: {key}: " in err, err


def test_error_gives_the_line_of_the_key():
    text, _ = BAD_SCENARIOS["camera rate zero"]
    with pytest.raises(Exception) as ei:
        parse_scenario(text, "g.toml")
    n = next(i for i, l in enumerate(text.splitlines(), 1) if "rate_hz = 0.0" in l)
    assert ei.value.lineno == n and ei.value.line().endswith(f"(line {n})")


# -------------------------------------------------------------------------- bad models
def _model_copy(tmp_path, old: str | None, new: str = "") -> Path:
    d = tmp_path / "models"
    shutil.copytree(ROOT / "models", d, ignore=shutil.ignore_patterns("*.png", "*.py", "*.md"))
    if old is not None:
        xml = (d / "beaconbot.xml").read_text()
        assert old in xml, old
        (d / "beaconbot.xml").write_text(xml.replace(old, new, 1))
    return d / "scene.xml"


BAD_MODELS = {
    "camera name missing": ('<camera name="camera"', '<camera name="eye"', "camera"),
    "actuator not a dcmotor": ('<dcmotor name="left_motor" class="motor" joint="left_wheel"/>',
                               '<motor name="left_motor" joint="left_wheel" gear="30"/>',
                               "dcmotor"),
    "MuJoCo compile error": ('<dcmotor name="left_motor" class="motor" joint="left_wheel"/>',
                             '<dcmotor name="left_motor" class="motor" joint="no_such_joint"/>',
                             "compile"),
    "XML syntax error": ('<dcmotor name="left_motor"', '<dcmotor name="left_motor" <<', "model"),
}


@pytest.mark.parametrize("name", sorted(BAD_MODELS))
def test_bad_model_exits_2_with_one_line(name, tmp_path, capsys):
    old, new, word = BAD_MODELS[name]
    scene = _model_copy(tmp_path, old, new)
    out = tmp_path / "out"
    rc = main(["run", str(ROOT / "scenarios" / "gates.toml"), "--out", str(out),
               "--model", str(scene)])
    err = capsys.readouterr().err
    _assert_one_clean_line(rc, err, out)
    assert word in err and "scene.xml" in err, err


def test_missing_model_and_scenario_and_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    for argv in (["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o1")],
                 ["run", str(ROOT / "scenarios" / "gates.toml"), "--out", str(tmp_path / "o2"),
                  "--model", str(tmp_path / "nope.xml")],
                 ["run", str(ROOT / "scenarios" / "gates.toml"), "--out", str(f)],
                 ["run", str(tmp_path), "--out", str(tmp_path / "o3")]):
        rc = main(argv)
        err = capsys.readouterr().err
        _assert_one_clean_line(rc, err, tmp_path / "o-none")
    assert not any((tmp_path / n).exists() for n in ("o1", "o2", "o3"))


def test_bad_input_through_a_real_process_has_no_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(BAD_SCENARIOS["beacon_off index out of range"][0])
    r = subprocess.run([sys.executable, "-m", "beaconbot.cli", "run", str(f), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------ faults
def _run(text, **kw):
    sc = parse_scenario(text, "faulty.toml")
    rec = run_episode(sc, filters=(), **kw)
    return sc, rec, rec.summary()


def _fault(s, kind):
    got = [f for f in s["faults"] if f["kind"] == kind]
    assert got, s["faults"]
    return got


def test_dropped_frames_and_outliers_are_survived_and_reported():
    text = _sub("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 0.3\n"
                "outlier_probability = 0.05")
    _, rec, s = _run(text)
    assert s["success"], s["failure"]
    f = _fault(s, "dropped_frames")[0]
    assert 0.15 < f["frames_lost"] / f["frames"] < 0.45
    o = _fault(s, "bearing_outliers")[0]
    assert o["large_errors_seen"] > 0 and o["gated_by_driving_filter"] > 0


def test_outliers_without_the_nis_gate_are_accepted():
    """The gate is what rejects them: the same run with the gate pushed out of reach
    accepts every bearing (no 'gated' rejections)."""
    text = _sub("fov_deg = 90.0", "fov_deg = 90.0\noutlier_probability = 0.05")
    _, _, s = _run(text)
    assert s["rejected_measurements"]["gated"] > 0
    import beaconbot.onboard.estimation.bank as bank
    old = bank.GATE_NIS
    bank.GATE_NIS = 1e12
    try:
        _, _, s2 = _run(text)
    finally:
        bank.GATE_NIS = old
    assert s2["rejected_measurements"]["gated"] == 0


def test_camera_blackout_loses_the_bearings_inside_it():
    text = _faults("drop_bursts = [{t = 2.0, duration = 1.5}]\ndrop_burst_rate = 0.1\n"
                   "drop_burst_s = 0.5")
    _, rec, s = _run(text)
    bursts = _fault(s, "drop_burst")
    assert any(b["t"] == 2.0 and b["bearings_lost"] > 0 for b in bursts)
    assert len(bursts) >= 2                     # the random ones too
    for b in bursts:
        ts = np.array([m[0] for m in rec.measurements])
        assert not np.any((ts >= b["t"]) & (ts < b["t"] + b["duration"]))
    assert s["success"], s["failure"]           # the robot rides it out on odometry


def test_beacon_switched_off_is_reported_as_the_reason():
    _, rec, s = _run(_faults("beacon_off = [{beacon = 3, t = 0.5}]"))
    assert not s["success"]
    assert "beacon 3 at t = 0.5 s" in s["failure"]
    assert _fault(s, "beacon_off")[0]["happened"]
    # the camera never reported beacon 3 after its lamp died
    assert not any(m[1] == 3 and m[0] >= 0.5 for m in rec.measurements)


def test_latency_is_reported_and_survived():
    _, _, s = _run(_sub("fov_deg = 90.0", "fov_deg = 90.0\nlatency_s = 0.15"))
    assert _fault(s, "latency")[0]["latency_s"] == 0.15 and s["success"], s["failure"]


def test_slip_patch_lowers_the_tyre_friction_on_it():
    # a patch of ice across the path to the first beacon
    text = _faults("slip_patches = [{min = [0.6, -0.6], max = [1.4, 0.9], friction = 0.02}]")
    _, rec, s = _run(text)
    p = _fault(s, "slip_patch")[0]
    assert p["first_entered"] is not None and min(p["wheel_time_s"]) > 0
    assert s["success"] or s["failure"]
    # a patch with the tyres' own friction (0.9) changes nothing; the icy one changes the motion
    _, rec0, _ = _run(GATES)
    _, rec9, _ = _run(text.replace("friction = 0.02", "friction = 0.9"))
    assert np.array_equal(rec9.traj, rec0.traj)
    n = min(len(rec.traj), len(rec0.traj))
    assert not np.array_equal(rec.traj[:n], rec0.traj[:n])


def test_voltage_saturation_clamps_the_motors():
    _, rec, s = _run(_faults("saturation = {u_max = 3.0, t = 1.0}"))
    f = _fault(s, "saturation")[0]
    assert f["clamped_steps"] > 0
    t = rec.traj[:, 0]
    assert np.all(np.abs(rec.traj[t > 1.0 + 0.011, 6:8]) <= 3.0 + 1e-9)
    assert s["success"] or "time limit" in s["failure"]


def test_stuck_wheel_is_detected_by_the_robot_and_stops_the_run():
    _, rec, s = _run(_faults('stuck_wheel = {wheel = "left", t = 2.0}'))
    assert not s["success"]
    assert s["stop_reason"].startswith("left wheel stuck")
    assert s["failure"] == s["stop_reason"]
    f = _fault(s, "stuck_wheel")[0]
    assert f["happened"] and f["detected"]
    assert s["simulated_time"] < 10.0


def test_instability_stops_with_a_reason_and_no_garbage(tmp_path, monkeypatch):
    import beaconbot.sim.physics as physics
    real = mujoco.mj_step
    calls = {"n": 0}

    def exploding(m, d, nstep=1):
        real(m, d, nstep=nstep)
        calls["n"] += 1
        if calls["n"] == 150:
            d.qvel[:] = np.nan
            d.qpos[0] = np.nan

    monkeypatch.setattr(physics.mujoco, "mj_step", exploding)
    sc = parse_scenario(GATES, "g.toml")
    rec = run_episode(sc, filters=())
    s = write_episode(rec, tmp_path)
    assert s["stop_reason"].startswith("unstable") and not s["success"]
    assert len(rec.traj) == 150 and np.all(np.isfinite(rec.traj))
    assert "nan" not in (tmp_path / "trajectory.csv").read_text().lower()
    assert _fault(s, "instability")


# ------------------------------------------------------------------------- determinism
ALL_FAULTS = _faults(
    "drop_bursts = [{t = 3.0, duration = 1.0}]\ndrop_burst_rate = 0.2\n"
    "beacon_off = [{beacon = 5, t = 40.0}]\n"
    "slip_patches = [{min = [0.5, -0.5], max = [1.2, 0.8], friction = 0.1}]\n"
    "saturation = {u_max = 8.0, t = 5.0}",
    _sub("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 0.2\n"
         "outlier_probability = 0.05\nlatency_s = 0.1\nclutter_rate = 0.2"))


def test_same_seed_same_bytes_with_every_fault(tmp_path):
    sc = parse_scenario(ALL_FAULTS, "all.toml")
    for k in (1, 2):
        write_episode(run_episode(sc, seed=11), tmp_path / str(k))
    for f in ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv"):
        assert (tmp_path / "1" / f).read_bytes() == (tmp_path / "2" / f).read_bytes(), f
    s = json.loads((tmp_path / "1" / "summary.json").read_text())
    assert {f["kind"] for f in s["faults"]} >= {"dropped_frames", "drop_burst", "bearing_outliers",
                                                "latency", "beacon_off", "slip_patch", "saturation"}


# ------------------------------------------------------------------------ interruption
LONG = """name = "long-spin"
task = "estimate"
duration = 3600.0
seed = 2
[camera]
rate_hz = 5.0
noise_deg = 0.5
[[beacons]]
pos = [1.3, 0.0]
[motion]
mode = "spin"
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_run_leaves_readable_partial_outputs(tmp_path, sig):
    f = tmp_path / "long.toml"
    f.write_text(LONG)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "beaconbot.cli", "run", str(f), "--out", str(out)],
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    first = p.stderr.readline()               # printed once the simulation is under way
    assert "running long-spin" in first, first
    p.send_signal(sig)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    s = json.loads((out / "summary.json").read_text())
    assert s["stop_reason"] == "interrupted" and s["interrupted_by"] == sig.name
    assert not s["success"]
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert rows[0].startswith("t,x,y,heading") and len(rows) > 2
    assert float(rows[-1].split(",")[0]) < 3600.0 and s["simulated_time"] < 3600.0
    from rerun.chunk import RrdReader  # the recording reads back
    entities = {c.entity_path for c in RrdReader(out / "episode.rrd").stream()}
    assert len(entities) > 3, entities
    assert not [p for p in out.iterdir() if p.name.startswith(".")]   # no temp files left


# ------------------------------------------------------------- generated [faults] tables
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from beaconbot.config.load import ScenarioError, scenario_from_dict  # noqa: E402
from beaconbot.config.schema import Scenario

_any = st.one_of(st.none(), st.booleans(), st.integers(-3, 12), st.floats(allow_nan=True),
                 st.text(max_size=4), st.lists(st.floats(-30, 30), max_size=3),
                 st.dictionaries(st.sampled_from(["t", "beacon", "duration", "wheel", "u_max",
                                                  "min", "max", "friction", "x"]),
                                 st.one_of(st.integers(-2, 8), st.floats(-5, 70),
                                           st.sampled_from(["left", "right", "up"]),
                                           st.lists(st.floats(-3, 3), max_size=3)), max_size=4))
_FKEYS = ["drop_bursts", "drop_burst_rate", "drop_burst_s", "beacon_off", "slip_patches",
          "saturation", "stuck_wheel", "bogus"]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(_FKEYS),
                       st.one_of(_any, st.lists(_any, max_size=3)), max_size=5))
def test_generated_faults_tables_load_or_raise_scenario_error(faults):
    import tomllib
    doc = tomllib.loads(GATES)
    doc["faults"] = faults
    try:
        sc = scenario_from_dict(doc, "gen.toml")
    except ScenarioError as e:
        assert e.line().startswith("gen.toml: faults")
    else:
        assert isinstance(sc, Scenario)
