"""beaconbot play: the shipped autopilot or the keyboard (twist mode) driving the dm_env
environment, tested without a display through the same loop with no viewer."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from beaconbot.cli import main
from beaconbot.commands import play
from beaconbot.config.load import load_scenario
from beaconbot.episode.env import make_env
from beaconbot.episode.loop import run_episode

ROOT = Path(__file__).resolve().parents[1]
GATES = ROOT / "scenarios" / "gates.toml"


def test_the_autopilot_drives_as_beaconbot_run_does():
    sc = dataclasses.replace(load_scenario(GATES), duration=3.0)
    env = make_env(sc)
    summary = play.play(env, env.default_policy(), realtime=False)
    rec = run_episode(sc)
    np.testing.assert_array_equal(env.record().traj, rec.traj)
    assert summary == rec.summary() | {"stop_reason": summary["stop_reason"],
                                       "failure": summary["failure"]}


def test_the_keyboard_drives_in_twist_mode():
    env = make_env(GATES, action="twist")
    kb = play.KeyboardTwist(env.action_spec())
    keys = play.parse_keys("up@0,up@0,up@0,up@0,left@2,space@4")
    play.play(env, kb, keys=keys, keyboard=kb, seconds=5.0, realtime=False)
    traj = env.record().traj
    at = lambda t: traj[int(round(t / 0.01))]          # noqa: E731
    assert at(1.9)[4] == pytest.approx(0.2, abs=0.02)            # v: four presses of 0.05
    assert abs(at(1.9)[3]) < 0.02                                # straight on
    assert at(3.9)[5] == pytest.approx(0.25, abs=0.05)           # omega after "left"
    assert at(3.9)[3] > 0.2                                      # turned left
    assert abs(at(4.9)[4]) < 0.02 and abs(at(4.9)[5]) < 0.05     # space: stopped
    assert at(4.9)[1] > 0.3


def test_key_presses_are_clipped_to_the_action_bounds():
    env = make_env(GATES, action="twist")
    spec = env.action_spec()
    kb = play.KeyboardTwist(spec)
    for _ in range(1000):
        kb.key(play.KEYS["up"])
        kb.key(play.KEYS["right"])
    assert kb(None)[0] == pytest.approx(spec.maximum[0])
    assert kb(None)[1] == pytest.approx(spec.minimum[1])


def test_the_command_runs_headless_and_refuses_bad_input(capsys, monkeypatch):
    assert main(["play", str(GATES), "--headless", "--seconds", "1"]) == 0
    assert "gates (autopilot)" in capsys.readouterr().out
    assert main(["play", str(GATES), "--headless", "--keyboard", "--keys", "up@0",
                 "--seconds", "1"]) == 0
    assert "gates (keyboard)" in capsys.readouterr().out
    for argv, words in ((["--keys", "up@0"], "only with --keyboard"),
                        (["--keyboard", "--keys", "jump@1"], "is not one of"),
                        (["--keyboard", "--viewer", "dm_control"], "autopilot only"),
                        (["--seconds", "-1"], "must be > 0")):
        assert main(["play", str(GATES), "--headless", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["play", str(GATES)]) == 2
    assert "no display" in capsys.readouterr().err
