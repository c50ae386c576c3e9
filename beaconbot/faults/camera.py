"""Camera faults: blackouts (drop bursts) injected here, and reporters for what the camera
model itself injects (`sensors.camera.BearingSensor`: dropped frames, outliers and
clutter, latency), so that every fault of a run appears in `summary.json`.

A blackout loses every frame captured inside it: the robot gets no image (no frame
arrives, so none counts as a miss), and bearings of frames captured inside are lost even
when they arrive later (latency). Times in s of simulated time.
"""

from __future__ import annotations

import numpy as np

from beaconbot.faults.base import Fault, ReportContext
from beaconbot.geometry import wrap_angle_float


class DroppedFrames(Fault):
    """Whole frames lost with `[camera] dropout_probability` (the camera's own draw)."""

    def __init__(self, probability: float):
        self.probability = probability

    @classmethod
    def build(cls, scenario, rng):
        p = scenario.camera.dropout_probability
        return cls(p) if p > 0 else None

    def report(self, ctx: ReportContext) -> list[dict]:
        return [{"kind": "dropped_frames", "probability": self.probability,
                 "frames_lost": int(ctx.sensor.dropped_frames),
                 "frames": int(ctx.sensor.frames)}]


class DropBursts(Fault):
    """Camera blackouts: `[faults] drop_bursts` (start, duration) and, with
    `drop_burst_rate`, random ones (Poisson arrivals drawn at set-up, each
    `drop_burst_s` long)."""

    def __init__(self, bursts: np.ndarray):
        self.bursts = bursts                       # (K, 2): start s, duration s
        self.lost = np.zeros(len(bursts), int)     # bearings lost in each

    @classmethod
    def build(cls, scenario, rng):
        fl = scenario.faults
        blind = list(fl.drop_bursts)
        if fl.drop_burst_rate > 0:
            tb = 0.0
            while True:
                tb += float(rng.exponential(1.0 / fl.drop_burst_rate))
                if tb >= scenario.duration:
                    break
                blind.append((round(tb, 6), fl.drop_burst_s))
        bursts = np.array(sorted(blind), float).reshape(-1, 2)
        return cls(bursts) if len(bursts) else None

    def _inside(self, t: float) -> np.ndarray:
        b = self.bursts
        return (b[:, 0] <= t) & (t < b[:, 0] + b[:, 1])

    def arrivals(self, t, measurements, frames):
        if frames and np.any(self._inside(t)):
            frames = 0                             # blacked out: the robot gets no image
        if measurements:
            keep = []
            for m in measurements:
                inside = self._inside(m.t)
                if inside.any():
                    self.lost[np.argmax(inside)] += 1
                else:
                    keep.append(m)
            measurements = keep
        return measurements, frames

    def report(self, ctx):
        return [{"kind": "drop_burst", "t": round(float(tb), 6), "duration": float(db),
                 "happened": bool(tb <= ctx.t_end), "bearings_lost": int(n)}
                for (tb, db), n in zip(self.bursts, self.lost)]


class BearingOutliers(Fault):
    """Outliers (`[camera] outlier_probability`: a bearing replaced by a uniform one in
    the view) and clutter (`clutter_rate` false bearings a frame): counts the bearings
    more than 6 sigma off their beacon's true bearing, and reports how many the driving
    filter gated (its NIS gate is on whenever the camera has outliers or clutter)."""

    def __init__(self, camera):
        self.camera = camera
        self.limit = 6 * camera.sigma + 1e-3
        self.large = 0

    @classmethod
    def build(cls, scenario, rng):
        cam = scenario.camera
        return cls(cam) if cam.outlier_probability > 0 or cam.clutter_rate > 0 else None

    def seen(self, measurements):
        for m in measurements:
            if m.beacon >= 0 and abs(wrap_angle_float(m.bearing - m.bearing_true)) > self.limit:
                self.large += 1

    def report(self, ctx):
        return [{"kind": "bearing_outliers", "probability": self.camera.outlier_probability,
                 "clutter_rate": self.camera.clutter_rate, "large_errors_seen": self.large,
                 "gated_by_driving_filter": int(ctx.robot["rejected"].get("gated", 0))}]


class Latency(Fault):
    """`[camera] latency_s`: each frame's bearings arrive this long after its capture."""

    def __init__(self, latency: float):
        self.latency = latency

    @classmethod
    def build(cls, scenario, rng):
        lat = scenario.camera.latency_s
        return cls(lat) if lat > 0 else None

    def report(self, ctx):
        return [{"kind": "latency", "latency_s": self.latency}]


__all__ = ["DroppedFrames", "DropBursts", "BearingOutliers", "Latency"]
