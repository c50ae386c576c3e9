"""What crosses between the world and the robot's computer, each control step.

`Observation` is all the robot senses: its wheel encoders (angles and speeds), the
bearings that arrived this step (capture time, beacon identity or -1, bearing) and how
many camera frames arrived. Ground truth never crosses: the world keeps each bearing's
true value (`sensors.camera.Measurement.bearing_true`) for the record. `Action` is all
the robot does: two terminal voltages, and optionally giving up (`stop`, e.g. a wheel it
believes stuck) or declaring its task complete (`done`, e.g. the map), with `Telemetry`
for the record (what it aimed at, its estimates), which never acts on the world.

Units: s, rad, rad/s, V; bearings left positive from the optical axis; estimate rows in
the body frame (m, m^2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Bearing(NamedTuple):
    """One bearing as the robot receives it."""

    t: float          # s, capture time of its frame
    beacon: int       # the beacon's identity, -1 when detections are anonymous (or clutter)
    bearing: float    # rad, as the camera reports it


class Observation(NamedTuple):
    """What the robot senses at time t (the state the last physics step left)."""

    t: float                              # s
    wheel_angles: tuple[float, float]     # rad, encoders (left, right)
    wheel_speeds: tuple[float, float]     # rad/s (left, right)
    bearings: tuple[Bearing, ...]         # arrived this step, in the camera's order
    frames: int                           # camera frames that arrived (0: none, or lost)
    image: np.ndarray | None = None       # pixels mode: the onboard image of a new frame


#: psi (rad, NaN: stop) and the guidance geometry (kind, x, y, x, y) for the record
NO_PLAN = (float("nan"),) * 6


class Telemetry(NamedTuple):
    """For the record only. psi_plan: (psi, kind, x1, y1, x2, y2) -- the heading error
    used and the guidance geometry in the body frame (kind 1: a point aimed at, 2: the
    arc of (38) round (x1, y1) to the gate midpoint (x2, y2); NaN: none); estimates:
    rows (t, beacon, filter, x, y, p11, p12, p22) of the filters updated this step;
    twist: the body velocity (v m/s, omega rad/s) commanded; w_ref: the wheel-speed
    references (rad/s) behind the voltages."""

    psi_plan: tuple = NO_PLAN
    estimates: tuple = ()
    twist: tuple[float, float] = (0.0, 0.0)
    w_ref: tuple[float, float] = (0.0, 0.0)


class Action(NamedTuple):
    """What the robot does with one observation: u (V, left and right), and optionally
    stop (it gives up: the reason, which ends the episode before physics) or done (it
    declares its task complete)."""

    u: tuple[float, float]
    stop: str | None = None
    done: bool = False
    telemetry: Telemetry = Telemetry()


__all__ = ["Bearing", "Observation", "Action", "Telemetry", "NO_PLAN"]
