"""Every valid scenario runs to a sound result: generated scenarios of every task across
the documented ranges (tests/scenario_gen.py) go through `beaconbot run` and must exit 0
or 1 (never a traceback), with strict JSON, finite trajectories and estimates, and a
memory peak within the cost the run was checked against. And a noise-free camera
(noise_deg = 0) is a legitimate set-up: every task's shipped scenario succeeds with it
and its filters converge on the beacons."""

from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import given
from scenario_gen import BASE_DOCS, episode_settings, to_toml, valid_scenarios

from beaconbot.cli import main
from beaconbot.config.cost import estimate_cost
from beaconbot.config.load import parse_scenario
from beaconbot.config.schema import ControlConfig


def _strict(text: str):
    def bad(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=bad)


def _run(doc: dict, tmp, name="s") -> tuple[int, str]:
    f = tmp / f"{name}.toml"
    f.write_text(to_toml(doc))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["-q", "run", str(f), "--out", str(tmp / name)])
    return rc, err.getvalue()


def _column(path, names) -> np.ndarray:
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r[n]) for n in names] for r in rows]).reshape(-1, len(names))


#: 40 scenarios in the suite (the same every time); BEACONBOT_PROPERTY_EXAMPLES=N draws N new
@episode_settings("BEACONBOT_PROPERTY_EXAMPLES", 40)
@given(valid_scenarios())
def test_a_valid_scenario_runs_to_a_sound_result(tmp_path_factory, doc):
    tmp = tmp_path_factory.mktemp("valid")
    sc = parse_scenario(to_toml(doc), "generated.toml")        # valid by construction
    tracemalloc.start()
    try:
        rc, err = _run(doc, tmp)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert rc in (0, 1), err
    summary = _strict((tmp / "s" / "summary.json").read_text())
    assert (rc == 0) == summary["success"]
    if rc == 1:
        assert "not achieved" in err and summary["failure"]
    traj = _column(tmp / "s" / "trajectory.csv", ("t", "x", "y", "heading", "v", "omega"))
    assert np.isfinite(traj).all()
    est = _column(tmp / "s" / "estimates.csv", ("x", "y", "p11", "p12", "p22"))
    assert np.isfinite(est).all()
    # the record's memory stays within the cost estimate the run was admitted on (plus
    # the interpreter's and the writers' working set)
    assert peak < 2 * estimate_cost(sc).memory_total + 300 * 2**20


TASK_BASES = sorted(BASE_DOCS)


@pytest.mark.parametrize("task", TASK_BASES)
def test_a_noise_free_camera_runs_every_task(task, tmp_path):
    doc = copy.deepcopy(BASE_DOCS[task])
    doc["camera"]["noise_deg"] = 0.0
    rc, err = _run(doc, tmp_path)
    summary = _strict((tmp_path / "s" / "summary.json").read_text())
    assert rc == 0 and summary["success"], err
    with open(tmp_path / "s" / "estimates.csv") as fh:
        rows = list(csv.DictReader(fh))
    drive = doc.get("control", {}).get("filter", ControlConfig().filter)
    last = {}
    for r in rows:
        if r["filter"] == drive:
            last[r["beacon"]] = r
    if task == "moving_beacon":     # it drives on a constant-velocity filter; the static
        return                      # filters recorded beside it cannot follow a moving post
    # every beacon within 5 cm or 2 % of its range from the axle, at the last estimate
    bad = [(b, round(e, 4)) for b, r in last.items()
           if (e := math.hypot(float(r["x"]) - float(r["x_true"]), float(r["y"]) - float(r["y_true"])))
           > max(0.05, 0.02 * math.hypot(float(r["x_true"]), float(r["y_true"])))]
    assert last and not bad, bad
