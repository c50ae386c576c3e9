"""The hull swept along a path, against the beacons' posts.

The hull is the robot's footprint (`geometry.Footprint`: a rectangle in the body frame,
O' at the origin, x forward), moved through the poses of a path sampled finely enough
that nothing passes between two samples: every 2 cm along lines and arcs and every
0.05 rad through a turn in place (the hull's farthest corner, 0.23 m from O' on the
shipped robot, moves about 1 cm then). A post is a circle of radius BEACON_RADIUS; its
clearance is the least distance from the footprint to its centre, less the radius
(what the judges measure: a touch at CONTACT_DISTANCE or less).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.geometry import Footprint
from beaconbot.raceline.path import ARC, SPIN, Path, Samples, Seg, advance

#: sampling of a path for the clearance test: m along it, rad through a turn in place
SAMPLE_DS, SAMPLE_DTH = 0.02, 0.05


def clearances(samples: Samples, posts, hull: Footprint) -> np.ndarray:
    """(S, P) clearance (m) of each post from the hull at each sampled pose; posts (P, 2)
    in the path's frame."""
    posts = np.asarray(posts, float).reshape(-1, 2)
    c, s = np.cos(samples.th)[:, None], np.sin(samples.th)[:, None]
    dx = posts[None, :, 0] - samples.x[:, None]
    dy = posts[None, :, 1] - samples.y[:, None]
    body = np.stack([c * dx + s * dy, -s * dx + c * dy], -1)
    return hull.distance(body) - BEACON_RADIUS


def seg_clearance(pose, seg: Seg, posts, hull: Footprint, reach: float) -> np.ndarray:
    """(P,) the least clearance (m) of each post from the hull swept along one segment
    from `pose`, exact for a line (the swept hull is the rectangle from x_min to
    length + x_max in the line's frame), sampled for arcs and spins where O' comes
    within `reach` (m: the hull's farthest point from O' plus the post's radius and any
    margin that matters) of a post; inf where it never does."""
    posts = np.asarray(posts, float).reshape(-1, 2)
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = posts[:, 0] - x, posts[:, 1] - y
    if seg.straight:
        bx, by = c * dx + s * dy, -s * dx + c * dy
        ex = np.maximum(np.maximum(hull.x_min - bx, bx - (seg.length + hull.x_max)), 0.0)
        ey = np.maximum(np.abs(by) - hull.half_width, 0.0)
        return np.hypot(ex, ey) - BEACON_RADIUS
    out = np.full(len(posts), np.inf)
    if seg.kind == SPIN:
        near = np.hypot(dx, dy) < reach
        if near.any():
            out[near] = clearances(Path(pose, [seg]).sample(SAMPLE_DS, SAMPLE_DTH),
                                   posts[near], hull).min(0)
        return out
    k = seg.kappa
    r = 1.0 / abs(k)
    cx, cy = x - s / k, y + c / k
    a0 = math.atan2(y - cy, x - cx)
    sign = math.copysign(1.0, seg.turn)
    for j, (px, py) in enumerate(posts.tolist()):
        rho = math.hypot(px - cx, py - cy)
        if abs(rho - r) >= reach:
            continue
        cosd = (r * r + rho * rho - reach * reach) / (2.0 * r * max(rho, 1e-12))
        half = math.pi if cosd <= -1.0 else math.acos(min(cosd, 1.0))
        mid = ((math.atan2(py - cy, px - cx) - a0) * sign) % (2.0 * math.pi)
        lo, hi = max(mid - half, 0.0), min(mid + half, abs(seg.turn))
        if mid + half > 2.0 * math.pi:          # the window wraps past the arc's start
            lo = 0.0
        if hi <= lo:
            continue
        part = Seg(ARC, r * (hi - lo), sign * (hi - lo))
        smp = Path(advance(pose, seg, r * lo), [part]).sample(SAMPLE_DS, SAMPLE_DTH)
        out[j] = clearances(smp, posts[j:j + 1], hull).min()
    return out


def path_clearance(path: Path, posts, hull: Footprint) -> np.ndarray:
    """(P,) the least clearance (m) of each post from the hull swept along `path`
    (inf for no path points)."""
    posts = np.asarray(posts, float).reshape(-1, 2)
    if not len(posts):
        return np.zeros(0)
    return clearances(path.sample(SAMPLE_DS, SAMPLE_DTH), posts, hull).min(0)


__all__ = ["clearances", "seg_clearance", "path_clearance", "SAMPLE_DS", "SAMPLE_DTH"]
