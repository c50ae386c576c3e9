"""Tours through points: the heap's visiting order and its lower bound.

A tour starts at the robot (the origin of the body frame, heading +x) and visits every
point once; it is not closed. Its cost (`tour_cost`) is the path length plus
`turn_radius` metres per radian of heading change -- a cheap stand-in for the time lost
turning at the turn-rate limit.

`plan_order` is exhaustive up to 8 points (all orders at once in numpy) and beyond that a
local search: the nearest-neighbour tour (or a given one, for re-planning) improved by
2-opt (reverse a stretch) and or-opt (move one point) until no move helps. Its cost is
linear per sweep: a move is tried only towards a point's `neighbours` nearest others,
its change of cost comes from the few edges and turns it touches (a turn depends only
on a point's two neighbours, so reversing a stretch leaves the turns inside it
unchanged), and a point is looked at again only when a move changed its neighbours
("don't-look bits"). Re-planning from the previous order with a few new points costs a
few dozen moves, not a new search.

Units: m and rad; pure Python and numpy.
"""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np

#: up to this many points plan_order searches every order
EXACT_UP_TO = 8
#: m: the least saving of a local-search move (`plan_order`'s min_gain); below, rounding
MIN_GAIN = 1e-12
_PERMS: dict[int, np.ndarray] = {}


def tour_cost(points: np.ndarray, order, *, turn_radius: float = 0.0) -> float:
    """Cost (m) of visiting points (body frame, robot at the origin heading +x) in order:
    path length plus turn_radius times the heading changes."""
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


def plan_order(points: np.ndarray, *, turn_radius: float = 0.0,
               exact_up_to: int = EXACT_UP_TO,
               neighbours: int = 10, start: list[int] | None = None,
               min_gain: float = MIN_GAIN, max_tries: int | None = None) -> list[int]:
    """Visiting order of `points` (N, 2) minimising `tour_cost` (see the module doc).

    start: an earlier order to improve (indices into points; those missing are inserted
    where they lengthen it least, those out of range dropped): only the inserted points
    and their neighbours are searched from at first. Ignored up to exact_up_to points,
    where the order is the exhaustive optimum. min_gain (m): the local search takes a
    move only if it saves more (a re-plan on wandering estimates: moves that save less
    than the estimates' noise are noise, and chasing them costs most of a re-plan).
    max_tries: look from at most this many points (None: until no move helps) -- a
    re-plan's budget; with `start`, the search begins at the tour's near end, the part
    the robot drives next, and the next re-plan goes on from its result."""
    n = len(points)
    if n <= 1:
        return list(range(n))
    pts = np.asarray(points, float)
    if n <= exact_up_to:
        if n not in _PERMS:
            _PERMS[n] = np.array(list(itertools.permutations(range(n))), int)
        perms = _PERMS[n]
        return perms[int(np.argmin(_all_tour_costs(pts, perms, turn_radius)))].tolist()
    if start is None:
        tour, active = _Tour(pts, _nearest_neighbour_order(pts), turn_radius), None
    else:
        tour, active = _Tour.from_start(pts, start, turn_radius)
    tour.min_gain = float(min_gain)
    tour.improve(_Near(pts, min(neighbours, n - 1)), active, max_tries)
    return tour.order


def _nearest_neighbour_order(pts: np.ndarray) -> list[int]:
    """From the origin, always to the nearest point not yet visited (ties: lowest index)."""
    left = np.ones(len(pts), bool)
    pos, order = np.zeros(2), []
    for _ in range(len(pts)):
        d = np.where(left, np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1]), np.inf)
        k = int(np.argmin(d))
        order.append(k)
        left[k] = False
        pos = pts[k]
    return order


class _Near:
    """Each point's k nearest other points, nearest first (ties by index), computed when
    first asked for (a re-plan looks from a few points only); index N is the start S,
    whose near points are those nearest the origin."""

    def __init__(self, pts: np.ndarray, k: int):
        self.x, self.y = pts[:, 0], pts[:, 1]
        self.k, self.n = k, len(pts)
        self._rows: dict[int, list[int]] = {}

    def __getitem__(self, v: int) -> list[int]:
        row = self._rows.get(v)
        if row is None:
            x0, y0 = (0.0, 0.0) if v == self.n else (self.x[v], self.y[v])
            d = np.hypot(self.x - x0, self.y - y0)
            if v < self.n:
                d[v] = np.inf
            idx = np.argpartition(d, self.k - 1)[:self.k]
            row = idx[np.lexsort((idx, d[idx]))].tolist()
            self._rows[v] = row
        return row


class _Tour:
    """An open tour as a sequence `seq` of point indices after the start S (index N,
    always first), with each point's position `pos` in seq. Moves change seq in place;
    `delta_*` give a move's change of cost without applying it."""

    def __init__(self, pts: np.ndarray, order: list[int], turn_radius: float):
        self.x = [float(v) for v in pts[:, 0]] + [0.0]
        self.y = [float(v) for v in pts[:, 1]] + [0.0]
        self.S = len(pts)
        self.r = float(turn_radius)
        self.min_gain = MIN_GAIN      # m: a move must save more than this to be taken
        self.seq = [self.S] + list(order)
        self.pos = [0] * (len(pts) + 1)
        self._reindex(0, len(self.seq) - 1)

    @classmethod
    def from_start(cls, pts: np.ndarray, start: list[int], turn_radius: float):
        """The tour `start` (kept points) with the missing points inserted where they
        lengthen it least; returns (tour, the points to search from)."""
        n = len(pts)
        kept = list(dict.fromkeys(int(i) for i in start if 0 <= int(i) < n))
        tour = cls(pts, kept, turn_radius)
        missing = sorted(set(range(n)) - set(kept))
        for v in missing:
            tour.insert_cheapest(v)
        active = set(missing)
        for v in missing:
            active.update(tour.neighbours(v))
        active.discard(tour.S)
        return tour, sorted(active, key=tour.pos.__getitem__)   # the near end first

    @property
    def order(self) -> list[int]:
        return self.seq[1:]

    def _reindex(self, lo: int, hi: int) -> None:
        for m in range(lo, hi + 1):
            self.pos[self.seq[m]] = m

    def neighbours(self, v: int) -> list[int]:
        m = self.pos[v]
        return [self.seq[j] for j in (m - 1, m + 1) if 0 <= j < len(self.seq)]

    def _after(self, v: int) -> int | None:
        m = self.pos[v] + 1
        return self.seq[m] if m < len(self.seq) else None

    def _before(self, v: int) -> int | None:
        m = self.pos[v]
        return self.seq[m - 1] if m > 0 else None

    # ---- the cost's pieces
    def _len(self, a: int, b: int | None) -> float:
        if b is None:
            return 0.0
        return math.hypot(self.x[b] - self.x[a], self.y[b] - self.y[a])

    def _turn(self, a: int | None, v: int, c: int | None) -> float:
        """Turn (rad) at v between its neighbours a and c (either may be None; at the
        start S the other side is the start heading +x). Symmetric in a and c."""
        if v == self.S:
            c = a if c is None else c
            if c is None:
                return 0.0
            return abs(math.atan2(self.y[c], self.x[c]))
        if a is None or c is None:
            return 0.0
        h1 = math.atan2(self.y[v] - self.y[a], self.x[v] - self.x[a])
        h2 = math.atan2(self.y[c] - self.y[v], self.x[c] - self.x[v])
        return abs((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)

    def delta_reverse(self, i: int, j: int) -> float:
        """Change of cost of reversing seq[i..j] (1 <= i < j)."""
        s, L, T = self.seq, self._len, self._turn
        prev, first, last = s[i - 1], s[i], s[j]
        nxt = s[j + 1] if j + 1 < len(s) else None
        d = L(prev, last) - L(prev, first) + L(first, nxt) - L(last, nxt)
        if self.r:
            pp = s[i - 2] if i >= 2 else None
            f2, l0 = s[i + 1], s[j - 1]
            nn = s[j + 2] if j + 2 < len(s) else None
            d += self.r * (T(pp, prev, last) - T(pp, prev, first)
                           + T(f2, first, nxt) - T(prev, first, f2)
                           + T(prev, last, l0) - T(l0, last, nxt))
            if nxt is not None:
                d += self.r * (T(first, nxt, nn) - T(last, nxt, nn))
        return d

    def delta_move(self, v: int, w: int) -> float:
        """Change of cost of moving point v to just after w (w neither v nor the point
        before v): the edges a-v, v-b, w-c become a-b, w-v, v-c. The turns change only at
        a, v, b, w and c: each is the turn between its new neighbours less the one
        between its old."""
        a, b, c = self._before(v), self._after(v), self._after(w)
        L = self._len
        d = L(a, b) + L(w, v) + L(v, c) - L(a, v) - L(v, b) - L(w, c)
        if not self.r:
            return d

        def new_prev(x):
            return a if x == b else w if x == v else v if x == c else self._before(x)

        def new_next(x):
            return b if x == a else v if x == w else c if x == v else self._after(x)

        T = self._turn
        for u in dict.fromkeys(x for x in (a, v, b, w, c) if x is not None):
            d += self.r * (T(new_prev(u), u, new_next(u))
                           - T(self._before(u), u, self._after(u)))
        return d

    # ---- moves
    def reverse(self, i: int, j: int) -> None:
        self.seq[i:j + 1] = self.seq[i:j + 1][::-1]
        self._reindex(i, j)

    def move(self, v: int, w: int) -> None:
        m = self.pos[v]
        del self.seq[m]
        q = self.pos[w] if self.pos[w] < m else self.pos[w] - 1
        self.seq.insert(q + 1, v)
        self._reindex(min(m, q + 1), max(m, q + 1))

    def insert_cheapest(self, v: int) -> None:
        """Put v where it adds the least path length (ends included)."""
        s = self.seq
        xs, ys = np.array([self.x[u] for u in s]), np.array([self.y[u] for u in s])
        dv = np.hypot(xs - self.x[v], ys - self.y[v])
        seg = np.hypot(np.diff(xs), np.diff(ys))
        add = np.append(dv[:-1] + dv[1:] - seg, dv[-1])      # after s[k], k = 0..len-1
        k = int(np.argmin(add))
        s.insert(k + 1, v)
        self._reindex(k + 1, len(s) - 1)

    def _try(self, v: int, near: _Near) -> list[int] | None:
        """The first improving move from v (a reversal making the edge v-c, or moving v
        after one of its near points); applied, returning the points whose neighbours
        changed; None if none helps."""
        for c in near[v]:
            pv, pc = self.pos[v], self.pos[c]
            i, j = (pv + 1, pc) if pc > pv else (pc + 1, pv)
            if j > i and self.delta_reverse(i, j) < -self.min_gain:
                touched = [self.seq[k] for k in (i - 1, i, j, j + 1) if k < len(self.seq)]
                self.reverse(i, j)
                return touched
        if v == self.S:
            return None
        for w in near[v]:
            if w == self._before(v):
                continue
            if self.delta_move(v, w) < -self.min_gain:
                touched = self.neighbours(v) + [w] + [u for u in [self._after(w)] if u is not None]
                self.move(v, w)
                return touched + [v]
        return None

    def improve(self, near: _Near, active: list[int] | None = None,
                max_tries: int | None = None) -> None:
        """Apply improving moves until none is left from any point still to look at, or
        max_tries points have been looked at."""
        queue = deque(range(self.S + 1) if active is None else active)
        waiting = set(queue)
        tries = 0
        while queue and (max_tries is None or tries < max_tries):
            tries += 1
            v = queue.popleft()
            waiting.discard(v)
            touched = self._try(v, near)
            if touched is None:
                continue
            for u in touched + [v]:
                if u not in waiting:
                    waiting.add(u)
                    queue.append(u)


__all__ = ["EXACT_UP_TO", "plan_order", "tour_cost"]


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
