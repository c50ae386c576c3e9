"""Paths of the axle midpoint O': lines, arcs and turns in place.

A `Path` is a start pose (x, y, heading) and segments (`Seg`): a LINE of some length, an
ARC of some length and signed turn (left positive; curvature turn / length), or a SPIN,
a turn in place (length 0). The heading is continuous along lines and arcs; a spin turns
it at a standstill (the differential drive can, and a speed profile must stop for it).

`join(p0, th0, p1, th1, r0, r1)` is the turn - straight - turn family between two poses:
a turn of radius r0 out of the first (0: a spin), a straight tangent, a turn of radius r1
into the second (Dubins' CSC words, with a radius of its own per turn: the speed a turn
allows depends on its radius, `params.DriveLimits.v_curve`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

LINE, ARC, SPIN = 0, 1, 2
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Seg:
    """One piece of a path: kind (LINE, ARC, SPIN), length (m of O' travel, 0 for a
    spin), turn (rad, signed, left positive: the heading change; 0 for a line)."""

    kind: int
    length: float
    turn: float = 0.0

    @property
    def kappa(self) -> float:
        """1/m, signed (left positive); 0 for lines and spins."""
        return self.turn / self.length if self.kind == ARC and self.length > 0 else 0.0

    @property
    def straight(self) -> bool:
        """O' moves along a line: a line, or an arc of no turn or of no length (what every
        function on segments takes for a line; a spin is not)."""
        return self.kind == LINE or (self.kind == ARC and self.kappa == 0.0)


def advance(pose, seg: Seg, s: float) -> tuple[float, float, float]:
    """The pose s into seg: s in m along lines and arcs, a fraction in [0, 1] of a spin."""
    x, y, th = pose
    if seg.straight:
        return x + s * math.cos(th), y + s * math.sin(th), th
    if seg.kind == SPIN:
        return x, y, th + s * seg.turn
    k = seg.kappa
    th1 = th + k * s
    return x + (math.sin(th1) - math.sin(th)) / k, y - (math.cos(th1) - math.cos(th)) / k, th1


class Samples(NamedTuple):
    """Poses along a path (arrays (S,)): s (m from the start; a spin adds none), x, y (m),
    th (rad), kappa (1/m; inf inside a spin), seg (index of the segment)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    th: np.ndarray
    kappa: np.ndarray
    seg: np.ndarray


class Path:
    """A start pose and segments (see the module docstring)."""

    def __init__(self, start, segs):
        self.start = tuple(float(v) for v in start)
        self.segs = [s for s in segs if s.length > 1e-12 or abs(s.turn) > 1e-12]
        poses = [self.start]
        for seg in self.segs:
            poses.append(advance(poses[-1], seg, 1.0 if seg.kind == SPIN else seg.length))
        self.poses = poses                          # at each segment's start, and the end
        self.length = float(sum(s.length for s in self.segs))

    @property
    def end(self) -> tuple[float, float, float]:
        return self.poses[-1]

    def sample(self, ds: float = 0.02, dth: float = 0.1) -> Samples:
        """Poses every ds (m) along lines and arcs and every dth (rad) of heading through
        arcs and spins; the start and each segment's end included."""
        out = [(np.zeros(1), *(np.array([v]) for v in self.start), np.zeros(1),
                np.zeros(1, int))]
        s0 = 0.0
        for i, (seg, p) in enumerate(zip(self.segs, self.poses)):
            if seg.kind == SPIN:
                n = max(1, math.ceil(abs(seg.turn) / dth))
                f = np.arange(1, n + 1) / n
                x, y = np.full(n, p[0]), np.full(n, p[1])
                th, s, k = p[2] + f * seg.turn, np.full(n, s0), np.full(n, np.inf)
            else:
                n = max(1, math.ceil(seg.length / ds), math.ceil(abs(seg.turn) / dth))
                s = np.arange(1, n + 1) * (seg.length / n)
                k = seg.kappa
                th = p[2] + k * s
                if seg.straight:
                    x, y = p[0] + s * math.cos(p[2]), p[1] + s * math.sin(p[2])
                else:
                    x = p[0] + (np.sin(th) - math.sin(p[2])) / k
                    y = p[1] - (np.cos(th) - math.cos(p[2])) / k
                s, k = s0 + s, np.full(n, k)
                s0 += seg.length
            out.append((s, x, y, th, k, np.full(n, i)))
        return Samples(*(np.concatenate(c) for c in zip(*out)))

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """The pose s m along the path (clamped to it; at a spin, the pose after it)."""
        s = min(max(s, 0.0), self.length)
        for seg, p in zip(self.segs, self.poses):
            if seg.kind == SPIN:
                continue
            if s <= seg.length:
                return advance(p, seg, s)
            s -= seg.length
        return self.end


def seg_distance(pose, seg: Seg, pts) -> list[float]:
    """Distance (m) from each point of pts ((x, y) pairs) to the O' path of seg starting
    at pose (plain floats: a handful of posts at a time)."""
    x, y, th = pose
    if seg.kind == SPIN or seg.length <= 0.0:
        return [math.hypot(px - x, py - y) for px, py in pts]
    if seg.straight:
        c, s, L = math.cos(th), math.sin(th), seg.length
        out = []
        for px, py in pts:
            dx, dy = px - x, py - y
            u = min(max(dx * c + dy * s, 0.0), L)
            out.append(math.hypot(dx - u * c, dy - u * s))
        return out
    k = seg.kappa
    r, sign, sweep = 1.0 / abs(k), math.copysign(1.0, seg.turn), abs(seg.turn)
    cx, cy = x - math.sin(th) / k, y + math.cos(th) / k
    a0 = math.atan2(y - cy, x - cx)
    ex, ey, _ = advance(pose, seg, seg.length)
    out = []
    for px, py in pts:
        f = ((math.atan2(py - cy, px - cx) - a0) * sign) % _TWO_PI   # angle swept to it
        if f <= sweep:
            out.append(abs(math.hypot(px - cx, py - cy) - r))
        else:
            out.append(min(math.hypot(px - x, py - y), math.hypot(px - ex, py - ey)))
    return out


def _turn(kind_sign: int, frm: float, to: float) -> float:
    """Signed turn (rad) from heading frm to heading to, turning left (+1) or right (-1),
    in [0, 2 pi) in that sense."""
    a = (kind_sign * (to - frm)) % _TWO_PI
    if a > _TWO_PI - 1e-9:
        a = 0.0
    return kind_sign * a


def _turn_seg(r: float, turn: float) -> Seg:
    return Seg(SPIN, 0.0, turn) if r <= 0.0 else Seg(ARC, r * abs(turn), turn)


def join(p0, th0: float, p1, th1: float, r0: float, r1: float) -> list[list[Seg]]:
    """The turn - straight - turn paths from pose (p0, th0) to (p1, th1): the first turn
    of radius r0 (0: a spin), the second of radius r1 (0: a spin), each either way
    (left-straight-left, left-straight-right, ...): up to four segment lists, the ones
    whose circles admit the tangent."""
    out = []
    c0t, s0t = math.cos(th0), math.sin(th0)
    c1t, s1t = math.cos(th1), math.sin(th1)
    for a in (1, -1):
        cx0, cy0 = p0[0] - a * r0 * s0t, p0[1] + a * r0 * c0t        # centre, left of travel
        for b in (1, -1):
            cx1, cy1 = p1[0] - b * r1 * s1t, p1[1] + b * r1 * c1t
            dx, dy = cx1 - cx0, cy1 - cy0
            d = math.hypot(dx, dy)
            k = b * r1 - a * r0
            if d < abs(k) - 1e-12:
                continue
            if d < 1e-12:
                phi, line = th0, 0.0
            else:
                q = max(-1.0, min(1.0, -k / d))
                phi = math.atan2(dy, dx) + math.asin(q)
                line = math.sqrt(max(d * d - k * k, 0.0))
            out.append([_turn_seg(r0, _turn(a, th0, phi)), Seg(LINE, line),
                        _turn_seg(r1, _turn(b, phi, th1))])
    return out


__all__ = ["Seg", "Path", "Samples", "advance", "join", "seg_distance", "LINE", "ARC", "SPIN"]
