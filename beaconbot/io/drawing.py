"""The geometry every picture of an episode draws (the rerun recording, the video's
overlays, the PNG figures): pure numpy, no plotting or logging library imported.

Frames: the world frame (x, y on the floor, z up; m) and the body frame O'X'Y' of the
robot (origin at the axle midpoint O', X' forward, Y' left). Poses are (x, y, heading)
of O' (m, m, rad). Covariances in m^2. The 95 % ellipse of a 2-D Gaussian is
{x : (x - m)' P^-1 (x - m) = chi2_2(0.95)}, chi2_2(0.95) = 5.991.

Ellipses are clipped to the arena box (`arena_box`): a filter whose covariance has blown
up (a beacon driven straight at keeps its range unobservable; 10^17 m^2 has been seen)
would otherwise draw a polygon 10^9 m across and stretch every view; a clipped ellipse is
flagged (`clip_to_box`'s `beyond`) so that the drawing can say "unbounded" instead.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from beaconbot.crlb import crlb_rmse, information_steps

CHI2_2_95 = math.sqrt(5.991464547107979)     # 95 % ellipse of a 2-D Gaussian, in sigmas
#: m: how far the arena box reaches beyond the beacons and the start
ARENA_MARGIN = 1.0


# --------------------------------------------------------------------------- rows, frames
def row_at(t: np.ndarray, when: float) -> int:
    """Index of the trajectory row at time `when` (s): the first row with t >= when."""
    return int(min(np.searchsorted(t, when - 1e-9), len(t) - 1))


def rows_at(t: np.ndarray, whens) -> np.ndarray:
    """`row_at` of many times at once: (n,) row indices into t."""
    idx = np.searchsorted(t, np.asarray(whens, float) - 1e-9)
    return np.minimum(idx, len(t) - 1)


def body_to_world(pose, xy_body, cov_body=None):
    """Point (2,) and optional covariance (2, 2) from the body frame of pose (x, y, phi)
    to the world frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    p = np.asarray(pose[:2], float) + R @ np.asarray(xy_body, float)
    return p, (None if cov_body is None else R @ np.asarray(cov_body, float) @ R.T)


def body_to_world_many(poses, xy_body, cov_body=None):
    """`body_to_world` of n points at once: poses (n, 3), xy_body (n, 2), cov_body
    (n, 2, 2) or None -> (points (n, 2), covariances (n, 2, 2) or None)."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)     # (n, 2, 2)
    p = poses[:, :2] + np.einsum("nij,nj->ni", R, np.asarray(xy_body, float).reshape(-1, 2))
    if cov_body is None:
        return p, None
    return p, R @ np.asarray(cov_body, float).reshape(-1, 2, 2) @ np.swapaxes(R, -1, -2)


def covariances(p11, p12, p22) -> np.ndarray:
    """(n, 2, 2) symmetric matrices from their three distinct entries (each (n,))."""
    p11, p12, p22 = (np.asarray(a, float) for a in (p11, p12, p22))
    return np.stack([np.stack([p11, p12], -1), np.stack([p12, p22], -1)], -2)


# --------------------------------------------------------------------------- ellipses
def ellipse_polygon(mean, cov, scale: float = CHI2_2_95, n: int = 32) -> np.ndarray:
    """Closed polygon (n + 1, 2) of the ellipse {x : (x-m)' cov^-1 (x-m) = scale^2}."""
    return ellipse_polygons(np.reshape(mean, (1, 2)), np.reshape(cov, (1, 2, 2)), scale, n)[0]


def ellipse_polygons(means, covs, scale: float = CHI2_2_95, n: int = 32) -> np.ndarray:
    """Closed polygons (m, n + 1, 2) of m ellipses at once (means (m, 2), covs (m, 2, 2)).
    A covariance with a non-finite entry gives an ellipse of infinite radii (clip it)."""
    covs = np.asarray(covs, float).reshape(-1, 2, 2)
    means = np.asarray(means, float).reshape(-1, 2)
    bad = ~np.isfinite(covs).all(axis=(1, 2))
    sym = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    sym[bad] = np.eye(2)
    w, V = np.linalg.eigh(sym)                        # ascending eigenvalues, (m, 2), (m, 2, 2)
    r = np.sqrt(np.maximum(w, 0.0)) * scale
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    circle = np.stack([np.cos(a), np.sin(a)], -1)     # (n + 1, 2)
    pts = np.einsum("pk,mk,mjk->mpj", circle, r, V)
    with np.errstate(invalid="ignore"):
        pts[bad] = np.where(circle == 0.0, 0.0, circle * np.inf)
    return means[:, None, :] + pts


def clip_to_box(polys, box) -> tuple[np.ndarray, np.ndarray]:
    """(polygons clamped into box, beyond (m,) bool: the polygon reached outside it).
    polys (m, p, 2); box ((x0, y0), (x1, y1)). Clamping a convex polygon that crosses one
    side of the box traces that side between the crossings: the drawn outline is the
    part of the ellipse inside the arena plus the arena's edge."""
    polys = np.asarray(polys, float)
    (x0, y0), (x1, y1) = box
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    beyond = ((polys < lo) | (polys > hi)).any(axis=(1, 2)) if polys.size else np.zeros(0, bool)
    return np.clip(polys, lo, hi), beyond


def arena_box(beacons, start=(0.0, 0.0), margin: float = ARENA_MARGIN):
    """((x_min, y_min), (x_max, y_max)) m: the beacons' start positions (B, 2) and the
    robot's start, grown by `margin` -- the frame every view of the episode is drawn in
    (known before the run, so a live view and the file agree)."""
    pts = np.concatenate([np.asarray(beacons, float).reshape(-1, 2),
                          np.asarray(start, float).reshape(1, -1)[:, :2]])
    lo, hi = pts.min(0) - margin, pts.max(0) + margin
    return (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))


# --------------------------------------------------------------------------- the robot
def hull_polygon(hull) -> np.ndarray:
    """Closed rectangle (5, 2) of the hull footprint in the body frame (m)."""
    return np.array([[hull.x_min, -hull.half_width], [hull.x_max, -hull.half_width],
                     [hull.x_max, hull.half_width], [hull.x_min, hull.half_width],
                     [hull.x_min, -hull.half_width]])


def plan_polyline(plan, n: int = 24):
    """Body-frame points (m) of the guidance geometry of one step (see Planner.step):
    the segment O' -> aim point, or the arc of (38) from O' round centre O to the gate
    midpoint C (the minor arc, the one the robot follows); None if there is no plan."""
    pts, ok = plan_polylines(np.reshape(plan, (1, 5)), n)
    if not ok[0]:
        return None
    return pts[0, [0, -1]] if int(plan[0]) == 1 else pts[0]


def plan_polylines(plans, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """The guidance geometry of many steps at once: (points (m, n, 2) body frame, ok (m,)
    bool: the step had a plan). A segment (kind 1) is n points along it, so every row has
    the same length; an arc (kind 2) runs from O' round (x1, y1) to (x2, y2) as in
    `plan_polyline`. Rows without a plan are zeros."""
    plans = np.asarray(plans, float).reshape(-1, 5)
    kind = plans[:, 0]
    ok = np.isfinite(kind)
    out = np.zeros((len(plans), n, 2))
    s = np.linspace(0.0, 1.0, n)
    seg = ok & (np.nan_to_num(kind) == 1)
    out[seg] = s[None, :, None] * plans[seg, None, 1:3]
    arc = ok & ~seg
    if arc.any():
        ox, oy, cx, cy = (plans[arc, j] for j in (1, 2, 3, 4))
        r = np.hypot(ox, oy)
        a0 = np.arctan2(-oy, -ox)
        da = (np.arctan2(cy - oy, cx - ox) - a0 + math.pi) % (2 * math.pi) - math.pi
        a = a0[:, None] + da[:, None] * s[None, :]
        out[arc] = np.stack([ox[:, None] + r[:, None] * np.cos(a),
                             oy[:, None] + r[:, None] * np.sin(a)], -1)
    return out, ok


def plan_targets(plans) -> tuple[np.ndarray, np.ndarray]:
    """(points (m, 2), ok (m,)): where each step's plan leads, in the body frame -- the
    aim point (kind 1) or the gate midpoint C the arc ends at (kind 2)."""
    plans = np.asarray(plans, float).reshape(-1, 5)
    ok = np.isfinite(plans[:, 0])
    seg = ok & (np.nan_to_num(plans[:, 0]) == 1)
    pts = np.where(seg[:, None], plans[:, 1:3], plans[:, 3:5])
    return np.where(ok[:, None], pts, 0.0), ok


def heading_quaternions(phi) -> np.ndarray:
    """(n, 4) quaternions (x, y, z, w) of rotations by phi (rad) about z."""
    h = 0.5 * np.asarray(phi, float)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], -1)


# --------------------------------------------------------------------------- estimates
def estimation_errors(estimates) -> dict:
    """{(filter, beacon): (t (n,), error (n,))}: distance (m) between estimate and truth."""
    out = defaultdict(list)
    for t, b, name, x, y, _p11, _p12, _p22, xt, yt in estimates:
        out[(name, int(b))].append((t, math.hypot(x - xt, y - yt)))
    return {k: (np.array([a for a, _ in v]), np.array([e for _, e in v])) for k, v in out.items()}


def crlb_of_rows(rows, heading, sigma: float, d: float):
    """(t (n,), bound (n,) m) of one static beacon: sqrt(trace) of the posterior CRLB from
    the prior recorded at its first estimate and one bearing of noise `sigma` (rad) at
    each later estimate time, at the true body-frame positions; rows: its estimate rows
    (t, beacon, filter, x, y, p11, p12, p22, x_true, y_true) of one filter, in time order;
    heading (n,): the true heading at each (rad, unwrapped); d: camera offset (m)."""
    run = RunningCrlb(sigma, d)
    run.add(np.array([[e[0], e[1], 0.0, *e[3:10]] for e in rows], float), heading)
    return run.series()


class RunningCrlb:
    """`crlb_of_rows` of one beacon fed its rows in pieces, as a run produces them: the
    same numbers, keeping only the information matrix, the last heading and the series
    (t, bound) -- not the rows (a long run's recording holds tens of thousands)."""

    def __init__(self, sigma: float, d: float):
        self.sigma, self.d = sigma, d
        self.J = self.heading = None
        self._t, self._bound = [], []

    def add(self, rows: np.ndarray, heading) -> None:
        """rows (n, 10): the next estimate rows (as crlb_of_rows'); heading (n,) rad."""
        if not len(rows):
            return
        heading = np.asarray(heading, float)
        measured = np.ones(len(rows), bool)
        if self.J is None:       # the prior was built from the first bearing
            p11, p12, p22 = rows[0, 5], rows[0, 6], rows[0, 7]
            self.J = np.linalg.inv(np.array([[p11, p12], [p12, p22]]))
            self.heading = heading[0]
            measured[0] = False
        dth = np.diff(heading, prepend=self.heading)
        c, s = np.cos(dth), np.sin(dth)
        phis = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)
        bound, self.J = information_steps(self.J, phis, rows[:, 8:10], self.sigma, self.d,
                                          measured=measured)
        self.heading = heading[-1]
        self._t.append(rows[:, 0].copy())
        self._bound.append(np.asarray(crlb_rmse(bound), float))

    def series(self):
        """(t (n,), bound (n,) m) of every row added."""
        if not self._t:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(self._t), np.concatenate(self._bound)


def crlb_series(estimates, traj: np.ndarray, sigma: float, d: float) -> dict:
    """{beacon: (t (n,), bound (n,))}: `crlb_of_rows` of each static beacon, on the rows
    of the first filter recorded, with the heading interpolated from traj (rows
    (t, x, y, heading, ...)). sigma: the bearing noise the filters assume (rad,
    `CameraConfig.filter_sigma`)."""
    first = None
    rows = defaultdict(list)
    for e in estimates:
        first = e[2] if first is None else first
        if e[2] == first:
            rows[int(e[1])].append(e)
    heading = np.unwrap(traj[:, 3]) if len(traj) else np.zeros(0)
    out = {}
    for b, es in rows.items():
        t = np.array([e[0] for e in es])
        out[b] = crlb_of_rows(es, np.interp(t, traj[:, 0], heading), sigma, d)
    return out


__all__ = ["CHI2_2_95", "ARENA_MARGIN", "row_at", "rows_at", "body_to_world",
           "body_to_world_many", "covariances", "ellipse_polygon", "ellipse_polygons",
           "clip_to_box", "arena_box", "hull_polygon", "plan_polyline", "plan_polylines",
           "plan_targets", "heading_quaternions", "estimation_errors", "crlb_of_rows", "RunningCrlb",
           "crlb_series"]
