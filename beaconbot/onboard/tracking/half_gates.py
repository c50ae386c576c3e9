"""Half gates of "gates" mode: a well-known post and a virtual partner.

The far post of a gate is typically outside the 60 deg view by the time the near one is
located, and the bearings it gets while the robot turns to look carry no parallax, so its
range may never firm up. A half gate binds the current stage's two slots to the near post
(the anchor) and a virtual partner GATE_NOMINAL from it along the gate line, on the side
chosen by the rules here (ALTERNATE, then HALF_EVIDENCE, then HALF_SIDE: `_half_side`);
the robot drives through at half a gate's width from the known post.

This module owns those rules and their constants (with their measured effect), the
bearings' evidence for a partner (`partner_evidence`, over the frames that
`TrackerEstimates.frame` records) and the half gate's binding (`_bind_half`). Positions m,
body frame O'X'Y' (X' forward, Y' left) unless named "odometry frame"; bearings rad, left
positive, at the camera x' = -camera_d.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from beaconbot.onboard.tracking.course import (
    CHI2_2_99,
    GATE_WIDTH,
    CourseFrame,
    gate_line,
    well_known,
)

#: m: the gate widths a half gate's partner is looked for at (`partner_evidence`)
EVIDENCE_WIDTHS = np.arange(GATE_WIDTH[0], GATE_WIDTH[1] + 1e-9, 0.025)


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


class HalfGates(CourseFrame):
    """The half-gate rules of "gates" mode (a base of `gates.GateBinding`).

    State (`_init_half`): camera_d (m: camera at x' = -camera_d), fov_half (rad),
    p_detect (the camera's probability of detection), `virtual` ((slot, anchor track id,
    side) of the current half gate, or None) and the recent frames for the evidence.
    The rule constants are experiment switches: set them on an instance to try a variant.
    """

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

    def _init_half(self, camera_d: float, fov_half: float, p_detect: float) -> None:
        """No half gate yet, no frame recorded."""
        self.camera_d = float(camera_d)    # m: camera at x' = -camera_d
        self.fov_half = float(fov_half)    # rad
        self.p_detect = float(p_detect)    # the camera's probability of detection
        self.virtual = None                # (slot, anchor track id, side): a half gate
        self._frames: deque = deque(maxlen=self.EVIDENCE_FRAMES)   # (odometry pose, bearings)

    def _record_frame(self, odo, bearings) -> None:
        """Keep one camera frame for `_evidence_side`: the odometry pose (x, y, heading)
        when the tracker took it and its anonymous bearings (rad)."""
        self._frames.append((tuple(float(v) for v in odo),
                             np.asarray(bearings, float).ravel().copy()))

    def _half_gate(self, moved, near: int, course: float, tracker):
        """(anchor track id, side) of a half gate on lone post `near`, or None.

        **Half gate**: if the post is an anchor (HALF_SIGMA, HALF_FRESH, HALF_MIN_HITS),
        the stage's slots are the post and a virtual partner GATE_NOMINAL from it along
        the gate line (square to the course) on the side that centres the gate across
        the axis from the gate passed last (ALTERNATE), else on the side where the
        recent bearings put the partner (HALF_EVIDENCE, `partner_evidence`), else on
        the side of the course axis (`_half_side`: HALF_SIDE "axis"; within
        AXIS_MARGIN of the axis, or with "witness", the side where some track can be
        its partner, `_partner_side`, and with "witness" no half gate if there is
        none): the robot drives through at half a gate's width from
        the known post. The real pair takes over as soon as the partner is well known;
        a half gate within LOCK_RANGE is final like a pair."""
        tr = tracker.track(near)
        if (self.HALF_GATES and well_known(moved[near][1], self.HALF_SIGMA)
                and tr.since_hit <= self.HALF_FRESH and tr.hits >= self.HALF_MIN_HITS):
            side = self._half_side(moved, near, course)
            return None if side is None else (near, side)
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
            rank = 0 if well_known(P) else 1
            A = np.linalg.inv(P + P0 + self.HALF_SLACK ** 2 * np.eye(2))
            for dth in (-0.35, 0.0, 0.35):
                g = gate_line(course + dth)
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

    def _evidence_side(self, moved, tid: int):
        """+1 or -1: the side of post `tid` where the recent bearings put its partner
        (`partner_evidence` over the last EVIDENCE_FRAMES frames, gate widths EVIDENCE_WIDTHS,
        the gate line square to the course), if one side's evidence is decisive
        (EVIDENCE_LLR); else None."""
        if not self.HALF_EVIDENCE or not self._frames:
            return None
        ev = partner_evidence(self._frames, self._to_odo(moved[tid][0]),
                              gate_line(self.course_heading), camera_d=self.camera_d,
                              half_fov=self.fov_half, tol=self.EVIDENCE_TOL,
                              p_detect=self.p_detect, p_other=self.EVIDENCE_P_OTHER,
                              widths=EVIDENCE_WIDTHS)
        best = max(ev, key=lambda k: ev[k][0])
        if ev[best][0] >= self.EVIDENCE_LLR and ev[best][0] - ev[-best][0] >= self.EVIDENCE_LLR:
            return best
        return None

    def _virtual_post(self, anchor, side: int) -> np.ndarray:
        """Body-frame position (2,) m of a half gate's virtual post: GATE_NOMINAL from its
        anchor (body frame, m) along the gate line, to its left (side +1) or right (-1)."""
        return anchor + side * self.GATE_NOMINAL * gate_line(self._course())

    def _show_virtual(self, mean, known, last, missed) -> None:
        """Fill the current half gate's virtual slot in the Planner's table (in place):
        its post GATE_NOMINAL from the anchor's mean, seen when the anchor was."""
        if self.virtual is None:
            return
        slot, anchor, side = self.virtual
        k = self.slot_of.get(anchor)
        if k is not None and known[k]:
            mean[slot] = self._virtual_post(mean[k], side)
            known[slot] = True
            last[slot] = last[k]
            missed[slot] = missed[k]

    def _bind_half(self, half, a: int, b: int) -> None:
        """Bind half gate `half` = (anchor, side) to the stage's slots a and b: slot a takes
        the post on the right, so the anchor is on the right when its partner is on its
        left (side +1); the virtual partner takes the other slot."""
        near, side = half
        sa, sb = (a, b) if side > 0 else (b, a)
        self._bind(near, sa)
        self.virtual = (sb, near, side)


__all__ = ["EVIDENCE_WIDTHS", "partner_evidence", "HalfGates"]
