"""Task rules (the referee, on ground truth) and task guidance (the robot, on estimates).

The two never share state: the `Referee` sees the true poses and decides events and
success, as the festival's judges would; the `Planner` sees only the robot's own beacon
estimates (body frame, from bearings) and its course card (which beacons form each
stage), and turns them into a heading error psi for the steering law (36).

Rules (``../shared/paper/digest.md``, interfaces.md):
- touching a beacon: the robot's hull footprint comes within CONTACT_DISTANCE of the
  beacon's post (radius BEACON_RADIUS);
- passing a gate: the axle midpoint O' crosses the segment AB between the two beacons;
- `beacon`, `gates`: stages in order; only the current stage's beacons are lit; a touched
  beacon goes dark and the next stage lights up;
- `figure_eight`: one two-beacon stage that stays lit; a lap is two passes of the gate in
  the same direction (around one beacon, then the other); `laps` laps;
- `snake`: all gate beacons lit from the start; pass the gates in order;
- `heap`: all beacons lit; touch each once, any order; a touched beacon goes dark;
- `moving_beacon`: touch the (moving) beacon of the first stage, or beacon 0;
- `estimate`: no goal; the episode runs for its duration.
A `collision` is a touch of a beacon the robot was not meant to touch (a gate's beacon, a
beacon of another stage); any collision makes the run unsuccessful. Brushing again a
beacon that the robot already put out with a goal touch is not a collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.config.arena import BEACON_RADIUS, LAMP_RADIUS
from beaconbot.config.schema import Scenario
from beaconbot.geometry import Footprint, plan_order, tour_cost, wrap_angle_float
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.guidance import gate_circle_centre, psi_on_arc, psi_through_gate

CONTACT_DISTANCE = 0.02     # m: hull-to-post gap that counts as a touch
#: m of path charged per radian of heading change when ordering a heap: part of the time a
#: turn costs (turning in place at omega_max costs v_max/omega_max = 0.175 m/rad; most
#: turning happens on the move). Small enough that the chosen path stays within 5% of
#: the shortest order (tests/test_closed_loop.py).
HEAP_TURN_COST = 0.08


# ------------------------------------------------------------------------- referee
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
    """Judges an episode from ground truth: which beacons are lit, events, success."""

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
        self._hull_reach = math.hypot(max(-hull.x_min, hull.x_max), hull.half_width)
        self.min_clearance = math.inf          # to beacons it was not meant to touch
        self.streak = 0                        # figure_eight: passes in one direction in a row
        self._cross_dir = 0.0
        self.laps = 0
        task = scenario.task
        if task in ("heap",):
            self.lit = np.ones(self.n, bool)
        elif task == "snake":
            self.lit = np.zeros(self.n, bool)
            for s in scenario.stages:
                self.lit[list(s.beacons)] = True
        elif task == "estimate" or task == "map":
            self.lit = np.ones(self.n, bool)
        elif task == "moving_beacon":
            self.lit = np.zeros(self.n, bool)
            self.lit[self.target_of_moving()] = True
        else:
            self.lit = np.zeros(self.n, bool)
            self._light_stage()

    def target_of_moving(self) -> int:
        return self.sc.stages[0].beacons[0] if self.sc.stages else 0

    @property
    def done(self) -> bool:
        return self.finished_at is not None

    def _light_stage(self) -> None:
        self.lit[:] = False
        if self.stage < len(self.sc.stages):
            self.lit[list(self.sc.stages[self.stage].beacons)] = True

    def meant_to_touch(self) -> np.ndarray:
        """(B,) bool: beacons a touch of which is the goal right now."""
        m = np.zeros(self.n, bool)
        task = self.sc.task
        if task == "heap":
            m = self.lit.copy()
        elif task == "moving_beacon":
            m[self.target_of_moving()] = True
        elif task in ("beacon", "gates") and self.stage < len(self.sc.stages):
            st = self.sc.stages[self.stage].beacons
            if len(st) == 1:
                m[st[0]] = True
        return m

    def update(self, t: float, beacons_world: np.ndarray, pose: np.ndarray,
               prev_pose: np.ndarray) -> None:
        """One step: beacons_world (B, 2) true positions, pose/prev_pose (x, y, phi) of O'
        (sequences of three numbers)."""
        if self.finished_at is not None or self.n == 0:
            return
        pts = beacons_world.tolist()
        if self._all_far(pts, pose):
            self._check_gate(t, beacons_world, pose, prev_pose, pts)
            return
        # exact clearances of the posts from the hull, plain floats (the footprint in the
        # body frame, as Footprint.distance)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x, y = float(pose[0]), float(pose[1])
        dist = self.hull.distance_xy
        clear = [dist(c * (bx - x) + s * (by - y), -s * (bx - x) + c * (by - y)) - BEACON_RADIUS
                 for bx, by in pts]
        if not self._any_contact and min(clear) > CONTACT_DISTANCE:
            # no contact before or now (in_contact and legit stay all False): only the
            # clearance to the beacons not meant to be touched can change
            low = [cl for cl, g, lg, tc in zip(clear, self.meant_to_touch().tolist(),
                                               self.legit.tolist(), self.touched.tolist())
                   if not (g or lg or tc)]
            if low:
                self.min_clearance = min(self.min_clearance, min(low))
            self._check_gate(t, beacons_world, pose, prev_pose, pts)
            return
        clearance = np.array(clear)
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
        task = self.sc.task
        for i in np.flatnonzero(new):
            if goal[i]:
                self.events.append(Event(t, "touch", [int(i)]))
                self.touched[i] = True
                self.legit[i] = True
                if task == "heap":
                    self.lit[i] = False
                    if not self.lit.any():
                        self.finished_at = t
                elif task == "moving_beacon":
                    self.finished_at = t
                else:
                    self._next_stage(t)
            elif task != "estimate" and not self.touched[i]:
                self.events.append(Event(t, "collision", [int(i)]))
        self._check_gate(t, beacons_world, pose, prev_pose, pts)

    def _all_far(self, pts, pose) -> bool:
        """Fast path (plain floats): True when no beacon can be within contact of the hull
        and none can lower min_clearance -- then the exact footprint test is skipped.
        Lower bound of the clearance: distance to O' minus the hull's reach from O' minus
        the post radius. pts: the beacons' positions as a list of (x, y)."""
        if self._any_contact:
            return False
        reach = self._hull_reach
        x, y = float(pose[0]), float(pose[1])
        floor = max(self.min_clearance, 2 * CONTACT_DISTANCE)
        for bx, by in pts:
            if math.hypot(bx - x, by - y) - reach - BEACON_RADIUS <= floor:
                return False
        return True

    def _check_gate(self, t, beacons_world, pose, prev_pose, pts) -> None:
        task = self.sc.task
        if task in ("gates", "figure_eight", "snake") and self.stage < len(self.sc.stages):
            st = self.sc.stages[self.stage].beacons
            if len(st) == 2:
                (ax, ay), (bx, by) = pts[st[0]], pts[st[1]]
                px, py, qx, qy = float(pose[0]), float(pose[1]), float(prev_pose[0]), float(prev_pose[1])
                # only near the gate can the step cross it
                half = 0.5 * math.hypot(bx - ax, by - ay)
                if math.hypot(px - 0.5 * (ax + bx), py - 0.5 * (ay + by)) > half + 0.5:
                    return
                # the step must change sides of the line AB before the full test
                s0 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
                s1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                if s0 * s1 > 0:
                    return
                a, b = beacons_world[st[0]], beacons_world[st[1]]
                if _segment_cross(prev_pose[:2], pose[:2], a, b):
                    self._gate(t, list(st), np.subtract(pose[:2], prev_pose[:2]), a, b)

    def _gate(self, t, st, step, a, b) -> None:
        normal = np.array([-(b - a)[1], (b - a)[0]])
        direction = math.copysign(1.0, float(step @ normal))
        self.events.append(Event(t, "gate", st))
        if self.sc.task == "figure_eight":
            # Every pass of a figure eight goes the same way; a pass the other way (backing
            # out through the gate) starts the count again. Passes 1, 2, 3 of a streak are
            # the start, after the loop round one beacon, after the loop round the other:
            # a lap is two loops.
            self.streak = self.streak + 1 if direction == self._cross_dir else 1
            self._cross_dir = direction
            if self.streak > 1 and (self.streak - 1) % 2 == 0:
                self.laps += 1
                self.events.append(Event(t, "lap", st))
                if self.laps >= (self.sc.laps or 1):
                    self.finished_at = t
            return
        self._next_stage(t)

    def _next_stage(self, t) -> None:
        self.stage += 1
        if self.stage >= len(self.sc.stages):
            self.finished_at = t
        if self.sc.task in ("beacon", "gates"):
            self._light_stage()

    @property
    def collisions(self) -> int:
        return sum(e.kind == "collision" for e in self.events)


@dataclass
class Planner:
    """Turns estimates into a heading error psi (rad) and a speed scale, per task.

    Uses the course card (the scenario's stage list: which beacons form each stage) but
    never the beacons' true positions.
    """

    scenario: Scenario
    hull: Footprint
    fov_half: float
    stage: int = 0
    phase: str = "go"
    touched: set = field(default_factory=set)
    order: list = field(default_factory=list)
    passes: int = 0
    loop_side: int = 0
    cross_sign: float = 0.0
    waypoint: int = 0
    _gate_prev_x: float | None = None
    v_cruise: float = 0.7
    camera_d: float = 0.0
    _back_until: float = -1.0
    _hold_until: float = -1.0
    _target: int = -1
    plan: tuple | None = None
    _order: list = field(default_factory=list)
    _replan_at: float = -1.0
    _touched_at: dict = field(default_factory=dict)
    _mapping: dict = field(default_factory=dict)
    map_done: bool = False

    REPLAN_S = 0.5        # s between heap re-plans (estimates change at the camera rate)
    LOST_RANGE = 1.0      # m: only a beacon believed this close can have been touched
    LOST_AFTER = 0.6      # s without a bearing while it should be visible: beacon went dark
    LOST_FRAMES = 3       # ... and in at least this many frames that arrived
    SEARCH_PSI = math.radians(80)

    @property
    def reach(self) -> float:
        """m: distance from O' to a beacon centre when the hull's front touches it."""
        return touch_reach(self.hull)

    def _search(self):
        return self.SEARCH_PSI, 0.0

    def targets(self) -> list[int]:
        sc = self.scenario
        if sc.task == "heap":
            return [i for i in range(len(sc.beacons)) if i not in self.touched]
        if sc.task == "moving_beacon":
            return [sc.stages[0].beacons[0] if sc.stages else 0]
        if self.stage < len(sc.stages):
            return list(sc.stages[self.stage].beacons)
        return []

    def finished(self) -> bool:
        sc = self.scenario
        if sc.task in ("estimate", "map"):
            return False
        if sc.task == "heap":
            return False      # never sure: a lit beacon seen again is not done (see step)
        if sc.task == "figure_eight":
            return False
        return self.stage >= len(sc.stages) if sc.task != "moving_beacon" else bool(self.touched)

    def _lost(self, i: int, est: Estimates, t: float) -> bool:
        """The beacon should be in the camera's view (camera at x' = -camera_d) but has
        not been seen for LOST_AFTER: it went dark. Only for beacons seen recently, so a
        long-unseen estimate that drifted into the view is not taken for a touch; and only
        for a beacon believed within LOST_RANGE -- except in `beacon` and `gates`, where
        the target is the only lit beacon, so its going dark in view is a touch however far
        its range estimate has drifted (driving straight at a beacon gives no parallax: in
        256 random beacon layouts the estimate ran off to metres in 40, and the robot kept
        chasing it after the touch; `beaconbot montecarlo --engine batch` success went from
        82 % to 96 % with this)."""
        p = est.mean[i]
        cx = p[0] + self.camera_d
        gap = t - est.last_seen[i]
        if est.missed is not None and est.missed[i] < self.LOST_FRAMES:
            return False
        if not (self.LOST_AFTER < gap < self.LOST_AFTER + 3.0 and cx > 0
                and abs(math.atan2(p[1], cx)) < 0.8 * self.fov_half
                and (math.hypot(p[0], p[1]) < self.LOST_RANGE
                     or self.scenario.task in ("beacon", "gates"))):
            return False
        # not if another beacon's lamp (lit or dark) may hide it from the camera
        a_i, r_i = math.atan2(p[1], cx), math.hypot(cx, p[1])
        for j in np.flatnonzero(est.known):
            if j == i:
                continue
            q = est.mean[j]
            qx = q[0] + self.camera_d
            r_j = math.hypot(qx, q[1])
            if qx > 0 and r_j < r_i and abs(math.atan2(q[1], qx) - a_i) < math.atan2(
                    LAMP_RADIUS + 0.05, r_j):
                return False
        return True

    def _touch(self, i: int, est: Estimates, t: float):
        p = est.mean[i]
        dist = math.hypot(p[0], p[1])
        if self.scenario.task == "moving_beacon":
            # a moving target is never believed touched: chase it until the judges say so
            return math.atan2(p[1], p[0]), max(0.5, min(1.0, (dist - self.reach) / 0.5))
        # believed touched: the front is at the beacon, or it went dark while close, or
        # it is already behind the front of the hull
        # Believed touched only when the lit beacon went dark while it should be in view
        # (the judges put a touched beacon out). Never from the range estimate: driving
        # straight at a beacon gives no parallax, and the range estimate then drifts
        # (it collapsed towards the camera in tests, stopping the robot short).
        if self._lost(i, est, t):
            return "done"
        self.plan = (1, float(p[0]), float(p[1]), math.nan, math.nan)
        psi = math.atan2(p[1], p[0])
        slow = min(1.0, max(0.35, (dist - self.reach) / 0.5))
        return psi, slow

    HOLD_RANGE = 0.15       # m: inside the gate, hold the course
    APPROACH_RANGE = 1.3    # m: beyond this a gate is approached via a point before it
    HOLD_AFTER_GATE = 0.5   # s straight on after a gate (the hull reaches 0.19 m behind O')
    BACK_UP_S = 0.8       # s of reversing after a touch, so the hull clears the beacon
    SEEN_RECENTLY = 0.5   # s

    def _sync_stage(self, t: float, est: Estimates) -> None:
        """In `beacon` and `gates` only the current stage's beacons are lit, and the robot
        sees which ones are: if what it sees lit right now belongs to another stage, that
        one is the current stage (a wrongly believed -- or missed -- completion)."""
        seen = {i for i in range(len(est.last_seen)) if t - est.last_seen[i] < self.SEEN_RECENTLY}
        if not seen:
            return
        stages = self.scenario.stages
        if self.stage < len(stages) and seen <= set(stages[self.stage].beacons):
            return
        for j in sorted(range(len(stages)), key=lambda j: abs(j - self.stage)):
            if seen <= set(stages[j].beacons):
                if j != self.stage:
                    self.stage = j
                    self._gate_prev_x = None
                return

    def step(self, t: float, est: Estimates):
        """Returns (psi, v_scale) or (None, 0) to stop; v_scale < 0 reverses.

        After the call `plan` holds the guidance geometry used, in the body frame, for the
        logs: (1, x, y, nan, nan) a point aimed at, (2, x_O, y_O, x_C, y_C) the arc of (38)
        round centre O to the gate midpoint C, or None."""
        self.plan = None
        psi, v_scale = self._step(t, est)
        if est.course is not None:
            v_scale *= min(1.0, self.ANON_STEP * self.scenario.camera.rate_hz / self.v_cruise)
        return psi, v_scale

    #: m: with anonymous bearings on the snake (est.course set: TrackerEstimates "gates"
    #: mode) the robot moves at most this far per camera frame (0.3 m/s at 5 Hz; the
    #: cruise speed is 0.7 m/s). Each frame's bearings are matched to tracks by their
    #: predicted bearings, whose spread grows with the distance moved since the last frame
    #: times the range uncertainty; and the slower robot turns on a tighter circle when a
    #: gate is resolved late. Snake, identities off, layouts 0-99, by v_max (m/s):
    #: 0.7: 76, 0.5: 75, 0.4: 81, 0.35: 80, 0.3: 84, 0.25: 83 of 100 (100-199: 0.7: 76,
    #: 0.3: 80). The price is time: see README, "The closed loop"
    ANON_STEP = 0.06

    def _step(self, t: float, est: Estimates):
        sc = self.scenario
        if t < self._back_until:
            return 0.0, -0.4
        if t < self._hold_until:          # just through a gate: let the hull's rear clear it
            return 0.0, 1.0
        if sc.task in ("beacon", "gates"):
            self._sync_stage(t, est)
        if est.redo and self.stage > 0:
            # the gate believed passed last was not (TrackerEstimates: a half gate on a
            # wrong anchor, with the real gate found just beyond it): it is to come again
            self.stage -= 1
            self._gate_prev_x = None
        if self.finished():
            if sc.task in ("beacon", "gates"):
                # believed done, yet the run goes on: a stage was wrongly believed done.
                # Look around; a lit beacon seen again puts the stage back (_sync_stage).
                return self._search()
            return None, 0.0
        if sc.task == "estimate":
            return None, 0.0
        if sc.task == "map":
            return self._map(t, est)
        tg = self.targets()
        if sc.task == "heap":
            for i in list(self.touched):      # seen lit again: it was not touched after all
                if est.last_seen[i] > self._touched_at.get(i, -math.inf) + 0.3:
                    self.touched.discard(i)
            known = [i for i in tg if est.known[i]]
            if not known:          # nothing left that it knows of: look around
                return self._search()
            # re-plan the order over the beacons the robot knows of
            pts = est.mean[known]
            if t >= self._replan_at or self._target not in known:
                self._order = [known[k] for k in plan_order(pts, turn_radius=HEAP_TURN_COST)]
                self._replan_at = t + self.REPLAN_S
            order = [known.index(j) for j in self._order if j in known]
            order += [k for k in range(len(known)) if known[k] not in self._order]
            i = known[order[0]]
            # hysteresis: keep the current target unless the new plan is clearly better
            # (range estimates wander; a target flip-flop costs more than a slightly
            # worse order)
            cur = self._target
            if cur in known and cur != i:
                rest = [known.index(cur)] + [k for k in order if known[k] != cur]
                if tour_cost(pts, rest, turn_radius=HEAP_TURN_COST) < 1.15 * tour_cost(
                        pts, order, turn_radius=HEAP_TURN_COST):
                    i = cur
            self._target = i
            r = self._touch(i, est, t)
            if r == "done":
                self.touched.add(i)
                self._touched_at[i] = t
                self._back_until = t + self.BACK_UP_S
                return self._step(t, est)
            return r
        if len(tg) == 1:
            i = tg[0]
            if not est.known[i]:
                return self._search()
            r = self._touch(i, est, t)
            if r != "done" and est.velocity is not None:
                # intercept: aim where the beacon will be when we get there (3 iterations
                # of t_go = distance / cruise speed)
                aim = est.mean[i]
                for _ in range(3):
                    t_go = math.hypot(*aim) / self.v_cruise
                    aim = est.mean[i] + est.velocity[i] * t_go
                r = (math.atan2(aim[1], aim[0]), r[1])
            if r == "done":
                if sc.task == "moving_beacon":
                    self.touched.add(i)
                else:
                    self.stage += 1
                    self._back_until = t + self.BACK_UP_S
                return self._step(t, est) if not self.finished() else (None, 0.0)
            return r
        a, b = tg
        if est.course is not None and not (est.known[a] and est.known[b]):
            return self._explore(est)
        if not (est.known[a] and est.known[b]):
            if est.known[a] or est.known[b]:
                k = a if est.known[a] else b
                p = est.mean[k]
                # one post seen: look further the same way for the other, turning in place
                return math.atan2(p[1], p[0]) + 1.2 * math.copysign(1, p[1] or 1.0), 0.0
            return self._search()
        return self._gate(t, est.mean[a], est.mean[b])

    def _gate(self, t, ra, rb):
        # plain-float geometry: this runs every control step
        ax, ay, bx, by = float(ra[0]), float(ra[1]), float(rb[0]), float(rb[1])
        cx, cy = 0.5 * (ax + bx), 0.5 * (ay + by)
        abx, aby = bx - ax, by - ay
        ab2 = max(abx * abx + aby * aby, 1e-12)
        along = -(cx * abx + cy * aby) / ab2                 # O' projected on AB, in |AB|
        side = -(cx * -aby + cy * abx) / math.sqrt(ab2)       # O' side of the gate line
        # passed: the midpoint C went from ahead of the axle to behind it while O' was
        # between the posts (with a little hysteresis against estimate jitter)
        ahead = cx
        crossed = (self._gate_prev_x is not None and self._gate_prev_x > 0.0
                   and ahead < -0.03 and abs(along) < 0.5)
        if self._gate_prev_x is None or ahead > 0.0 or crossed:
            self._gate_prev_x = ahead
        c = (cx, cy)
        normal = (-aby / math.sqrt(ab2), abx / math.sqrt(ab2))
        if self.scenario.task == "figure_eight":
            return self._figure_eight(ra, rb, c, normal, side, crossed)
        if crossed:
            self.stage += 1
            self._gate_prev_x = None
            self._hold_until = t + self.HOLD_AFTER_GATE
            return (None, 0.0) if self.finished() else (0.0, 1.0)
        # the last metre: slower, so the posts' ranges (from parallax) settle before the
        # robot is between them -- and with dropped frames there are fewer bearings a metre
        near = math.hypot(c[0], c[1]) < self.APPROACH_RANGE
        return self._through(ra, rb, c, along, self), (self.GATE_SLOW if near else 1.0)

    GATE_SLOW = 0.6
    EXPLORE_SPEED = 0.45   # speed scale while the next gate is not yet resolved
    #: m: while exploring, head for the course axis this far ahead (est.axis_offset; 0: off).
    #: The gates sit across the axis (TrackerEstimates.HALF_SIDE), so from near it the next
    #: gate's posts stay in view; 1.3 m off it a post can pass outside the 60 deg view
    #: before it is located. Snake, identities off, layouts 0-99 / 100-199: 71 / 71 of 100
    #: without, 74 / 72 with 3 m (72 on 0-99 with 1.5 m; 75 / 69 with 6 m): a small gain.
    AXIS_LOOKAHEAD = 3.0
    EXPLORE_MARGIN = 0.1   # m: clearance kept from a track's line of sight while exploring
    EXPLORE_NEAR = 0.5     # m: a track's range is taken as at least this (clearance angle)
    EXPLORE_MAX_TURN = math.radians(70)   # rad: farthest off the course direction
    #: m: a post this close to O' may be hit by the hull's rear corners (0.23 m from O')
    #: when the robot turns: then it does not
    SWING_RADIUS = 0.36

    def _explore(self, est: Estimates):
        """Anonymous snake, next gate not yet resolved (its posts' ranges are still poor):
        drive on slowly along the course direction (`est.course`, the slalom's direction:
        the start heading) -- turned aside just enough to keep every track's line of sight
        clear by the hull's half width plus EXPLORE_MARGIN at the track's estimated range (at
        least EXPLORE_NEAR). Moving across the posts' lines of sight gives the parallax
        their ranges need; turning in place would give none. (A weave of +-0.4 rad about
        the course direction, for more parallax, lowered success on 100 random layouts
        from 38 to 21.) With est.axis_offset the direction aimed at is turned towards the
        course axis (AXIS_LOOKAHEAD) and the clear direction nearest to it is taken.
        Called only with est.course set (the tracker's "gates" mode)."""
        obs = est.obstacles if est.obstacles is not None else np.zeros((0, 2))
        if len(obs) and np.hypot(obs[:, 0], obs[:, 1]).min() < self.SWING_RADIUS:
            # a post beside the hull: turning would swing the rear into it; drive on straight
            self.plan = (1, 1.0, 0.0, math.nan, math.nan)
            return 0.0, self.EXPLORE_SPEED
        if est.look is not None:
            # a lone post close by, its partner not in sight: turn in place to look where
            # the partner would be (bring that point well inside the view)
            brg = math.atan2(est.look[1], est.look[0] + self.camera_d)
            self.plan = (1, float(est.look[0]), float(est.look[1]), math.nan, math.nan)
            return brg, 0.0
        rel = est.course
        brg = np.arctan2(obs[:, 1], obs[:, 0]) - rel            # course-relative bearings
        rng = np.maximum(np.hypot(obs[:, 0], obs[:, 1]), self.EXPLORE_NEAR)
        half = np.arctan2(self.hull.half_width + BEACON_RADIUS + self.EXPLORE_MARGIN, rng)
        ahead = np.abs(brg) < math.pi / 2
        lo, hi = (brg - half)[ahead], (brg + half)[ahead]
        best = None
        x0 = 0.0
        if est.axis_offset is not None and self.AXIS_LOOKAHEAD > 0:
            x0 = -math.atan2(est.axis_offset, self.AXIS_LOOKAHEAD)
        for x in [x0, *lo.tolist(), *hi.tolist()]:
            if abs(x) > self.EXPLORE_MAX_TURN or np.any((lo < x - 1e-9) & (x + 1e-9 < hi)):
                continue
            if best is None or abs(x - x0) < abs(best - x0):
                best = x
        if best is None:
            return self._search()
        psi = wrap_angle_float(best + rel)
        self.plan = (1, math.cos(psi), math.sin(psi), math.nan, math.nan)
        return psi, self.EXPLORE_SPEED

    @staticmethod
    def _through(ra, rb, c, along, planner=None) -> float:
        """psi for the gate.

        - Far away (midpoint beyond APPROACH_RANGE): head for an approach point 0.5 m
          before the midpoint on the robot's side. Only bearings matter then, and freshly
          seen posts have poorly known ranges, so the arc through them would be far off.
        - Near: the paper's arc of (38)-(39) through the midpoint at a right angle.
        - Inside the gate (midpoint within 0.3 m, between the posts): hold the course;
          there the arc degenerates and estimate jitter would swing psi around.
        """
        cx, cy = float(c[0]), float(c[1])
        dist = math.hypot(cx, cy)
        if dist < Planner.HOLD_RANGE and abs(along) < 0.5 and cx > -0.1:
            if planner is not None:
                planner.plan = (1, cx, cy, math.nan, math.nan)
            return 0.0
        if dist > Planner.APPROACH_RANGE:
            abx, aby = float(rb[0] - ra[0]), float(rb[1] - ra[1])
            nn = max(math.hypot(abx, aby), 1e-9)
            nx, ny = -aby / nn, abx / nn
            if nx * cx + ny * cy < 0:   # make n point from the robot's side through the gate
                nx, ny = -nx, -ny
            if planner is not None:
                planner.plan = (1, cx - 0.5 * nx, cy - 0.5 * ny, math.nan, math.nan)
            return math.atan2(cy - 0.5 * ny, cx - 0.5 * nx)
        r_o = gate_circle_centre(ra, rb)
        if planner is not None:
            planner.plan = ((1, cx, cy, math.nan, math.nan) if r_o is None
                            else (2, float(r_o[0]), float(r_o[1]), cx, cy))
        return psi_on_arc(r_o, cx, cy)

    # -------------------------------------------------------------------- task map
    MAP_GOOD = 0.04        # m: a beacon counts as mapped when sqrt(trace P) is below this
    MAP_LOOK_PSI = 0.5     # rad: turn-in-place command of a look-around (k psi = 1.5 rad/s)
    MAP_LOOK_S = 4.6       # s: a full turn at that rate, with margin
    MAP_LOOK_EVERY = 20.0  # s between look-arounds while surveying
    MAP_PASS_OFFSET = 0.6  # m: pass a beacon at this lateral distance (parallax, no touch)

    def _map(self, t: float, est: Estimates):
        """Explore to map every beacon: look around (turn in place once) to find beacons,
        then drive past the nearest poorly known beacon at MAP_PASS_OFFSET to its side --
        sideways motion of the camera gives the parallax that fixes its range -- and look
        around again now and then. Done when every beacon found is known to MAP_GOOD and a
        look-around found no new one."""
        st = self._mapping
        n_known = int(np.count_nonzero(est.known))
        if t < st.get("look_until", -1.0):
            return self.MAP_LOOK_PSI, 0.0
        if "look_from" in st:                      # a look-around just ended
            st["new_in_look"] = n_known > st.pop("look_from")
        if "looked_at" not in st or t - st["looked_at"] > self.MAP_LOOK_EVERY:
            return self._map_look(t, n_known)
        cand = []
        for i in np.flatnonzero(est.known):
            sd = math.sqrt(max(float(np.trace(est.cov[i])), 0.0)) if est.cov is not None else 1.0
            if sd > self.MAP_GOOD:
                cand.append((math.hypot(*est.mean[i]), int(i)))
        if not cand:
            if n_known and st.get("new_in_look") is False:
                self.map_done = True             # a look found nothing new: all mapped
                return None, 0.0
            return self._map_look(t, n_known)    # look once more before calling it done
        i = st.get("target")
        if i is None or i not in [c[1] for c in cand]:
            i = min(cand)[1]
            st["target"] = i
        px, py = float(est.mean[i][0]), float(est.mean[i][1])
        r = max(math.hypot(px, py), 1e-9)
        side = -1.0 if py >= 0 else 1.0          # pass between the robot's line and the beacon
        wx, wy = px + side * self.MAP_PASS_OFFSET * (-py / r), py + side * self.MAP_PASS_OFFSET * (px / r)
        self.plan = (1, wx, wy, math.nan, math.nan)
        if math.hypot(wx, wy) < 0.3:
            st["target"] = None                  # passed it: the next one (or it again)
        psi = math.atan2(wy, wx)
        corr = self._steer_clear(est, psi)
        return psi + corr, (0.5 if corr else 1.0)      # slower while steering round a post

    def _steer_clear(self, est: Estimates, psi: float) -> float:
        """Explorer only: a heading correction (rad) away from known beacons in the swath
        the robot is about to sweep (it is not meant to touch any of them). Zero when the
        way is clear; at most 0.8 rad."""
        need = self.hull.half_width + BEACON_RADIUS + 0.12
        c, s = math.cos(psi), math.sin(psi)
        corr = 0.0
        for i in np.flatnonzero(est.known):
            px, py = float(est.mean[i][0]), float(est.mean[i][1])
            along, across = c * px + s * py, -s * px + c * py
            if -0.1 < along < 1.0 and abs(across) < need:
                corr += (-1.0 if across > 0 else 1.0) * 0.8 * (need - abs(across)) / need \
                    * (1.0 - max(along, 0.0) / 1.0)
        return max(-0.8, min(0.8, corr))

    def _map_look(self, t: float, n_known: int):
        st = self._mapping
        st["looked_at"] = t
        st["look_until"] = t + self.MAP_LOOK_S
        st["look_from"] = n_known
        return self.MAP_LOOK_PSI, 0.0

    def _figure_eight(self, ra, rb, c, normal, side, crossed):
        """Gate, then around one beacon (outside it), back to the near side, gate again,
        then around the other one. Waypoints are rebuilt from the estimates every step."""
        if crossed and self.phase == "go":
            if self.cross_sign == 0.0:
                self.cross_sign = math.copysign(1.0, side)    # O' is on the far side now
            self.phase, self.waypoint = "loop", 0
            self.loop_side = 1 - self.loop_side if self.passes else 0
            self.passes += 1
        cx, cy = float(c[0]), float(c[1])
        ra, rb = (float(ra[0]), float(ra[1])), (float(rb[0]), float(rb[1]))   # plain floats
        if self.phase == "go":
            abx, aby = rb[0] - ra[0], rb[1] - ra[1]
            along = -(cx * abx + cy * aby) / max(abx * abx + aby * aby, 1e-12)
            return self._through(ra, rb, c, along, self), 1.0
        nx, ny = float(normal[0]) * self.cross_sign, float(normal[1]) * self.cross_sign
        px, py = rb if self.loop_side == 0 else ra
        on = max(math.hypot(px - cx, py - cy), 1e-9)
        ox, oy = (px - cx) / on, (py - cy) / on
        # waypoints: outside the post on the far side, then outside it on the near side
        wps = [(px + 0.45 * ox + 0.35 * nx, py + 0.45 * oy + 0.35 * ny),
               (px + 0.55 * ox - 0.55 * nx, py + 0.55 * oy - 0.55 * ny)]
        w = wps[self.waypoint]
        if math.hypot(*w) < 0.2:
            self.waypoint += 1
            if self.waypoint >= len(wps):
                self.phase = "go"
                self._gate_prev_x = None
                return psi_through_gate(ra, rb), 1.0
            w = wps[self.waypoint]
        self.plan = (1, w[0], w[1], math.nan, math.nan)
        return math.atan2(w[1], w[0]), 1.0


# ------------------------------------------------------------------------- lower bound
def _point_segment(p, a, b):
    """Closest point of segment a-b to p, and its distance."""
    ab = b - a
    u = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    q = a + u * ab
    return q, float(np.hypot(*(p - q)))


def touch_reach(hull: Footprint) -> float:
    """m: distance from O' to a beacon centre when the hull's front touches it (the
    planner's `reach`, and the touch distance of `lower_bound_time`)."""
    return hull.x_max + BEACON_RADIUS


def lower_bound_time(sc: Scenario, *, reach: float, v_max: float, omega_max: float) -> float | None:
    """A lower bound (s) on the task time: the shortest path the axle midpoint must travel,
    at the robot's top speed v_max, ignoring acceleration limits.

    - touching a beacon needs O' within `reach` of its centre (hull front + post radius);
    - a gate needs O' on its segment;
    - heap: the best order (exhaustive up to 8 beacons, else the planner's heuristic,
      which is then not a strict bound);
    - figure_eight: each loop round a post is at least a circle of the turning radius
      v_max / omega_max (or the hull's clearance, whichever is larger).
    Returns None for tasks without a goal (estimate, map).
    """
    start = np.array(sc.robot.start[:2], float)
    pos = [np.array(b.pos, float) for b in sc.beacons]
    task = sc.task
    if task in ("estimate", "map"):
        return None
    if task == "heap":
        pts = np.array(pos) - start
        c, s_ = math.cos(sc.robot.start[2]), math.sin(sc.robot.start[2])
        body = np.stack([c * pts[:, 0] + s_ * pts[:, 1], -s_ * pts[:, 0] + c * pts[:, 1]], -1)
        order = plan_order(body)
        length, cur = 0.0, np.zeros(2)
        for k, i in enumerate(order):
            d = float(np.hypot(*(body[i] - cur)))
            length += max(0.0, d - (reach if k == 0 else 2 * reach))
            cur = body[i]
        return length / v_max
    if task == "moving_beacon":
        b = sc.stages[0].beacons[0] if sc.stages else 0
        p0, vb = pos[b], np.array(sc.beacons[b].velocity, float)
        # earliest t with |p0 + vb t - start| - reach <= v_max t (bisection)
        lo, hi = 0.0, sc.duration
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.hypot(*(p0 + vb * mid - start)) - reach <= v_max * mid:
                hi = mid
            else:
                lo = mid
        return hi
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
    if task == "figure_eight":
        r_turn = max(v_max / omega_max, 0.0)
        length += (sc.laps or 1) * 2 * 2 * math.pi * r_turn
    return length / v_max
