"""The record's extra filters in a worker process (onboard.estimation.aside) give the
record an in-process bank gives, number for number and row for row."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scenario_gen import episode_settings, to_toml, valid_scenarios

from beaconbot.config.load import load_scenario, parse_scenario
from beaconbot.config.paths import SCENARIOS_DIR
from beaconbot.episode.loop import run_episode
from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.estimation.aside import AsideFilters
from beaconbot.onboard.estimation.bank import FilterBank
from beaconbot.onboard.odometry import Odometry
from beaconbot.sensors.observation import Bearing, Observation

FILTERS = ("paper", "ekf", "ukf", "mle")


def _same_records(sc, filters=FILTERS) -> None:
    here = run_episode(sc, filters=filters)
    aside = run_episode(sc, filters=filters, filters_aside=True)
    assert len(here.estimates) > 0
    assert here.estimates.names == aside.estimates.names
    assert np.array_equal(here.estimates.array(), aside.estimates.array(), equal_nan=True)
    assert here.rejected == aside.rejected
    assert np.array_equal(here.traj, aside.traj)
    assert here.summary() == aside.summary()


@pytest.mark.parametrize("name, change", [
    ("fig6-spin", {}),
    # gating restarts, outliers, dropouts and latency (bearings applied in their capture frame)
    ("gates", {"latency_s": 0.1, "outlier_probability": 0.1, "dropout_probability": 0.2}),
    ("moving_beacon", {}),
])
def test_the_worker_gives_the_record_of_an_in_process_bank(name, change):
    sc = load_scenario(SCENARIOS_DIR / f"{name}.toml")
    sc = dataclasses.replace(sc, duration=min(sc.duration, 6.0),
                             camera=dataclasses.replace(sc.camera, **change))
    _same_records(sc)


@pytest.mark.parametrize("batch", [1, 7])
def test_any_batch_of_updates_to_a_message_gives_the_same_record(batch, monkeypatch):
    """Updates go to the worker AsideFilters.BATCH to a message; a run whose updates
    are not a whole number of batches, a batch of one, and a record taken mid-run (the
    updates not yet sent sent then) give the in-process bank's rows."""
    from beaconbot.episode.loop import Episode
    from beaconbot.onboard.estimation.aside import AsideFilters
    monkeypatch.setattr(AsideFilters, "BATCH", batch)
    sc = dataclasses.replace(load_scenario(SCENARIOS_DIR / "fig6-spin.toml"), duration=3.1)
    _same_records(sc)
    ep = Episode(sc, filters=FILTERS, filters_aside=True)
    for _ in range(150):
        ep.step()
    mid = ep.record()
    ep.task.close()
    here = Episode(sc, filters=FILTERS)
    for _ in range(150):
        here.step()
    assert np.array_equal(mid.estimates.array(), here.record().estimates.array(),
                          equal_nan=True)


@episode_settings("BEACONBOT_ASIDE_EXAMPLES", 6)
@given(doc=valid_scenarios(tasks=("beacon", "gates", "heap", "estimate"), max_duration=2.0))
def test_generated_scenarios_give_the_same_record_with_the_worker(doc):
    sc = parse_scenario(to_toml(doc), "generated.toml")
    if not sc.camera.identities:        # the tracker: no filter bank, nothing aside
        return
    here = run_episode(sc, filters=FILTERS)
    aside = run_episode(sc, filters=FILTERS, filters_aside=True)
    assert np.array_equal(here.estimates.array(), aside.estimates.array(), equal_nan=True)
    assert here.rejected == aside.rejected


@st.composite
def bearing_streams(draw):
    """Steps of (wheel angles, bearings): a few beacons, frames of one or two capture
    times (latency), bearings anywhere in a wide field of view."""
    n_beacons = draw(st.integers(1, 4))
    steps, q = [], (0.0, 0.0)
    for k in range(draw(st.integers(5, 40))):
        q = (q[0] + draw(st.floats(-0.3, 0.3)), q[1] + draw(st.floats(-0.3, 0.3)))
        ms = []
        if draw(st.booleans()):
            lag = draw(st.sampled_from([0, 0, 1, 2])) * 0.01
            for b in draw(st.lists(st.integers(0, n_beacons - 1), max_size=3)):
                ms.append(Bearing(max(0.0, k * 0.01 - lag), b, draw(st.floats(-1.4, 1.4))))
        steps.append((k * 0.01, q, tuple(ms)))
    return n_beacons, steps


def _bank_rows(n_beacons, steps, aside):
    geom = CameraGeometry(0.15, 160.0)
    bank = FilterBank(n_beacons, ("mpekf",) + FILTERS, geom, math.radians(0.5),
                      prior=(1.5, 1.0, math.radians(3.0)), robust=True, aside=aside)
    odo = Odometry(0.02, 0.16, 0.01, history=True)
    rows = []
    for t, q, ms in steps:
        odo.step(q)
        rows.append(bank.update(Observation(t, q, (0.0, 0.0), ms, int(bool(ms))), odo))
    return rows, bank


@episode_settings("BEACONBOT_ASIDE_EXAMPLES", 8)
@given(stream=bearing_streams())
def test_a_bank_with_its_record_filters_aside_gives_the_same_rows(stream):
    n_beacons, steps = stream
    here, _ = _bank_rows(n_beacons, steps, None)
    aside = AsideFilters()
    try:
        drive, bank = _bank_rows(n_beacons, steps, aside)
        late, rejected = aside.finish()
    finally:
        aside.close()
    width = len(FILTERS)
    late = iter(late)
    for mine, drv in zip(here, drive):
        if not drv:
            assert not mine
            continue
        others = next(late)
        joined = []
        for j, r in enumerate(drv):
            joined += [r] + others[j * width:(j + 1) * width]
        assert joined == mine
    assert next(late, None) is None


def test_a_failing_worker_is_an_error_in_the_run():
    aside = AsideFilters()
    aside.open({"n_beacons": 1, "names": ("no-such-filter",), "geom": None, "sigma": 0.01,
                "prior": (1.0, 1.0, 0.1), "drive": False}, ("no-such-filter",))
    try:
        with pytest.raises(RuntimeError, match="filter worker"):
            aside.finish()
    finally:
        aside.close()


def test_a_run_whose_worker_cannot_start_runs_every_filter_itself(monkeypatch):
    import beaconbot.onboard.estimation.aside as aside_mod

    def refuse(*args, **kwargs):
        raise OSError("no process to spare")
    monkeypatch.setattr(aside_mod.subprocess, "Popen", refuse)
    sc = load_scenario(SCENARIOS_DIR / "fig6-spin.toml")
    _same_records(dataclasses.replace(sc, duration=2.0))


def test_the_worker_has_a_session_of_its_own():
    """A Ctrl-C at the terminal goes to the run's process group: the run stops and takes
    the worker's rows; the worker, in its own session, is not interrupted mid-row."""
    import os
    aside = AsideFilters()
    aside.open({"n_beacons": 1, "names": ("ekf",), "geom": CameraGeometry(0.15, 90.0),
                "sigma": 0.01, "prior": (1.0, 1.0, 0.1), "drive": False}, ("ekf",))
    try:
        assert os.getsid(aside._proc.pid) != os.getsid(0)
        assert aside.finish() == ([], {})
    finally:
        aside.close()


def test_an_episode_closed_mid_batch_leaves_the_worker_quiet(tmp_path):
    """An episode closed while its worker answers a batch (a user stepping an episode
    and dropping it) ends the worker without a traceback on the terminal."""
    import subprocess
    import sys
    script = tmp_path / "drop.py"
    script.write_text(
        "import dataclasses, time\n"
        "from beaconbot.config.load import load_scenario\n"
        "from beaconbot.config.paths import SCENARIOS_DIR\n"
        "from beaconbot.episode.loop import Episode\n"
        "from beaconbot.onboard.estimation.aside import AsideFilters\n"
        "AsideFilters.BATCH = 1\n"
        "sc = load_scenario(SCENARIOS_DIR / 'fig6-spin.toml')\n"
        "sc = dataclasses.replace(sc, duration=4.0)\n"
        f"ep = Episode(sc, filters={FILTERS!r}, filters_aside=True)\n"
        "for _ in range(400):\n"
        "    ep.step()\n"
        "ep.task.close()\n"
        "time.sleep(1.0)\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr, out.stderr
