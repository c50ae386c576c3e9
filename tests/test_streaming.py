"""Outputs written while the episode runs: the same bytes as from the finished record, a
block at a time, with the recorder holding a few blocks whatever the duration."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconbot.config.load import load_scenario
from beaconbot.episode.loop import Episode, recorded_filters, run_episode
from beaconbot.episode.record import Recorder, RowTable
from beaconbot.io import estimate_csv, outputs
from beaconbot.io.recording import write_recording

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import capture  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FILES = ("trajectory.csv", "measurements.csv", "estimates.csv", "summary.json")

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, 1e-5, 1e16, 5e-324, 0.1 + 0.2, 1e-4, 123456789.0]))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(floats, min_size=10, max_size=10), min_size=1, max_size=20))
def test_block_format_is_repr_of_every_number(rows):
    a = np.array(rows, float)
    want = "".join(",".join(repr(float(v)) for v in r) + "\n" for r in a)
    assert estimate_csv.format_block(outputs.TRAJECTORY_FORMAT, a) == want


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(floats, st.integers(-1, 999), floats, floats,
                          st.sampled_from(["paper", "ekf", "my_filter"])), min_size=1,
                max_size=20))
def test_table_formats_match_the_row_writer(rows):
    _fmt = estimate_csv._fmt
    names = list(dict.fromkeys(r[4] for r in rows))
    m = np.array([[t, b, x, y] for t, b, x, y, _ in rows], float)
    want = "".join(",".join(_fmt(v) for v in (t, b, x, y)) + "\n" for t, b, x, y, _ in rows)
    assert estimate_csv.format_block(estimate_csv.MEASUREMENT_FORMAT, m) == want
    e = np.array([[t, b, names.index(n), x, y, x, y, x, y, t] for t, b, x, y, n in rows], float)
    want = "".join(",".join(_fmt(v) for v in (t, b, n, x, y, x, y, x, y, t)) + "\n"
                   for t, b, x, y, n in rows)
    assert estimate_csv.format_block(estimate_csv.ESTIMATE_FORMAT, e, names) == want


@settings(max_examples=100, deadline=None)
@given(st.integers(16, 40), st.integers(0, 130), st.integers(0, 140), st.integers(0, 140))
def test_a_row_table_reads_back_any_range_of_its_rows(chunk, n, i0, i1):
    rows = np.random.default_rng(n).normal(size=(n, 3))
    rows[:, 1] = np.arange(n)
    table = RowTable(3, chunk)
    for r in rows:
        table.append(r)
    got = table.array(i0, i1)
    want = rows[i0:i1] if i0 < min(i1, n) else np.zeros((0, 3))
    assert got.shape == want.shape and np.array_equal(got, want)
    assert np.array_equal(table.array(), rows.reshape(-1, 3))
    assert [tuple(r) for r in table] == [(a, int(b), c) for a, b, c in rows.tolist()]


def test_the_recorder_lets_go_of_rows_it_no_longer_needs():
    r = Recorder(10_000, np.zeros((2, 2)), moving=False, traction=lambda: (0.1, 0.2))
    for k in range(0, 3001):
        r.step(k, k * 0.01, tuple(float(k + j) for j in range(13)), None)
        if k == 1000:
            r.lamps(1000, np.array([True, False]))
    r.flush()
    r.lamps(r.rows_done, np.array([False, True]))
    w = r.window(2000, 3001)
    assert w["traj"][0, 0] == pytest.approx(20.0) and w["lit"][0].tolist() == [False, True]
    r.drop_before(2000)
    assert r.base == 2000 and r.window(2000, 2001)["traj"][0, 0] == pytest.approx(20.0)
    with pytest.raises(ValueError):
        r.window(1999, 2001)
    for k in range(3001, 3100):
        r.step(k, k * 0.01, tuple(float(k + j) for j in range(13)), None)
    r.flush()
    r.lamps(r.rows_done, np.array([False, True]))
    assert r.window(3050, 3051)["traj"][0, 1] == pytest.approx(3050.0)


@pytest.mark.parametrize("name, duration", [("gates", None), ("moving_beacon", 12.0),
                                            ("snake-anonymous", 10.0), ("map", None)])
def test_streamed_outputs_equal_those_of_the_finished_record(tmp_path, name, duration):
    """Blocks of 300 steps (the recorder drops the written ones): the same CSV bytes,
    summary and recording content as writing the finished record."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    if duration:
        sc = dataclasses.replace(sc, duration=duration)
    ep = Episode(sc, filters=recorded_filters(sc))
    writer = outputs.EpisodeWriter(tmp_path / "s", ep, world=ep.physics.world)
    writer.BLOCK_STEPS = writer._every = 300
    with writer:
        # on a second core the rows and the recording are written by worker processes
        from beaconbot.io.recording_worker import RecordingAside
        assert isinstance(writer._rrd, RecordingAside) == (writer._rows is not None)
        rec = ep.run(stop_flag=lambda: (writer.poll(), False)[1])
        assert rec.first_row > 0 and len(rec.traj) <= 900       # a few blocks held
        writer.finish(rec)
    full = run_episode(sc, filters=recorded_filters(sc))
    outputs.write_episode(full, tmp_path / "p")
    write_recording(full, ep.physics.world, tmp_path / "p" / "episode.rrd")
    for f in FILES:
        assert (tmp_path / "s" / f).read_bytes() == (tmp_path / "p" / f).read_bytes(), f
    # the robot's tracks are sampled while it runs only (anonymous runs)
    skip = ("/world/tracks", "/tracker/tracks")
    assert (capture.recording_digest(tmp_path / "s" / "episode.rrd", skip)
            == capture.recording_digest(tmp_path / "p" / "episode.rrd", skip))
    assert not [p for p in (tmp_path / "s").iterdir() if p.name.startswith(".")]


def test_a_failed_run_leaves_no_half_written_files(tmp_path):
    sc = dataclasses.replace(load_scenario(ROOT / "scenarios" / "gates.toml"), duration=2.0)
    ep = Episode(sc)
    with pytest.raises(RuntimeError):
        with outputs.EpisodeWriter(tmp_path, ep, world=ep.physics.world) as writer:
            ep.run(stop_flag=lambda: (writer.poll(), False)[1])
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_trajectory_csv_is_written_from_blocks():
    sc = dataclasses.replace(load_scenario(ROOT / "scenarios" / "beacon.toml"), duration=1.0)
    rec = run_episode(sc)
    text = outputs.trajectory_csv(rec)
    lines = text.splitlines()
    assert lines[0].split(",")[0] == "t" and len(lines) == len(rec.traj) + 1
    assert [float(v) for v in lines[-1].split(",")] == rec.traj[-1].tolist()
    assert math.isclose(float(lines[1].split(",")[0]), 0.0)


def test_the_trajectory_worker_writes_the_bytes_of_formatting_here(tmp_path):
    """trajectory.csv's worker process (`io.trajectory_worker`) writes, after the header
    its caller wrote, the text `format_block` makes of every block sent -- odd floats
    (NaN, infinities, -0.0, subnormals) among them, and blocks of any size."""
    from beaconbot.io.files import atomic_open
    from beaconbot.io.trajectory_worker import TrajectoryWorker

    rng = np.random.default_rng(5)
    w = outputs.TRAJECTORY_FORMAT.count("%")
    blocks = [rng.normal(size=(n, w)) * 10.0 ** rng.integers(-300, 300, (n, w))
              for n in (1, 700, 0, 4096)]
    blocks[1][3, :6] = [np.nan, np.inf, -np.inf, -0.0, 5e-324, 0.1 + 0.2]
    with atomic_open(tmp_path / "t.csv") as fh:
        fh.write(outputs.TRAJECTORY_HEADER)
        worker = TrajectoryWorker(fh, outputs.TRAJECTORY_FORMAT)
        for b in blocks:
            worker.write(b)
        worker.close()
    want = outputs.TRAJECTORY_HEADER + "".join(
        estimate_csv.format_block(outputs.TRAJECTORY_FORMAT, b) for b in blocks)
    assert (tmp_path / "t.csv").read_text() == want


@pytest.mark.parametrize("which", ["_rows", "_rrd"])
def test_a_run_whose_output_worker_dies_fails_and_leaves_no_files(tmp_path, which):
    """trajectory.csv's or the recording's worker process killed mid-run: the run fails
    with the reason, and no file (nor a temporary one) is left in the folder."""
    sc = dataclasses.replace(load_scenario(ROOT / "scenarios" / "gates.toml"), duration=2.0)
    ep = Episode(sc)
    writer = outputs.EpisodeWriter(tmp_path, ep, world=ep.physics.world)
    writer.BLOCK_STEPS = writer._every = 50
    with pytest.raises(RuntimeError, match="writer process"):
        with writer:
            proc = getattr(writer, which)._proc      # (this machine has a second core)
            proc.kill()
            proc.wait()
            rec = ep.run(stop_flag=lambda: (writer.poll(), False)[1])
            writer.finish(rec)
    assert list(tmp_path.iterdir()) == []
