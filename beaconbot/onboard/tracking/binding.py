"""From anonymous tracks to the Planner's per-beacon `Estimates` (issue 7, item 4).

The Planner (tasks.py) indexes beacons by id (0..B-1, the course card's numbering). With
identities off the tracker's confirmed tracks carry their own ids, so a stateful mapping
binds tracks to beacon slots:

- `heap` (order is free): any confirmed track is a target. Each new confirmed track gets
  a free slot -- never-used slots first, then the one freed longest ago -- and keeps it for
  its whole life; a deleted track frees its slot. More confirmed tracks than slots: the
  extra (youngest) ones are not shown.
- `snake` (gates in a given order, every post lit): "gates" mode, see `_bind_gates`. The
  robot knows how many gates the course has and the competition's gate geometry (a gate
  is two posts GATE_WIDTH apart; posts of different gates are farther apart than that),
  not where the posts are. The current stage's two slots are bound to the pair of
  confirmed tracks ahead that looks most like the next gate, or to one well-known post
  and a virtual partner on the side where its poorly known partner can be (a "half
  gate"). Status: see README, "The closed loop" (docs/layouts-anonymous/); most of
  what still fails is the tracker's mixing of posts nearly on one line of sight.
- "card" mode (not used by the runner: our scenarios' card positions ARE the true ones):
  tracks are matched to the course card by geometry. The card gives nominal world
  positions of the beacons (`card_world`, m) and
  their uncertainty `card_sigma` (m); with the robot's odometry pose (start pose composed
  with dead reckoning) they are moved into the body frame and matched to the confirmed
  tracks with `linear_sum_assignment` on the squared Mahalanobis distance under
  P_track + card_sigma^2 I, gated at chi^2_2(0.99) = 9.21. A binding, once made, is kept
  while the track lives and stays inside a looser gate (`keep_gate`), so it does not
  flip-flop with estimate jitter.

`estimates(...)` returns Estimates(mean (B, 2), known (B,), last_seen (B,), missed (B,):
frames given to the tracker since the track's last bearing), with the means
moved by the odometry accumulated since the tracker was last propagated (as the runner does
for its per-beacon filters).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.optimize import linear_sum_assignment

from beaconbot.geometry import pose_compose, wrap_angle_float
from beaconbot.onboard.belief import Estimates

CHI2_2_99 = 9.21
#: m: the separation of a gate's two posts that "gates" mode accepts. Competition gates are
#: 0.7-1.0 m wide and posts of different gates are at least 1.3 m apart (beaconbot.layouts);
#: the window leaves room for estimate error on both sides.
GATE_WIDTH = (0.55, 1.2)
#: m: the gate widths a half gate's partner is looked for at (`partner_evidence`)
EVIDENCE_WIDTHS = np.arange(GATE_WIDTH[0], GATE_WIDTH[1] + 1e-9, 0.025)
#: m: only tracks this well localised (largest standard deviation of the position) are
#: paired into a gate; a fresh track's range is anything along its line of sight
PAIR_SIGMA = 0.25


def _gate_line(course: float) -> np.ndarray:
    """Unit vector (2,) along a gate's line, square to the course direction (rad), to its
    left (the gates of a slalom are square to the course)."""
    return np.array([-math.sin(course), math.cos(course)])


def partner_evidence(frames, anchor, line, *, camera_d: float, half_fov: float, tol: float,
                     p_detect: float, p_other: float, widths) -> dict:
    """How well the recent bearings support a gate partner of a post on either side.

    frames: sequence of (odometry pose (x, y, heading) at the frame, bearings (D,) rad);
    anchor (2,): the post, odometry frame (m); line (2,): unit vector along its gate line
    (side +1 is along it); widths (W,) m: the candidate gate widths. A partner on side s
    at width w sits at anchor + s w line, and in every frame where that point was in view
    (not within 2 tol of the anchor's own bearing) it should have had a bearing within tol
    of where it was seen from (probability p_detect), where another bearing lands with
    probability p_other. Returns {s: (log-likelihood ratio, w)} for s = +1, -1: the largest
    over widths of sum over those frames of log(p_detect / p_other) per hit and
    log((1 - p_detect) / (1 - p_other)) per miss (0 with no frame in view).

    A lone post whose partner's range is poorly known (its bearings carry no parallax, or
    the tracker lost it) is thus paired by its bearings along the one line the partner
    can be on -- a parallax test over the robot's recent motion, which needs no range."""
    widths = np.asarray(widths, float)
    line = np.asarray(line, float)
    if not len(frames):
        return {s: (0.0, float(widths[len(widths) // 2])) for s in (1, -1)}
    pose = np.array([f[0] for f in frames], float)                       # (F, 3)
    cam = pose[:, :2] - camera_d * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
    a = np.asarray(anchor, float)
    r_a = a - cam
    b_anchor = np.angle(np.exp(1j * (np.arctan2(r_a[:, 1], r_a[:, 0]) - pose[:, 2])))
    hit_llr = math.log(p_detect / p_other)
    miss_llr = math.log((1.0 - p_detect) / (1.0 - p_other))
    out = {}
    for side in (1, -1):
        q = a[None, :] + side * widths[:, None] * line[None, :]                     # (W, 2)
        rel = q[None, :, :] - cam[:, None, :]                                       # (F, W, 2)
        brg = np.angle(np.exp(1j * (np.arctan2(rel[..., 1], rel[..., 0]) - pose[:, 2:3])))
        seen = (np.abs(brg) < half_fov - tol) & (np.abs(brg - b_anchor[:, None]) > 2 * tol)
        hit = np.zeros_like(seen)
        for k, (_, bs) in enumerate(frames):
            bs = np.asarray(bs, float)
            if len(bs):
                hit[k] = (np.abs(np.angle(np.exp(1j * (bs[None, :] - brg[k][:, None]))))
                          < tol).any(1)
        llr = np.where(seen, np.where(hit, hit_llr, miss_llr), 0.0).sum(0)          # (W,)
        j = int(np.argmax(llr))
        out[side] = (float(llr[j]), float(widths[j]))
    return out


class TrackerEstimates:
    """Stateful track -> beacon-slot mapping for the Planner.

    n_beacons: B (the card's number of beacons). mode: "free" (heap) or "card".
    card_world (B, 2) m and start (x, y, heading) are needed in "card" mode.
    """

    def __init__(self, n_beacons: int, *, mode: str = "free", card_world=None,
                 start=(0.0, 0.0, 0.0), card_sigma: float = 0.3, gate: float = CHI2_2_99,
                 keep_gate: float = 4 * CHI2_2_99, stages=None, camera_d: float = 0.0,
                 fov_half: float = math.pi / 4, p_detect: float = 0.9):
        if mode not in ("free", "card", "gates"):
            raise ValueError(f"mode must be 'free', 'card' or 'gates', got {mode!r}")
        if mode == "gates" and not stages:
            raise ValueError("mode 'gates' needs stages (the slots of each gate, in order)")
        if mode == "card" and card_world is None:
            raise ValueError("mode 'card' needs card_world (nominal beacon positions)")
        self.B = int(n_beacons)
        self.mode = mode
        self.card = None if card_world is None else np.asarray(card_world, float).reshape(-1, 2)
        self.start = tuple(float(v) for v in start)
        self.card_sigma = float(card_sigma)
        self.gate = float(gate)
        self.keep_gate = float(keep_gate)
        self.slot_of: dict[int, int] = {}            # track id -> slot
        self._freed_at = np.full(self.B, -np.inf)    # when each slot was last freed
        self._used = np.zeros(self.B, bool)
        # "gates" mode
        self.stages = [tuple(int(i) for i in st) for st in (stages or ())]
        self.stage = 0
        self.retired: set[int] = set()     # tracks of gates already passed, or left behind
        self.locked = False                # the current gate's pair is final (robot close)
        self.course_heading = 0.0          # odometry heading of the course (rad)
        self.camera_d = float(camera_d)    # m: camera at x' = -camera_d
        self.fov_half = float(fov_half)    # rad
        self.p_detect = float(p_detect)    # the camera's probability of detection
        self.look = None                   # (2,) body point to bring into view, or None
        self._looked: dict = {}            # (track id, side) -> s in view
        self._no_partner: set[int] = set()  # lone tracks looked around in vain
        self._look_t = None
        self._passed_at = None             # odometry-frame midpoint of the gate passed last
        self._passed_off = None            # m: that gate's centre left of the course axis
        self._passes: list = []            # (_passed_at, _passed_off before, was half) a pass
        self.redo = False                  # the half gate passed last was none: go back
        self.virtual = None                # (slot, anchor track id, side): a half gate
        self._odo = (0.0, 0.0, 0.0)
        self._frames: deque = deque(maxlen=self.EVIDENCE_FRAMES)   # (odometry pose, bearings)

    @classmethod
    def for_scenario(cls, scenario, *, card_sigma: float = 0.3, camera_d: float = 0.0,
                     fov_half: float | None = None,
                     p_detect: float = 0.9) -> "TrackerEstimates":
        """heap -> free slots; snake -> "gates" (pairs of tracks ahead, gate by gate); other
        tasks -> matched to the card (the scenario's nominal beacon positions and start
        pose). p_detect: the camera's probability of detection, in (0, 1) (the runner
        passes its tracker's), for the half gates' bearing evidence."""
        B = len(scenario.beacons)
        if scenario.task == "heap":
            return cls(B, mode="free")
        if scenario.task == "snake":
            return cls(B, mode="gates", stages=[s.beacons for s in scenario.stages],
                       camera_d=camera_d,
                       fov_half=(math.radians(0.5 * scenario.camera.fov_deg)
                                 if fov_half is None else fov_half),
                       p_detect=p_detect)
        card = np.array([b.pos for b in scenario.beacons], float).reshape(B, 2)
        return cls(B, mode="card", card_world=card, start=scenario.robot.start,
                   card_sigma=card_sigma)

    # ------------------------------------------------------------------ binding
    def _free(self, tid: int, t: float) -> None:
        s = self.slot_of.pop(tid)
        self._freed_at[s] = t

    def _bind_free(self, tracks, t: float) -> None:
        taken = set(self.slot_of.values())
        for tid, _, _ in sorted(tracks, key=lambda c: c[0]):     # oldest track first
            if tid in self.slot_of:
                continue
            free = [s for s in range(self.B) if s not in taken]
            if not free:
                break
            s = min(free, key=lambda s: (self._used[s], self._freed_at[s]))
            self.slot_of[tid] = s
            self._used[s] = True
            taken.add(s)

    def _bind_card(self, tracks, t: float, odo) -> None:
        pose = pose_compose(self.start, odo)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rel = self.card - pose[:2]
        card_body = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1)
        by_id = {tid: (m, P) for tid, m, P in tracks}

        def d2(tid, slot):
            m, P = by_id[tid]
            e = m - card_body[slot]
            return float(e @ np.linalg.solve(P + self.card_sigma ** 2 * np.eye(2), e))

        for tid, slot in list(self.slot_of.items()):           # keep or drop old bindings
            if d2(tid, slot) > self.keep_gate:
                self._free(tid, t)
        free_slots = [s for s in range(self.B) if s not in self.slot_of.values()]
        new = [tid for tid in by_id if tid not in self.slot_of]
        if not free_slots or not new:
            return
        C = np.array([[d2(tid, s) for s in free_slots] for tid in new])
        r, k = linear_sum_assignment(np.minimum(C, 1e6))
        for i, j in zip(r, k):
            if C[i, j] <= self.gate:
                self.slot_of[new[i]] = free_slots[j]
                self._used[free_slots[j]] = True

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
    #: m: posts of the next gate lie this far beyond the last passed gate's line at least
    PASSED_MARGIN = 0.4
    #: m: ... and this far beyond it when the gate passed last was a pair (both posts well
    #: known, so its line is): gates are farther apart than REDO_SPACING. A track just
    #: beyond a pair's line is most often a post of that gate seen again after the turn,
    #: its range wrong: taken as the next gate's half-gate anchor, the robot "passed" it
    #: at once and turned into the real post. After a half gate the margin stays
    #: PASSED_MARGIN, for the redo needs the real gate found just beyond it. Snake,
    #: identities off, layouts 0-99 / 100-199 / 200-399: 92 / 86 / 173 (of 200) with
    #: PASSED_MARGIN after every gate, 92 / 89 / 184 with this (0.9 m after every gate,
    #: half gates included: 86 / 92 / 179; the redo could no longer see the real gate).
    #: 0 switches it off
    PASSED_MARGIN_PAIR = 0.9
    #: m: tracks estimated farther than this are not considered for the next gate
    MAX_RANGE = 5.0
    #: m: the next gate's midpoint lies at most this far beyond the gate passed last, along
    #: the course (a slalom's gates are 1.3-1.8 m apart, beaconbot.layouts): a pair
    #: farther on is the gate after next, seen while the next one's posts are not yet well
    #: known. Without this rule the robot skipped that gate and drove on to the one after
    #: (0 switches it off)
    GATE_SPACING_MAX = 2.2
    #: s: a candidate partner position in view this long without a partner: nothing there
    LOOK_S = 1.6

    @staticmethod
    def _good(P, sigma: float = PAIR_SIGMA) -> bool:
        """The position's largest standard deviation is below sigma (m)."""
        return float(np.linalg.eigvalsh(P)[-1]) < sigma ** 2

    def _bind_gates(self, moved: dict, t: float, stage: int, tracker) -> None:
        """"gates" mode: bind the current stage's two slots to the pair of confirmed tracks
        that looks like the next gate.

        moved: track id -> (mean (2,) m, cov) in the body frame now; tracker: the tracker
        (for a track's frames since its last bearing). The course direction
        (rad, body frame, `_course`: the start heading, STRAIGHT_COURSE) is read after a
        stage change (which sets the new course heading when STRAIGHT_COURSE is off).
        A gate is two well-known posts (position standard deviation below PAIR_SIGMA,
        range below MAX_RANGE, beyond the line of the gate
        passed last) GATE_WIDTH apart on a line within SQUARE of square to the course (the
        gates of a slalom are parallel and square to the course), with its midpoint at
        most GATE_SPACING_MAX beyond the gate passed last. Of the gates ahead
        (midpoint x' > 0) the one with the nearest midpoint is next. Until the robot
        is within LOCK_RANGE of it, the pair is re-chosen at every call (estimates improve
        with parallax) with a REPAIR_MARGIN of hysteresis; then it is final while both
        tracks live. When the planner moves on to the next stage the passed gate's tracks
        are retired for good, as are tracks left behind the robot (BEHIND along the course,
        BEHIND_ALONG_COURSE), so a passed gate is never chosen again.

        With no gate found, the nearest well-known post within LOOK_RANGE (and within
        GATE_SPACING_MAX beyond the gate passed last) is a gate whose partner is not well
        known yet. Its far post is typically outside the 60 deg view by the time the
        near one is located, and the bearings it gets while the robot turns to look
        carry no parallax, so its range may never firm up. Then:

        - **Half gate**: if the post is an anchor (HALF_SIGMA, HALF_FRESH, HALF_MIN_HITS),
          the stage's slots are the post and a virtual partner GATE_NOMINAL from it along
          the gate line (square to the course) on the side that centres the gate across
          the axis from the gate passed last (ALTERNATE), else on the side where the
          recent bearings put the partner (HALF_EVIDENCE, `partner_evidence`), else on
          the side of the course axis (`_half_side`: HALF_SIDE "axis"; within
          AXIS_MARGIN of the axis, or with "witness", the side where some track can be
          its partner, `_partner_side`, and with "witness" no half gate if there is
          none): the robot drives through at half a gate's width from
          the known post. The real pair takes over as soon as the partner is well known;
          a half gate within LOCK_RANGE is final like a pair.
        - Else `look` is set to where its partner would be (0.85 m either way along its
          gate line) and not yet looked at: the planner turns to bring that point into
          view. A point counts as looked at after LOOK_S in the field of view.

        **Redo.** A half gate on a wrong anchor may be "passed" short of the real gate.
        If the gate passed last was a half gate and the gate found next (pair midpoint or
        half-gate anchor; after the last stage, any well-known post) lies less than
        REDO_SPACING beyond it, it is that same gate: nothing is bound, `redo` is set, and
        the planner goes back a stage (Estimates.redo); at the stage before, the gate passed
        before that is the last one passed again.
        """
        self.look = None
        self.redo = False
        if stage < self.stage and self._passes:
            # the planner went back a stage (the redo below): the gate before is the last
            # one passed again
            self._passed_at, self._passed_off, _ = self._passes.pop()
            for tid in [k for k, s in self.slot_of.items() if s not in self.stages[stage]]:
                self._free(tid, t)
            self.stage, self.locked, self.virtual = stage, False, None
            self._looked = {}
        if stage != self.stage:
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
            self.stage, self.locked, self.virtual = stage, False, None
            self._looked = {}
        course = self._course()
        # the course direction (unit, body frame)
        ahead = (math.cos(course), math.sin(course)) if self.BEHIND_ALONG_COURSE else (1.0, 0.0)
        for tid, (m, _) in moved.items():
            if m[0] * ahead[0] + m[1] * ahead[1] < -self.BEHIND and tid not in self.slot_of:
                self.retired.add(tid)
        # tracks whose range ran off to many metres (inverse depth near zero: no parallax
        # yet) say nothing about the next gate
        good = [tid for tid, (m, P) in moved.items() if tid not in self.retired and m[0] > 0.0
                and math.hypot(m[0], m[1]) < self.MAX_RANGE and self._beyond_passed(m)
                and self._good(P)]
        if stage >= len(self.stages):
            # the last gate was a half gate: a well-known post just beyond it is its real
            # gate (see the redo below)
            self.redo = self._redo_due() and any(
                self._along(moved[k][0]) < self.REDO_SPACING for k in good)
            return
        a, b = self.stages[stage][:2]
        cur = tuple(sorted(k for k, s in self.slot_of.items() if s in (a, b)))
        lo, hi = GATE_WIDTH
        sq = math.sin(self.SQUARE)

        def gate(i, j):
            """Midpoint distance (m) of the pair as a gate, or None if it is none."""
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

        if self.locked and len(cur) == 2:
            return
        if self.locked and self.virtual is not None and self.virtual[1] in self.slot_of:
            return
        self.locked = False
        self.virtual = None
        best, best_d, cur_d = None, math.inf, None
        for n, i in enumerate(good):
            for j in good[n + 1:]:
                d = gate(i, j)
                if d is None:
                    continue
                if tuple(sorted((i, j))) == cur:
                    cur_d = d
                if d < best_d:
                    best, best_d = (i, j), d
        if cur_d is not None and cur_d <= best_d + self.REPAIR_MARGIN:
            best, best_d = cur, cur_d
        # the next gate is the nearest one: a well-known post nearer than the best pair's
        # midpoint, and in no pair, is a post of a gate whose partner is not in sight yet.
        # Look for it first (unless both places were looked at in vain: then it is no post)
        lone = [k for k in good if k not in self._no_partner
                and (best is None or k not in best)
                and math.hypot(*moved[k][0]) < min(self.LOOK_RANGE, best_d - 0.2)
                and self._within_spacing(moved[k][0])]
        half = None
        if lone:
            best = None
            near = min(lone, key=lambda k: math.hypot(*moved[k][0]))
            tr = tracker.track(near)
            if (self.HALF_GATES and self._good(moved[near][1], self.HALF_SIGMA)
                    and tr.since_hit <= self.HALF_FRESH and tr.hits >= self.HALF_MIN_HITS):
                side = self._half_side(moved, near, course)
                half = None if side is None else (near, side)
        for tid in cur:
            if best is None or tid not in best:
                if half is None or tid != half[0]:
                    self._free(tid, t)
        if self._redo_due():
            # the gate passed last was a half gate: a gate found much nearer beyond it than
            # gates are spaced is the same gate (the half gate's anchor was a wrong track,
            # and the robot crossed a line short of the real gate): go back a stage
            at = (moved[half[0]][0] if half is not None else
                  0.5 * (moved[best[0]][0] + moved[best[1]][0]) if best is not None else None)
            if at is not None and self._along(at) < self.REDO_SPACING:
                self.redo = True
                return
        if half is not None:
            near, side = half
            # slot a takes the post on the right: the anchor is on the right when its
            # partner is on its left (side +1)
            sa, sb = (a, b) if side > 0 else (b, a)
            if self.slot_of.get(near) != sa:
                self.slot_of.pop(near, None)
                self.slot_of[near] = sa
                self._used[sa] = True
            self.virtual = (sb, near, side)
            self.locked = math.hypot(*moved[near][0]) < self.LOCK_RANGE
            return
        if best is None:
            if lone:
                self._look_for_partner(moved, near, course, t)
            return
        i, j = best
        # slot a takes the post on the right (smaller y'), so a pair keeps its orientation
        if moved[i][0][1] > moved[j][0][1]:
            i, j = j, i
        for tid, slot in ((i, a), (j, b)):
            if self.slot_of.get(tid) != slot:
                self.slot_of.pop(tid, None)
                self.slot_of[tid] = slot
                self._used[slot] = True
        self.locked = best_d < self.LOCK_RANGE

    #: half gates (see `_bind_gates`): on (False: look for the partner instead)
    HALF_GATES = True
    #: m: the virtual partner lies this far from its post along the gate line (the middle
    #: of the competition's 0.7-1.0 m gate widths)
    GATE_NOMINAL = 0.85
    #: m: an anchor post is this well known (largest standard deviation) ...
    HALF_SIGMA = 0.1
    #: frames: ... and had a bearing at most this many frames ago (a track coasting out of
    #: view may have collapsed onto a crossing of two posts' lines of sight)
    HALF_FRESH = 3
    #: ... and has had at least this many bearings (2 s at 5 Hz): a track confident after
    #: a few bearings is more often a wrong one (snake, identities off, layouts 0-99 /
    #: 100-199: 74 / 72 of 100 with no minimum, 76 / 76 with 10; 75 on 0-99 with 7, 71 with 20)
    HALF_MIN_HITS = 10
    #: m: slack added to both tracks' covariances when testing where the partner can be
    HALF_SLACK = 0.15
    #: the side of a half gate's virtual partner (`_half_side`): "axis", the course axis's
    #: side of the post (a slalom's gates sit across the line the robot starts on, along
    #: its start heading), or "witness", the side where another confirmed track can be the
    #: partner (`_partner_side`). The witness is often a post of the next gate or a track
    #: whose range is wrong. Snake, identities off, layouts 0-99 / 100-199: witness 59 / 57
    #: of 100, axis 68 / 67; with association by the truth (oracle_association.py, 0-99)
    #: witness 96, axis 87 with AXIS_MARGIN 0 and 93 with 0.05 (real tracker: 68 / 67).
    HALF_SIDE = "axis"
    #: m: a post this close to the axis may have its partner on either side (the axis just
    #: misses some gates): there the witness decides, if there is one (after a gate centred
    #: off the axis, ALTERNATE decides)
    AXIS_MARGIN = 0.05
    #: a slalom alternates: a gate's centre lies across the course axis from the centre of
    #: the gate before it. A half gate whose post is within GATE_NOMINAL / 2 of the axis,
    #: whose axis side would centre it more than ALTERNATE_MARGIN on the same side as the
    #: gate passed last, takes the other side (`_half_side`): the random layouts centre
    #: gates 0.1-0.5 m either side, so the post nearer the axis may lie on the gate's own
    #: side of it (snake, identities off, with ANON_STEP: layouts 0-99 / 100-199: 84 / 80
    #: of 100 without, 86 / 79 with it; 6 half gates on the wrong side on 0-99 -> 0). A
    #: post within AXIS_MARGIN of the axis takes, after such a gate, the side that centres
    #: it across the axis from that gate's centre, instead of the witness's side (which
    #: put 1 of the 3 wrong-side half gates left on layouts 100-199 there; 92 / 83 of 100
    #: either way, with the jump check)
    ALTERNATE = True
    #: m: a gate centred this close to the axis is on neither side (a course may centre
    #: some gates on the axis: scenarios/snake-anonymous.toml does)
    ALTERNATE_MARGIN = 0.15
    #: the slalom is straight: its course is the start heading for every gate (the robot
    #: starts facing along it; odometry keeps that heading to a fraction of a degree). With
    #: False the course is the robot's own heading when each stage began, which through a
    #: gate may be 30 deg askew: the robot then explored off the slalom past the next gate
    #: (snake, layouts 0-99: 51 -> 57 of 100; 100-199: 48 -> 50)
    STRAIGHT_COURSE = True

    def _partner_side(self, moved, tid: int, course: float):
        """+1 (to the left of post `tid` along its gate line) or -1 (to the right): the side
        where another confirmed track can be its partner, or None.

        "Can be": the track's position is within chi^2_2(0.99) (Mahalanobis, under both
        tracks' covariances plus HALF_SLACK^2 I) of the segment GATE_WIDTH away from the
        post along a gate line within 20 deg of square to the course. A well-known track
        (PAIR_SIGMA) there outranks a poorly known one -- a track known only in bearing
        fits wherever its line of sight passes -- and between equals the smaller distance
        wins."""
        m0, P0 = moved[tid]
        lo, hi = GATE_WIDTH
        best = {}
        for k, (m, P) in moved.items():
            if k == tid or k in self.retired or m[0] <= 0.0:
                continue
            # a well-known track counts before any poorly known one (which fits anything)
            rank = 0 if self._good(P) else 1
            A = np.linalg.inv(P + P0 + self.HALF_SLACK ** 2 * np.eye(2))
            for dth in (-0.35, 0.0, 0.35):
                g = _gate_line(course + dth)
                for side in (1, -1):
                    p1 = m0 + side * lo * g
                    d = side * (hi - lo) * g
                    e = m - p1
                    tt = min(1.0, max(0.0, float(d @ A @ e) / float(d @ A @ d)))
                    r = e - tt * d
                    d2 = float(r @ A @ r)
                    if d2 <= CHI2_2_99 and (rank, d2) < best.get(side, (2, math.inf)):
                        best[side] = (rank, d2)
        return min(best, key=best.get) if best else None

    #: a half gate's side by the bearings' evidence (`_evidence_side`), where alternation
    #: does not decide (the first gate; after a gate centred on the axis): the random
    #: layouts put the first gate's near post within 0.4 m of the axis on either side of
    #: it, so there the axis rule is a coin toss, and the witness (a track whose line of
    #: sight passes where the partner can be) is often a post of a later gate. Snake,
    #: identities off, layouts 0-99 / 100-199: 92 / 83 of 100 without, 92 / 86 with it
    #: (3 first gates on 100-199 passed on the wrong side -> 0, no new failure). Used
    #: before alternation as well (its evidence overrode the alternation's side, which was
    #: right, at 14 second gates): 78 / 79
    HALF_EVIDENCE = True
    #: frames of bearings kept for the evidence (8 s at 5 Hz)
    EVIDENCE_FRAMES = 40
    #: rad: a bearing this close to where the partner would be seen counts as its (2 sigma
    #: of the 0.5 deg noise). The snake's rates are the same with 1, 1.5 and 2 deg; with 2
    #: deg a post of the next gate, nearly in line with a partner position on the wrong
    #: side over part of the drive, lent that side evidence (tests/test_tracker.py)
    EVIDENCE_TOL = math.radians(1.0)
    #: the chance that some other bearing (clutter, another post) lands within the
    #: tolerance: one clutter bearing and 3-5 posts a frame spread over the 60 deg view
    #: put 0.1-0.2 bearings in the 2 deg window (tol either side); the upper end, so that
    #: a hit counts for less
    EVIDENCE_P_OTHER = 0.15
    #: a side whose log-likelihood ratio is this large (log 100), and this much larger
    #: than the other side's, is the half gate's side
    EVIDENCE_LLR = 4.6

    def frame(self, odo, bearings) -> None:
        """Record one camera frame ("gates" mode): the odometry pose (x, y, heading) when
        the tracker took it and its anonymous bearings (rad), for `_evidence_side`."""
        if self.mode == "gates":
            self._frames.append((tuple(float(v) for v in odo),
                                 np.asarray(bearings, float).ravel().copy()))

    def _evidence_side(self, moved, tid: int):
        """+1 or -1: the side of post `tid` where the recent bearings put its partner
        (`partner_evidence` over the last EVIDENCE_FRAMES frames, gate widths EVIDENCE_WIDTHS,
        the gate line square to the course), if one side's evidence is decisive
        (EVIDENCE_LLR); else None."""
        if not self.HALF_EVIDENCE or not self._frames:
            return None
        ev = partner_evidence(self._frames, self._to_odo(moved[tid][0]),
                              _gate_line(self.course_heading), camera_d=self.camera_d,
                              half_fov=self.fov_half, tol=self.EVIDENCE_TOL,
                              p_detect=self.p_detect, p_other=self.EVIDENCE_P_OTHER,
                              widths=EVIDENCE_WIDTHS)
        best = max(ev, key=lambda k: ev[k][0])
        if ev[best][0] >= self.EVIDENCE_LLR and ev[best][0] - ev[-best][0] >= self.EVIDENCE_LLR:
            return best
        return None

    def _half_side(self, moved, tid: int, course: float):
        """+1 or -1: the side of post `tid` (along its gate line) where its half gate's
        virtual partner goes (ALTERNATE, then HALF_EVIDENCE, then HALF_SIDE), or None (no
        half gate: "witness" found none)."""
        off = self._off_axis(moved[tid][0])
        prev = self._passed_off
        # the axis side's centre of the gate (left of the axis, m)
        centre = off + (-1 if off > 0.0 else 1) * 0.5 * self.GATE_NOMINAL
        if (self.ALTERNATE and prev is not None and abs(off) < 0.5 * self.GATE_NOMINAL
                and abs(prev) > self.ALTERNATE_MARGIN):
            if centre * prev > 0.0 and abs(centre) > self.ALTERNATE_MARGIN:
                # the axis side would centre this gate on the same side as the gate passed
                # last, the other side centres it across the axis: a slalom alternates
                return 1 if off > 0.0 else -1
            if abs(off) < self.AXIS_MARGIN:
                # on the axis either side centres the gate off it: across from the last
                return -1 if prev > 0.0 else 1
            if centre * prev < 0.0:
                return -1 if off > 0.0 else 1      # the axis side alternates
        side = self._evidence_side(moved, tid)
        if side is not None:
            return side
        if self.HALF_SIDE == "witness" or abs(off) < self.AXIS_MARGIN:
            side = self._partner_side(moved, tid, course)
            if side is not None or self.HALF_SIDE == "witness":
                return side
        # the gates of a slalom sit across the axis: a post to the left of it has its
        # partner to its right, and the other way round
        return -1 if off > 0.0 else 1

    def _virtual_post(self, anchor, side: int) -> np.ndarray:
        """Body-frame position (2,) m of a half gate's virtual post: GATE_NOMINAL from its
        anchor (body frame, m) along the gate line, to its left (side +1) or right (-1)."""
        return anchor + side * self.GATE_NOMINAL * _gate_line(self._course())

    def _last_pass_half(self) -> bool:
        """A gate was passed, and the one passed last was a half gate."""
        return bool(self._passes) and self._passes[-1][2]

    def _redo_due(self) -> bool:
        """The gate passed last was a half gate (and REDO_SPACING is on)."""
        return (self.REDO_SPACING > 0 and self._last_pass_half()
                and self._passed_at is not None)

    def _off_axis(self, m) -> float:
        """How far (m) body-frame point m lies to the left of the course axis: the line
        from the start position along the start heading, i.e. the odometry frame's x axis
        (a straight slalom, as STRAIGHT_COURSE has it)."""
        return float(self._to_odo(m)[1])

    def _to_odo(self, m) -> np.ndarray:
        """Body-frame point -> odometry frame (the start frame, by dead reckoning)."""
        return pose_compose(self._odo, (m[0], m[1], 0.0))[:2]

    def _beyond_passed(self, m) -> bool:
        """The course only goes forward: a post of a gate to come lies at least
        PASSED_MARGIN (PASSED_MARGIN_PAIR after a pair) beyond the line of the gate passed
        last (along the course heading).
        This keeps the posts of a passed gate, seen again as new tracks after a turn, from
        being taken for the next gate."""
        if self._passed_at is None:
            return True
        margin = self.PASSED_MARGIN
        if self.PASSED_MARGIN_PAIR and not self._last_pass_half():
            margin = self.PASSED_MARGIN_PAIR
        return self._along(m) > margin

    def _within_spacing(self, m) -> bool:
        """Body-frame point m is at most GATE_SPACING_MAX beyond the gate passed last
        (always, before the first gate or with the rule switched off)."""
        return (self._passed_at is None or self.GATE_SPACING_MAX <= 0
                or self._along(m) <= self.GATE_SPACING_MAX)

    def _along(self, m) -> float:
        """How far (m) body-frame point m lies beyond the line of the gate passed last,
        along the course heading (call only once a gate was passed)."""
        q = self._to_odo(m) - self._passed_at
        h = self.course_heading
        return float(q[0] * math.cos(h) + q[1] * math.sin(h))

    def _look_for_partner(self, moved, tid: int, course: float, t: float) -> None:
        m = moved[tid][0]
        gx, gy = _gate_line(course)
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

    # ------------------------------------------------------------------ output
    def estimates(self, tracker, t: float, *, acc_th: float = 0.0, acc_u=(0.0, 0.0),
                  odo=(0.0, 0.0, 0.0), stage: int = 0) -> Estimates:
        """Estimates for the Planner at time t (s). acc_th (rad), acc_u (m): odometry since
        the tracker was last propagated; odo: the dead-reckoned pose in the start frame
        (used in "card" mode); stage: the planner's current stage ("gates" mode)."""
        tracks = tracker.confirmed_tracks()
        alive = {tid for tid, _, _ in tracks}
        for tid in [i for i in self.slot_of if i not in alive]:
            self._free(tid, t)
        c, s = math.cos(acc_th), math.sin(acc_th)
        u = np.asarray(acc_u, float)
        moved = {tid: (np.array([c * m[0] + s * m[1] + u[0], -s * m[0] + c * m[1] + u[1]]), P)
                 for tid, m, P in tracks}
        if self.mode == "free":
            self._bind_free(tracks, t)
        elif self.mode == "gates":
            self._odo = tuple(float(v) for v in odo)
            self._bind_gates(moved, t, stage, tracker)
        else:
            self._bind_card(tracks, t, odo)
        mean = np.zeros((self.B, 2))
        known = np.zeros(self.B, bool)
        last = np.full(self.B, -np.inf)
        missed = np.zeros(self.B, int)
        for tid, m, _ in tracks:
            slot = self.slot_of.get(tid)
            if slot is None:
                continue
            mean[slot] = moved[tid][0]
            known[slot] = True
            tr = tracker.track(tid)
            last[slot] = tr.last_seen
            missed[slot] = tr.since_hit
        if self.mode == "gates" and self.virtual is not None:
            slot, anchor, side = self.virtual
            k = self.slot_of.get(anchor)
            if k is not None and known[k]:
                mean[slot] = self._virtual_post(mean[k], side)
                known[slot] = True
                last[slot] = last[k]
                missed[slot] = missed[k]
        obstacles = None
        if self.mode == "gates":
            obstacles = np.array([m for m, _ in moved.values()], float).reshape(-1, 2)
        return Estimates(mean, known, last, missed=missed, obstacles=obstacles,
                         redo=self.mode == "gates" and self.redo,
                         axis_offset=self._odo[1] if self.mode == "gates" else None,
                         course=self._course() if self.mode == "gates" else None,
                         look=self.look if self.mode == "gates" else None)

    def _course(self) -> float:
        """The course direction in the body frame now (rad), by odometry: the start heading
        (STRAIGHT_COURSE), else the heading the robot had when the current stage began."""
        return wrap_angle_float(self.course_heading - self._odo[2])


__all__ = ["TrackerEstimates"]
