"""From anonymous tracks to the Planner's per-beacon `Estimates` (issue 7, item 4).

The Planner (tasks.py) indexes beacons by id (0..B-1, the course card's numbering). With
identities off the tracker's confirmed tracks carry their own ids, so a stateful mapping
binds tracks to beacon slots:

- `heap` (order is free): any confirmed track is a target. Each new confirmed track gets
  a free slot -- never-used slots first, then the one freed longest ago -- and keeps it for
  its whole life; a deleted track frees its slot. More confirmed tracks than slots: the
  extra (youngest) ones are not shown.
- `snake`/`gates`/... (beacons in a given order): tracks are matched to the course card by
  geometry. The card gives nominal world positions of the beacons (`card_world`, m) and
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

import numpy as np
from scipy.optimize import linear_sum_assignment

from beaconbot.tasks import Estimates

CHI2_2_99 = 9.21


def pose_compose(start, odo) -> np.ndarray:
    """World pose (x, y, heading) of the robot from its start pose and the odometry pose
    (dead reckoning in the start frame)."""
    x0, y0, h0 = start
    c, s = math.cos(h0), math.sin(h0)
    return np.array([x0 + c * odo[0] - s * odo[1], y0 + s * odo[0] + c * odo[1], h0 + odo[2]])


class TrackerEstimates:
    """Stateful track -> beacon-slot mapping for the Planner.

    n_beacons: B (the card's number of beacons). mode: "free" (heap) or "card".
    card_world (B, 2) m and start (x, y, heading) are needed in "card" mode.
    """

    def __init__(self, n_beacons: int, *, mode: str = "free", card_world=None,
                 start=(0.0, 0.0, 0.0), card_sigma: float = 0.3, gate: float = CHI2_2_99,
                 keep_gate: float = 4 * CHI2_2_99):
        if mode not in ("free", "card"):
            raise ValueError(f"mode must be 'free' or 'card', got {mode!r}")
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

    @classmethod
    def for_scenario(cls, scenario, *, card_sigma: float = 0.3) -> "TrackerEstimates":
        """heap -> free slots; other tasks -> matched to the card (the scenario's nominal
        beacon positions and start pose)."""
        B = len(scenario.beacons)
        if scenario.task == "heap":
            return cls(B, mode="free")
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

    # ------------------------------------------------------------------ output
    def estimates(self, tracker, t: float, *, acc_th: float = 0.0, acc_u=(0.0, 0.0),
                  odo=(0.0, 0.0, 0.0)) -> Estimates:
        """Estimates for the Planner at time t (s). acc_th (rad), acc_u (m): odometry since
        the tracker was last propagated; odo: the dead-reckoned pose in the start frame
        (used in "card" mode)."""
        tracks = tracker.confirmed_tracks()
        alive = {tid for tid, _, _ in tracks}
        for tid in [i for i in self.slot_of if i not in alive]:
            self._free(tid, t)
        if self.mode == "free":
            self._bind_free(tracks, t)
        else:
            self._bind_card(tracks, t, odo)
        mean = np.zeros((self.B, 2))
        known = np.zeros(self.B, bool)
        last = np.full(self.B, -np.inf)
        missed = np.zeros(self.B, int)
        c, s = math.cos(acc_th), math.sin(acc_th)
        u = np.asarray(acc_u, float)
        for tid, m, _ in tracks:
            slot = self.slot_of.get(tid)
            if slot is None:
                continue
            mean[slot] = (c * m[0] + s * m[1] + u[0], -s * m[0] + c * m[1] + u[1])
            known[slot] = True
            tr = tracker.track(tid)
            last[slot] = tr.last_seen
            missed[slot] = tr.since_hit
        return Estimates(mean, known, last, missed=missed)


__all__ = ["TrackerEstimates", "pose_compose"]
