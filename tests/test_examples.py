"""The three examples run as a user runs them: a controller of one's own on the dm_env
interface completes task beacon, a filter of one's own drives `beaconbot run`, and a
random-action loop steps an environment to its end."""

import runpy
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"


def _load(name):
    return runpy.run_path(str(EX / f"{name}.py"), run_name=f"example_{name}")


def test_own_controller_completes_a_beacon_task_through_twist_actions():
    s = _load("own_controller")["main"]()
    assert s["success"] and s["collisions"] == 0
    assert sum(e["kind"] == "touch" for e in s["events"]) == 3


def test_own_filter_drives_beaconbot_run(tmp_path):
    sys.path.insert(0, str(EX))
    try:
        assert _load("own_filter")["main"](str(tmp_path)) == 0
    finally:
        sys.path.remove(str(EX))
    rows = (tmp_path / "estimates.csv").read_text().splitlines()
    assert any(",own_filter:IteratedEKF," in r for r in rows[1:])
    assert '"success": true' in (tmp_path / "summary.json").read_text()


def test_random_actions_step_an_environment():
    s = _load("random_actions")["main"](steps=120)
    assert s["stop_reason"] == "running" and s["simulated_time"] > 1.0
