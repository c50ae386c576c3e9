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
  bound): `tour_cost`, `plan_order`.

Nothing here imports MuJoCo; units are metres, seconds and radians.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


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
        dx = np.maximum(np.maximum(self.x_min - p[..., 0], p[..., 0] - self.x_max), 0.0)
        dy = np.maximum(np.abs(p[..., 1]) - self.half_width, 0.0)
        return np.hypot(dx, dy)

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


# ------------------------------------------------------------------------- heap order
def tour_cost(points: np.ndarray, order, *, turn_radius: float = 0.0) -> float:
    """Cost (m) of visiting points (body frame, robot at the origin heading +x) in order:
    path length plus turn_radius times the heading changes (a cheap stand-in for the
    time lost turning at the turn-rate limit)."""
    pos = np.zeros(2)
    heading = 0.0
    cost = 0.0
    for k in order:
        d = points[k] - pos
        dist = math.hypot(d[0], d[1])
        h = math.atan2(d[1], d[0])
        turn = abs((h - heading + math.pi) % (2 * math.pi) - math.pi)
        cost += dist + turn_radius * turn
        pos, heading = points[k], h
    return cost


def _all_tour_costs(points: np.ndarray, perms: np.ndarray, turn_radius: float) -> np.ndarray:
    """`tour_cost` of every row of perms (P, n) at once (numpy)."""
    pts = np.vstack([np.zeros((1, 2)), points])[np.hstack([np.zeros((len(perms), 1), int),
                                                            perms + 1])]      # (P, n+1, 2)
    d = np.diff(pts, axis=1)                                               # (P, n, 2)
    dist = np.hypot(d[..., 0], d[..., 1])
    h = np.arctan2(d[..., 1], d[..., 0])
    dh = np.diff(np.hstack([np.zeros((len(perms), 1)), h]), axis=1)
    turn = np.abs((dh + np.pi) % (2 * np.pi) - np.pi)
    return (dist + turn_radius * turn).sum(axis=1)


_PERMS: dict[int, np.ndarray] = {}


def plan_order(points: np.ndarray, *, turn_radius: float = 0.0, exact_up_to: int = 8) -> list[int]:
    """Visiting order minimising `tour_cost`: exhaustive for up to `exact_up_to` points
    (8! = 40320 tours, evaluated at once with numpy in ~30 ms), otherwise nearest-neighbour improved
    by 2-opt and or-opt moves until no move helps. Not nearest-first: the whole tour
    counts."""
    n = len(points)
    if n <= 1:
        return list(range(n))
    if n <= exact_up_to:
        if n not in _PERMS:
            _PERMS[n] = np.array(list(itertools.permutations(range(n))), int)
        perms = _PERMS[n]
        return perms[int(np.argmin(_all_tour_costs(np.asarray(points, float), perms,
                                                   turn_radius)))].tolist()
    left = set(range(n))
    pos, order = np.zeros(2), []
    while left:
        k = min(left, key=lambda j: float(np.hypot(*(points[j] - pos))))
        order.append(k)
        left.remove(k)
        pos = points[k]
    best = tour_cost(points, order, turn_radius=turn_radius)
    improved = True
    while improved:
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                cand = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
                c = tour_cost(points, cand, turn_radius=turn_radius)
                if c < best - 1e-12:
                    order, best, improved = cand, c, True
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                cand = order[:i] + order[i + 1:]
                cand.insert(j, order[i])
                c = tour_cost(points, cand, turn_radius=turn_radius)
                if c < best - 1e-12:
                    order, best, improved = cand, c, True
    return order


def ranked_orders(start, points, n: int, *, turn_radius: float = 0.3) -> list[list[int]]:
    """The n visiting orders of points (world frame) from the pose `start` (x, y,
    heading) that rank best by `tour_cost` (every order up to 8 points; beyond,
    `plan_order`'s one)."""
    pts = np.asarray(points, float).reshape(-1, 2) - np.asarray(start[:2], float)
    c, s = math.cos(start[2]), math.sin(start[2])
    body = np.stack([c * pts[:, 0] + s * pts[:, 1], -s * pts[:, 0] + c * pts[:, 1]], -1)
    k = len(body)
    if k > 8 or k <= 1:
        return [plan_order(body, turn_radius=turn_radius)]
    if k not in _PERMS:
        _PERMS[k] = np.array(list(itertools.permutations(range(k))), int)
    perms = _PERMS[k]
    best = np.argsort(_all_tour_costs(body, perms, turn_radius), kind="stable")[:n]
    return [perms[i].tolist() for i in best]


def touch_reach(hull: Footprint) -> float:
    """m: distance from O' to a beacon centre when the hull's front touches its post (the
    planner's reach, and the touch distance of the tasks' lower bounds)."""
    from beaconbot.config.arena import BEACON_RADIUS
    return hull.x_max + BEACON_RADIUS
