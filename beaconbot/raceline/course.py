"""A task's targets as waypoints, and the fastest path through them.

A `Course` is a start (pose and speed), the posts (P, 2) of the arena and `Leg`s: each
leg's goal is a `Touch` (the hull's front meets a post) or a `Cross` (O' crosses a
segment in a given sense: a gate between its posts, or the ray outside a post that a
loop round it must cross), and the posts the hull keeps clear of on the way, each with
its margin. `solve(course, limits, hull)` returns the fastest `Plan` it finds: one pose
per goal (where on the goal and at what heading), joined by turn - straight - turn
paths (`path.join`, a radius of its own per turn, 0 for a turn in place), timed by the
speed profile (`profile.speed_profile`, a touch capped at its speed), with every post
kept at its margin from the swept hull (`clearance`).

The search is a pattern search over the goals' poses and the turns' radii (a few
thousand cheap evaluations), from several starts (headings along the course, along the
legs; tight and wide turns); its answer is tested against brute force on small courses
(tests/test_raceline.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.geometry import Footprint
from beaconbot.params import DriveLimits
from beaconbot.raceline.clearance import seg_clearance
from beaconbot.raceline.path import LINE, SPIN, Path, advance, join, seg_distance
from beaconbot.raceline.profile import Pieces, path_pieces, pieces_time, speed_profile

#: turn radii the search may use (m): below R_SPIN a turn is a turn in place
R_MIN, R_MAX, R_SPIN = 0.02, 4.0, 0.03
#: m a repair grows a keep-out disc beyond the intrusion it found (the search settles
#: against the grown disc, so a little more than the intrusion is what clears it)
REPAIR_STEP = 0.015
#: s of time per metre a post is inside its margin (a soft wall for the search; a plan
#: that keeps every margin has none of it)
WALL = 60.0


@dataclass(frozen=True)
class Touch:
    """Touch the post at `at` with the hull's front: O' `reach` behind the post's centre
    along the heading, the centre at most `offset` m to either side of the heading line
    (q in [-1, 1] picks where); arrive no faster than v_max (m/s)."""

    at: tuple[float, float]
    reach: float
    offset: float = 0.0
    v_max: float = math.inf

    def pose(self, q: float, h: float) -> tuple[float, float, float]:
        c, s = math.cos(h), math.sin(h)
        d = q * self.offset
        return (self.at[0] - self.reach * c + d * s, self.at[1] - self.reach * s - d * c, h)

    def guess(self) -> tuple[float, float]:
        return self.at


@dataclass(frozen=True)
class Cross:
    """O' crosses the segment a-b moving along `normal`, within max_angle (rad) of it:
    q in [-1, 1] picks the point (a to b), h in [-1, 1] the heading."""

    a: tuple[float, float]
    b: tuple[float, float]
    normal: float                 # rad: the direction of crossing
    max_angle: float = 1.2

    def pose(self, q: float, h: float) -> tuple[float, float, float]:
        f = 0.5 * (q + 1.0)
        return (self.a[0] + f * (self.b[0] - self.a[0]), self.a[1] + f * (self.b[1] - self.a[1]),
                self.normal + h * self.max_angle)

    def guess(self) -> tuple[float, float]:
        return (0.5 * (self.a[0] + self.b[0]), 0.5 * (self.a[1] + self.b[1]))


@dataclass(frozen=True)
class Leg:
    """A goal and the posts (indices into Course.posts) to keep clear of on the way;
    tie: the index of an earlier leg whose pose on the goal and turn radii this one
    repeats (a lap of a figure eight repeats the one before), -1 for none; hint: a
    starting point for the search."""

    goal: Touch | Cross
    avoid: tuple[int, ...] = ()
    tie: int = -1
    #: starting points for the search: options (q, h, r_out, r_in) (radii in m), the
    #: i-th option of every leg making the i-th start
    hint: tuple = ()


@dataclass
class Course:
    """start (x, y, heading), v0 (m/s), posts (P, 2) m, margins (P,) m (clearance each
    post keeps from the hull), legs in order; spin_start: the path may begin with a turn
    in place (the robot is at rest) -- nowhere else does it turn in place."""

    start: tuple[float, float, float]
    legs: list[Leg]
    posts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    margins: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v0: float = 0.0
    spin_start: bool = True


@dataclass
class Plan:
    """The fastest path found: x (the search's variables: per leg q, h, log r_out,
    log r_in), path, time (s), profile (`profile.Profile`), clearance (the least of
    clearance - margin over the posts avoided, m, from the swept hull; >= 0: every
    margin kept), goal_s (m along the path of each leg's goal)."""

    x: np.ndarray
    path: Path
    time: float
    profile: object
    clearance: float
    goal_s: list[float]

    @property
    def feasible(self) -> bool:
        return self.clearance >= -1e-9


def _floats(x) -> list:
    """The search's variables as plain floats: the paths built from them are then plain
    float arithmetic, not numpy scalars' (the same IEEE operations, several times faster)."""
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


def _radius(rho: float) -> float:
    r = math.exp(rho)
    return 0.0 if r < 0.5 * (R_MIN + R_SPIN) else r


def _word_time(segs, lim: DriveLimits) -> float:
    """A quick time of a turn - straight - turn word: each piece at its own top speed."""
    t = 0.0
    for s in segs:
        if s.kind == SPIN:
            t += lim.spin_time(s.turn)
        elif s.kind == LINE:
            t += s.length / lim.v_top
        else:
            t += s.length / lim.v_curve(s.kappa)
    return t


class _Evaluator:
    """Builds and times the path of a vector of variables. The search keeps O' out of a
    disc round each avoided post (`keep`: the hull's half-width, the post's radius and
    the margin, grown where the swept hull proved it too small: `grow`), cheap and
    exact for the O' path; `clearance` then sweeps the hull itself."""

    def __init__(self, course: Course, lim: DriveLimits, hull: Footprint):
        self.c, self.lim, self.hull = course, lim, hull
        self.cache: dict = {}
        # per leg, its avoided posts (plain floats) and their keep-out radii (m), in the
        # order of leg.avoid
        base = hull.half_width + BEACON_RADIUS
        posts = np.asarray(course.posts, float).tolist()
        self._pts = [[tuple(posts[j]) for j in leg.avoid] for leg in course.legs]
        self.keep = [[base + float(course.margins[j]) for j in leg.avoid] for leg in course.legs]
        #: m: the farthest the hull reaches from O', plus a post's radius
        self.reach = hull.reach + BEACON_RADIUS

    def grow(self, k: int, j: int, by: float) -> None:
        """Leg k's keep-out disc round post j grown by `by` m."""
        self.keep[k][self.c.legs[k].avoid.index(j)] += by
        self.cache.clear()

    def poses(self, x: list):
        out = [self.c.start]
        for k, leg in enumerate(self.c.legs):
            out.append(leg.goal.pose(x[4 * k], x[4 * k + 1]))
        return out

    def leg_path(self, k: int, p0, p1, r0: float, r1: float):
        """(segments, keep-out penalty s, profile pieces) of leg k: the quickest word that
        keeps out of the discs, else the one that enters them least."""
        key = (k, p0, p1, r0, r1)
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        words = sorted(join(p0[:2], p0[2], p1[:2], p1[2], r0, r1),
                       key=lambda w: _word_time(w, self.lim))
        best = ([], 1e6)          # no word joins them (cannot happen for r0 = r1 = 0)
        for segs in words[:3]:
            pen = WALL * self._intrusion(k, p0, segs)
            if pen < best[1]:
                best = (segs, pen)
            if pen == 0.0:
                break
        best = best + (path_pieces(best[0], self.lim),)
        if len(self.cache) > 20000:
            self.cache.clear()
        self.cache[key] = best
        return best

    def _intrusion(self, k: int, p0, segs) -> float:
        """m: the summed depth O' goes into the keep-out discs of leg k's avoided posts."""
        pts, keep = self._pts[k], self.keep[k]
        if not pts:
            return 0.0
        worst, most = [math.inf] * len(pts), max(keep)
        pose = p0
        for seg in segs:
            # a post farther than the segment's length plus the largest keep-out radius
            # along x or y from where it starts stays beyond its own disc: not measured
            r, x0, y0 = seg.length + most, pose[0], pose[1]
            near = [j for j, (px, py) in enumerate(pts) if abs(px - x0) < r and abs(py - y0) < r]
            if near:
                for j, d in zip(near, seg_distance(pose, seg, [pts[j] for j in near])):
                    if d < worst[j]:
                        worst[j] = d
            pose = advance(pose, seg, 1.0 if seg.kind == SPIN else seg.length)
        return sum(max(0.0, kp - d) for kp, d in zip(keep, worst))

    def clearance(self, x) -> dict:
        """(leg, post) -> clearance - margin (m) of the swept hull, for every avoided post
        that comes within the hull's reach."""
        x = _floats(x)
        poses, out = self.poses(x), {}
        for k, leg in enumerate(self.c.legs):
            if not leg.avoid:
                continue
            segs = self.leg_path(k, poses[k], poses[k + 1], _radius(x[4 * k + 2]),
                                 _radius(x[4 * k + 3]))[0]
            idx = list(leg.avoid)
            posts, margins = self.c.posts[idx], self.c.margins[idx]
            reach = self.reach + float(margins.max())
            pose = poses[k]
            for seg in segs:
                cl = seg_clearance(pose, seg, posts, self.hull, reach) - margins
                for j, v in zip(idx, cl.tolist()):
                    if math.isfinite(v):
                        out[k, j] = min(out.get((k, j), math.inf), v)
                pose = advance(pose, seg, 1.0 if seg.kind == SPIN else seg.length)
        return out

    def __call__(self, x, full: bool = False):
        x = _floats(x)
        poses = self.poses(x)
        segs, pen, goal_s, caps = [], 0.0, [], []
        lens, lims, stops, dwell = [], [], [], 0.0
        for k, leg in enumerate(self.c.legs):
            r0, r1 = _radius(x[4 * k + 2]), _radius(x[4 * k + 3])
            ls, p, pc = self.leg_path(k, poses[k], poses[k + 1], r0, r1)
            if full:
                segs += ls
                goal_s.append(sum(lens) + sum(pc.lens))
            pen += p
            stops += [len(lens) + i for i in pc.stops]
            dwell += pc.dwell
            lens += pc.lens
            lims += pc.lims
            if isinstance(leg.goal, Touch) and math.isfinite(leg.goal.v_max):
                caps.append((len(lens), leg.goal.v_max))
        time = pieces_time(Pieces(lens, lims, stops, dwell), self.lim, self.c.v0, caps)
        if full:
            path = Path(self.c.start, segs)
            cl = self.clearance(x)
            prof = speed_profile(path, self.lim, self.c.v0,
                                 [(goal_s[k], leg.goal.v_max) for k, leg in enumerate(self.c.legs)
                                  if isinstance(leg.goal, Touch)])
            return time + pen, Plan(np.array(x, float), path, time, prof,
                                    min(cl.values(), default=math.inf), goal_s)
        return time + pen


def _bounds(course: Course):
    """(lo, hi) of every variable: q in [-1, 1], a crossing's h in [-1, 1], a touch's h
    free, radii in [R_SPIN, R_MAX] (log) -- the first from R_MIN (a spin below R_SPIN)
    when the course may start with a turn in place."""
    lo, hi = [], []
    for leg in course.legs:
        h = 1.0 if isinstance(leg.goal, Cross) else math.inf
        lo += [-1.0, -h, math.log(R_SPIN), math.log(R_SPIN)]
        hi += [1.0, h, math.log(R_MAX), math.log(R_MAX)]
    if course.spin_start and lo:
        lo[2] = math.log(R_MIN)
    return np.array(lo), np.array(hi)


def _clip(x, course: Course):
    lo, hi = _bounds(course)
    x = np.clip(np.array(x, float), lo, hi)
    for k, leg in enumerate(course.legs):
        if leg.tie >= 0:
            x[4 * k:4 * k + 4] = x[4 * leg.tie:4 * leg.tie + 4]
    return x


def initial_guesses(course: Course) -> list[np.ndarray]:
    """Starting points of the search: the legs' hints where they have them, then
    headings along the course (the bisector of the legs either side of a goal) or along
    the leg into it, turns of 0.3, 0.15 and 0.8 m."""
    pts = [course.start[:2]] + [leg.goal.guess() for leg in course.legs]
    modes = [("bisect", 0.3), ("arrive", 0.3), ("bisect", 0.15), ("bisect", 0.8)]
    n_hint = max((len(leg.hint) for leg in course.legs), default=0)
    modes = [(i, 0.3) for i in range(n_hint)] + modes
    out = []
    for mode, r in modes:
        x = []
        for k, leg in enumerate(course.legs):
            if isinstance(mode, int) and mode < len(leg.hint):
                q, h, r0, r1 = leg.hint[mode]
                x += [q, h, math.log(max(r0, R_MIN)), math.log(max(r1, R_MIN))]
                continue
            p0, p1 = np.asarray(pts[k]), np.asarray(pts[k + 1])
            d = p1 - p0
            if mode != "arrive" and k + 2 < len(pts):
                e = np.asarray(pts[k + 2]) - p1
                d = d / max(np.hypot(*d), 1e-9) + e / max(np.hypot(*e), 1e-9)
            h = math.atan2(d[1], d[0])
            if isinstance(leg.goal, Cross):
                h = math.remainder(h - leg.goal.normal, 2 * math.pi) / leg.goal.max_angle
            x += [0.0, h, math.log(r), math.log(r)]
        out.append(_clip(x, course))
    return out


def _memo(f):
    """f remembered by its argument's bytes (the search comes back to the same points;
    f is deterministic, so the result is the same, only sooner)."""
    if hasattr(f, "memo"):
        return f
    seen: dict = {}

    def g(x):
        key = np.asarray(x, float).tobytes()
        if key not in seen:
            seen[key] = f(x)
        return seen[key]
    g.memo = seen
    return g


def pattern_search(f, x, course: Course, steps=(0.4, 0.2, 0.1, 0.05, 0.02),
                   sweeps: int = 6):
    """Coordinate pattern search on f from x: each free variable (a tied leg's follow
    its leader's) up and down by the step (q and h in their units, radii in log), the
    step halved when a sweep finds nothing; returns (x, f(x))."""
    lo, hi = _bounds(course)
    x = _clip(x, course)
    f = _memo(f)
    fx = f(x)
    copies = {}                                       # variable -> tied copies of it
    for k, leg in enumerate(course.legs):
        if leg.tie >= 0:
            for v in range(4):
                copies.setdefault(4 * leg.tie + v, []).append(4 * k + v)
    free = [i for i in range(len(x)) if course.legs[i // 4].tie < 0]
    for step in steps:
        for _ in range(sweeps):
            better = False
            for i in free:
                for d in (step, -step):
                    v = min(max(x[i] + d, lo[i]), hi[i])
                    if v == x[i]:
                        continue
                    y = x.copy()
                    y[[i] + copies.get(i, [])] = v
                    fy = f(y)
                    if fy < fx - 1e-9:
                        x, fx, better = y, fy, True
                        break
            if not better:
                break
    return x, fx


def solve(course: Course, lim: DriveLimits, hull: Footprint, *, x0=None,
          steps=(0.3, 0.1, 0.03, 0.01), starts: int = 2, repairs: int = 3) -> Plan:
    """The fastest plan found through the course's legs (see the module docstring).
    x0: a warm start (from the last plan), tried besides `starts` of the initial
    guesses; steps: the pattern search's steps, coarse to fine; repairs: rounds of
    growing a keep-out disc where the swept hull came closer than its margin, and
    searching again with the finest steps."""
    full = _Evaluator(course, lim, hull)
    f = _memo(full)
    tries = ([] if x0 is None else [np.asarray(x0, float)]) + initial_guesses(course)[:starts]
    best = None
    for x in tries:
        xs, fx = pattern_search(f, x, course, steps=steps[:2])
        if best is None or fx < best[1]:
            best = (xs, fx)
    xs, _ = pattern_search(f, best[0], course, steps=steps)
    for _ in range(repairs):
        short = {key: v for key, v in full.clearance(xs).items() if v < 0.0}
        if not short:
            break
        for (k, j), v in short.items():
            full.grow(k, j, -v + REPAIR_STEP)
        f = _memo(full)                  # the keep-out discs changed f
        xs, _ = pattern_search(f, xs, course, steps=steps[-2:])
    return full(xs, full=True)[1]


def solve_any(courses, lim: DriveLimits, hull: Footprint, *, keep: int = 1, **kw) -> Plan:
    """The fastest plan through any of the alternative courses (a heap's orders, a
    figure eight round either post first): each searched coarsely (one start, the first
    two steps), the `keep` best of them in full."""
    courses = list(courses)
    steps = kw.get("steps", (0.3, 0.1, 0.03, 0.01))
    if len(courses) > keep:
        rough = [solve(c, lim, hull, steps=steps[:2], starts=1, repairs=0).time for c in courses]
        courses = [courses[i] for i in np.argsort(rough, kind="stable")[:keep]]
    return min((solve(c, lim, hull, **kw) for c in courses), key=lambda p: p.time)


__all__ = ["Touch", "Cross", "Leg", "Course", "Plan", "solve", "solve_any", "initial_guesses",
           "pattern_search", "R_MIN", "R_MAX"]
