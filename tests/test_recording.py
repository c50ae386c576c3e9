"""The rerun recording: read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import load_scenario
from beaconbot.io import recording
from beaconbot.episode.loop import run_episode
from beaconbot.sim.world import build_world

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def episode():
    sc = load_scenario(ROOT / "scenarios" / "fig10-gate.toml")
    sc = dataclasses.replace(sc, duration=5.0)
    rec = run_episode(sc, filters=("paper", "ekf", "ukf"))
    return rec, build_world(sc)


@pytest.fixture(scope="module")
def rrd(episode, tmp_path_factory):
    rec, world = episode
    path = tmp_path_factory.mktemp("rrd") / "episode.rrd"
    assert recording.write_recording(rec, world, path) == path
    return path


def _chunks(path):
    from rerun.chunk import RrdReader
    by_entity = defaultdict(list)
    for c in RrdReader(path).stream():
        by_entity[c.entity_path].append(c)
    return by_entity


def _column(chunks, name):
    """All rows of one component column (flattened lists) and their sim_time (s)."""
    t, v = [], []
    for c in chunks:
        rb = c.to_record_batch()
        if name not in rb.schema.names:
            continue
        vals = rb.column(name).to_pylist()
        if "sim_time" in rb.schema.names:
            ts = rb.column("sim_time").cast("int64").to_pylist()
            t += [x / 1e9 for x in ts]
        v += vals
    return np.array(t), v


def test_expected_entities_and_timeline(episode, rrd):
    rec, _ = episode
    ents = recording.read_entities(rrd)
    static = ["/world/arena", "/world/trajectory", "/world/robot/hull", "/world/robot/camera"]
    timed = ["/world/robot", "/world/beacons", "/world/robot/camera/rays",
             "/signals/psi", "/signals/v", "/signals/omega", "/signals/voltage/left",
             "/signals/voltage/right", "/signals/current/left", "/signals/current/right"]
    for e in static:
        assert e in ents, f"missing static entity {e}"
    for e in timed:
        assert e in ents, f"missing entity {e}"
        assert ents[e] == {"sim_time"}, f"{e} timelines {ents[e]}"
    filters = {e[2] for e in rec.estimates}
    assert {"paper", "ekf", "ukf"} <= filters
    beacons = {int(e[1]) for e in rec.estimates}
    for f in filters:
        for b in beacons:
            assert f"/errors/{f}/beacon_{b}" in ents
            assert f"/world/estimates/{f}/beacon_{b}" in ents
            assert f"/world/estimates/{f}/beacon_{b}/cov" in ents


def test_file_has_a_blueprint(rrd):
    from rerun.chunk import RrdReader
    r = RrdReader(rrd)
    assert len(r.recordings()) == 1
    assert len(r.blueprints()) == 1


def test_time_series_match_the_record(episode, rrd):
    rec, _ = episode
    chunks = _chunks(rrd)
    t, v = _column(chunks["/signals/v"], "Scalars:scalars")
    assert len(t) == len(rec.traj)
    order = np.argsort(t, kind="stable")
    np.testing.assert_allclose(t[order], rec.traj[:, 0], atol=1e-9)
    np.testing.assert_allclose(np.array([x[0] for x in v])[order], rec.traj[:, 4])
    # estimation error of the ukf for beacon 0 = distance estimate - truth
    rows = [e for e in rec.estimates if e[2] == "ukf" and e[1] == 0]
    t, err = _column(chunks["/errors/ukf/beacon_0"], "Scalars:scalars")
    np.testing.assert_allclose(sorted(t), [r[0] for r in rows], atol=1e-9)
    want = [math.hypot(r[3] - r[8], r[4] - r[9]) for r in rows]
    np.testing.assert_allclose(np.array([x[0] for x in err])[np.argsort(t, kind="stable")], want)


def test_beacon_colours_follow_the_lit_mask(episode, rrd):
    rec, _ = episode
    chunks = _chunks(rrd)
    t, colors = _column(chunks["/world/beacons"], "Points3D:colors")
    assert len(t) >= 1
    lit_rgba = int.from_bytes(bytes(recording.LIT_COLOR + (255,)), "big")
    for ti, cs in zip(t, colors):
        k = int(np.argmin(abs(rec.traj[:, 0] - ti)))
        assert [c == lit_rgba for c in cs] == list(rec.lit[k])


def test_robot_pose_is_logged_at_every_measurement_time(episode, rrd):
    rec, _ = episode
    chunks = _chunks(rrd)
    t, trans = _column(chunks["/world/robot"], "Transform3D:translation")
    assert len(t) < len(rec.traj)          # subsampled
    have = set(np.round(t, 6))
    for m in rec.measurements:
        assert round(m[0], 6) in have
    k = recording.row_at(rec.traj[:, 0], t[-1])
    np.testing.assert_allclose(trans[-1][0][:2], rec.traj[k, 1:3], atol=1e-5)  # float32


def test_ellipse_polygon_lies_on_the_95_percent_contour():
    cov = np.array([[0.04, 0.015], [0.015, 0.01]])
    mean = np.array([1.0, -2.0])
    poly = recording.ellipse_polygon(mean, cov, n=16)
    assert np.allclose(poly[0], poly[-1])
    q = np.einsum("ni,ij,nj->n", poly - mean, np.linalg.inv(cov), poly - mean)
    np.testing.assert_allclose(q, recording.CHI2_2_95 ** 2, rtol=1e-9)


def test_body_to_world_rotates_points_and_covariances():
    p, c = recording.body_to_world((1.0, 2.0, math.pi / 2), (1.0, 0.0),
                                   [[4.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(p, [1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(c, [[1.0, 0.0], [0.0, 4.0]], atol=1e-12)


def test_map_sample_rows_keep_measurements_and_lit_changes():
    t = np.arange(0, 1001) * 0.01
    lit = np.zeros((len(t), 2), bool)
    lit[333:, 1] = True
    rows = recording.map_sample_rows(t, 20.0, extra_times=[0.37, 5.21], lit=lit)
    assert {0, 5, 37, 333, 521, 1000} <= set(rows.tolist())
    assert len(rows) < 220


def test_view_command_checks_the_file(rrd, tmp_path, capsys):
    from beaconbot.cli import main
    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.rrd"
    bad.write_text("not a recording\n")
    assert main(["view", str(bad)]) == 2
    assert "not a rerun recording" in capsys.readouterr().err
    assert main(["view", str(rrd), "--print-command"]) == 0
    out = capsys.readouterr().out.split()
    assert out[-1] == str(rrd) and "rerun" in out[0]


def test_wheel_speeds_are_logged(rrd):
    ents = recording.read_entities(rrd)
    assert "/signals/wheel/left" in ents and "/signals/wheel/right" in ents


def test_pixels_mode_logs_the_onboard_image(tmp_path):
    from beaconbot.sim.render import gl_available
    if not gl_available():
        pytest.skip("no OpenGL context (EGL) on this machine")
    sc = load_scenario(ROOT / "scenarios" / "fig10-gate.toml")
    sc = dataclasses.replace(sc, duration=1.5,
                             camera=dataclasses.replace(sc.camera, mode="pixels"))
    rec = run_episode(sc, filters=())
    assert len(rec.images) >= 7                   # 5 Hz over 1.5 s
    assert rec.images[0][1].shape == (120, 160, 3)
    path = recording.write_recording(rec, None, tmp_path / "px.rrd")
    assert "/camera" in recording.read_entities(path)


def test_planned_path_is_drawn_in_the_robot_frame(episode, rrd):
    rec, _ = episode
    assert "/world/robot/plan" in recording.read_entities(rrd)
    arcs = rec.plan[rec.plan[:, 0] == 2]
    assert len(arcs)                    # the gate was entered along the arc of (38)
    pts = recording.plan_polyline(arcs[0])
    # the arc starts at O' and ends at the gate midpoint C, on the circle round O
    np.testing.assert_allclose(pts[0], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(pts[-1], arcs[0][3:5], atol=1e-9)
    r = np.hypot(pts[:, 0] - arcs[0][1], pts[:, 1] - arcs[0][2])
    np.testing.assert_allclose(r, r[0], rtol=1e-9)


def test_traction_budget_is_sampled_and_logged(episode, rrd):
    rec, _ = episode
    tr = rec.traction[np.isfinite(rec.traction[:, 0])]
    assert len(tr) >= len(rec.traction) // 6
    # a gentle closed loop stays well inside the friction cone: no sliding
    assert 0.0 < tr.max() < 1.0
    assert "/signals/traction/left" in recording.read_entities(rrd)


def test_validation_runs_get_a_recording(tmp_path):
    from beaconbot.studies import validate
    res = validate.run_suite(only=["turn"], out_dir=None, plots=False)
    path = recording.write_validation_recording(res, tmp_path / "validation.rrd")
    ents = recording.read_entities(path)
    for model in ("mujoco", "extended", "paper", "kinematic"):
        assert f"/cases/turn/paths/{model}" in ents
    assert "sim_time" in ents["/cases/turn/position_error/paper"]
