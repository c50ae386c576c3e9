"""Offscreen episode video (`episode.mp4`) rendered by MuJoCo's renderer, with the story
of the episode drawn over it (`beaconbot.io.video_overlay`).

`render_video(rec, world, path)` is a KINEMATIC REPLAY of the record: for each video frame
at simulated time t_i = i / fps it places the robot at the recorded pose of the axle
midpoint (x, y in m, heading in rad; `Robot.set_pose`, so the wheels do not spin and the
chassis sits at its rest height), moves moving beacons to their recorded positions, colours
the lamps lit/dark from the record's lit mask, and renders

- the main view (`view`): a camera following the chassis from behind-above ("tracking"),
  a fixed camera over the whole arena ("overhead", with each filter's estimates and their
  95 % ellipses drawn on the floor), or the robot's own camera ("onboard");
- picture in picture (top right, 45 % of the width, the camera's 4:3): the robot's
  onboard camera (the MJCF camera named `camera`, at the scenario's horizontal field of
  view), or in the onboard view the arena from above;
- the overlays: beacon numbers and lamp state, the status line (time, stage, events), a
  banner at each event, and a result card held for `card_s` seconds after the end.

No physics is stepped: the video shows exactly the poses the episode recorded (every
control step, 100 Hz by default), sampled at the video's frame times.

Frames are encoded to MP4 (H.264, yuv420p) by the ffmpeg binary bundled with
imageio-ffmpeg, so it works offline. Needs an OpenGL context: set `MUJOCO_GL=egl` on a
headless machine (Mesa's llvmpipe works).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import mujoco
import numpy as np

from beaconbot.sim.render import SHADOW_SIZE, RenderError, offscreen_context  # noqa: F401 (RenderError: part of this API)
from beaconbot.io.files import unique_temp
from beaconbot.sim.robot import Robot

VIEWS = ("tracking", "overhead", "onboard")
PIP_SHARE = 0.45          # of the frame's width


def top_margin(height: int) -> int:
    """Pixels between the frame's top and the inset: room for the status line."""
    return max(24, height // 40 + 14)


def frame_rows(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(frame times (N,) s, trajectory row per frame (N,)): frames at i / fps from 0 to
    the last recorded time, each mapped to the first row at or after it."""
    t = np.asarray(t, float)
    n = int(math.floor(t[-1] * fps + 1e-9)) + 1
    times = np.arange(n) / fps
    rows = np.clip(np.searchsorted(t, times - 1e-9), 0, len(t) - 1)
    return times, rows


def _overhead(rec) -> mujoco.MjvCamera:
    xy = [rec.traj[:, 1:3]]
    if rec.beacons_world is not None and rec.beacons_world.size:
        xy.append(rec.beacons_world.reshape(-1, 2))
    p = np.concatenate(xy)
    lo, hi = p.min(0) - 0.4, p.max(0) + 0.4
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0)
    cam.distance = 1.25 * max(hi[0] - lo[0], hi[1] - lo[1], 1.0)
    cam.elevation = -70.0
    cam.azimuth = 90.0
    return cam


def _camera(robot: Robot, rec, view: str) -> mujoco.MjvCamera:
    if view == "overhead":
        return _overhead(rec)
    cam = mujoco.MjvCamera()
    if view == "tracking":
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = robot.ids.chassis
        cam.distance = 2.6
        cam.elevation = -35.0
        cam.azimuth = -150.0 + math.degrees(rec.traj[0, 3]) + 180.0
    elif view == "onboard":
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = robot.ids.camera
    else:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    return cam


class _Replay:
    """Places the model at a record's row k and draws the composed frame.

    One OpenGL context and one offscreen buffer: the main view is rendered into the full
    viewport, the inset into a sub-viewport of the same buffer, the frame is read back
    once and the overlays are drawn on it. (Two `mujoco.Renderer`s, one per view, were
    ~2x slower on llvmpipe.)
    """

    def __init__(self, rec, world, size, view, pip, shadows, summary=None, overlays=True):
        from beaconbot.io.video_overlay import Story
        from beaconbot.sim.pixels import fovy_for_horizontal

        width, height = int(size[0]), int(size[1])
        if width < 64 or height < 48:
            raise ValueError(f"size must be at least 64x48 pixels, got {width}x{height}")
        self.rec, self.world, self.w, self.h, self.view = rec, world, width, height, view
        model = self.model = world.model
        model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
        self.gl, self.ctx = offscreen_context(model, width, height,
                                              mujoco.mjtFontScale.mjFONTSCALE_150)
        self.robot = Robot(model)
        self.opt, self.pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        flags = mujoco.mjtRndFlag
        self.scene = mujoco.MjvScene(model, 2000)
        self.scene.flags[flags.mjRND_REFLECTION] = False   # it draws the scene twice
        self.scene.flags[flags.mjRND_SHADOW] = bool(shadows)
        self.cam = _camera(self.robot, rec, view)
        self.full = mujoco.MjrRect(0, 0, width, height)
        self.pip = bool(pip)
        cid = self.robot.ids.camera
        self._fovy = float(model.cam_fovy[cid])
        pw = int(width * PIP_SHARE) & ~1
        ph = (pw * 3 // 4) & ~1
        # the onboard camera at the scenario's horizontal field of view
        fov = fovy_for_horizontal(rec.scenario.camera.fov_deg,
                                  *((width, height) if view == "onboard" else (pw, ph)))
        model.cam_fovy[cid] = fov
        if self.pip:
            top = top_margin(height)        # below the overlays' status line
            self.sub = mujoco.MjrRect(width - pw - 8, height - ph - top, pw, ph)
            self.border = mujoco.MjrRect(width - pw - 10, height - ph - top - 2, pw + 4, ph + 4)
            self.inset = _camera(self.robot, rec, "overhead" if view == "onboard" else "onboard")
            self.scene_pip = mujoco.MjvScene(model, 2000)
            self.scene_pip.flags[flags.mjRND_REFLECTION] = False
            self.scene_pip.flags[flags.mjRND_SHADOW] = False
        self.rgb = np.zeros((height, width, 3), np.uint8)
        self.moving = rec.beacons_world is not None and len(rec.beacons_world) > 1
        self.prev_lit = None
        self.pip_pixels = None
        self.story = Story(rec, summary) if overlays else None

    def draw(self, k: int, *, pip: bool = True, card: bool = False) -> np.ndarray:
        """The frame (height, width, 3) uint8 at trajectory row k. pip=False re-uses the
        last inset picture instead of rendering it again; card: the result card over it."""
        rec, world, robot, model = self.rec, self.world, self.robot, self.model
        x, y, phi = rec.traj[k, 1:4]
        robot.set_pose(float(x), float(y), float(phi))
        if self.moving:
            robot.data.mocap_pos[world.beacon_mocap, :2] = rec.beacons_world[k]
            mujoco.mj_kinematics(model, robot.data)
            mujoco.mj_camlight(model, robot.data)
        if rec.lit is not None:
            lit = rec.lit[k]
            if self.prev_lit is None or np.any(lit != self.prev_lit):
                world.set_lit(lit)
                self.prev_lit = lit.copy()
        self.gl.make_current()
        cat = mujoco.mjtCatBit.mjCAT_ALL
        mujoco.mjv_updateScene(model, robot.data, self.opt, self.pert, self.cam, cat, self.scene)
        mujoco.mjr_render(self.full, self.scene, self.ctx)
        fresh = self.pip and (pip or self.pip_pixels is None)
        if fresh:
            mujoco.mjv_updateScene(model, robot.data, self.opt, self.pert, self.inset, cat,
                                   self.scene_pip)
            mujoco.mjr_rectangle(self.border, 1.0, 1.0, 1.0, 1.0)
            mujoco.mjr_render(self.sub, self.scene_pip, self.ctx)
        mujoco.mjr_readPixels(self.rgb, None, self.full, self.ctx)
        if self.pip:
            b = self.border            # OpenGL rows count from the bottom
            block = (slice(b.bottom, b.bottom + b.height), slice(b.left, b.left + b.width))
            if fresh:
                self.pip_pixels = self.rgb[block].copy()
            else:
                self.rgb[block] = self.pip_pixels
        frame = self.rgb[::-1]
        if self.story is None:
            return frame
        return self._overlays(frame, k, card)

    def _overlays(self, frame, k: int, card: bool) -> np.ndarray:
        from PIL import Image

        from beaconbot.io.video_overlay import draw_overlays
        img = Image.fromarray(np.ascontiguousarray(frame))
        pip_cam = pip_rect = None
        if self.pip:
            s = self.sub
            pip_cam = self.scene_pip.camera[0]
            pip_rect = (s.left, self.h - s.bottom - s.height, s.width, s.height)
        draw_overlays(img, self.story, k, self.scene.camera[0], (0, 0, self.w, self.h),
                      pip_cam=pip_cam, pip_rect=pip_rect, estimates=self.view == "overhead",
                      card=card)
        return np.asarray(img)

    def close(self):
        self.model.cam_fovy[self.robot.ids.camera] = self._fovy
        self.ctx.free()
        self.gl.free()


def render_video(rec, world, path, *, fps: int = 30, size: tuple[int, int] = (640, 480),
                 view: str = "tracking", pip: bool = True, pip_every: int = 2,
                 shadows: bool = False, progress=None, summary: dict | None = None,
                 overlays: bool = True, card_s: float = 2.0) -> Path:
    """Render the record as an MP4 at `path` and return the path.

    rec: `beaconbot.episode.record.EpisodeRecord` (all its rows); world: the
    `beaconbot.sim.world.World` it ran in (its model is used for rendering; its lamp
    colours are changed per frame and left at the record's final lit state). fps: frames
    per simulated second (the video plays in real time); the video has floor(t_end * fps)
    + 1 frames of the episode, then the last one held `card_s` seconds under the result
    card (overlays only). size: (width, height) in pixels (multiples of 16 suit H.264).
    view: "tracking", "overhead" or "onboard". pip: draw the inset (top right);
    pip_every: render it every n-th frame and repeat it in between (the inset costs
    almost a full frame on llvmpipe at any size; the real camera samples at 5 Hz anyway,
    so 15 fps loses nothing). shadows: cast shadows in the main view (about twice the
    render time on llvmpipe). summary: the episode's summary (default rec.summary()).
    overlays: draw the story over the picture. progress: optional callable(i, n_frames).
    The file is written under a temporary name and renamed into place.
    """
    import imageio.v2 as imageio

    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    replay = _Replay(rec, world, size, view, pip, shadows, summary, overlays)
    _times, rows = frame_rows(rec.traj[:, 0], fps)
    held = int(round(card_s * fps)) if overlays else 0
    tmp = unique_temp(path, ".mp4")              # a unique name; the encoder wants .mp4
    writer = None
    try:
        writer = imageio.get_writer(tmp, fps=fps, codec="libx264", pixelformat="yuv420p",
                                    quality=6, macro_block_size=16, ffmpeg_log_level="error")
        n = len(rows) + held
        for i, k in enumerate(rows):
            writer.append_data(replay.draw(int(k), pip=(i % max(1, int(pip_every)) == 0)))
            if progress is not None:
                progress(i, n)
        if held:
            last = replay.draw(int(rows[-1]), card=True)
            for j in range(held):
                writer.append_data(last)
                if progress is not None:
                    progress(len(rows) + j, n)
        writer.close()
        writer = None
        os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.close()
        tmp.unlink(missing_ok=True)
        replay.close()
    return path


def render_frame(rec, world, t: float, *, size=(640, 480), view="tracking", pip=True,
                 shadows=True, overlays=True, card=False, summary=None) -> np.ndarray:
    """One frame (height, width, 3) uint8 as `render_video` draws it at simulated time
    t (s) (for pictures in the documentation and tests)."""
    k = int(min(np.searchsorted(rec.traj[:, 0], t - 1e-9), len(rec.traj) - 1))
    replay = _Replay(rec, world, size, view, pip, shadows, summary, overlays)
    try:
        return np.array(replay.draw(k, card=card))
    finally:
        replay.close()
