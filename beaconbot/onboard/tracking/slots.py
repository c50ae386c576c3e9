"""The slot table of `binding.TrackerEstimates`, and the "free" (heap) and "card" modes.

The Planner indexes beacons by slot (0..B-1, the course card's numbering); the tracker's
confirmed tracks carry their own ids. This module owns the table track id -> slot
(`slot_of`), when each slot was freed and whether it was ever used, and the two simple
ways of filling it:

- "free" (heap, order is free): each new confirmed track gets a free slot -- never-used
  slots first, then the one freed longest ago -- and keeps it for its whole life.
- "card" (not used by the autopilot: our scenarios' card positions ARE the true ones): the
  card's nominal world positions (`card_world`, m, uncertainty `card_sigma` m) are moved
  into the body frame by the odometry pose (start pose composed with dead reckoning) and
  matched to the confirmed tracks with `linear_sum_assignment` on the squared Mahalanobis
  distance under P_track + card_sigma^2 I, gated at `gate`; a binding, once made, is kept
  while the track lives and stays inside the looser `keep_gate`, so it does not flip-flop
  with estimate jitter.

Positions m, body frame O'X'Y' (X' forward, Y' left); poses (x, y, heading) in the start
frame; times s.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from beaconbot.geometry import pose_compose


class SlotBinding:
    """The track -> slot table and the "free" and "card" binding rules.

    n_beacons: B; card_world (B, 2) m or None; start (x, y, heading): the start pose;
    card_sigma (m), gate, keep_gate: the card matching (squared Mahalanobis distances).
    """

    def __init__(self, n_beacons: int, *, card_world, start, card_sigma: float, gate: float,
                 keep_gate: float):
        self.B = int(n_beacons)
        self.card = None if card_world is None else np.asarray(card_world, float).reshape(-1, 2)
        self.start = tuple(float(v) for v in start)
        self.card_sigma = float(card_sigma)
        self.gate = float(gate)
        self.keep_gate = float(keep_gate)
        self.slot_of: dict[int, int] = {}            # track id -> slot
        self._freed_at = np.full(self.B, -np.inf)    # when each slot was last freed
        self._used = np.zeros(self.B, bool)

    def _free(self, tid: int, t: float) -> None:
        """Unbind track `tid` at t (s); its slot is free from then on."""
        s = self.slot_of.pop(tid)
        self._freed_at[s] = t

    def _bind(self, tid: int, slot: int) -> None:
        """Bind track `tid` to `slot` (moving it from any slot it had)."""
        if self.slot_of.get(tid) != slot:
            self.slot_of.pop(tid, None)
            self.slot_of[tid] = slot
            self._used[slot] = True

    def _bind_free(self, tracks, t: float) -> None:
        """"free" mode: every unbound confirmed track (oldest first) takes the free slot
        never used, else freed longest ago; with no slot free the youngest go unshown."""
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
        """"card" mode: keep the bindings inside `keep_gate`, then match the unbound tracks
        to the free slots' card positions (body frame at odometry pose `odo`)."""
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


__all__ = ["SlotBinding"]
