"""The `pixels` camera mode: render the onboard camera, find the lit lamps, bearings from
pixel columns.

`PixelCamera` implements `beaconbot.sensors.camera.PixelDetector`. Each `detect(beacons)` call

1. renders the MJCF camera named `camera` at the robot's CURRENT mjData state (whatever
   the last `mj_step` / `mj_forward` / `Robot.set_pose` left in it: mjv_updateScene reads
   the kinematics, nothing is recomputed or written) into an offscreen buffer of
   `width` x `height` pixels, kept as `last_image` ((height, width, 3) uint8, row 0 at
   the top of the picture);
2. thresholds the lit lamp colour (`sim.world.LIT_RGBA`, saturated red; see `red_mask`) and
   labels its 8-connected components with `scipy.ndimage.label`; each component is a blob
   with a centroid (u, v) in pixels; blobs cut by the left or right image edge are
   dropped (their centroid is biased inwards; see `edge_blobs`);
3. turns each blob's centroid column u into a bearing through the pinhole intrinsics;
4. with identities on, associates blobs to the lit beacons listed in `beacons` by
   projecting each lamp centre into the image (`project`) and taking the nearest unused
   blob within `match_px` pixels of the lamp's image disc; with identities off every blob
   is reported as beacon -1.

Image coordinates (pixels): u to the right, v down, origin at the top-left CORNER of the
picture, so pixel (row j, column i) covers [i, i+1) x [j, j+1) and its centre is at
(i + 0.5, j + 0.5). The principal point is the image centre (cx, cy) = (W/2, H/2), which
is where MuJoCo puts it for a camera defined by `fovy` (no `sensorsize`/`focalpixel`).

Intrinsics: MuJoCo's `fovy` is the VERTICAL field of view; the horizontal one follows from
the viewport's aspect A = W/H. The scenario's `[camera] fov_deg` is the HORIZONTAL field
of view, so the constructor sets the model camera's

    fovy = 2 atan(tan(fovx / 2) / A)

(mutating `world.model.cam_fovy`, so every later render of that camera -- the video's
picture in picture included -- shows the same view). The focal length in pixels is then
f = (H/2) / tan(fovy/2) = (W/2) / tan(fovx/2) (square pixels), and a column u sees

    bearing = atan((cx - u) / f)      (rad, positive to the LEFT of the optical axis)

-- the same angle as `beaconbot.geometry.CameraGeometry.bearing`: the camera looks along its
-z axis with x to the right and is level, so a point with camera coordinates p_c is at
u = cx + f p_c.x / (-p_c.z), i.e. (cx - u)/f = -p_c.x / -p_c.z = tan(atan2(-p_c.x, -p_c.z)).

One pixel subtends atan(1/f) at the image centre (f = 80 px, 0.72 deg, for 160 px at 90 deg;
less off-axis).
The blob centroid of a sphere seen off-axis is not exactly the projection of its centre
(the perspective image of a sphere is an ellipse stretched outwards), but for a 4 cm lamp
beyond ~0.5 m the shift is a small fraction of a pixel.

Occlusion comes for free (a hidden lamp leaves no pixels; a half-hidden one moves its
centroid); the renderer draws with reflections and shadows off (the floor's reflection
would be a second, mirrored red blob).

OpenGL: one context, one MjrContext, one MjvScene, created once and reused. The context
comes from `beaconbot.sim.render.offscreen_context` (MuJoCo's MUJOCO_GL backend, with the same
headless EGL fallback as the video) rather than `mujoco.Renderer`, whose backend is fixed
at import and has no such fallback. Raises `beaconbot.sim.render.RenderError` when no context
can be made.
"""

from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np
from scipy import ndimage

from beaconbot.config.arena import LAMP_RADIUS
from beaconbot.errors import BeaconbotError
from beaconbot.sim.render import offscreen_context
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import World

#: 8-connectivity for the blob labelling.
_EIGHT = np.ones((3, 3), bool)


def fovy_for_horizontal(fov_deg: float, width: int, height: int) -> float:
    """MuJoCo `fovy` (deg, vertical) that gives a horizontal field of view `fov_deg` (deg)
    on a width x height picture: 2 atan(tan(fovx/2) / (width/height))."""
    fx = math.radians(fov_deg)
    return math.degrees(2.0 * math.atan(math.tan(fx / 2.0) * height / width))


def red_mask(img: np.ndarray) -> np.ndarray:
    """Pixels (H, W, 3) uint8 that show a lit lamp: red >= 60 and red >= 1.6 max(green,
    blue) + 20. The lit lamp (rgba 1, 0.05, 0.02) renders with r from ~90 (shaded side) to
    255 and g, b below ~50; a lamp smaller than a pixel (beyond ~4 m at f = 80 px) is
    blended with the blue-grey background by the multisampling, e.g. (147, 57, 66), which
    still passes. Nothing else in the scene is that red: the wheel hubs (0.85, 0.55, 0.1)
    have g ~ 0.65 r, the sky, floor, posts and dark lamps are grey or blue."""
    r = img[..., 0].astype(np.int16)
    gb = np.maximum(img[..., 1], img[..., 2]).astype(np.int16)
    return (r >= 60) & (5 * r >= 8 * gb + 100)


class PixelCamera:
    """Bearings to lit lamps from the rendered onboard image (a `PixelDetector`).

    world: the `beaconbot.sim.world.World` the robot lives in (its model is rendered, and its
    `cam_fovy` for the camera `camera` is set from fov_deg); robot: the `Robot` whose
    `data` holds the state to render. width, height: picture size in pixels. fov_deg:
    HORIZONTAL field of view (deg, 0 < fov < 180: a pinhole camera). identities: report
    beacon ids (True) or -1 for every blob (False). match_px: association tolerance
    (pixels) beyond the projected lamp radius. min_pixels: smallest blob (pixels) that
    counts as a detection. edge_blobs: also report blobs that touch the left or right
    image edge (default False: such a lamp is cut by the edge, its centroid lies up to a
    lamp radius inwards, and its centre may well be outside the field of view).

    Attributes after each `detect`/`render`: `last_image` (H, W, 3) uint8 (overwritten by
    the next frame: copy it to keep it), `last_blobs` list of (u, v, n_pixels),
    `frames` (frames rendered), `unmatched` (blobs, summed over frames, that no lit beacon
    claimed with identities on: a merged or half-occluded lamp, or a lamp not in the
    `beacons` list).
    """

    def __init__(self, world: World, robot: Robot, width: int = 160, height: int = 120,
                 fov_deg: float = 90.0, *, identities: bool = True, match_px: float = 3.0,
                 min_pixels: int = 1, edge_blobs: bool = False):
        width, height = int(width), int(height)
        if width < 8 or height < 8:
            raise ValueError(f"picture must be at least 8x8 pixels, got {width}x{height}")
        if not 0.0 < fov_deg < 180.0:
            raise BeaconbotError(f"camera.fov_deg: the pixels mode renders a pinhole camera, "
                                 f"0 < fov_deg < 180, got {fov_deg}")
        self.world, self.robot = world, robot
        self.width, self.height = width, height
        self.fov_deg = float(fov_deg)
        self.identities = bool(identities)
        self.match_px = float(match_px)
        self.min_pixels = int(min_pixels)
        self.edge_blobs = bool(edge_blobs)
        model = self.model = world.model
        cam = self.cam_id = robot.ids.camera
        if np.any(model.cam_sensorsize[cam] != 0):
            raise BeaconbotError("camera 'camera': the pixels mode sets the field of view "
                                 "through fovy; remove sensorsize/focal/resolution from the MJCF")
        self.fovy_deg = fovy_for_horizontal(fov_deg, width, height)
        model.cam_fovy[cam] = self.fovy_deg
        #: focal length (pixels) and principal point (pixels, image centre)
        self.f = (height / 2.0) / math.tan(math.radians(self.fovy_deg) / 2.0)
        self.cx, self.cy = width / 2.0, height / 2.0

        self._gl, self._ctx = offscreen_context(model, width, height,
                                                mujoco.mjtFontScale.mjFONTSCALE_100)
        self._opt, self._pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        self._scene = mujoco.MjvScene(model, 1000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._buf = np.zeros((height, width, 3), np.uint8)
        self.last_image = np.zeros((height, width, 3), np.uint8)
        self.last_blobs: list[tuple[float, float, int]] = []
        self.frames = 0
        self.unmatched = 0

    # -- intrinsics ----------------------------------------------------------------------
    @property
    def pixel_angle(self) -> float:
        """atan(1/f) (rad): the angle one pixel subtends at the image centre."""
        return math.atan(1.0 / self.f)

    def column_to_bearing(self, u):
        """Pixel column u (continuous, pixels from the left edge) -> bearing (rad, left +)."""
        return np.arctan((self.cx - np.asarray(u, float)) / self.f)

    def bearing_to_column(self, bearing):
        """Inverse of `column_to_bearing`: bearing (rad, |b| < pi/2) -> column u (pixels)."""
        return self.cx - self.f * np.tan(np.asarray(bearing, float))

    def project(self, points_world) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) m -> (uv (N, 2) pixels, depth (N,) m along the optical axis)
        with the camera pose of `robot.camera_pose()`; depth <= 0: behind the camera (its
        uv is NaN)."""
        pos, R = self.robot.camera_pose()
        pc = (np.atleast_2d(np.asarray(points_world, float)) - pos) @ R   # = R^T (p - pos)
        depth = -pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.f * pc[:, 0] / depth
            v = self.cy - self.f * pc[:, 1] / depth    # camera y is up, rows go down
        uv = np.stack([u, v], -1)
        uv[depth <= 0] = np.nan
        return uv, depth

    def lamp_positions(self, beacons: Sequence[int]) -> np.ndarray:
        """World positions (N, 3) m of the lamps of `beacons`, as last computed by MuJoCo's
        kinematics (what the renderer draws)."""
        g = self.world.lamp_geoms[np.asarray(list(beacons), int)]
        return self.robot.data.geom_xpos[g].copy()

    # -- image ---------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        """Render the onboard camera now; returns `last_image` (H, W, 3) uint8, top row
        first."""
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, self.robot.data, self._opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._ctx)
        self.last_image[:] = self._buf[::-1]        # OpenGL rows count from the bottom
        self.frames += 1
        return self.last_image

    def blobs(self, img: np.ndarray | None = None) -> list[tuple[float, float, int]]:
        """Lit-lamp blobs of img (default `last_image`): (u, v, n_pixels) per 8-connected
        component of `red_mask` with at least `min_pixels` pixels and (unless
        `edge_blobs`) not touching the left or right edge; (u, v) is the centroid in
        pixels (pixel centres at i + 0.5), sorted by u."""
        img = self.last_image if img is None else img
        mask = red_mask(img)
        labels, n = ndimage.label(mask, structure=_EIGHT)
        if n == 0:
            return []
        idx = np.arange(1, n + 1)
        count = ndimage.sum_labels(mask, labels, idx)
        rows, cols = np.indices(mask.shape, dtype=float)
        u = ndimage.sum_labels(cols, labels, idx) / count + 0.5
        v = ndimage.sum_labels(rows, labels, idx) / count + 0.5
        keep = count >= self.min_pixels
        if not self.edge_blobs:        # a lamp cut by the left/right edge: centroid biased
            sl = ndimage.find_objects(labels)
            keep &= np.array([s[1].start > 0 and s[1].stop < mask.shape[1] for s in sl])
        out = [(float(a), float(b), int(c)) for a, b, c, k in zip(u, v, count, keep) if k]
        return sorted(out)

    # -- the PixelDetector hook ------------------------------------------------------------
    def detect(self, beacons: Sequence[int]) -> list[tuple[int, float]]:
        """Render, find the blobs, return [(beacon, bearing rad)].

        beacons: ids of the lit beacons (candidates for association). Identities on: at
        most one blob per beacon, sorted by beacon id. Lamps are taken nearest (to the
        camera) first -- where two lamps' images overlap, the nearer one is in front and
        owns the merged blob -- and each takes the nearest unclaimed blob whose centroid
        lies within (projected lamp radius + match_px) pixels of its projected centre. Identities off: every blob,
        beacon -1, left to right.
        """
        self.render()
        blobs = self.last_blobs = self.blobs()
        if not self.identities:
            return [(-1, float(self.column_to_bearing(u))) for u, _, _ in blobs]
        ids = [int(b) for b in beacons]
        if not blobs or not ids:
            self.unmatched += len(blobs)
            return []
        uv, depth = self.project(self.lamp_positions(ids))
        with np.errstate(divide="ignore", invalid="ignore"):
            tol = np.where(depth > 0, self.f * LAMP_RADIUS / depth, 0.0) + self.match_px
        buv = np.array([(u, v) for u, v, _ in blobs])
        dist = np.linalg.norm(uv[:, None, :] - buv[None, :, :], axis=-1)   # (beacons, blobs)
        dist = np.where(np.isfinite(dist) & (dist <= tol[:, None]), dist, np.inf)
        out, used_k = [], set()
        # nearest lamp first: where two lamps' images overlap, the nearer one is in front
        for i in np.argsort(np.where(depth > 0, depth, np.inf), kind="stable"):
            free = [k for k in np.argsort(dist[i], kind="stable")
                    if np.isfinite(dist[i, k]) and k not in used_k]
            if free:
                used_k.add(free[0])
                out.append((ids[i], float(self.column_to_bearing(blobs[free[0]][0]))))
        self.unmatched += len(blobs) - len(used_k)
        return sorted(out)

    # -- cleanup -------------------------------------------------------------------------
    def close(self) -> None:
        """Free the OpenGL resources (the object cannot render afterwards)."""
        if getattr(self, "_ctx", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None
            self._gl.free()
            self._gl = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
