"""The camera as a sensor: frames, noise, field of view, latency, dropouts, outliers.

`BearingSensor` adds rate, Gaussian noise, field of view, latency, dropouts, missed
detections, outliers and clutter to the pure bearing geometry of
`beaconbot.geometry.CameraGeometry`, with its own `np.random.Generator`, and reports
bearings only for visible beacons. Occlusion and the `pixels` mode need MuJoCo; they plug
in through the `occluder` and `detector` hooks (see `Occluder`, `PixelDetector`), which
the world side (`beaconbot.sim.physics.Physics.visible`, `beaconbot.sim.pixels`)
provides. Frames and sign conventions: `beaconbot.geometry`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry, wrap_angle, wrap_angle_float


def time_slack(t: float) -> float:
    """s: how far before a due time (a frame, an arrival) time t still counts as there --
    control steps are k * dt, which lands a rounding off a frame's k / rate."""
    return 1e-9 * max(1.0, abs(t))


@dataclass(frozen=True)
class Measurement:
    """One reported bearing. beacon = -1 for clutter (a false detection)."""

    t: float  # s, capture time
    beacon: int
    bearing: float  # rad, as reported (noisy)
    bearing_true: float  # rad, NaN for clutter
    t_arrival: float  # s, capture time + latency


class Occluder(Protocol):
    """Hook for line of sight (`sim.physics.Physics` implements it with mj_ray)."""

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
        """camera: a `config.schema.CameraConfig` (or anything with the same attributes)."""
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
        eps = time_slack(t)
        return t + eps >= self._next_frame or bool(
            self._queue and self._queue[0].t_arrival <= t + eps)

    def next_due(self) -> float:
        """s: the earliest time t at which `due(t)` holds -- the next frame, or the arrival
        of the first measurement in flight if that comes first (the batch engine tests
        many sensors' at once)."""
        if self._queue:
            return min(self._next_frame, self._queue[0].t_arrival)
        return self._next_frame

    def step(self, t: float, beacons_body, beacon_ids: Sequence[int] | None = None) -> list[Measurement]:
        """Advance to time t (s): take a frame if one is due, return what has arrived."""
        eps = time_slack(t)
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
        vis = g.in_fov(pts)
        # the draws frame by frame, in frame()'s order; the arithmetic on all frames at
        # once afterwards (element by element the same numbers)
        drop = np.empty(K)
        det, noise, outl, outv = (np.empty((K, B)) for _ in range(4))
        for k in range(K):
            drop[k], det[k], noise[k], outl[k], outv[k], n_clutter = self._draws(B)
            self.rng.uniform(-1.0, 1.0, n_clutter)
        dropped = drop < cfg.dropout_probability
        self.frames += K
        self.dropped_frames += int(np.count_nonzero(dropped))
        a = true + cfg.sigma * noise
        a = np.where(outl < cfg.outlier_probability, outv * g.half_fov, a)
        ok = vis & (det < cfg.detection_probability) & ~dropped[:, None]
        meas = np.where(ok, wrap_angle(a), np.nan)
        return meas, true
