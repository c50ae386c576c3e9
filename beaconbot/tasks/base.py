"""The judges: what every task's rules share, on ground truth (world side).

A task's rules are a `TaskRules` subclass in `beaconbot.tasks.<name>`, registered in
`beaconbot.config.names.TASKS`; its `Referee` subclass sees the true poses each step and
decides events and success, as the festival's judges would. The robot never sees any of
it: its planner (`beaconbot.onboard.planning`) works on its own estimates.

Rules shared by every task (the paper's event rules):
- touching a beacon: the robot's hull footprint comes within CONTACT_DISTANCE of the
  beacon's post (radius BEACON_RADIUS);
- passing a gate: the axle midpoint O' crosses the segment AB between the two beacons;
- a `collision` is a touch of a beacon the robot was not meant to touch (a gate's
  beacon, a beacon of another stage); any collision makes the run unsuccessful. Brushing
  again a beacon that the robot already put out with a goal touch is not a collision.
Each task's own rules (which beacons are lit, which touch is a goal, what a gate pass
does) are in its module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS, CONTACT_DISTANCE
from beaconbot.config.schema import Beacon, RobotConfig, Scenario, Stage
from beaconbot.geometry import Footprint
from beaconbot.params import DriveLimits
from beaconbot.raceline.course import Course, solve
from beaconbot.raceline.legs import gate_leg, touch_leg

#: m: the clearance the minimum-time bound keeps from a post it must not touch: the
#: judges' CONTACT_DISTANCE and what sampling the swept hull every 2 cm may miss
BOUND_MARGIN = CONTACT_DISTANCE + 0.005
#: arenas with more beacons than this get no minimum-time bound (TaskRules.min_time_bound)
MIN_TIME_MAX_BEACONS = 30
#: the minimum-time bounds computed, by layout (TaskRules.min_time_bound)
_BOUNDS: dict = {}

#: arenas with more beacons than this judge clearances with numpy (`_clearances_near`)
VECTOR_BEYOND = 16

#: dm_env reward of each event kind (beaconbot.make_env)
REWARDS = {"touch": 1.0, "gate": 1.0, "lap": 1.0, "collision": -1.0}


def _segment_cross(p0, p1, a, b) -> bool:
    """True if the segment p0->p1 crosses segment a-b (2-D, proper or touching)."""
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    d1, d2 = orient(a, b, p0), orient(a, b, p1)
    d3, d4 = orient(p0, p1, a), orient(p0, p1, b)
    return (d1 * d2 <= 0 and d1 != d2) and d3 * d4 <= 0


@dataclass
class Event:
    t: float
    kind: str            # touch | gate | collision | lap
    beacons: list[int]

    def as_dict(self) -> dict:
        return {"t": round(self.t, 6), "kind": self.kind, "beacons": list(self.beacons)}


class Referee:
    """Judges an episode from ground truth: which beacons are lit, events, success.

    The base judges touches, collisions and the closest approach; a task's subclass says
    which beacons are lit (`_initial_lit`), which touch is a goal (`meant_to_touch`) and
    what a goal touch or a gate pass does (`_goal_touched`, `_gate_passed`).
    has_gates: gate passes are judged; relights: a stage change lights the next stage
    (only the current stage is lit); judges_collisions: touching a beacon not meant to be
    touched is a collision."""

    has_gates = False
    relights = False
    judges_collisions = True

    def __init__(self, scenario: Scenario, hull: Footprint):
        self.sc = scenario
        self.hull = hull
        self.n = len(scenario.beacons)
        self.stage = 0
        self.events: list[Event] = []
        self.finished_at: float | None = None
        self.touched = np.zeros(self.n, bool)
        self.in_contact = np.zeros(self.n, bool)
        self._any_contact = False
        self.legit = np.zeros(self.n, bool)    # in contact since a goal touch: not a collision
        self._hull_reach = hull.reach
        self.min_clearance = math.inf          # to beacons it was not meant to touch
        self.lit = self._initial_lit()
        # Posts that never move allow a calm stretch (`_calm`): (x, y, slack) where O' was
        # when every post's clearance bound lay above the floor by at least slack; while
        # O' stays within slack of there, no post can be near (each bound falls by at most
        # the distance O' moved), so the step is judged without looking at any.
        self._static = not any(b.velocity[0] or b.velocity[1] for b in scenario.beacons)
        self._calm: tuple[float, float, float] | None = None
        # each static post's last exact clearance, with the pose it was computed at:
        # post -> (x, y, heading, clearance) (`_still_clear`)
        self._anchors: dict[int, tuple] = {}
        self._gate_of: tuple | None = None     # (stage, its gate's geometry) when static

    # ---- what a task decides
    def _initial_lit(self) -> np.ndarray:
        """(B,) bool: the lamps lit at the start. Base: the first stage's."""
        self.lit = np.zeros(self.n, bool)
        self._light_stage()
        return self.lit

    def meant_to_touch(self) -> np.ndarray:
        """(B,) bool: beacons a touch of which is the goal right now. Base: none."""
        return np.zeros(self.n, bool)

    def _goal_touched(self, t: float, i: int) -> None:
        """Beacon i was touched as a goal at t. Base: the next stage."""
        self._next_stage(t)

    def _gate_passed(self, t: float, st: list, direction: float) -> None:
        """The current stage's gate st was passed at t in `direction` (+-1, across AB).
        Base: the next stage."""
        self._next_stage(t)

    # ---- the machinery
    def target_of_moving(self) -> int:
        return self.sc.stages[0].beacons[0] if self.sc.stages else 0

    @property
    def done(self) -> bool:
        return self.finished_at is not None

    def _light_stage(self) -> None:
        self.lit[:] = False
        if self.stage < len(self.sc.stages):
            self.lit[list(self.sc.stages[self.stage].beacons)] = True

    def update(self, t: float, beacons_world: np.ndarray, pose, prev_pose) -> None:
        """One step: beacons_world (B, 2) true positions, pose/prev_pose (x, y, phi) of O'
        (sequences of three numbers)."""
        if self.finished_at is not None or self.n == 0:
            return
        calm = self._calm
        if (calm is not None and not self._any_contact
                and math.hypot(pose[0] - calm[0], pose[1] - calm[1]) < calm[2]):
            clear = None                 # what _clearances_near would say, without the work
        else:
            clear = self._clearances_near(beacons_world, pose)
        if clear is not None:
            small = isinstance(clear, list)         # a small arena's: plain floats
            lowest = min(clear) if small else clear.min()
            if not self._any_contact and lowest > CONTACT_DISTANCE:
                # no contact before or now (in_contact and legit stay all False): only the
                # clearance to the beacons not meant to be touched can change, and only
                # when a post is closer than it
                if lowest < self.min_clearance:
                    self._closer(clear, small)
            else:
                self._contacts(t, np.array(clear) if small else clear)
        self._check_gate(t, beacons_world, pose, prev_pose)

    def _closer(self, clear, small: bool) -> None:
        """min_clearance from this step's clearances (no contact): of the posts that are
        neither a goal nor touched."""
        others = ~(self.meant_to_touch() | self.legit | self.touched)
        low = [c for c, o in zip(clear, others.tolist()) if o] if small else clear[others].tolist()
        if low:
            self.min_clearance = min(self.min_clearance, min(low))

    def _clearances_near(self, beacons_world: np.ndarray, pose) -> list | np.ndarray | None:
        """Each post's clearance (m) from the hull where it can matter (a list of plain
        floats up to VECTOR_BEYOND beacons, else an array), None when no
        beacon can (none can be within contact of the hull or lower min_clearance: the
        lower bound, distance to O' less the hull's reach from O' less the post radius,
        is above 2 * CONTACT_DISTANCE, and above min_clearance too for a post that is
        neither a goal nor touched).

        Up to VECTOR_BEYOND beacons in plain floats; beyond, the bounds in one numpy pass
        and the exact clearance only where the bound is not above that floor -- elsewhere
        the bound stands in, which decides contact, release and min_clearance exactly as
        the exact value would (both lie above the floor). So the cost per step is one
        pass over the arena plus the few posts near the hull."""
        if self.n <= VECTOR_BEYOND:
            return self._clearances_near_plain(beacons_world.tolist(), pose)
        x, y = float(pose[0]), float(pose[1])
        bound = (np.hypot(beacons_world[:, 0] - x, beacons_world[:, 1] - y)
                 - self._hull_reach - BEACON_RADIUS)
        # a post can lower min_clearance only if it is neither a goal nor touched (then it
        # is one of the "others" of `_contacts`, or of the no-contact branch of `update`)
        floor = np.where(self.meant_to_touch() | self.touched, 2 * CONTACT_DISTANCE,
                         max(self.min_clearance, 2 * CONTACT_DISTANCE))
        near = np.flatnonzero(bound <= floor + 1e-9)    # margin: numpy's hypot vs math's
        if not self._any_contact and near.size == 0:
            self._calm_at(x, y, float(bound.min()))
            return None
        bound[near] = self._clearances(beacons_world[near].tolist(), pose)
        return bound

    def _clearances_near_plain(self, pts, pose) -> list | None:
        """`_clearances_near` for a small arena, in plain floats: the bound of every post
        against one floor (min_clearance, at least 2 * CONTACT_DISTANCE: the highest of
        the per-post floors, so every post the numpy pass would judge exactly is judged
        exactly here too), the exact clearance where the bound is not above it."""
        reach = self._hull_reach
        x, y = float(pose[0]), float(pose[1])
        floor = max(self.min_clearance, 2 * CONTACT_DISTANCE)
        bound = [math.hypot(bx - x, by - y) - reach - BEACON_RADIUS for bx, by in pts]
        near = [i for i, b in enumerate(bound) if b <= floor]
        if not near:
            if self._any_contact:
                return bound
            self._calm_at(x, y, min(bound))
            return None
        phi, anchors = float(pose[2]), self._anchors if self._static else None
        if anchors is not None:
            near = self._still_clear(near, bound, anchors, x, y, phi, floor)
        for i, c in zip(near, self._clearances([pts[i] for i in near], pose)):
            bound[i] = c
            if anchors is not None:
                anchors[i] = (x, y, phi, c)
        return bound

    def _still_clear(self, near: list, bound: list, anchors: dict, x: float, y: float,
                     phi: float, floor: float) -> list:
        """The posts of `near` whose exact clearance is still needed: a static post whose
        clearance c was last computed with O' at (x0, y0) and heading phi0 is at least
        c - |O' - (x0, y0)| - reach |phi - phi0| away now (no point of the hull moved
        farther), and where that is above the floor it stands in for the exact value in
        `bound`, deciding as it would (contact, release and min_clearance lie below the
        floor); a margin of 1e-9 m covers the rounding."""
        reach, todo = self._hull_reach, []
        for i in near:
            a = anchors.get(i)
            if a is not None:
                low = a[3] - math.hypot(x - a[0], y - a[1]) - reach * abs(phi - a[2]) - 1e-9
                if low > floor:
                    bound[i] = low
                    continue
            todo.append(i)
        return todo

    def _calm_at(self, x: float, y: float, lowest_bound: float) -> None:
        """No post near with O' at (x, y), the lowest clearance bound lowest_bound: the calm
        stretch from there (static posts only). The slack is against the highest floor any
        post has (max(min_clearance, 2 * CONTACT_DISTANCE)), which can only fall, less a
        margin for rounding and for the numpy pass's 1e-9."""
        if self._static:
            self._calm = (x, y, lowest_bound - max(self.min_clearance, 2 * CONTACT_DISTANCE)
                          - 1e-8)

    def _clearances(self, pts, pose) -> list[float]:
        """Exact clearances (m) of the posts from the hull, plain floats (the footprint in
        the body frame, as Footprint.distance)."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x, y = float(pose[0]), float(pose[1])
        dist = self.hull.distance_xy
        return [dist(c * (bx - x) + s * (by - y), -s * (bx - x) + c * (by - y)) - BEACON_RADIUS
                for bx, by in pts]

    def _contacts(self, t: float, clearance: np.ndarray) -> None:
        contact = clearance <= CONTACT_DISTANCE
        new = contact & ~self.in_contact
        # leave contact only with some margin, so one graze is one event
        self.in_contact = contact | (self.in_contact & (clearance <= 2 * CONTACT_DISTANCE))
        self._any_contact = bool(self.in_contact.any())
        self.legit &= self.in_contact
        goal = self.meant_to_touch()
        # Brushing a beacon that a goal touch already put out is not a collision (it is
        # dark and done with); everything else not meant to be touched is.
        others = ~goal & ~self.legit & ~self.touched
        if others.any():
            self.min_clearance = min(self.min_clearance, float(clearance[others].min()))
        for i in np.flatnonzero(new):
            if goal[i]:
                self.events.append(Event(t, "touch", [int(i)]))
                self.touched[i] = True
                self.legit[i] = True
                self._goal_touched(t, int(i))
            elif self.judges_collisions and not self.touched[i]:
                self.events.append(Event(t, "collision", [int(i)]))

    def _gate_now(self, beacons_world) -> tuple | None:
        """The current stage's gate: (posts, ax, ay, bx, by, mx, my, reach) -- its beacons,
        their positions and its midpoint (m, plain floats), and the distance from the
        midpoint beyond which a step cannot cross it; None when the stage has no gate.
        Kept for the stage when the posts are static."""
        if not (self.has_gates and self.stage < len(self.sc.stages)):
            return None
        kept = self._gate_of
        if kept is not None and kept[0] == self.stage:
            return kept[1]
        st = self.sc.stages[self.stage].beacons
        gate = None
        if len(st) == 2:
            (ax, ay), (bx, by) = beacons_world[st[0]].tolist(), beacons_world[st[1]].tolist()
            gate = (st, ax, ay, bx, by, 0.5 * (ax + bx), 0.5 * (ay + by),
                    0.5 * math.hypot(bx - ax, by - ay) + 0.5)
        if self._static:
            self._gate_of = (self.stage, gate)
        return gate

    def _check_gate(self, t, beacons_world, pose, prev_pose) -> None:
        gate = self._gate_now(beacons_world)
        if gate is None:
            return
        st, ax, ay, bx, by, mx, my, reach = gate
        px, py = float(pose[0]), float(pose[1])
        # only near the gate can the step cross it
        if math.hypot(px - mx, py - my) > reach:
            return
        qx, qy = float(prev_pose[0]), float(prev_pose[1])
        # the step must change sides of the line AB before the full test
        s0 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
        s1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
        if s0 * s1 > 0:
            return
        a, b = beacons_world[st[0]], beacons_world[st[1]]
        if _segment_cross(prev_pose[:2], pose[:2], a, b):
            step = np.subtract(pose[:2], prev_pose[:2])
            normal = np.array([-(b - a)[1], (b - a)[0]])
            direction = math.copysign(1.0, float(step @ normal))
            self.events.append(Event(t, "gate", list(st)))
            self._gate_passed(t, list(st), direction)

    def _next_stage(self, t) -> None:
        self.stage += 1
        if self.stage >= len(self.sc.stages):
            self.finished_at = t
        if self.relights:
            self._light_stage()

    @property
    def collisions(self) -> int:
        return sum(e.kind == "collision" for e in self.events)


def _point_segment(p, a, b):
    """Closest point of segment a-b to p, and its distance."""
    ab = b - a
    u = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    q = a + u * ab
    return q, float(np.hypot(*(p - q)))


class TaskRules:
    """One task's rules for the world side: its referee, its lower bound on the task
    time, what success and the reason for a failure are, the dm_env reward, and random
    layouts. Subclasses override what differs; `referee_class` is the task's referee."""

    referee_class = Referee
    #: stream key of `beaconbot layouts`' random layouts of this task (None: none)
    LAYOUT_STREAM: int | None = None

    def __init__(self, scenario: Scenario):
        self.sc = scenario

    def referee(self, hull: Footprint) -> Referee:
        return self.referee_class(self.sc, hull)

    # ---- judging a finished record (beaconbot.episode.record.EpisodeRecord)
    def achieved(self, rec) -> bool:
        """The task's goal was reached (collisions and stop reasons aside)."""
        return rec.referee.done

    def finish_time(self, rec, success: bool, t_end: float) -> float | None:
        """s: the task time, None if the task was not completed."""
        r = rec.referee
        return r.finished_at if r.done else None

    def shortfall(self, rec) -> str | None:
        """Why a run that ended in time without collisions did not complete the task."""
        return "time limit reached"

    def summary_extra(self, rec) -> dict:
        """Task-specific entries put first in summary.json."""
        return {}

    def reward(self, events) -> float:
        """dm_env reward of a step's events: REWARDS per event."""
        return sum(REWARDS.get(e.kind, 0.0) for e in events)

    # ---- the shortest time
    def lower_bound(self, reach: float, v_max: float, omega_max: float) -> float | None:
        """A lower bound (s) on the task time: the shortest path the axle midpoint must
        travel, at the robot's top speed v_max, ignoring acceleration limits; None for a
        task without a goal. Base: the stages in order -- touching a beacon needs O'
        within `reach` of its centre (hull front + post radius), a gate needs O' on its
        segment."""
        sc = self.sc
        start = np.array(sc.robot.start[:2], float)
        pos = [np.array(b.pos, float) for b in sc.beacons]
        length, cur = 0.0, start
        for st in sc.stages:
            if len(st.beacons) == 1:
                p = pos[st.beacons[0]]
                d = float(np.hypot(*(p - cur)))
                length += max(0.0, d - reach)
                cur = p + (cur - p) / max(d, 1e-9) * min(reach, d)
            else:
                q, d = _point_segment(cur, pos[st.beacons[0]], pos[st.beacons[1]])
                length += d
                cur = q
        return (length + self._extra_path(v_max, omega_max)) / v_max

    def _extra_path(self, v_max: float, omega_max: float) -> float:
        """m of path the stages' shortest path leaves out (figure eight: the loops)."""
        return 0.0

    # ---- the minimum time
    def min_time_bound(self, hull: Footprint, limits: DriveLimits) -> float | None:
        """s: the least time the robot needs for the task, knowing the layout: the fastest
        path through the task's goals that keeps the hull off every post it must not
        touch, at the speed profile the robot's limits allow (`raceline.course.solve`:
        touches at `raceline.legs.touch_speed` at most, from rest at the start pose);
        None for a task without a goal, and beyond MIN_TIME_MAX_BEACONS beacons (the
        solver's cost grows faster than the arena: 100 beacons take about 30 s, so a
        large arena would spend minutes on its bound after the run). Memoised per
        layout."""
        if len(self.sc.beacons) > MIN_TIME_MAX_BEACONS:
            return None
        key = (type(self).__name__, self.sc.robot.start, self.sc.laps,
               tuple(b.pos for b in self.sc.beacons), tuple(s.beacons for s in self.sc.stages),
               hull, limits)
        if key not in _BOUNDS:
            if len(_BOUNDS) > 4096:
                _BOUNDS.clear()
            _BOUNDS[key] = self._min_time(hull, limits)
        return _BOUNDS[key]

    def _min_time(self, hull: Footprint, limits: DriveLimits) -> float | None:
        """Base: the stages in order -- a touch of each single beacon with the hull's
        front, a pass between each gate's posts (in the sense away from the goal before),
        clear of every beacon that is not the goal and was not touched before."""
        sc = self.sc
        pos = np.array([b.pos for b in sc.beacons], float).reshape(-1, 2)
        legs, cur, touched = [], np.array(sc.robot.start[:2], float), set()
        for st in sc.stages:
            goal = set(st.beacons) if len(st.beacons) == 1 else set()
            avoid = tuple(i for i in range(len(pos)) if i not in touched | goal)
            if goal:
                legs.append(touch_leg(pos[st.beacons[0]], hull, limits, avoid))
                touched |= goal
                cur = pos[st.beacons[0]]
            else:
                a, b = pos[st.beacons[0]], pos[st.beacons[1]]
                legs.append(gate_leg(a, b, hull, cur, avoid, margin=BOUND_MARGIN))
                cur = 0.5 * (a + b)
        return solve(self._course(legs, pos), limits, hull).time if legs else None

    def _course(self, legs, pos) -> Course:
        return Course(tuple(self.sc.robot.start), legs, pos, np.full(len(pos), BOUND_MARGIN))

    # ---- random layouts
    @staticmethod
    def draw_layout(rng: np.random.Generator) -> dict:
        """A random competition layout: {"beacons": [(x, y)], "stages": [[i, ...]],
        "duration": s or None for the scenario's}, drawn from rng (robot at the origin
        heading +x)."""
        raise NotImplementedError

    def random_episode(self, seed: int) -> Scenario:
        """This scenario on a random layout drawn from `seed` (`draw_layout`, stream
        [seed, LAYOUT_STREAM]): beacons, stages and duration replaced, robot at the
        origin heading +x, the episode seeded with `seed`; camera, control and faults
        are the scenario's."""
        if self.LAYOUT_STREAM is None:
            raise NotImplementedError(f"task {self.sc.task} has no random layouts")
        lay = self.draw_layout(np.random.default_rng([seed, self.LAYOUT_STREAM]))
        beacons = tuple(Beacon(pos=(round(float(p[0]), 4), round(float(p[1]), 4)))
                        for p in lay["beacons"])
        duration = self.sc.duration if lay["duration"] is None else float(lay["duration"])
        return replace(self.sc, seed=int(seed), duration=duration,
                       beacons=beacons, robot=RobotConfig(start=(0.0, 0.0, 0.0)),
                       stages=tuple(Stage(beacons=tuple(s)) for s in lay["stages"]))


def dead_lamps(rec) -> str:
    """"; switched off: beacon i at t = s, ..." for the lamps a fault killed, or ""."""
    dead = [f for f in rec.faults if f["kind"] == "beacon_off" and f["happened"]]
    if not dead:
        return ""
    return "; switched off: " + ", ".join(f"beacon {f['beacon']} at t = {f['t']:g} s"
                                          for f in dead)


__all__ = ["Event", "Referee", "TaskRules", "REWARDS", "dead_lamps"]


def far_enough(p, pts, dmin: float) -> bool:
    """Point p is at least dmin (m) from every point of pts (random layouts)."""
    return all(math.dist(p, q) >= dmin for q in pts)
