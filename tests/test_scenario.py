"""Scenario loader: valid files load, every kind of bad input raises ScenarioError."""

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beaconbot.config.arena import BEACON_RADIUS, ROBOT_START_RADIUS
from beaconbot.config.load import (
    ScenarioError,
    load_scenario,
    parse_scenario,
    scenario_from_dict,
)
from beaconbot.config.schema import Scenario
from beaconbot.errors import BeaconbotError

ROOT = Path(__file__).resolve().parents[1]

BASE = """
name = "t"
task = "gates"
duration = 10.0
seed = 3
[robot]
start = [0.0, 0.0, 0.0]
[camera]
rate_hz = 5.0
noise_deg = 0.5
fov_deg = 90.0
[[beacons]]
pos = [2.0, 0.5]
[[beacons]]
pos = [3.0, -0.5]
[[beacons]]
pos = [3.0, 0.5]
[[stages]]
beacons = [0]
[[stages]]
beacons = [1, 2]
"""


def test_fig6_loads_with_its_stated_parameters():
    sc = load_scenario(ROOT / "scenarios" / "fig6-spin.toml")
    assert sc.task == "estimate" and sc.motion.mode == "spin"
    assert sc.motion.v == 0.0 and sc.motion.omega_frequency == 3.5
    assert sc.camera.rate_hz == 5.0 and sc.camera.offset_d > 0
    assert sc.estimate.filters == ("paper", "ekf", "ukf", "mpekf", "mle")


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_every_scenario_file_loads(path):
    assert isinstance(load_scenario(path), Scenario)


def test_base_example_loads():
    sc = parse_scenario(BASE, "base.toml")
    assert [s.beacons for s in sc.stages] == [(0,), (1, 2)]
    assert sc.camera.mode == "geometric" and sc.camera.identities is True


MINIMAL = {
    "estimate": '[motion]\nmode = "spin"\n',
    "beacon": "[[stages]]\nbeacons = [0]\n",
    "gates": "[[stages]]\nbeacons = [0, 1]\n",
    "figure_eight": "laps = 2\n[[stages]]\nbeacons = [0, 1]\n",
    "snake": "[[stages]]\nbeacons = [0, 1]\n",
    "heap": "",
    "moving_beacon": "",
    "map": "",
}


@pytest.mark.parametrize("task", sorted(MINIMAL))
def test_each_task_has_a_valid_minimal_file(task):
    vel = "velocity = [0.1, 0.0]\n" if task == "moving_beacon" else ""
    extra = MINIMAL[task]
    head, tables = (extra, "") if extra.startswith("laps") else ("", extra)
    if extra.startswith("laps"):
        head, tables = "laps = 2\n", "[[stages]]\nbeacons = [0, 1]\n"
    text = (f'name = "m"\ntask = "{task}"\nduration = 5.0\n{head}'
            f"[[beacons]]\npos = [1.0, 0.0]\n{vel}[[beacons]]\npos = [1.0, 1.0]\n{tables}")
    sc = parse_scenario(text, "m.toml")
    assert sc.task == task


def _mutate(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


BAD = [
    ("syntax", "name = \n", "syntax"),
    ("unknown top key", _mutate("seed = 3", "seed = 3\ncolour = 1"), "colour"),
    ("unknown camera key", _mutate("fov_deg = 90.0", "fov_deg = 90.0\nzoom = 2"), "camera.zoom"),
    ("unknown beacon key", _mutate("pos = [2.0, 0.5]", "pos = [2.0, 0.5]\nsize = 1"), "beacons[0].size"),
    ("unknown task", _mutate('task = "gates"', 'task = "dance"'), "task"),
    ("duration string", _mutate("duration = 10.0", 'duration = "10"'), "duration"),
    ("duration zero", _mutate("duration = 10.0", "duration = 0.0"), "duration"),
    ("duration negative", _mutate("duration = 10.0", "duration = -1"), "duration"),
    ("duration nan", _mutate("duration = 10.0", "duration = nan"), "duration"),
    ("missing name", _mutate('name = "t"', ""), "name"),
    ("seed float", _mutate("seed = 3", "seed = 3.5"), "seed"),
    ("seed negative", _mutate("seed = 3", "seed = -1"), "seed"),
    ("rate zero", _mutate("rate_hz = 5.0", "rate_hz = 0"), "camera.rate_hz"),
    ("rate negative", _mutate("rate_hz = 5.0", "rate_hz = -5"), "camera.rate_hz"),
    ("noise negative", _mutate("noise_deg = 0.5", "noise_deg = -0.1"), "camera.noise_deg"),
    ("fov zero", _mutate("fov_deg = 90.0", "fov_deg = 0"), "camera.fov_deg"),
    ("fov too wide", _mutate("fov_deg = 90.0", "fov_deg = 361"), "camera.fov_deg"),
    ("fov bool", _mutate("fov_deg = 90.0", "fov_deg = true"), "camera.fov_deg"),
    ("mode unknown", _mutate("fov_deg = 90.0", 'fov_deg = 90.0\nmode = "lidar"'), "camera.mode"),
    ("probability > 1", _mutate("fov_deg = 90.0", "fov_deg = 90.0\ndropout_probability = 1.5"),
     "camera.dropout_probability"),
    ("latency negative", _mutate("fov_deg = 90.0", "fov_deg = 90.0\nlatency_s = -0.1"), "camera.latency_s"),
    ("start short", _mutate("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0]"), "robot.start"),
    ("start string", _mutate("start = [0.0, 0.0, 0.0]", 'start = [0.0, "a", 0.0]'), "robot.start[1]"),
    ("camera not a table", _mutate("[camera]\nrate_hz = 5.0\nnoise_deg = 0.5\nfov_deg = 90.0\n", "")
     .replace("seed = 3", "seed = 3\ncamera = 3"), "camera"),
    ("beacons overlap", _mutate("pos = [3.0, 0.5]", "pos = [3.0, -0.45]"), "beacons[2].pos"),
    ("beacon on start", _mutate("pos = [2.0, 0.5]", "pos = [0.1, 0.1]"), "beacons[0].pos"),
    ("stage index out of range", _mutate("beacons = [1, 2]", "beacons = [1, 3]"), "stages[1].beacons[1]"),
    ("stage index negative", _mutate("beacons = [1, 2]", "beacons = [1, -1]"), "stages[1].beacons[1]"),
    ("stage three beacons", _mutate("beacons = [1, 2]", "beacons = [0, 1, 2]"), "stages[1].beacons"),
    ("gate same beacon", _mutate("beacons = [1, 2]", "beacons = [1, 1]"), "stages[1].beacons"),
    ("gates without stages", BASE.split("[[stages]]")[0], "stages"),
    ("no beacons", BASE.split("[[beacons]]")[0], "beacons"),
    ("laps on gates", _mutate("seed = 3", "seed = 3\nlaps = 2"), "laps"),
    ("motion on gates", BASE + "[motion]\nmode = \"spin\"\n", "motion"),
    ("velocity on gates", _mutate("pos = [2.0, 0.5]", "pos = [2.0, 0.5]\nvelocity = [0.1, 0.0]"),
     "beacons[0].velocity"),
]


@pytest.mark.parametrize("text,key", [(t, k) for _, t, k in BAD], ids=[n for n, _, _ in BAD])
def test_bad_input_names_file_and_key(text, key):
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(text, "bad.toml")
    e = ei.value
    assert isinstance(e, BeaconbotError)
    assert e.file == "bad.toml" and e.key == key
    line = e.line()
    assert line.startswith(f"bad.toml: {key}: ") and "\n" not in line and len(e.reason) > 5


def test_estimate_needs_motion_and_checks_filters():
    text = 'name = "e"\ntask = "estimate"\nduration = 5.0\n[[beacons]]\npos = [1.0, 0.0]\n'
    with pytest.raises(ScenarioError, match="motion"):
        parse_scenario(text)
    ok = text + "[motion]\nmode = \"spin\"\n"
    assert parse_scenario(ok).estimate.filters == ("paper", "ekf", "ukf", "mpekf", "mle")
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(ok + '[estimate]\nfilters = ["ekf", "kalman9"]\n')
    assert ei.value.key == "estimate.filters[1]"


def test_overlap_threshold_is_the_documented_radius():
    d_ok = BEACON_RADIUS + ROBOT_START_RADIUS + 1e-6
    base = 'name = "o"\ntask = "heap"\nduration = 5.0\n[[beacons]]\npos = [%r, 0.0]\n'
    parse_scenario(base % d_ok)
    with pytest.raises(ScenarioError):
        parse_scenario(base % (d_ok - 2e-6))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="directory"):
        load_scenario(tmp_path)
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(bad)


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
                     st.text(max_size=5), st.lists(st.floats(-3, 3), max_size=4))
_KEYS = ["name", "task", "duration", "seed", "laps", "robot", "camera", "beacons", "stages",
         "motion", "estimate", "rate_hz", "pos", "start", "fov_deg", "bogus"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_documents_either_load_or_raise_scenario_error(data):
    import tomllib

    doc = tomllib.loads(BASE)
    for _ in range(data.draw(st.integers(1, 4))):
        target = data.draw(st.sampled_from(["top", "camera", "robot", "beacon", "stage"]))
        key = data.draw(st.sampled_from(_KEYS))
        val = data.draw(_scalars)
        def first(lst):
            return lst[0] if isinstance(lst, list) and lst else None

        t = {"top": doc, "camera": doc.get("camera"), "robot": doc.get("robot"),
             "beacon": first(doc.get("beacons")), "stage": first(doc.get("stages"))}[target]
        if isinstance(t, dict):
            if val is None:
                t.pop(key, None)
            else:
                t[key] = val
    try:
        sc = scenario_from_dict(doc, "gen.toml")
    except ScenarioError as e:
        assert e.line().startswith("gen.toml: ")
    else:
        assert isinstance(sc, Scenario)
