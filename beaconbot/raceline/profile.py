"""The fastest speed along a path within the drive limits (`params.DriveLimits`).

Along the path's length s, the speed v(s) is the largest that keeps
- v <= v_curve(kappa(s)) on every piece (the outer wheel at its top speed, grip), and 0
  where the path turns in place;
- v <= a cap at given points (a touch);
- acceleration within `accel(v)` (traction, then the motors' back-EMF): from speed u to
  speed w takes at least F(w) - F(u) metres, F(v) = integral of v / accel(v) dv;
- braking within a_brk: from w down to u takes at least (w^2 - u^2) / (2 a_brk) metres;
starting at the robot's speed v0, free at the end. Both passes are exact minima over
the points before (after) each point, so they are computed at once (cumulative minima in
F and in v^2). The time is the sum over the pieces of ds / mean speed (exact where the
acceleration is constant) plus each turn in place's `spin_time`.

Each arc is also driven no faster than lets the yaw rate rise and fall within the yaw
acceleration over its turn (`piece_limit`), so a kink is never cheap. Left out (so the
time is never more than the limits allow): the friction a turn uses while accelerating
on it (the outer wheel's limit keeps turns well inside the grip) and the yaw rate's
continuity between pieces beyond that.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from beaconbot.params import DriveLimits
from beaconbot.raceline.path import SPIN, Path

try:        # numpy's compiled interpolation, which np.interp calls for real data: on the
    # search's short arrays its Python checks cost more than the interpolation
    from numpy._core.multiarray import interp as _interp
except ImportError:           # another numpy's layout: the public function
    _interp = np.interp


def piece_limit(seg, lim: DriveLimits) -> float:
    """m/s: the fastest a line or arc may be driven: `v_curve` of its curvature, and no
    faster than lets the yaw rate rise from zero and fall back within alpha_spin over
    its turn (a turn of theta takes at least 2 sqrt(|theta| / alpha_spin))."""
    v = lim.v_curve(seg.kappa)
    if seg.turn:
        v = min(v, seg.length / (2.0 * math.sqrt(abs(seg.turn) / lim.alpha_spin)))
    return v


class Profile(NamedTuple):
    """Speed along a path: s (N,) m at the points, v (N,) m/s, t (N,) s from the start
    (a turn in place at a point: t is after it), time (s, the whole path)."""

    s: np.ndarray
    v: np.ndarray
    t: np.ndarray
    time: float

    def speed_at(self, s: float) -> float:
        return float(np.interp(s, self.s, self.v))

    def time_at(self, s: float) -> float:
        return float(np.interp(s, self.s, self.t))


def _points(path: Path, lim: DriveLimits, ds: float):
    """(s, v_limit, dwell) at points every <= ds along the path: the speed limit of the
    pieces either side of each point, and the time a spin spends at it."""
    lens, caps, spins, seg_of = [], [], [], []
    for seg in path.segs:
        if seg.kind == SPIN:
            spins.append((len(lens), lim.spin_time(seg.turn)))
        else:
            lens.append(seg.length)
            caps.append(piece_limit(seg, lim))
    n = np.maximum(1, np.ceil(np.array(lens) / ds)).astype(int) if lens else np.zeros(0, int)
    ends = np.concatenate([[0.0], np.cumsum(lens)])
    piece = np.repeat(np.arange(len(lens)), n)                       # piece of each point
    first = np.concatenate([[0], np.cumsum(n)])[:-1]
    k = np.arange(len(piece)) - np.repeat(first, n) + 1               # 1..n within a piece
    s = np.concatenate([[0.0], ends[piece] + np.array(lens)[piece] * k / np.repeat(n, n)])
    cap = np.array(caps)
    vl = np.concatenate([[lim.v_top], cap[piece]]) if len(cap) else np.array([lim.v_top])
    # a point ending a piece also bounds the next piece's start
    starts = np.concatenate([[0], np.cumsum(n)])[:-1]                 # point before piece j
    if len(cap):
        vl[starts] = np.minimum(vl[starts], cap)
    dwell = np.zeros(len(s))
    for j, t_spin in spins:       # a spin before piece j: at the point that starts it
        i = starts[j] if j < len(lens) else len(s) - 1
        vl[i] = 0.0
        dwell[i] += t_spin
    return s, vl, dwell


def speed_profile(path: Path, lim: DriveLimits, v0: float = 0.0, caps=(),
                  ds: float = 0.08) -> Profile:
    """The fastest speed along `path` from speed v0 (m/s); caps: (s, v_max) pairs, a cap
    at the point nearest s (m along the path). See the module docstring."""
    s, vl, dwell = _points(path, lim, ds)
    for sc, vc in caps:
        i = int(np.argmin(np.abs(s - sc)))
        vl[i] = min(vl[i], vc)
    tf, tv, _, _ = kinetics(lim).arrays
    vl[0] = min(max(v0, 0.0), lim.v_top)
    # forward: F(v_i) <= min over j <= i of F(vl_j) + (s_i - s_j)
    f = np.minimum.accumulate(np.interp(vl, tv, tf) - s) + s
    v = np.minimum(np.interp(f, tf, tv), vl)
    # backward: v_i^2 <= min over j >= i of v_j^2 + 2 a_brk (s_j - s_i)
    a2 = 2.0 * lim.a_brk
    w = v * v + a2 * s
    v = np.sqrt(np.maximum(np.minimum.accumulate(w[::-1])[::-1] - a2 * s, 0.0))
    v[0] = vl[0]
    ds_ = np.diff(s)
    # a piece that starts and ends at rest: accelerate, then brake (mean speed v_peak / 2)
    ab = lim.a_acc * lim.a_brk / (lim.a_acc + lim.a_brk)
    mean = np.maximum(0.5 * (v[1:] + v[:-1]), 0.5 * np.sqrt(2.0 * ds_ * ab))
    dt = ds_ / np.maximum(mean, 1e-6)
    t = np.concatenate([[0.0], np.cumsum(dt)]) + np.cumsum(dwell)
    return Profile(s, v, t, float(t[-1]))


__all__ = ["Profile", "speed_profile"]


class Kinetics:
    """The straight-line acceleration of `DriveLimits` in closed form, tabulated finely
    (1 mm/s): traction a_acc up to the speed v_k where the motors' force falls below it,
    then a_motor (1 - v / v_free). arrays = (F, v, T, G): F(v) metres from rest to v,
    T(v) seconds, G(v) = F(v) + v^2 / (2 a_brk) (up to v, then braking to rest) -- for
    np.interp either way (all increasing). Used by `pieces_time`."""

    def __init__(self, lim: DriveLimits, n: int = 1024):
        a, vf = lim.a_acc, lim.v_free
        k = lim.a_motor / vf
        vk = min(max(vf * (1.0 - a / lim.a_motor), 0.0), lim.v_top)
        v = np.linspace(0.0, lim.v_top, n)
        with np.errstate(divide="ignore"):
            hi = v > vk
            lg = np.log((vf - vk) / (vf - v))
        F = np.where(hi, vk * vk / (2 * a) + ((vk - v) + vf * lg) / k, v * v / (2 * a))
        T = np.where(hi, vk / a + lg / k, v / a)
        self.arrays = (F, v, T, F + v * v / (2.0 * lim.a_brk))


_KIN: dict = {}


def kinetics(lim: DriveLimits) -> Kinetics:
    kin = _KIN.get(lim)
    if kin is None:
        kin = _KIN[lim] = Kinetics(lim)
    return kin


class Pieces(NamedTuple):
    """A path as the profile sees it: lens, lims (m, m/s) of its lines and arcs, stops
    (indices of the junctions, 0 = before the first piece, where a turn in place stops
    the robot) and dwell (s, the turns in place)."""

    lens: list
    lims: list
    stops: list
    dwell: float


def path_pieces(segs, lim: DriveLimits) -> Pieces:
    lens, lims, stops, dwell = [], [], [], 0.0
    for seg in segs:
        if seg.kind == SPIN:
            stops.append(len(lens))
            dwell += lim.spin_time(seg.turn)
            continue
        lens.append(seg.length)
        lims.append(piece_limit(seg, lim))
    return Pieces(lens, lims, stops, dwell)


def pieces_time(p: Pieces, lim: DriveLimits, v0: float = 0.0, caps=()) -> float:
    """The time (s) of `speed_profile` over pieces, in closed form; caps: (junction
    index, v) speed caps (a touch at the end of a leg). The passes as cumulative minima:
    forward in F (metres of acceleration from rest), backward in v^2."""
    kin = kinetics(lim)
    n = len(p.lens)
    if n == 0:
        return p.dwell
    lens, lims = np.array(p.lens), np.array(p.lims)
    # the speed limit at each junction (plain floats: n is a handful of pieces)
    pl = p.lims
    u = [min(max(v0, 0.0), lim.v_top, pl[0])] + [min(a, b) for a, b in zip(pl, pl[1:])]
    u.append(pl[-1])
    for i in p.stops:
        u[i] = 0.0
    for i, v in caps:
        u[i] = min(u[i], v)
    u = np.array(u)
    S = np.zeros(n + 1)                       # m at each junction: 0, then the cumsum
    np.add.accumulate(lens, out=S[1:])
    tf, tv, tt, tg = kin.arrays
    f = np.minimum.accumulate(_interp(u, tv, tf) - S) + S        # forward, F-space
    v = np.minimum(_interp(f, tf, tv), u)
    v[0] = u[0]
    a2 = 2.0 * lim.a_brk
    w = v * v + a2 * S                                              # backward, v^2-space
    v[1:] = np.sqrt(np.maximum(np.minimum.accumulate(w[::-1])[::-1][1:] - a2 * S[1:], 0.0))
    v = np.minimum(v, u)
    v[0] = u[0]
    a, b = v[:-1], v[1:]                      # entry and exit speeds of each piece
    Fa, Fc = _interp(a, tv, tf), _interp(lims, tv, tf)
    Ta, Tc = _interp(a, tv, tt), _interp(lims, tv, tt)
    d_up, d_dn = Fc - Fa, (lims * lims - b * b) / a2
    cruise = d_up + d_dn <= lens
    t_cruise = Tc - Ta + (lens - d_up - d_dn) / np.maximum(lims, 1e-9) + (lims - b) / lim.a_brk
    # min(max(.)), np.clip's arithmetic without its dispatch
    peak = np.minimum(np.maximum(_interp(lens + Fa + b * b / a2, tg, tv), np.maximum(a, b)),
                      lims)
    t_peak = _interp(peak, tv, tt) - Ta + (peak - b) / lim.a_brk
    return float(p.dwell + np.where(lens > 0, np.where(cruise, t_cruise, t_peak), 0.0).sum())


def path_time(path: Path, lim: DriveLimits, v0: float = 0.0, caps=()) -> float:
    """The time (s) of `speed_profile` computed piece by piece in closed form (each line
    or arc a piece with its own limit; caps (s, v) at the junction nearest s)."""
    p = path_pieces(path.segs, lim)
    ends = np.concatenate([[0.0], np.cumsum(p.lens)])
    return pieces_time(p, lim, v0, [(int(np.argmin(np.abs(ends - s))), v) for s, v in caps])


__all__ += ["Kinetics", "Pieces", "path_pieces", "pieces_time", "path_time"]
