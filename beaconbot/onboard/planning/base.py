"""The planner: from the robot's estimates to a heading error psi and a speed scale.

One planner per task (`onboard.planning.<module>`, registered in
`beaconbot.config.names.TASKS`). A planner sees only the robot's own beacon estimates
(`onboard.belief.Estimates`: body frame, from bearings) and its course card (the
scenario's stage list: which beacons form each stage), never the true positions, and turns
them into psi (rad) for the steering law (36) and a speed scale. `Planner` holds what
every task shares: backing up after a touch, holding the course after a gate, looking
around when nothing is known ("search"), the belief that a beacon was touched because it
went dark in view (`_lost`), and the approach of a beacon to touch it (`_touch`); the
estimate task's planner is this base (it never drives: the motion is open-loop).

State the robot's other parts read (active sensing, the tracker's binding) is public:
`stage`, `target`, `touched`, `touched_at`, `back_until`, `hold_until`, `plan`,
`map_done`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaconbot.config.arena import LAMP_RADIUS
from beaconbot.config.schema import Scenario
from beaconbot.geometry import Footprint, touch_reach
from beaconbot.onboard.belief import Estimates


def lit_stage(lit: set, stages, current: int) -> int | None:
    """Where only the current stage is lit (tasks beacon and gates): the stage holding
    every beacon seen lit, the nearest to `current` first; None when none is seen or no
    stage holds them all."""
    if not lit:
        return None
    for j in sorted(range(len(stages)), key=lambda j: abs(j - current)):
        if lit <= set(stages[j].beacons):
            return j
    return None


@dataclass
class Planner:
    """Turns estimates into a heading error psi (rad) and a speed scale (base: stop).

    scenario: the course card and camera (never the true positions); hull: the robot's
    footprint; fov_half: half the camera's field of view (rad); v_cruise: the cruise
    speed (m/s); camera_d: the camera's offset behind the axle (m)."""

    scenario: Scenario
    hull: Footprint
    fov_half: float
    stage: int = 0
    touched: set = field(default_factory=set)
    v_cruise: float = 0.7
    camera_d: float = 0.0
    back_until: float = -1.0
    hold_until: float = -1.0
    target: int = -1
    plan: tuple | None = None
    touched_at: dict = field(default_factory=dict)
    map_done: bool = False
    _gate_prev_x: float | None = None
    _at: tuple | None = None          # (beacon, since when O' is within reach of it)

    REPLAN_S = 0.5        # s between heap re-plans (estimates change at the camera rate)
    LOST_RANGE = 1.0      # m: only a beacon believed this close can have been touched
    LOST_AFTER = 0.6      # s without a bearing while it should be visible: beacon went dark
    LOST_FRAMES = 3       # ... and in at least this many frames that arrived
    AT_TARGET_S = 3.0     # s within reach of a target's estimate, unseen: it went dark
    SEARCH_PSI = math.radians(80)
    HOLD_RANGE = 0.15       # m: inside the gate, hold the course
    APPROACH_RANGE = 1.3    # m: beyond this a gate is approached via a point before it
    HOLD_AFTER_GATE = 0.5   # s straight on after a gate (the hull reaches 0.19 m behind O')
    BACK_UP_S = 0.8       # s of reversing after a touch, so the hull clears the beacon
    SEEN_RECENTLY = 0.5   # s
    #: only the current stage's beacons are lit (beacon, gates): a lit beacon seen tells
    #: the stage (`_sync_stage`), and the target going dark in view is a touch whatever
    #: its range estimate (`_lost`)
    ONLY_STAGE_LIT = False
    #: the estimator hands the planner the beacons' covariances too (map)
    NEEDS_COV = False
    #: the robot makes a map of the beacons (world frame) at the end of the run (map)
    MAKES_MAP = False
    #: active sensing hands a target over to this planner's guidance once it is located
    #: (or after a time cap); False: active sensing is the whole motion (estimate)
    ACTIVE_HANDOVER = True
    #: active sensing keeps clear of the known beacons that are not its targets (in the
    #: heap nothing else is an obstacle: touching a lit beacon is a touch, brushing a dark
    #: one is allowed)
    ACTIVE_AVOIDS_OTHERS = True
    #: m: with anonymous bearings on the snake (est.course set: TrackerEstimates "gates"
    #: mode) the robot moves at most this far per camera frame (0.3 m/s at 5 Hz; the
    #: cruise speed is 0.7 m/s). Each frame's bearings are matched to tracks by their
    #: predicted bearings, whose spread grows with the distance moved since the last frame
    #: times the range uncertainty; and the slower robot turns on a tighter circle when a
    #: gate is resolved late. Snake, identities off, layouts 0-99, by v_max (m/s):
    #: 0.7: 76, 0.5: 75, 0.4: 81, 0.35: 80, 0.3: 84, 0.25: 83 of 100 (100-199: 0.7: 76,
    #: 0.3: 80). The price is time: see README, "The closed loop"
    ANON_STEP = 0.06

    @property
    def reach(self) -> float:
        """m: distance from O' to a beacon centre when the hull's front touches it."""
        return touch_reach(self.hull)

    def targets(self) -> list[int]:
        """The beacons of the current stage (none after the last)."""
        sc = self.scenario
        if self.stage < len(sc.stages):
            return list(sc.stages[self.stage].beacons)
        return []

    def finished(self) -> bool:
        """The robot believes the task done (base: never)."""
        return False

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

    def _step(self, t: float, est: Estimates):
        if t < self.back_until:
            return 0.0, -0.4
        if t < self.hold_until:          # just through a gate: let the hull's rear clear it
            return 0.0, 1.0
        if self.ONLY_STAGE_LIT:
            self._sync_stage(t, est)
        if est.redo and self.stage > 0:
            # the gate believed passed last was not (TrackerEstimates: a half gate on a
            # wrong anchor, with the real gate found just beyond it): it is to come again
            self.stage -= 1
            self._gate_prev_x = None
        if self.finished():
            if self.ONLY_STAGE_LIT:
                # believed done, yet the run goes on: a stage was wrongly believed done.
                # Look around; a lit beacon seen again puts the stage back (_sync_stage).
                return self._search()
            return None, 0.0
        return self._goal_step(t, est)

    def _goal_step(self, t: float, est: Estimates):
        """The task's own guidance (base: stop)."""
        return None, 0.0

    def active_targets(self, t: float, known) -> tuple | None:
        """(beacons, touch) active sensing may drive to now, or None (not handled by the
        active-sensing hook). Base: none."""
        return None

    # ---- shared behaviour
    def _search(self):
        return self.SEARCH_PSI, 0.0

    def _standing_on(self, i: int, dist: float, est: Estimates, t: float) -> bool:
        """True when O' has been within reach of beacon i's estimate for AT_TARGET_S and
        the lamp has not been seen for longer than `_lost` looks: it went dark unnoticed
        (hidden, or out of view in `_lost`'s window), and standing there teaches nothing
        more -- without this a robot stood on a dark beacon's estimate to the end. (Close
        to a beacon it is often out of view, so a pass over the estimate is not enough.)"""
        if dist > self.reach:
            self._at = None
            return False
        if self._at is None or self._at[0] != i:
            self._at = (i, t)
        return t - self._at[1] >= self.AT_TARGET_S and t - est.last_seen[i] > self.LOST_AFTER + 3.0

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
                and (math.hypot(p[0], p[1]) < self.LOST_RANGE or self.ONLY_STAGE_LIT)):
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
        """Drive to beacon i to touch it: (psi, speed scale), or "done" when it is
        believed touched -- only when the lit beacon went dark while it should be in view
        (the judges put a touched beacon out). Never from the range estimate: driving
        straight at a beacon gives no parallax, and the range estimate then drifts (it
        collapsed towards the camera in tests, stopping the robot short)."""
        p = est.mean[i]
        dist = math.hypot(p[0], p[1])
        if self._lost(i, est, t):
            return "done"
        if self._standing_on(i, dist, est, t):
            return "done"
        self.plan = (1, float(p[0]), float(p[1]), math.nan, math.nan)
        psi = math.atan2(p[1], p[0])
        slow = min(1.0, max(0.35, (dist - self.reach) / 0.5))
        return psi, slow

    def _sync_stage(self, t: float, est: Estimates) -> None:
        """In `beacon` and `gates` only the current stage's beacons are lit, and the robot
        sees which ones are: if what it sees lit right now belongs to another stage, that
        one is the current stage (a wrongly believed -- or missed -- completion)."""
        seen = {i for i in range(len(est.last_seen)) if t - est.last_seen[i] < self.SEEN_RECENTLY}
        j = lit_stage(seen, self.scenario.stages, self.stage)
        if j is not None and j != self.stage:
            self.stage = j
            self._gate_prev_x = None


__all__ = ["Planner"]
