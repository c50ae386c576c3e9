"""The course-card planner: stages in order, each a beacon to touch or a gate to pass
(tasks `beacon` and `gates`; the snake, the figure eight and the moving beacon refine it).

A one-beacon stage: drive at the beacon's estimate and touch it (`Planner._touch`); it
is believed touched when it goes dark in view, then the robot backs up and the next stage
begins. A two-beacon stage is a gate: far away, head for an approach point before its
midpoint; near, the paper's arc of (38)-(39) through the midpoint at a right angle; inside
it hold the course; it is believed passed when the midpoint goes from ahead of the axle
to behind it (`_gate`). Only the current stage's beacons are lit in beacon and gates
(`ONLY_STAGE_LIT`), so the lit beacon the robot sees tells the stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.guidance import gate_circle_centre, psi_on_arc
from beaconbot.onboard.planning.base import Planner


@dataclass
class StagePlanner(Planner):
    ONLY_STAGE_LIT = True
    GATE_SLOW = 0.6

    def finished(self) -> bool:
        return self.stage >= len(self.scenario.stages)

    def _goal_step(self, t: float, est: Estimates):
        tg = self.targets()
        if len(tg) == 1:
            return self._single(t, est, tg[0])
        a, b = tg
        if not (est.known[a] and est.known[b]):
            return self._unresolved_gate(est, a, b)
        return self._gate(t, est.mean[a], est.mean[b])

    def _single(self, t: float, est: Estimates, i: int):
        """A stage of one beacon: touch it (with a velocity estimate: intercept it)."""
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
            self._believed_touched(t, i)
            return self._step(t, est) if not self.finished() else (None, 0.0)
        return r

    def _believed_touched(self, t: float, i: int) -> None:
        """The stage's beacon is believed touched: the next stage, after backing up."""
        self.stage += 1
        self.back_until = t + self.BACK_UP_S

    def _unresolved_gate(self, est: Estimates, a: int, b: int):
        """A gate whose posts are not both known: one post seen -- look further the same
        way for the other, turning in place; none: look around."""
        if est.known[a] or est.known[b]:
            k = a if est.known[a] else b
            p = est.mean[k]
            return math.atan2(p[1], p[0]) + 1.2 * math.copysign(1, p[1] or 1.0), 0.0
        return self._search()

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
        return self._gate_course(t, ra, rb, c, normal, side, along, crossed)

    def _gate_course(self, t, ra, rb, c, normal, side, along, crossed):
        """(psi, speed scale) for the current gate: passed -> the next stage (holding the
        course a moment); else through it, slower in the last metre so the posts' ranges
        (from parallax) settle before the robot is between them -- and with dropped frames
        there are fewer bearings a metre."""
        if crossed:
            self.stage += 1
            self._gate_prev_x = None
            self.hold_until = t + self.HOLD_AFTER_GATE
            return (None, 0.0) if self.finished() else (0.0, 1.0)
        near = math.hypot(c[0], c[1]) < self.APPROACH_RANGE
        return self._through(ra, rb, c, along, self), (self.GATE_SLOW if near else 1.0)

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

    def active_targets(self, t: float, known):
        """Active sensing drives to the stage's beacons once all are known (a touch for a
        one-beacon stage)."""
        if t < self.back_until or t < self.hold_until or self.finished():
            return None
        tg = tuple(self.targets())
        if not tg or not all(known[i] for i in tg):
            return None
        return tg, len(tg) == 1


class BeaconPlannerN:
    """`StagePlanner`'s twin for task beacon (stages of one beacon), N episodes at once:
    back up after a believed touch, re-sync the stage from the lit beacon seen, search
    while the target is unknown, else drive at it, slower within half a metre of the
    touch; "believed touched" is the scalar `Planner._lost`, called as it is on the few
    episodes where it can fire. camera_d (N,) m: each episode's camera offset."""

    def __init__(self, scenario, hull, fov_half: float, camera_d: np.ndarray, *,
                 v_cruise: float):
        self.one = StagePlanner(scenario, hull, fov_half, v_cruise=v_cruise,
                                camera_d=float(camera_d[0]))
        self.d = np.asarray(camera_d, float)
        n, S = len(self.d), len(scenario.stages)
        self.S = S
        self.stage_beacon = np.array([st.beacons[0] for st in scenario.stages], int)
        self.in_stage = np.zeros((S, len(scenario.beacons)), bool)
        self.in_stage[np.arange(S), self.stage_beacon] = True
        self.stage = np.zeros(n, int)
        self.back_until = np.full(n, -1.0)

    def step(self, t: float, means, known, last_seen, missed, A):
        """(psi (N,), v_scale (N,), stop (N,) bool) for the episodes A (bool (N,))."""
        one, S, N = self.one, self.S, len(self.d)
        back = t < self.back_until
        self._sync(t, last_seen, A & ~back)
        done = self.stage >= S
        tgt = self.stage_beacon[np.minimum(self.stage, S - 1)]
        tk = known[np.arange(N), tgt]
        pt = means[np.arange(N), tgt]
        search = ~back & (done | ~tk)
        chase = ~back & ~done & tk
        stop = np.zeros(N, bool)
        maybe = np.flatnonzero(A & chase & (missed[np.arange(N), tgt] >= one.LOST_FRAMES))
        for e in maybe.tolist():
            one.camera_d = float(self.d[e])
            est = Estimates(means[e], known[e], last_seen[e], missed=missed[e])
            if one._lost(int(tgt[e]), est, t):
                self.stage[e] += 1
                self.back_until[e] = t + one.BACK_UP_S
                chase[e] = False
                if self.stage[e] >= S:
                    stop[e] = True
                else:
                    back[e] = True
        # Planner._touch: psi to the estimate, slower within half a metre of the touch
        psi_t = _math_map(math.atan2, pt[:, 1], pt[:, 0])
        dist = _math_map(math.hypot, pt[:, 0], pt[:, 1])
        slow = np.minimum(1.0, np.maximum(0.35, (dist - one.reach) / 0.5))
        psi = np.where(chase, psi_t, 0.0)
        vs = np.where(chase, slow, 0.0)
        psi, vs = np.where(search, one.SEARCH_PSI, psi), np.where(search, 0.0, vs)
        psi, vs = np.where(back, 0.0, psi), np.where(back, -0.4, vs)
        return psi, vs, stop

    def _sync(self, t: float, last_seen, rows_mask) -> None:
        """Planner._sync_stage: the lit beacon seen recently belongs to another stage."""
        S = self.S
        seen = (t - last_seen) < self.one.SEEN_RECENTLY
        rows = np.flatnonzero(rows_mask & seen.any(1))
        if not len(rows):
            return
        fits = ~(seen[rows, None, :] & ~self.in_stage[None]).any(-1)          # (n, S)
        st = self.stage[rows]
        cur = (st < S) & fits[np.arange(len(rows)), np.minimum(st, S - 1)]
        j = np.arange(S)
        cost = np.where(fits, np.abs(j[None] - st[:, None]) * (S + 1) + j[None], np.inf)
        best = np.argmin(cost, 1)
        move = ~cur & fits.any(1)
        self.stage[rows[move]] = best[move]


def _math_map(f, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """f (math.atan2 or math.hypot) element by element: the scalar planner's rounding
    (numpy's vectorised arctan2 / hypot round differently in the last bit)."""
    return np.fromiter(map(f, a.tolist(), b.tolist()), float, count=a.size).reshape(a.shape)


__all__ = ["StagePlanner", "BeaconPlannerN"]
