"""From anonymous tracks to the Planner's per-beacon `Estimates`.

The planner (`onboard.planning`) indexes beacons by id (0..B-1, the course card's numbering). With
identities off the tracker's confirmed tracks carry their own ids, so a stateful mapping,
`TrackerEstimates`, binds tracks to beacon slots. This module owns the mapping's front:
the choice of mode (`for_scenario`), the per-call flow (`estimates`: free the slots of
dead tracks, move the means by the odometry since the tracker was propagated, bind,
fill the table) and the frames it records (`frame`). The modes live in their own modules:

- `heap` (order is free): "free" mode (`slots.py`). Any confirmed track is a target. Each
  new confirmed track gets a free slot -- never-used slots first, then the one freed
  longest ago -- and keeps it for its whole life; a deleted track frees its slot. More
  confirmed tracks than slots: the extra (youngest) ones are not shown.
- `snake` (gates in a given order, every post lit): "gates" mode (`gates.py`, with the
  half gates in `half_gates.py` and the course frame in `course.py`). The robot knows
  how many gates the course has and the competition's gate geometry (a gate is two posts
  GATE_WIDTH apart; posts of different gates are farther apart than that), not where the
  posts are. The current stage's two slots are bound to the pair of confirmed tracks
  ahead that looks most like the next gate, or to one well-known post and a virtual
  partner on the side where its poorly known partner can be (a "half gate"). Status: see
  README, "The closed loop" (docs/layouts-anonymous/); most of what still fails is the
  tracker's mixing of posts nearly on one line of sight.
- "card" mode (`slots.py`; not used by the autopilot: our scenarios' card positions ARE the
  true ones): tracks are matched to the course card by geometry. The card gives nominal
  world positions of the beacons (`card_world`, m) and their uncertainty `card_sigma`
  (m); with the robot's odometry pose (start pose composed with dead reckoning) they are
  moved into the body frame and matched to the confirmed tracks with
  `linear_sum_assignment` on the squared Mahalanobis distance under P_track +
  card_sigma^2 I, gated at chi^2_2(0.99) = 9.21. A binding, once made, is kept while the
  track lives and stays inside a looser gate (`keep_gate`), so it does not flip-flop with
  estimate jitter.

`estimates(...)` returns Estimates(mean (B, 2), known (B,), last_seen (B,), missed (B,):
frames given to the tracker since the track's last bearing), with the means
moved by the odometry accumulated since the tracker was last propagated (as the filter bank does
for its per-beacon filters). Positions m, body frame O'X'Y' (X' forward, Y' left).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.names import TASKS
from beaconbot.onboard.belief import Estimates
from beaconbot.onboard.tracking.course import CHI2_2_99, GATE_WIDTH, PAIR_SIGMA
from beaconbot.onboard.tracking.gates import GateBinding
from beaconbot.onboard.tracking.half_gates import EVIDENCE_WIDTHS, partner_evidence


class TrackerEstimates(GateBinding):
    """Stateful track -> beacon-slot mapping for the Planner.

    n_beacons: B (the card's number of beacons). mode: "free" (heap), "gates" (snake) or
    "card". card_world (B, 2) m and start (x, y, heading) are needed in "card" mode;
    stages (the slots of each gate, in order), camera_d (m), fov_half (rad) and p_detect
    in "gates" mode. The slot table and the free and card rules: `slots.SlotBinding`;
    the gates rules and their constants (experiment switches, set on an instance):
    `gates.GateBinding`, `half_gates.HalfGates`, `course.CourseFrame`.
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
        super().__init__(n_beacons, card_world=card_world, start=start,
                         card_sigma=card_sigma, gate=gate, keep_gate=keep_gate)
        self.mode = mode
        self._init_gates(stages, camera_d=camera_d, fov_half=fov_half, p_detect=p_detect)

    @classmethod
    def for_scenario(cls, scenario, *, card_sigma: float = 0.3, camera_d: float = 0.0,
                     fov_half: float | None = None,
                     p_detect: float = 0.9) -> "TrackerEstimates":
        """The task's binding (`config.names.TaskEntry.binding`): "free" slots (heap),
        "gates" (the snake: pairs of tracks ahead, gate by gate), else "card" (matched to
        the scenario's nominal beacon positions and start pose). p_detect: the camera's
        probability of detection, in (0, 1) (the autopilot passes its tracker's), for the
        half gates' bearing evidence."""
        B = len(scenario.beacons)
        mode = TASKS[scenario.task].binding
        if mode == "free":
            return cls(B, mode="free")
        if mode == "gates":
            return cls(B, mode="gates", stages=[s.beacons for s in scenario.stages],
                       camera_d=camera_d,
                       fov_half=(math.radians(0.5 * scenario.camera.fov_deg)
                                 if fov_half is None else fov_half),
                       p_detect=p_detect)
        card = np.array([b.pos for b in scenario.beacons], float).reshape(B, 2)
        return cls(B, mode="card", card_world=card, start=scenario.robot.start,
                   card_sigma=card_sigma)

    def frame(self, odo, bearings) -> None:
        """Record one camera frame ("gates" mode): the odometry pose (x, y, heading) when
        the tracker took it and its anonymous bearings (rad), for `_evidence_side`."""
        if self.mode == "gates":
            self._record_frame(odo, bearings)

    # ------------------------------------------------------------------ output
    def estimates(self, tracker, t: float, *, acc_th: float = 0.0, acc_u=(0.0, 0.0),
                  odo=(0.0, 0.0, 0.0), stage: int = 0) -> Estimates:
        """Estimates for the Planner at time t (s). acc_th (rad), acc_u (m): odometry since
        the tracker was last propagated; odo: the dead-reckoned pose in the start frame
        (used in "card" and "gates" modes); stage: the planner's current stage ("gates"
        mode)."""
        tracks = tracker.confirmed_tracks()
        alive = {tid for tid, _, _ in tracks}
        for tid in [i for i in self.slot_of if i not in alive]:
            self._free(tid, t)
        moved = self._moved(tracks, acc_th, acc_u)
        if self.mode == "free":
            self._bind_free(tracks, t)
        elif self.mode == "gates":
            self._odo = tuple(float(v) for v in odo)
            self._bind_gates(moved, t, stage, tracker)
        else:
            self._bind_card(tracks, t, odo)
        mean, known, last, missed = self._table(tracks, moved, tracker)
        if self.mode != "gates":
            return Estimates(mean, known, last, missed=missed, obstacles=None, redo=False,
                             axis_offset=None, course=None, look=None)
        self._show_virtual(mean, known, last, missed)
        obstacles = np.array([m for m, _ in moved.values()], float).reshape(-1, 2)
        return Estimates(mean, known, last, missed=missed, obstacles=obstacles,
                         redo=self.redo, axis_offset=self._odo[1], course=self._course(),
                         look=self.look)

    @staticmethod
    def _moved(tracks, acc_th: float, acc_u) -> dict:
        """track id -> (mean (2,) m, cov) of the confirmed `tracks`, the means moved by the
        odometry s <- R(-acc_th) s + acc_u since the tracker was last propagated."""
        c, s = math.cos(acc_th), math.sin(acc_th)
        u = np.asarray(acc_u, float)
        return {tid: (np.array([c * m[0] + s * m[1] + u[0], -s * m[0] + c * m[1] + u[1]]), P)
                for tid, m, P in tracks}

    def _table(self, tracks, moved: dict, tracker):
        """(mean (B, 2) m, known (B,), last_seen (B,) s, missed (B,) frames) of the bound
        slots."""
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
        return mean, known, last, missed


__all__ = ["TrackerEstimates", "partner_evidence", "CHI2_2_99", "GATE_WIDTH",
           "EVIDENCE_WIDTHS", "PAIR_SIGMA"]
