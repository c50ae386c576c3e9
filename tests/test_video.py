"""The episode video: decoded back with imageio (its bundled ffmpeg)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from beaconbot.config.load import load_scenario
from beaconbot.io import video
from beaconbot.episode.loop import run_episode
from beaconbot.sim.render import gl_available
from beaconbot.sim.world import build_world

ROOT = Path(__file__).resolve().parent.parent
W, H, FPS = 320, 240, 10


pytestmark = pytest.mark.skipif(not gl_available(),
                                reason="no OpenGL context (MUJOCO_GL=egl needs libEGL + Mesa)")


@pytest.fixture(scope="module")
def episode():
    sc = load_scenario(ROOT / "scenarios" / "fig10-gate.toml")
    sc = dataclasses.replace(sc, duration=3.0)
    rec = run_episode(sc)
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
    n = int(np.floor(rec.traj[-1, 0] * FPS + 1e-9)) + 1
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
    with_pip = video.render_frame(rec, world, t, size=(W, H), shadows=False)
    without = video.render_frame(rec, world, t, size=(W, H), pip=False, shadows=False)
    pw, ph = (W // 3) & ~1, (H // 3) & ~1
    box = (slice(8, 8 + ph), slice(W - pw - 8, W - 8))
    assert np.abs(with_pip[box].astype(int) - without[box].astype(int)).mean() > 5.0
    outside = (slice(H // 2, H), slice(0, W // 2))
    np.testing.assert_array_equal(with_pip[outside], without[outside])
    # the white border around the inset
    assert (with_pip[8 - 2, W - pw - 8: W - 8] == 255).all()


def test_lit_lamps_are_red_in_the_onboard_view(episode):
    """fig10-gate lights both gate beacons from the start; they are in front of the robot,
    so the onboard inset must contain strongly red pixels."""
    rec, world = episode
    assert rec.lit[0].all()
    f = video.render_frame(rec, world, 0.0, size=(W, H), shadows=False)
    pw, ph = (W // 3) & ~1, (H // 3) & ~1
    inset = f[8:8 + ph, W - pw - 8: W - 8].astype(int)
    red = (inset[..., 0] > 150) & (inset[..., 1] < 80) & (inset[..., 2] < 80)
    assert red.sum() >= 3


def test_frame_rows_map_times_to_rows():
    t = np.arange(0, 201) * 0.01
    times, rows = video.frame_rows(t, 30)
    assert len(times) == 61 and times[-1] == pytest.approx(2.0)
    assert (t[rows] >= times - 1e-9).all() and (t[rows] - times < 0.01 + 1e-9).all()
