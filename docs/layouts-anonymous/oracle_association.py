"""Diagnostic: the anonymous snake with the tracker's association replaced by the truth.

The same binder (`tracker_estimates`, "gates" mode) and planner run on the same random
layouts, camera and seeds as `docs/layouts-anonymous/`, but each bearing is given to its
own beacon's track (a track per beacon, started at its first bearing with the tracker's
inverse-depth prior, confirmed after M bearings) and clutter is dropped. What is left of
the failures is the binder's and the planner's; the rest of the gap to this figure is the
tracker's association.

Usage: .venv/bin/python docs/layouts-anonymous/oracle_association.py [FIRST LAST]
(layouts FIRST..LAST-1, default 0 100; 2 worker processes, about 1 min on 2 cores)
"""
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

CAMERA = {"identities": False, "fov_deg": 60.0, "detection_probability": 0.9,
          "clutter_rate": 1.0}
_SRC: dict = {}     # (frame time, bearing) -> true beacon index (-1: clutter), this episode


def _patch():
    """Once per worker process: the sensor records each bearing's true source, and the
    tracker's update assigns by it."""
    from beaconbot import camera
    from beaconbot import tracker as trk
    frame0 = camera.BearingSensor.frame

    def frame(self, t, body, ids=None):
        out = frame0(self, t, body, ids)
        true = self.geometry.bearing(np.atleast_2d(np.asarray(body, float)))
        for m in out:
            src = -1
            if np.isfinite(m.bearing_true):
                k = int(np.argmin(np.abs(true - m.bearing_true)))
                src = ids[k] if ids is not None else k
            _SRC[(round(m.t, 6), float(m.bearing))] = src
        return out

    def update(self, t, bearings):
        res = trk.FrameResult(float(t))
        a = np.atleast_1d(np.asarray(bearings, float)).ravel()
        self.frames += 1
        self.t = float(t)
        label = self.__dict__.setdefault("_label", {})          # track id -> beacon
        by_src = {}
        for j, b in enumerate(a):
            s = _SRC.get((round(t, 6), float(b)), -1)
            if s >= 0:
                by_src[s] = j
        m_confirm = self.confirm[0]
        for s, j in by_src.items():
            tr = next((x for x in self.tracks if label.get(x.id) == s), None)
            if tr is None:
                tr = trk.Track(self._next_id, self._new_filter(float(a[j])), float(t), float(t))
                label[tr.id] = s
                self._next_id += 1
                self.tracks.append(tr)
                res.born.append(tr.id)
                continue
            tr.filt.update(a[j], self.sigma)
            res.assigned[tr.id] = j
            tr.last_seen, tr.since_hit = float(t), 0
            tr.hits += 1
            if not tr.confirmed and tr.hits >= m_confirm:
                tr.confirmed, tr.confirmed_at = True, float(t)
                res.confirmed.append(tr.id)
        for tr in self.tracks:
            if tr.id not in res.assigned and tr.id not in res.born:
                tr.since_hit += 1
        return res

    camera.BearingSensor.frame = frame
    trk.Tracker.update = update


def one(seed: int):
    from beaconbot import runner
    from beaconbot.studies.layouts import random_layout
    _SRC.clear()
    ref = runner.run_episode(random_layout("snake", seed, camera=CAMERA)).referee
    return seed, bool(ref.done and ref.collisions == 0)


if __name__ == "__main__":
    first, last = (int(v) for v in sys.argv[1:3]) if len(sys.argv) > 2 else (0, 100)
    with ProcessPoolExecutor(2, initializer=_patch) as ex:
        r = list(ex.map(one, range(first, last)))
    print(f"snake, association by the truth: {sum(ok for _, ok in r)} of {len(r)} succeed;",
          "failed:", [s for s, ok in r if not ok])
