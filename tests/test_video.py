"""The episode video: decoded back with imageio (its bundled ffmpeg); the overlays
checked on the pixels where they are drawn."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import load_scenario
from beaconbot.episode.loop import recorded_filters, run_episode
from beaconbot.io import video
from beaconbot.io.video_overlay import project
from beaconbot.sim.render import gl_available
from beaconbot.sim.world import build_world

ROOT = Path(__file__).resolve().parent.parent
W, H, FPS = 320, 240, 10


pytestmark = pytest.mark.skipif(not gl_available(),
                                reason="no OpenGL context (MUJOCO_GL=egl needs libEGL + Mesa)")


def _inset():
    pw = int(W * video.PIP_SHARE) & ~1
    ph = (pw * 3 // 4) & ~1
    top = video.top_margin(H)
    return (slice(top, top + ph), slice(W - pw - 8, W - 8)), pw, ph, top


@pytest.fixture(scope="module")
def episode():
    sc = load_scenario(ROOT / "scenarios" / "fig10-gate.toml")
    sc = dataclasses.replace(sc, duration=3.0)
    rec = run_episode(sc)
    return rec, build_world(sc)


@pytest.fixture(scope="module")
def gates():
    """The gates episode (a touch at 3.43 s), with the filters recorded."""
    sc = load_scenario(ROOT / "scenarios" / "gates.toml")
    rec = run_episode(sc, filters=recorded_filters(sc))
    return rec, build_world(sc)


@pytest.fixture(scope="module")
def frames(episode, tmp_path_factory):
    import imageio.v2 as imageio
    rec, world = episode
    path = tmp_path_factory.mktemp("mp4") / "episode.mp4"
    assert video.render_video(rec, world, path, fps=FPS, size=(W, H)) == path
    reader = imageio.get_reader(path)
    try:
        out = np.stack([np.asarray(f) for f in reader])
    finally:
        reader.close()
    return out


def test_frame_count_and_size(episode, frames):
    rec, _ = episode
    n = int(np.floor(rec.traj[-1, 0] * FPS + 1e-9)) + 1 + 2 * FPS       # + the result card
    assert frames.shape == (n, H, W, 3)


def test_frames_are_not_blank(frames):
    for f in frames[:: max(1, len(frames) // 5)]:
        assert f.std() > 10.0                    # a real picture, not one flat colour
        assert 10 < f.mean() < 245


def test_frames_change_over_time(frames):
    diffs = np.abs(frames[1:].astype(int) - frames[:-1].astype(int)).mean(axis=(1, 2, 3))
    assert np.count_nonzero(diffs > 0.05) > len(diffs) // 2
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 2.0


def test_picture_in_picture_shows_the_onboard_camera(episode):
    rec, world = episode
    t = rec.traj[-1, 0]
    kw = dict(size=(W, H), shadows=False, overlays=False)
    with_pip = video.render_frame(rec, world, t, **kw)
    without = video.render_frame(rec, world, t, pip=False, **kw)
    box, pw, ph, top = _inset()
    assert np.abs(with_pip[box].astype(int) - without[box].astype(int)).mean() > 5.0
    outside = (slice(H // 2 + 40, H), slice(0, W // 2))
    np.testing.assert_array_equal(with_pip[outside], without[outside])
    assert (with_pip[top - 2, W - pw - 8: W - 8] == 255).all()    # the white border
    assert pw >= 0.4 * W                                          # a larger inset


def test_lit_lamps_are_red_in_the_onboard_view(episode):
    """fig10-gate lights both gate beacons from the start; they are in front of the robot,
    so the onboard inset must contain strongly red pixels."""
    rec, world = episode
    assert rec.lit[0].all()
    f = video.render_frame(rec, world, 0.0, size=(W, H), shadows=False, overlays=False)
    box, *_ = _inset()
    inset = f[box].astype(int)
    red = (inset[..., 0] > 150) & (inset[..., 1] < 80) & (inset[..., 2] < 80)
    assert red.sum() >= 3


def _boxes(f, color, tol=40):
    """Pixels of one overlay colour (the label boxes, the banner)."""
    return (np.abs(f.astype(int) - np.array(color)).sum(-1) < tol)


def test_overlays_change_with_the_events(gates):
    """Before and after the touch of beacon 0 (3.43 s): its label box turns from red (lit)
    to green (touched), a banner appears and the status line counts the event."""
    from beaconbot.io.video_overlay import BANNER, DONE, LIT
    rec, world = gates
    t_touch = next(e.t for e in rec.referee.events if e.kind == "touch")
    kw = dict(size=(640, 480), shadows=False, view="tracking")
    before = video.render_frame(rec, world, t_touch - 0.3, **kw)
    after = video.render_frame(rec, world, t_touch + 0.2, **kw)
    raw = video.render_frame(rec, world, t_touch + 0.2, overlays=False, **kw)
    banner = (slice(30, 80), slice(120, 230))
    assert _boxes(after[banner], BANNER["touch"]).mean() > 0.3
    assert _boxes(before[banner], BANNER["touch"]).mean() < 0.01
    status = (slice(0, 20), slice(0, 300))
    assert np.abs(after[status].astype(int) - raw[status].astype(int)).mean() > 20
    assert np.abs(before[status].astype(int) - after[status].astype(int)).mean() > 1
    assert _boxes(before, LIT).sum() > 100 and _boxes(after, DONE).sum() > 100
    # the card after the end
    card = video.render_frame(rec, world, rec.traj[-1, 0], card=True, **kw)
    end = video.render_frame(rec, world, rec.traj[-1, 0], **kw)
    mid = (slice(200, 280), slice(150, 490))
    assert np.abs(card[mid].astype(int) - end[mid].astype(int)).mean() > 20


def test_labels_sit_on_the_beacons(gates):
    """The projection the labels use puts a lit lamp where MuJoCo drew it red."""
    from beaconbot.config.arena import LAMP_HEIGHT
    rec, world = gates
    rep = video._Replay(rec, world, (640, 480), "overhead", False, False, None, False)
    try:
        f = rep.draw(0)
        bw = rec.beacons_world[0]
        uv, ok = project(rep.scene.camera[0], [[*bw[0], LAMP_HEIGHT]], 640, 480)
        assert ok[0]
        u, v = np.round(uv[0]).astype(int)
        patch = f[v - 6:v + 7, u - 6:u + 7].astype(int)
        red = (patch[..., 0] > 150) & (patch[..., 1] < 90)
        assert red.sum() >= 3
    finally:
        rep.close()


@pytest.mark.parametrize("view", ["overhead", "onboard"])
def test_every_view_renders(gates, view):
    rec, world = gates
    f = video.render_frame(rec, world, 9.0, size=(W, H), shadows=False, view=view)
    assert f.shape == (H, W, 3) and f.std() > 10
    with pytest.raises(ValueError):
        video.render_frame(rec, world, 9.0, size=(W, H), view="sideways")


def test_the_run_command_makes_the_video(tmp_path):
    from beaconbot.cli import main
    f = tmp_path / "g.toml"
    f.write_text((ROOT / "scenarios" / "gates.toml").read_text().replace(
        "duration = 60.0", "duration = 1.0"))
    assert main(["-q", "run", str(f), "--out", str(tmp_path / "o"), "--video-view",
                 "overhead"]) == 1
    assert (tmp_path / "o" / "episode.mp4").stat().st_size > 1000
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".")]


def test_frame_rows_map_times_to_rows():
    t = np.arange(0, 201) * 0.01
    times, rows = video.frame_rows(t, 30)
    assert len(times) == 61 and times[-1] == pytest.approx(2.0)
    assert (t[rows] >= times - 1e-9).all() and (t[rows] - times < 0.01 + 1e-9).all()
