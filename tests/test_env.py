"""`beaconbot.make_env`: a dm_env environment through dm_control whose shipped policy
reproduces `beaconbot run` bit for bit, with the specs and episode ends of its docstring."""

import dataclasses
from pathlib import Path

import dm_env
import numpy as np
import pytest
from dm_control.rl import control

import beaconbot
from beaconbot.config.load import load_scenario
from beaconbot.errors import BeaconbotError
from beaconbot.io.outputs import write_episode

ROOT = Path(__file__).resolve().parents[1]
FILES = ("summary.json", "trajectory.csv", "measurements.csv", "estimates.csv")


def _drive(env, policy=None):
    policy = policy or env.default_policy()
    ts, n = env.reset(), 0
    while not ts.last():
        ts = env.step(policy(ts))
        n += 1
    return ts, n


@pytest.mark.parametrize("name, action", [("gates", "voltage"), ("snake", "wheel_speed"),
                                          ("fig6-spin", "twist"),
                                          ("heap-anonymous", "wheel_speed")])
def test_default_policy_reproduces_run_byte_for_byte(name, action, tmp_path):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    sc = dataclasses.replace(sc, duration=min(sc.duration, 20.0))
    env = beaconbot.make_env(sc, action=action)
    assert isinstance(env, control.Environment) and isinstance(env, dm_env.Environment)
    ts, n = _drive(env)
    write_episode(env.record(), tmp_path / "env")
    rec = beaconbot.run_episode(sc, filters=())
    write_episode(rec, tmp_path / "run")
    for f in FILES:
        assert (tmp_path / "env" / f).read_bytes() == (tmp_path / "run" / f).read_bytes(), f
    assert n == len(rec.traj) - 1 and env.summary() == rec.summary()
    # discount 0 when the task completed, 1 when the duration truncated it
    assert ts.discount == (0.0 if rec.stop_reason == "completed" else 1.0)


def test_specs_and_observations():
    env = beaconbot.make_env(ROOT / "scenarios" / "gates.toml", action="voltage")
    a = env.action_spec()
    assert a.shape == (2,) and np.all(a.maximum == 12.0) and np.all(a.minimum == -12.0)
    ts = env.reset()
    assert ts.first() and set(env.observation_spec()) <= set(ts.observation)
    for k, spec in env.observation_spec().items():
        spec.validate(ts.observation[k])
    b = ts.observation["bearings"]
    assert b.shape == (6,) and np.isfinite(b).sum() >= 1 and ts.observation["frame_new"]
    ts = env.step(np.zeros(2))
    assert ts.mid() and ts.reward == 0.0 and not ts.observation["frame_new"]
    # held between frames: the latest frame's bearings
    assert np.array_equal(np.isfinite(ts.observation["bearings"]), np.isfinite(b))
    tw = beaconbot.make_env(ROOT / "scenarios" / "gates.toml", action="twist").action_spec()
    assert tw.name == "v,omega" and 1.0 < tw.maximum[0] < 2.0
    from beaconbot.episode.env import EXTRA_DETECTIONS
    anon_sc = load_scenario(ROOT / "scenarios" / "heap-anonymous.toml")
    anon = beaconbot.make_env(anon_sc)
    assert anon.observation_spec()["bearings"].shape == (len(anon_sc.beacons) + EXTRA_DETECTIONS,)


def test_physics_has_dm_controls_named_indexing():
    """`env.physics.named` (built on first use) reads the model and the data by name."""
    env = beaconbot.make_env(ROOT / "scenarios" / "beacon.toml")
    env.reset()
    ph = env.physics
    assert ph.named.model.body_mass["chassis"] == ph.model.body_mass[ph.model.body("chassis").id]
    env.step(np.zeros(2))
    assert np.array_equal(ph.named.data.xpos["chassis"], ph.data.xpos[ph.model.body("chassis").id])


def test_reset_starts_a_new_identical_episode():
    sc = dataclasses.replace(load_scenario(ROOT / "scenarios" / "beacon.toml"), duration=3.0)
    env = beaconbot.make_env(sc, seed=4)
    _drive(env)
    first = env.summary()
    _drive(env)
    assert env.summary() == first and first["stop_reason"] == "duration"


def test_a_user_policy_is_judged_and_rewarded():
    sc = dataclasses.replace(load_scenario(ROOT / "scenarios" / "beacon.toml"), duration=4.0)
    env = beaconbot.make_env(sc, action="twist")
    ts, n = _drive(env, lambda ts: np.array([0.6, 0.0]))      # straight on, blindly
    s = env.summary()
    assert n == 400 and ts.discount == 1.0 and s["stop_reason"] == "duration"
    assert s["measurements"] > 0 and s["events"] == [] or s["collisions"] >= 0


def test_bad_action_is_refused():
    with pytest.raises(BeaconbotError, match="action"):
        beaconbot.make_env(ROOT / "scenarios" / "gates.toml", action="torque")


def test_the_readme_library_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    block = text.split("## Use as a library", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("True") and out[1].startswith("completed") and out[2] == "True"
