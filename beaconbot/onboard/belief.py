"""What the robot believes about the beacons: `Estimates`, handed to the planner.

The estimators (`onboard.estimation.bank.FilterBank` with identities,
`onboard.tracking` without) turn bearings and odometry into per-beacon estimates in the
body frame NOW (the filters' means moved by the odometry since they were last
propagated); the planner turns them into a heading error. Indices are the course card's
beacon numbers (0..B-1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


# ------------------------------------------------------------------------- planner
@dataclass
class Estimates:
    """What the robot believes, body frame: means (B, 2) m, known (B,) bool (has a track),
    last_seen (B,) s (time of the last accepted bearing, -inf if never)."""

    mean: np.ndarray
    known: np.ndarray
    last_seen: np.ndarray
    velocity: np.ndarray | None = None   # (B, 2) m/s, body axes: moving beacons only
    #: (B,) frames that ARRIVED since the beacon's last accepted bearing (a dropped frame is
    #: known to the robot -- no image came -- and is no evidence that a beacon went dark)
    missed: np.ndarray | None = None
    cov: np.ndarray | None = None        # (B, 2, 2) m^2, body frame: task map only
    #: rad, body frame: the course direction (anonymous snake: the start heading, by
    #: odometry -- see TrackerEstimates.STRAIGHT_COURSE)
    course: float | None = None
    #: (2,) m, body frame: a point to bring into view (where a lone post's partner may be)
    look: np.ndarray | None = None
    #: (K, 2) m, body frame: every confirmed track, whatever its role (anonymous snake)
    obstacles: np.ndarray | None = None
    #: the gate believed passed last was not passed: go back a stage (anonymous snake)
    redo: bool = False
    #: m: the robot's distance to the left of the course axis, by odometry (anonymous snake)
    axis_offset: float | None = None
    #: (B,) bool: the row's position is known well enough to be in the map (task map)
    certain: np.ndarray | None = None
    #: (B,) int: the estimator's own names of the rows, stable while rows come and go
    #: (task map: the landmarks' numbers)
    ids: np.ndarray | None = None
    #: (2,) m, body frame: a place inside the map the robot has not been near, to look
    #: around from (task map with anonymous bearings; None: none left)
    vantage: np.ndarray | None = None
    #: the vantage's number: the next number once the robot has reached it
    vantage_no: int = 0
