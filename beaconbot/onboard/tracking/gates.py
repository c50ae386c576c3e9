"""The snake's "gates" mode of `binding.TrackerEstimates`: pairs of tracks ahead, gate by
gate.

The robot knows how many gates the course has and the competition's gate geometry (a gate
is two posts GATE_WIDTH apart; posts of different gates are farther apart than that), not
where the posts are. `GateBinding._bind_gates` binds the current stage's two slots to the
pair of confirmed tracks ahead that looks most like the next gate, or to one well-known
post and a virtual partner on the side where its poorly known partner can be (a half
gate, `half_gates.py`), or asks the planner to look for a lone post's partner (`look`) or
to go back a stage (`redo`). This module owns those phases, the stage bookkeeping and the
rule constants (with their measured effect; they are experiment switches, set on an
instance). Status: see README, "The closed loop" (docs/layouts-anonymous/); most of what
still fails is the tracker's mixing of posts nearly on one line of sight.

Positions m, body frame O'X'Y' (X' forward, Y' left) unless named "odometry frame";
bearings rad, left positive, at the camera x' = -camera_d; times s.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.onboard.tracking.course import GATE_WIDTH, gate_line, well_known
from beaconbot.onboard.tracking.half_gates import HalfGates


class GateBinding(HalfGates):
    """"gates" mode (a base of `binding.TrackerEstimates`, whose slot table it fills).

    State (`_init_gates`, besides the course's and the half gates'): `stages` (the slots
    of each gate, in order), `stage` (the stage bound now), `locked` (the current gate's
    pair is final: the robot is close), `look` ((2,) body point to bring into view, or
    None), `redo` (the half gate passed last was none: go back a stage) and what was
    looked at for a lone post's partner.
    """

    #: m: a pair whose midpoint is this close is final for its gate (no re-pairing)
    LOCK_RANGE = 1.0
    #: m: keep the current pair unless another valid pair's midpoint is this much closer
    REPAIR_MARGIN = 0.3
    #: m: tracks this far behind the axle along the course direction belong to passed gates
    BEHIND = 0.3
    #: "behind" is measured along the course, not along the robot's heading x': while the
    #: robot turns to look for a partner or swings through a half gate it may face 90 deg
    #: or more off the course, and the next gates' posts then lie behind its axle
    #: (retired by x' < -BEHIND, they were never bound again: the robot drove past them;
    #: snake, layouts 0-99: 57 -> 59 of 100; 100-199: 50 -> 57). False: along x'.
    BEHIND_ALONG_COURSE = True
    #: m: gates are farther apart than this (the redo in `_bind_gates`; 0 switches it
    #: off). Snake, identities off, layouts 0-99 / 100-199: 68 / 67 of 100 without, 71 / 71
    #: with 0.9 m (72 / 71 with 1.1 m; the random layouts space gates 1.3-1.8 m)
    REDO_SPACING = 0.9

    #: rad: a gate's line must be this close to square to the course direction (the gates of
    #: a slalom are parallel, and the robot drives through each one square to it)
    SQUARE = math.radians(40)

    #: m: a lone well-known post this close, with no partner in sight: look for the partner
    LOOK_RANGE = 2.0
    #: m: tracks estimated farther than this are not considered for the next gate
    MAX_RANGE = 5.0
    #: s: a candidate partner position in view this long without a partner: nothing there
    LOOK_S = 1.6

    def _init_gates(self, stages, *, camera_d: float, fov_half: float, p_detect: float) -> None:
        """The state of a fresh course of `stages` (the slots of each gate, in order)."""
        self._init_course()
        self._init_half(camera_d, fov_half, p_detect)
        self.stages = [tuple(int(i) for i in st) for st in (stages or ())]
        self.stage = 0
        self.locked = False                # the current gate's pair is final (robot close)
        self.look = None                   # (2,) body point to bring into view, or None
        self._looked: dict = {}            # (track id, side) -> s in view
        self._no_partner: set[int] = set()  # lone tracks looked around in vain
        self._look_t = None
        self.redo = False                  # the half gate passed last was none: go back

    def _bind_gates(self, moved: dict, t: float, stage: int, tracker) -> None:
        """"gates" mode: bind the current stage's two slots to the pair of confirmed tracks
        that looks like the next gate.

        moved: track id -> (mean (2,) m, cov) in the body frame now; tracker: the tracker
        (for a track's frames since its last bearing). The course direction
        (rad, body frame, `_course`: the start heading, STRAIGHT_COURSE) is read after a
        stage change (which sets the new course heading when STRAIGHT_COURSE is off).
        The phases, each a method with its rule: the stage change and the bookkeeping of
        passes (`_change_stage`), the candidate tracks (`_candidates`), the pair choice
        (`_choose_pair`), the lone post (`_lone_posts`) and its half gate (`_half_gate`)
        or the look for its partner (`_look_for_partner`), and the redo (`_redo_here`).
        """
        self.look = None
        self.redo = False
        self._change_stage(moved, t, stage)
        course = self._course()
        good = self._candidates(moved, course)
        if stage >= len(self.stages):
            # the last gate was a half gate: a well-known post just beyond it is its real
            # gate (see the redo below)
            self.redo = self._redo_due() and any(
                self._along(moved[k][0]) < self.REDO_SPACING for k in good)
            return
        a, b = self.stages[stage][:2]
        cur = tuple(sorted(k for k, s in self.slot_of.items() if s in (a, b)))
        if self.locked and (len(cur) == 2 or (self.virtual is not None
                                              and self.virtual[1] in self.slot_of)):
            return
        self.locked = False
        self.virtual = None
        best, best_d = self._choose_pair(moved, good, cur, course)
        lone = self._lone_posts(moved, good, best, best_d)
        near = half = None
        if lone:
            best = None
            near = min(lone, key=lambda k: math.hypot(*moved[k][0]))
            half = self._half_gate(moved, near, course, tracker)
        self._release(cur, best, half, t)
        if self._redo_here(moved, best, half):
            self.redo = True
        elif half is not None:
            self._bind_half(half, a, b)
            self.locked = math.hypot(*moved[half[0]][0]) < self.LOCK_RANGE
        elif best is not None:
            self._bind_pair(moved, best, a, b)
            self.locked = best_d < self.LOCK_RANGE
        elif lone:
            self._look_for_partner(moved, near, course, t)

    # ------------------------------------------------------------------ stage change
    def _change_stage(self, moved, t: float, stage: int) -> None:
        """Follow the planner to `stage`: back a stage after a redo (`_go_back`), or on to
        the next one (`_pass_gate`)."""
        if stage < self.stage and self._passes:
            self._go_back(t, stage)
        if stage != self.stage:
            self._pass_gate(moved, t, stage)

    def _go_back(self, t: float, stage: int) -> None:
        """The planner went back a stage (the redo): at the stage before, the gate passed
        before that is the last one passed again."""
        self._passed_at, self._passed_off, _ = self._passes.pop()
        for tid in [k for k, s in self.slot_of.items() if s not in self.stages[stage]]:
            self._free(tid, t)
        self._enter(stage)

    def _pass_gate(self, moved, t: float, stage: int) -> None:
        """The planner moved on to `stage`: the passed gate's line (and its centre's offset
        from the axis) is recorded, and the tracks of the stages passed are retired for
        good, so a passed gate is never chosen again."""
        self._passes.append((self._passed_at, self._passed_off, self.virtual is not None))
        passed = [moved[k][0] for k, s in self.slot_of.items()
                  if s in self.stages[self.stage] and k in moved]
        if passed:
            # the passed gate's line, in the odometry frame: the course goes on beyond it
            self._passed_at = self._to_odo(0.5 * sum(passed) if len(passed) == 2
                                           else passed[0])
            if len(passed) == 1 and self.virtual is not None:
                # a half gate: its other post is the virtual one
                passed.append(self._virtual_post(passed[0], self.virtual[2]))
            self._passed_off = self._off_axis(0.5 * sum(passed) if len(passed) == 2
                                              else passed[0])
        if not self.STRAIGHT_COURSE:
            self.course_heading = self._odo[2]
        for st in self.stages[:min(stage, len(self.stages))]:
            for tid in [k for k, s in self.slot_of.items() if s in st]:
                self.retired.add(tid)
                self._free(tid, t)
        self._enter(stage)

    def _enter(self, stage: int) -> None:
        """Start binding `stage` afresh: nothing final, no half gate, nothing looked at."""
        self.stage, self.locked, self.virtual = stage, False, None
        self._looked = {}

    # ------------------------------------------------------------------ candidates
    def _candidates(self, moved, course: float) -> list[int]:
        """Retire the tracks left behind the robot (BEHIND along the course,
        BEHIND_ALONG_COURSE); return the ids of the posts a gate can be made of: well
        known (position standard deviation below PAIR_SIGMA), ahead (x' > 0), range below
        MAX_RANGE, beyond the line of the gate passed last, not retired."""
        # the course direction (unit, body frame)
        ahead = (math.cos(course), math.sin(course)) if self.BEHIND_ALONG_COURSE else (1.0, 0.0)
        for tid, (m, _) in moved.items():
            if m[0] * ahead[0] + m[1] * ahead[1] < -self.BEHIND and tid not in self.slot_of:
                self.retired.add(tid)
        # tracks whose range ran off to many metres (inverse depth near zero: no parallax
        # yet) say nothing about the next gate
        return [tid for tid, (m, P) in moved.items() if tid not in self.retired and m[0] > 0.0
                and math.hypot(m[0], m[1]) < self.MAX_RANGE and self._beyond_passed(m)
                and well_known(P)]

    # ------------------------------------------------------------------ pair choice
    def _gate_distance(self, moved, i: int, j: int, course: float):
        """Midpoint distance (m) of the pair (i, j) as a gate, or None if it is none: its
        posts GATE_WIDTH apart on a line within SQUARE of square to the course (the gates
        of a slalom are parallel and square to the course), its midpoint ahead (x' > 0)
        and at most GATE_SPACING_MAX beyond the gate passed last."""
        lo, hi = GATE_WIDTH
        sq = math.sin(self.SQUARE)
        pi, pj = moved[i][0], moved[j][0]
        dx, dy = pj[0] - pi[0], pj[1] - pi[1]
        if abs(math.cos(math.atan2(dy, dx) - course)) > sq:
            return None
        if not lo <= math.hypot(dx, dy) <= hi:
            return None
        cx, cy = 0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1])
        if not self._within_spacing((cx, cy)):
            return None
        return math.hypot(cx, cy) if cx > 0.0 else None

    def _choose_pair(self, moved, good: list[int], cur: tuple, course: float):
        """(pair, midpoint distance m) of the next gate among the candidates, or (None,
        inf). Of the gates ahead the one with the nearest midpoint is next. Until the robot
        is within LOCK_RANGE of it, the pair is re-chosen at every call (estimates improve
        with parallax) with a REPAIR_MARGIN of hysteresis for the current pair `cur`; then
        it is final while both tracks live."""
        best, best_d, cur_d = None, math.inf, None
        for n, i in enumerate(good):
            for j in good[n + 1:]:
                d = self._gate_distance(moved, i, j, course)
                if d is None:
                    continue
                if tuple(sorted((i, j))) == cur:
                    cur_d = d
                if d < best_d:
                    best, best_d = (i, j), d
        if cur_d is not None and cur_d <= best_d + self.REPAIR_MARGIN:
            best, best_d = cur, cur_d
        return best, best_d

    def _bind_pair(self, moved, best, a: int, b: int) -> None:
        """Bind the pair `best` to the stage's slots: slot a takes the post on the right
        (smaller y'), so a pair keeps its orientation."""
        i, j = best
        if moved[i][0][1] > moved[j][0][1]:
            i, j = j, i
        for tid, slot in ((i, a), (j, b)):
            self._bind(tid, slot)

    def _release(self, cur: tuple, best, half, t: float) -> None:
        """Free the current stage's tracks that are neither in the chosen pair nor the
        half gate's anchor."""
        for tid in cur:
            if best is None or tid not in best:
                if half is None or tid != half[0]:
                    self._free(tid, t)

    # ------------------------------------------------------------------ lone post
    def _lone_posts(self, moved, good: list[int], best, best_d: float) -> list[int]:
        """The lone posts: with no gate found, the nearest well-known post within
        LOOK_RANGE (and within GATE_SPACING_MAX beyond the gate passed last) is a gate
        whose partner is not well known yet. Its far post is typically outside the 60 deg
        view by the time the near one is located, and the bearings it gets while the
        robot turns to look carry no parallax, so its range may never firm up. Then a half
        gate (`_half_gate`), else a look for the partner (`_look_for_partner`)."""
        # the next gate is the nearest one: a well-known post nearer than the best pair's
        # midpoint, and in no pair, is a post of a gate whose partner is not in sight yet.
        # Look for it first (unless both places were looked at in vain: then it is no post)
        return [k for k in good if k not in self._no_partner
                and (best is None or k not in best)
                and math.hypot(*moved[k][0]) < min(self.LOOK_RANGE, best_d - 0.2)
                and self._within_spacing(moved[k][0])]

    def _look_for_partner(self, moved, tid: int, course: float, t: float) -> None:
        """Set `look` to where the partner of lone post `tid` would be (0.85 m either way
        along its gate line) and not yet looked at: the planner turns to bring that point
        into view. A point counts as looked at after LOOK_S in the field of view; with
        both looked at, the post is given up (`_no_partner`)."""
        m = moved[tid][0]
        gx, gy = gate_line(course)
        w = 0.5 * sum(GATE_WIDTH)
        dt = t - self._look_t if self._look_t is not None else 0.0
        self._look_t = t
        options = []
        for side in (1, -1):
            q = np.array([m[0] + side * w * gx, m[1] + side * w * gy])
            key = (tid, side)
            brg = math.atan2(q[1], q[0] + self.camera_d)
            if q[0] + self.camera_d > 0 and abs(brg) < self.fov_half - math.radians(5):
                self._looked[key] = self._looked.get(key, 0.0) + dt
            if self._looked.get(key, 0.0) < self.LOOK_S:
                options.append((abs(brg), q))
        if options:
            self.look = min(options, key=lambda o: o[0])[1]
        else:
            self._no_partner.add(tid)

    # ------------------------------------------------------------------ redo
    def _redo_due(self) -> bool:
        """The gate passed last was a half gate (and REDO_SPACING is on)."""
        return (self.REDO_SPACING > 0 and self._last_pass_half()
                and self._passed_at is not None)

    def _redo_here(self, moved, best, half) -> bool:
        """**Redo.** A half gate on a wrong anchor may be "passed" short of the real gate.
        If the gate passed last was a half gate and the gate found next (pair midpoint or
        half-gate anchor; after the last stage, any well-known post) lies less than
        REDO_SPACING beyond it, it is that same gate: nothing is bound, `redo` is set, and
        the planner goes back a stage (Estimates.redo); at the stage before, the gate passed
        before that is the last one passed again (`_go_back`)."""
        if not self._redo_due():
            return False
        # the half gate's anchor was a wrong track, and the robot crossed a line short of
        # the real gate
        at = (moved[half[0]][0] if half is not None else
              0.5 * (moved[best[0]][0] + moved[best[1]][0]) if best is not None else None)
        return at is not None and self._along(at) < self.REDO_SPACING


__all__ = ["GateBinding"]
