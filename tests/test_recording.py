"""The rerun recording: read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import load_scenario
from beaconbot.episode.loop import recorded_filters, run_episode
from beaconbot.io import drawing, recording
from beaconbot.sim.world import build_world

ROOT = Path(__file__).resolve().parent.parent


def _episode(name, duration=None, **camera):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration)
    if camera:
        sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, **camera))
    return run_episode(sc, filters=recorded_filters(sc)), build_world(sc)


@pytest.fixture(scope="module")
def episode():
    return _episode("fig10-gate", 5.0)


@pytest.fixture(scope="module")
def rrd(episode, tmp_path_factory):
    rec, world = episode
    path = tmp_path_factory.mktemp("rrd") / "episode.rrd"
    assert recording.write_recording(rec, world, path) == path
    return path


@pytest.fixture(scope="module")
def gates(tmp_path_factory):
    """The shipped gates episode, its recording and its chunks."""
    rec, world = _episode("gates")
    path = recording.write_recording(rec, world, tmp_path_factory.mktemp("g") / "episode.rrd")
    return rec, path, _chunks(path)


def _chunks(path):
    from rerun.chunk import RrdReader
    by_entity = defaultdict(list)
    for c in RrdReader(path).stream():
        by_entity[c.entity_path].append(c)
    return by_entity


def _column(chunks, name):
    """All rows of one component column (lists of instances) and their sim_time (s),
    sorted by time (stable)."""
    t, v = [], []
    for c in chunks:
        rb = c.to_record_batch()
        if name not in rb.schema.names or "sim_time" not in rb.schema.names:
            continue
        t += [x / 1e9 for x in rb.column("sim_time").cast("int64").to_pylist()]
        v += rb.column(name).to_pylist()
    order = np.argsort(t, kind="stable")
    return np.array(t)[order], [v[i] for i in order]


def _static(chunks, name):
    for c in chunks:
        rb = c.to_record_batch()
        if name in rb.schema.names and "sim_time" not in rb.schema.names:
            return rb.column(name).to_pylist()[0]
    return None


def test_expected_entities_and_timeline(episode, rrd):
    rec, _ = episode
    ents = recording.read_entities(rrd)
    static = ["/world/arena", "/world/robot/hull", "/world/robot/camera",
              "/world/robot/camera/view"]
    timed = ["/world/robot", "/world/beacons", "/world/robot/camera/rays", "/world/trajectory",
             "/world/robot/plan", "/world/robot/target", "/events",
             "/signals/psi", "/signals/v", "/signals/omega", "/signals/voltage/left",
             "/signals/voltage/right", "/signals/current/left", "/signals/current/right",
             "/signals/wheel/left", "/signals/wheel/right", "/signals/traction/left"]
    for e in static:
        assert e in ents, f"missing static entity {e}"
    for e in timed:
        assert e in ents, f"missing entity {e}"
        assert ents[e] == {"sim_time"}, f"{e} timelines {ents[e]}"
    filters = {e[2] for e in rec.estimates}
    assert {"paper", "ekf", "ukf"} <= filters
    for f in filters:
        for b in {int(e[1]) for e in rec.estimates}:
            for suffix in ("", "/cov", "/unbounded"):
                assert f"/world/estimates/{f}/beacon_{b}{suffix}" in ents
            assert f"/errors/{f}/beacon_{b}" in ents
    assert "/errors/crlb/beacon_0" in ents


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
    np.testing.assert_allclose(t, rec.traj[:, 0], atol=1e-9)
    np.testing.assert_allclose([x[0] for x in v], rec.traj[:, 4])
    # estimation error of the ukf for beacon 0 = distance estimate - truth
    rows = [e for e in rec.estimates if e[2] == "ukf" and e[1] == 0]
    t, err = _column(chunks["/errors/ukf/beacon_0"], "Scalars:scalars")
    np.testing.assert_allclose(t, [r[0] for r in rows], atol=1e-9)
    want = [math.hypot(r[3] - r[8], r[4] - r[9]) for r in rows]
    np.testing.assert_allclose([x[0] for x in err], want)


def test_robot_pose_is_logged_at_every_measurement_time(episode, rrd):
    rec, _ = episode
    t, trans = _column(_chunks(rrd)["/world/robot"], "Transform3D:translation")
    assert len(t) < len(rec.traj)          # subsampled
    have = set(np.round(t, 6))
    for m in rec.measurements:
        assert round(m[0], 6) in have
    k = recording.row_at(rec.traj[:, 0], t[-1])
    np.testing.assert_allclose(trans[-1][0][:2], rec.traj[k, 1:3], atol=1e-5)  # float32


def test_a_gates_recording_tells_the_episode(gates):
    """The event log on sim_time (levels), the path growing with time, labelled beacons."""
    rec, _path, chunks = gates
    t, text = _column(chunks["/events"], "TextLog:text")
    _, level = _column(chunks["/events"], "TextLog:level")
    text = [x[0] for x in text]
    for ev in rec.referee.events:
        i = int(np.argmin(abs(t - ev.t)))
        assert abs(t[i] - ev.t) < 1e-6 and any(ev.kind.split("_")[0] in s for s in
                                               np.array(text)[abs(t - ev.t) < 1e-6])
    assert sum("touch" in s for s in text) == 2 and sum("gate passed" in s for s in text) == 2
    assert any(s.startswith("lamps lit: 1 and 2") for s in text)      # the second stage
    assert text[-1].startswith("result: task achieved") and level[-1][0] == "INFO"
    # the path: strips that end at their time; together, up to T, they are the path to T
    ts, strips = _column(chunks["/world/trajectory"], "LineStrips3D:strips")
    assert len(ts) > 100 and ts[0] > 0.0
    for T in (2.0, 9.0, rec.traj[-1, 0]):
        shown = np.concatenate([np.array(s[0])[:, :2] for s, ti in zip(strips, ts) if ti <= T])
        k = recording.row_at(rec.traj[:, 0], T)
        # it reaches where the robot is at T (within a stride of 5 steps) ...
        assert np.min(np.hypot(*(shown - rec.traj[k, 1:3]).T)) < 0.05
        # ... and every point of it is where the robot has already been
        past = rec.traj[:k + 1, 1:3]
        d = np.hypot(*(shown[:, None, :] - past[None, :, :]).transpose(2, 0, 1)).min(1)
        assert d.max() < 1e-5
    # the blueprint keeps the path's history in the map view: a visible range on it
    assert ts[-1] == pytest.approx(rec.traj[-1, 0], abs=1e-6)
    # labelled beacons: index and lamp state, touched ones say so
    tb, labels = _column(chunks["/world/beacons"], "Points3D:labels")
    assert labels[0][0] == "0 lit" and labels[0][1] == "1 dark"
    assert labels[-1][0] == "0 touched" and len(labels[-1]) == len(rec.scenario.beacons)
    _, colors = _column(chunks["/world/beacons"], "Points3D:colors")
    lit_rgba = int.from_bytes(bytes(recording.LIT_COLOR + (255,)), "big")
    for ti, cs in zip(tb, colors):
        k = recording.row_at(rec.traj[:, 0], ti)
        assert [c == lit_rgba for c in cs] == list(rec.lit[k])


def test_blown_up_covariances_are_clipped_to_the_arena(tmp_path):
    """A covariance of 8e17 m^2 (seen on a beacon driven straight at) draws inside the
    arena, flagged unbounded; a tight one is drawn whole and not flagged."""
    rec, world = _episode("fig10-gate", 1.0)
    rows = list(rec.estimates)
    t0 = rows[0][0]
    huge = [(t0, 0, "huge", 1.0, 0.2, 8e17, 1e16, 5e17, 1.0, 0.2),
            (t0 + 0.2, 0, "huge", 1.0, 0.2, 1e-4, 0.0, 1e-4, 1.0, 0.2)]
    rec = dataclasses.replace(rec, estimates=rows + huge)
    path = recording.write_recording(rec, world, tmp_path / "huge.rrd")
    chunks = _chunks(path)
    t, strips = _column(chunks["/world/estimates/huge/beacon_0/cov"], "LineStrips3D:strips")
    box = drawing.arena_box([b.pos for b in rec.scenario.beacons], rec.scenario.robot.start)
    (x0, y0), (x1, y1) = box
    big = np.array(strips[0][0])
    assert big[:, 0].min() >= x0 - 1e-6 and big[:, 0].max() <= x1 + 1e-6
    assert big[:, 1].min() >= y0 - 1e-6 and big[:, 1].max() <= y1 + 1e-6
    assert np.ptp(np.array(strips[1][0])[:, 0]) < 0.2                 # the tight one, whole
    tu, marks = _column(chunks["/world/estimates/huge/beacon_0/unbounded"], "Points3D:positions")
    assert [len(m) for m in marks] == [1, 0]                          # flagged, then cleared
    assert _static(chunks["/world/estimates/huge/beacon_0/unbounded"],
                   "Points3D:labels") == ["unbounded"]


def test_clip_to_box_keeps_what_is_inside():
    polys = drawing.ellipse_polygons([[0.0, 0.0], [0.0, 0.0]],
                                     [np.eye(2) * 1e-3, np.eye(2) * 1e18])
    out, beyond = drawing.clip_to_box(polys, ((-1, -1), (1, 1)))
    assert beyond.tolist() == [False, True]
    np.testing.assert_array_equal(out[0], polys[0])
    assert np.abs(out[1]).max() == pytest.approx(1.0)
    bad = drawing.ellipse_polygons([[0.0, 0.0]], [[[np.inf, 0.0], [0.0, 1.0]]])
    assert drawing.clip_to_box(bad, ((-1, -1), (1, 1)))[1].all()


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
    pm, cm = drawing.body_to_world_many([(1.0, 2.0, math.pi / 2)] * 2, [(1.0, 0.0)] * 2,
                                        [[[4.0, 0.0], [0.0, 1.0]]] * 2)
    np.testing.assert_allclose(pm[1], p, atol=1e-12)
    np.testing.assert_allclose(cm[1], c, atol=1e-12)


def test_the_crlb_uses_the_noise_the_filters_assume(tmp_path):
    """A noise-free camera: the bound uses CameraConfig.filter_sigma (finite, > 0)."""
    rec, world = _episode("fig6-spin", 3.0, noise_deg=0.0)
    path = recording.write_recording(rec, world, tmp_path / "clean.rrd")
    t, val = _column(_chunks(path)["/errors/crlb/beacon_0"], "Scalars:scalars")
    v = np.array([x[0] for x in val])
    assert len(v) > 5 and np.isfinite(v).all() and (v[1:] > 0).all()
    assert v[-1] < v[0]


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


def test_anonymous_runs_get_the_tracker_tab(tmp_path):
    rec, world = _episode("snake-anonymous", 4.0)
    path = recording.write_recording(rec, world, tmp_path / "anon.rrd")
    chunks = _chunks(path)
    tb, n_b = _column(chunks["/tracker/detections/beacon"], "Scalars:scalars")
    tc, n_c = _column(chunks["/tracker/detections/clutter"], "Scalars:scalars")
    clutter = sum(1 for m in rec.measurements if not np.isfinite(m[3]))
    assert sum(x[0] for x in n_c) == clutter > 0
    assert sum(x[0] for x in n_b) == len(rec.measurements) - clutter
    from rerun.chunk import RrdReader
    assert len(RrdReader(path).blueprints()) == 1


def test_a_run_draws_the_robots_tracks_and_their_slots(tmp_path):
    """beaconbot run of an anonymous course: the tracker's tracks at every frame, bound
    to the course's slots as the robot's binding has them."""
    from beaconbot.cli import main
    f = tmp_path / "anon.toml"
    f.write_text((ROOT / "scenarios" / "snake-anonymous.toml").read_text().replace(
        "duration = 60.0", "duration = 8.0"))
    main(["-q", "run", str(f), "--out", str(tmp_path / "o")])
    chunks = _chunks(tmp_path / "o" / "episode.rrd")
    t, labels = _column(chunks["/world/tracks"], "Points3D:labels")
    assert len(t) >= 8 * 5 * 0.9                                   # ~ every frame
    flat = [x for row in labels for x in row]
    assert any("->" in x for x in flat)                            # bound to a slot
    _, strips = _column(chunks["/world/tracks/cov"], "LineStrips3D:strips")
    assert [len(s) for s in strips] == [len(x) for x in labels]
    tc, conf = _column(chunks["/tracker/tracks/confirmed"], "Scalars:scalars")
    assert max(x[0] for x in conf) >= 2


def test_pixels_mode_logs_the_onboard_image(tmp_path):
    from beaconbot.sim.render import gl_available
    if not gl_available():
        pytest.skip("no OpenGL context (EGL) on this machine")
    rec, _ = _episode("fig10-gate", 1.5, mode="pixels")
    assert len(rec.images) >= 7                   # 5 Hz over 1.5 s
    assert rec.images[0][1].shape == (120, 160, 3)
    path = recording.write_recording(rec, None, tmp_path / "px.rrd")
    chunks = _chunks(path)
    t, _ = _column(chunks["/world/robot/camera/view"], "EncodedImage:blob")
    assert len(t) == len(rec.images)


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
    t, targets = _column(_chunks(rrd)["/world/robot/target"], "Points3D:positions")
    k = [recording.row_at(rec.traj[:, 0], ti) for ti in t]
    for kk, tg in zip(k, targets):
        if np.isfinite(rec.plan[kk, 0]):
            want = rec.plan[kk, 1:3] if rec.plan[kk, 0] == 1 else rec.plan[kk, 3:5]
            np.testing.assert_allclose(tg[0][:2], want, atol=1e-5)
        else:
            assert tg == []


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
