"""The camera: pure bearing geometry, and a stateful bearing sensor.

Frames and sign conventions (docs/estimation.md):
- Body frame O'X'Y': origin at the axle midpoint, X' forward, Y' left (paper, Kinematics).
- The camera sits on the X' axis at x' = -d (d = `[camera] offset_d`, metres; d > 0 is
  behind the axle) and looks along +X'. This is where the paper's formula (26)
  alpha = atan2(y', x' + d) puts it (errata 4: the text's "(0, -d)" is wrong).
- A bearing alpha (rad) is measured from the optical axis, positive to the left
  (counter-clockwise seen from above), in (-pi, pi].

`BearingSensor` adds rate, Gaussian noise, field of view, latency, dropouts and outliers
with its own `np.random.Generator`, and reports bearings only for visible beacons.
Occlusion and the `pixels` mode need MuJoCo; they plug in through the `occluder` and
`detector` hooks (see `Occluder`, `PixelDetector`), which the MuJoCo runner provides.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from beaconbot.errors import BeaconbotError


def wrap_angle(a):
    """Wrap angles (rad) to [-pi, pi); works on scalars and arrays."""
    return (np.asarray(a, float) + np.pi) % (2.0 * np.pi) - np.pi


_TWO_PI = 2.0 * math.pi


def wrap_angle_float(a: float) -> float:
    """`wrap_angle` of one number as a plain float: the same value bit for bit (Python's
    float % and numpy's remainder are both fmod with the sign of the divisor), without
    numpy's overhead on a scalar."""
    return (float(a) + math.pi) % _TWO_PI - math.pi


@dataclass(frozen=True)
class CameraGeometry:
    """Where the camera is and what it sees. offset_d in m, fov_deg full horizontal angle."""

    offset_d: float = 0.0
    fov_deg: float = 90.0

    @property
    def half_fov(self) -> float:
        return math.radians(self.fov_deg) / 2.0

    @property
    def pinhole(self) -> bool:
        """A camera with fov <= 180 deg is a pinhole camera: it cannot see behind itself."""
        return self.fov_deg <= 180.0

    def bearing(self, pos_body):
        """Bearing (26): alpha = atan2(y', x' + d). pos_body (..., 2) in m -> (...) rad."""
        p = np.asarray(pos_body, float)
        return np.arctan2(p[..., 1], p[..., 0] + self.offset_d)

    def camera_range(self, pos_body):
        """Distance (m) from the camera to each point (..., 2)."""
        p = np.asarray(pos_body, float)
        return np.hypot(p[..., 0] + self.offset_d, p[..., 1])

    def in_front(self, pos_body):
        """True where the point is in front of the camera's image plane (x' + d > 0)."""
        p = np.asarray(pos_body, float)
        return p[..., 0] + self.offset_d > 0.0

    def in_fov(self, pos_body, bearing=None):
        """True where the point is inside the horizontal field of view (and in front for a
        pinhole camera). bearing: `self.bearing(pos_body)` if the caller has it already."""
        a = self.bearing(pos_body) if bearing is None else bearing
        ok = np.abs(a) <= self.half_fov
        if self.pinhole:
            ok &= self.in_front(pos_body)
        return ok

    def bearing_jacobian(self, pos_body):
        """d alpha / d(x', y') = [-y', x' + d] / r_c^2 (1/m), shape (..., 2)."""
        p = np.asarray(pos_body, float)
        cx, cy = p[..., 0] + self.offset_d, p[..., 1]
        r2 = cx * cx + cy * cy
        return np.stack([-cy / r2, cx / r2], axis=-1)


def world_to_body(points_world, pose):
    """Points (..., 2) in the world frame -> body frame of pose (x, y, heading) (T (1)^-1)."""
    x, y, phi = pose
    c, s = math.cos(phi), math.sin(phi)
    p = np.asarray(points_world, float)
    if p.ndim == 2 and len(p) <= 32:
        # a few points (the closed loop's beacons): plain floats, the same arithmetic
        # (numpy's elementwise float64 ops round exactly as Python's), less overhead
        out = [(c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y))
               for px, py in p.tolist()]
        return np.array(out).reshape(-1, 2)
    p = p - np.array([x, y])
    px, py = p[..., 0], p[..., 1]
    out = np.empty(p.shape)
    out[..., 0] = c * px + s * py
    out[..., 1] = -s * px + c * py
    return out


@dataclass(frozen=True)
class Measurement:
    """One reported bearing. beacon = -1 for clutter (a false detection)."""

    t: float  # s, capture time
    beacon: int
    bearing: float  # rad, as reported (noisy)
    bearing_true: float  # rad, NaN for clutter
    t_arrival: float  # s, capture time + latency


class Occluder(Protocol):
    """Hook for line of sight (the MuJoCo runner implements it with mj_ray)."""

    def visible(self, beacons: Sequence[int]) -> np.ndarray:  # bool per beacon
        ...


class PixelDetector(Protocol):
    """Hook for `mode = "pixels"`: render the onboard camera, find the lit beacons' blobs,
    return (beacon, bearing) pairs (beacon -1 when identities are off)."""

    def detect(self, beacons: Sequence[int]) -> list[tuple[int, float]]:
        ...


class BearingSensor:
    """The camera as a sensor: frames at `rate_hz`, bearing noise, fov, latency, dropouts.

    Randomness comes only from `rng`, drawn in a fixed order per frame, so a seed fixes the
    measurement sequence. Use `step(t, beacons_body)` in a closed loop (returns the
    measurements whose arrival time has come), or `measure_sequence(...)` when the true
    trajectory is known beforehand (kinematic runs, Monte Carlo).
    """

    def __init__(self, camera, rng: np.random.Generator, *, occluder: Occluder | None = None,
                 detector: PixelDetector | None = None):
        """camera: a `scenario.CameraConfig` (or anything with the same attributes)."""
        self.cfg = camera
        self.geometry = CameraGeometry(camera.offset_d, camera.fov_deg)
        self.rng = rng
        self.occluder = occluder
        self.detector = detector
        if camera.mode == "pixels" and detector is None:
            raise BeaconbotError("camera.mode: 'pixels' needs the MuJoCo renderer "
                                 "(no pixel detector given); use mode = \"geometric\"")
        self.period = 1.0 / camera.rate_hz
        self._next_frame = 0.0
        self._frame = 0
        self._queue: deque[Measurement] = deque()
        self.frames = 0
        self.dropped_frames = 0

    # -- one frame ---------------------------------------------------------------------
    def _draws(self, n: int):
        """The random numbers of one frame for n beacons, always all of them (fixed order)."""
        r = self.rng
        return (r.random(), r.random(n), r.standard_normal(n), r.random(n),
                r.uniform(-1.0, 1.0, n), r.poisson(self.cfg.clutter_rate), )

    def frame(self, t: float, beacons_body, beacon_ids: Sequence[int] | None = None) -> list[Measurement]:
        """Take one frame now: beacons_body (B, 2) lit beacons in the body frame (m)."""
        cfg, g = self.cfg, self.geometry
        pts = np.atleast_2d(np.asarray(beacons_body, float)).reshape(-1, 2)
        ids = list(range(len(pts))) if beacon_ids is None else list(beacon_ids)
        drop, det, noise, outl, outv, n_clutter = self._draws(len(pts))
        # (no draw at all for no clutter: a size-0 draw leaves the generator as it is)
        clutter = self.rng.uniform(-1.0, 1.0, n_clutter) * g.half_fov if n_clutter else ()
        self.frames += 1
        if drop < cfg.dropout_probability:
            self.dropped_frames += 1
            return []
        true = g.bearing(pts)
        vis = g.in_fov(pts, bearing=true).tolist()
        if self.occluder is not None:
            # line of sight only where the field of view lets the beacon in
            k_in = [k for k, v in enumerate(vis) if v]
            if k_in:
                seen = np.asarray(self.occluder.visible([ids[k] for k in k_in]), bool).tolist()
                for k, v in zip(k_in, seen):
                    vis[k] = v
        ta = t + cfg.latency_s
        out = []
        if self.detector is not None:  # pixels mode: the detector gives the bearings
            for b, a in self.detector.detect(ids):
                k = ids.index(b) if b in ids else -1
                out.append(Measurement(t, b, float(a), float(true[k]) if k >= 0 else math.nan, ta))
        else:
            # plain floats per beacon (the same arithmetic as on numpy scalars)
            p_det, sigma, p_out = cfg.detection_probability, cfg.sigma, cfg.outlier_probability
            true_l = true.tolist()
            for k, (b, v, dk, nk, ok_, ov) in enumerate(zip(ids, vis, det.tolist(),
                                                           noise.tolist(), outl.tolist(),
                                                           outv.tolist())):
                if not v or dk >= p_det:
                    continue
                a = true_l[k] + sigma * nk
                if ok_ < p_out:
                    a = ov * g.half_fov
                out.append(Measurement(t, b if cfg.identities else -1, wrap_angle_float(a),
                                       true_l[k], ta))
        for a in clutter:
            out.append(Measurement(t, -1, float(a), math.nan, ta))
        return out

    # -- closed loop -------------------------------------------------------------------
    def due(self, t: float) -> bool:
        """True if `step(t, ...)` would take a frame or deliver a measurement -- so a
        closed loop can skip computing the beacons' positions on the other steps."""
        eps = 1e-9 * max(1.0, abs(t))
        return t + eps >= self._next_frame or bool(
            self._queue and self._queue[0].t_arrival <= t + eps)

    def step(self, t: float, beacons_body, beacon_ids: Sequence[int] | None = None) -> list[Measurement]:
        """Advance to time t (s): take a frame if one is due, return what has arrived."""
        eps = 1e-9 * max(1.0, abs(t))
        while t + eps >= self._next_frame:
            self._queue.extend(self.frame(self._next_frame, beacons_body, beacon_ids))
            self._frame += 1
            self._next_frame = self._frame * self.period
        out = []
        while self._queue and self._queue[0].t_arrival <= t + eps:
            out.append(self._queue.popleft())
        return out

    # -- whole trajectory at once ------------------------------------------------------
    def frame_times(self, duration: float) -> np.ndarray:
        """Capture times 0, 1/rate, ... <= duration (s)."""
        n = int(math.floor(duration * self.cfg.rate_hz + 1e-9))
        return np.arange(n + 1) * self.period

    def measure_sequence(self, beacons_body) -> tuple[np.ndarray, np.ndarray]:
        """Bearings for a known trajectory: beacons_body (K, B, 2) at the K frame times.

        Returns (bearing, bearing_true), each (K, B) rad; bearing is NaN where nothing was
        reported (outside the fov, dropped frame, missed detection). Draws the same random
        numbers, in the same order, as K calls of `frame()` (clutter is not reported here).
        """
        if self.detector is not None or self.occluder is not None:
            raise BeaconbotError("measure_sequence is geometric only (no occlusion, no pixels)")
        cfg, g = self.cfg, self.geometry
        pts = np.asarray(beacons_body, float)
        K, B = pts.shape[:2]
        true = g.bearing(pts)
        meas = np.full((K, B), np.nan)
        vis = g.in_fov(pts)
        for k in range(K):
            drop, det, noise, outl, outv, n_clutter = self._draws(B)
            self.rng.uniform(-1.0, 1.0, n_clutter)
            self.frames += 1
            if drop < cfg.dropout_probability:
                self.dropped_frames += 1
                continue
            a = true[k] + cfg.sigma * noise
            a = np.where(outl < cfg.outlier_probability, outv * g.half_fov, a)
            ok = vis[k] & (det < cfg.detection_probability)
            meas[k] = np.where(ok, wrap_angle(a), np.nan)
        return meas, true
