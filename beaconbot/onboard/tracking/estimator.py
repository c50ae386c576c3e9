"""The estimator for anonymous bearings: the multi-beacon tracker and the binding of its
tracks to the course card's beacon slots, behind the same interface as the filter bank
(`onboard.estimation.bank.FilterBank`): `update`, `estimates`, `after_plan`, `report`.

Each camera frame that arrives (with bearings or not: that is how misses are counted) the
tracker is propagated by the pending odometry and updated frame by frame (capture
times), and the binder records the frame with the odometry pose it was taken from (the
half gates' bearing evidence). A beacon the planner believes touched (put out by the
judges) has its track dropped: a dead track close to the camera has a huge predicted
bearing spread and would otherwise keep gating and absorbing other beacons' bearings.
"""

from __future__ import annotations

import numpy as np


class TrackedBeacons:
    """tracker: `onboard.tracking.tracker.Tracker`; binder: `binding.TrackerEstimates`;
    n_beacons: B (the slots); identities: the camera gives bearings' identities, and they
    are handed to the tracker (a privileged associator's diagnostics,
    associator.TruthAssociator); normally the bearings are anonymous."""

    def __init__(self, tracker, binder, n_beacons: int, *, identities: bool = False):
        self.tracker, self.binder, self.B = tracker, binder, n_beacons
        self.identities = identities
        # what active sensing would drive on: no identified beacon, ever
        self.drive = [None] * n_beacons
        self.known = np.zeros(n_beacons, bool)
        self.means = np.zeros((n_beacons, 2))

    def update(self, obs, odo) -> list:
        if not (obs.bearings or obs.frames):
            return []
        Phi, u = odo.pending()
        self.tracker.predict_transition(Phi, u)
        by_t: dict[float, list] = {}
        ids_t: dict[float, list] = {}
        for m in obs.bearings:
            by_t.setdefault(m.t, []).append(m.bearing)
            ids_t.setdefault(m.t, []).append(m.beacon)
        for tf in sorted(by_t) or [obs.t]:
            self.tracker.update(tf, by_t.get(tf, []),
                                ids_t.get(tf, []) if self.identities else None)
            # the same frame, with the pose it was taken from, for the bearings' evidence
            # on a half gate's side (TrackerEstimates.HALF_EVIDENCE)
            self.binder.frame(odo.pose, by_t.get(tf, []))
        odo.take()
        return []

    def estimates(self, t: float, odo, planner, fresh: bool):
        return self.binder.estimates(self.tracker, t, acc_th=odo.acc_th,
                                     acc_u=np.array([odo.au0, odo.au1]),
                                     odo=np.array(odo.pose), stage=planner.stage)

    def after_plan(self, planner, est) -> None:
        """Drop the tracks of beacons believed touched since their last bearing."""
        if not planner.touched:
            return
        for tid, slot in list(self.binder.slot_of.items()):
            if slot in planner.touched and planner.touched_at.get(slot, -1.0) >= \
                    est.last_seen[slot]:
                self.tracker.drop(tid)

    def report(self) -> dict:
        return {"rejected": {}, "reacquired": []}

    def world_map(self, odo, start) -> list:
        return []


__all__ = ["TrackedBeacons"]
