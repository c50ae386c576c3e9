"""Frames, angles and shapes as plain data: the pure geometry every layer shares.

Frames and sign conventions (docs/estimation.md):
- World frame: z up, the floor is z = 0; headings counter-clockwise from world x.
- Body frame O'X'Y': origin at the axle midpoint, X' forward, Y' left (paper, Kinematics).
  A point moves between the two by T (1): `world_to_body`, `pose_compose`.
- The camera sits on the X' axis at x' = -d (d > 0 is behind the axle) and looks along
  +X'. This is where the paper's formula (26) alpha = atan2(y', x' + d) puts it (errata
  4: the text's "(0, -d)" is wrong). A bearing alpha (rad) is measured from the optical
  axis, positive to the left, in (-pi, pi]: `CameraGeometry`.
- The robot's hull seen from above is a rectangle in the body frame: `Footprint`
  (computed from the MJCF by `beaconbot.sim.world`).
- Tours through points in the body frame (the heap's visiting order and its lower
  bound): `tour_cost`, `plan_order`, `ranked_orders`, in `beaconbot.tours` (re-exported
  here).

Nothing here imports MuJoCo; units are metres, seconds and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaconbot.tours import _all_tour_costs, plan_order, ranked_orders, tour_cost  # noqa: F401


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


def pose_compose(start, odo) -> np.ndarray:
    """World pose (x, y, heading) of the robot from its start pose and the odometry pose
    (dead reckoning in the start frame)."""
    x0, y0, h0 = start
    c, s = math.cos(h0), math.sin(h0)
    return np.array([x0 + c * odo[0] - s * odo[1], y0 + s * odo[0] + c * odo[1], h0 + odo[2]])


@dataclass(frozen=True)
class Footprint:
    """The robot's hull seen from above, as a rectangle in the body frame (m):
    x in [x_min, x_max], y in [-half_width, half_width]. Computed from the chassis
    subtree's visual geoms' bounding boxes (group 2: the body as built, wheels included;
    the sphere tyres are collision stand-ins and would overstate the width)."""

    x_min: float
    x_max: float
    half_width: float

    def distance(self, points_body: np.ndarray) -> np.ndarray:
        """Distance (m) from points (..., 2) in the body frame to the rectangle (0 inside)."""
        p = np.asarray(points_body, float)
        return np.hypot(*self.gaps(p[..., 0], p[..., 1]))

    def gaps(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(dx, dy) m: how far points (x, y) (arrays, body frame) lie outside the
        rectangle along each axis (0 within its extent); the distance is their hypot."""
        return (np.maximum(np.maximum(self.x_min - x, x - self.x_max), 0.0),
                np.maximum(np.abs(y) - self.half_width, 0.0))

    @property
    def reach(self) -> float:
        """m: the farthest point of the rectangle from O' (a corner)."""
        return math.hypot(max(abs(self.x_min), abs(self.x_max)), self.half_width)

    def distance_xy(self, x: float, y: float) -> float:
        """`distance` of one point (x, y), plain floats: the same number, bit for bit
        (hypot(d, 0) = |d| exactly, C99 Annex F; numpy's hypot where both are nonzero)."""
        dx = max(max(self.x_min - x, x - self.x_max), 0.0)
        dy = max(abs(y) - self.half_width, 0.0)
        if dy == 0.0:
            return dx
        if dx == 0.0:
            return dy
        return float(np.hypot(dx, dy))


def touch_reach(hull: Footprint) -> float:
    """m: distance from O' to a beacon centre when the hull's front touches its post (the
    planner's reach, and the touch distance of the tasks' lower bounds)."""
    from beaconbot.config.arena import BEACON_RADIUS
    return hull.x_max + BEACON_RADIUS
