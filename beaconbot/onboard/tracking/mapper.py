"""The map task's estimator: bearings -> landmarks (`landmarks.LandmarkMap`) -> the
planner's `Estimates` and, at the end, the map.

The same back end serves both cameras; only the association differs:

- with identities, a bearing's beacon is its landmark (the filter bank still runs beside
  it, for the record's estimate rows);
- without (anonymous lamps, missed detections, clutter), the multi-beacon tracker
  (`tracker.Tracker`) associates each frame's bearings; every track, from its first
  bearing, feeds a landmark of its own. A tentative track that is pruned takes its
  landmark with it (clutter, most often); a confirmed track that is deleted leaves its
  landmark in the map (the lamp is still there, unseen); a landmark the frames refute
  (`LandmarkMap.check`: predicted in view, not seen) is removed, and its track, while it
  lives, starts a fresh one from its next bearing; so is a landmark not yet certain whose
  fit leaves out its latest bearings (`LandmarkMap.drop_stale`: the lamp its track
  follows is elsewhere; a certain one stays, and its track feeds a fresh landmark). Landmarks the back end merges (one lamp, two tracks) keep the older
  landmark; of two live tracks the younger is dropped from the tracker, and a live track
  of the folded landmark now feeds the kept one.

Each frame is recorded with the odometry pose it was taken from (the capture time's, with
camera latency); the landmarks are fitted in the odometry frame by the batch estimator
over all their bearings. The planner sees every confirmed landmark in the body frame now
(mean, covariance, and whether it is certain); the map (`world_map`) holds the certain
ones, in the world frame (the start pose composed with the odometry frame), their
covariances with the odometry's drift.

With anonymous bearings the builder also holds a vantage point (`Estimates.vantage`): the
place inside the map farthest from the robot's trail, for the planner's look-arounds
before it calls the map done (a ghost is refuted, a lamp lost from one place is found,
from another). What the map holds when the planner has surveyed it (it would have been
done) is kept: what follows may add lamps found apart from it and take away landmarks
refuted beside another (`_final`), never lose a lamp's only landmark -- the map had
lost good landmarks in the extra time (arenas 0-19: measured in docs/estimation.md).
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.onboard.belief import Estimates


def _nearest(points, ref) -> np.ndarray:
    """m: each point's (N, 2) distance to the nearest of ref (K >= 1, 2)."""
    d = np.asarray(points, float)[:, None] - np.asarray(ref, float)[None]
    return np.min(np.hypot(d[..., 0], d[..., 1]), axis=1)


class MapBuilder:
    """landmarks: the `LandmarkMap`; tracker: the anonymous-bearings tracker (None: the
    camera gives identities); bank: the filter bank run beside it for the record (with
    identities), or None."""

    #: m: the candidate vantage points' grid spacing, their least distance from every
    #: landmark, the least distance of the one chosen from the robot's trail, the
    #: distance within which it is reached; the trail's spacing
    VANTAGE_GRID, VANTAGE_CLEAR, VANTAGE_NEW, VANTAGE_REACHED = 0.4, 0.7, 1.0, 0.3
    TRAIL_STEP = 0.2

    def __init__(self, landmarks, *, tracker=None, bank=None):
        self.lm, self.tracker, self.bank = landmarks, tracker, bank
        self.trail: list = []           # odometry positions (m) the robot has been at
        self.survey: dict | None = None  # id -> landmark: what the survey holds
        self.vantage, self.vantage_no = None, 0     # odometry frame (m), its number
        self.key_of: dict = {}          # ("id", beacon) or ("track", track id) -> landmark id
        # what active sensing would drive on: nothing (the map drives on its own planner)
        self.drive, self.known, self.means = [], np.zeros(0, bool), np.zeros((0, 2))
        self._view = []

    # ------------------------------------------------------------------ one control step
    def update(self, obs, odo) -> list:
        """Bearings of this step (with identities: through the bank too) into the landmarks;
        returns the bank's estimate rows (none without identities)."""
        if self.tracker is None:
            rows = self.bank.update(obs, odo) if self.bank is not None else []
            self._identified(obs, odo)
        else:
            rows = []
            self._tracked(obs, odo)
        if obs.bearings or obs.frames:
            self.lm.fit()
            if self.tracker is not None:     # with identities a beacon is one landmark
                for lm in self.lm.drop_stale()[1]:
                    self.key_of[lm.key] = lm.id      # the track feeds the fresh landmark
                self._merge()
        return rows

    def _identified(self, obs, odo) -> None:
        by_t: dict[float, list] = {}
        for m in obs.bearings:
            if m.beacon >= 0:
                by_t.setdefault(m.t, []).append(m)
        for tf in sorted(by_t):
            pose = odo.pose_at(tf)
            self.lm.frame(pose)
            for m in by_t[tf]:
                key = ("id", m.beacon)
                lid = self.key_of.get(key)
                if lid is None or lid not in self.lm.items:
                    lm = self.lm.new(key, pose, m.bearing, tf)
                    lm.confirmed = True
                    self.key_of[key] = lm.id
                else:
                    self.lm.observe(self.lm.items[lid], pose, m.bearing, tf)

    def _tracked(self, obs, odo) -> None:
        if not (obs.bearings or obs.frames):
            return
        Phi, u = odo.pending()
        self.tracker.predict_transition(Phi, u)
        by_t: dict[float, list] = {}
        for m in obs.bearings:
            by_t.setdefault(m.t, []).append(m.bearing)
        for tf in sorted(by_t) or [obs.t]:
            bearings = by_t.get(tf, [])
            res = self.tracker.update(tf, bearings)
            pose = odo.pose_at(tf)
            self.lm.frame(pose)
            self.lm.check(pose, bearings)
            for tid, j in res.born_from.items():
                self.key_of[("track", tid)] = self.lm.new(("track", tid), pose, bearings[j], tf).id
            for tid, j in res.assigned.items():
                key = ("track", tid)
                lid = self.key_of.get(key)
                if lid is not None and lid in self.lm.items:
                    self.lm.observe(self.lm.items[lid], pose, bearings[j], tf)
                elif lid is not None:        # its landmark was refuted: start afresh
                    lm = self.lm.new(key, pose, bearings[j], tf)
                    tr = self.tracker.track(tid)
                    lm.confirmed = tr is not None and tr.confirmed
                    self.key_of[key] = lm.id
            for tid in res.confirmed:
                lid = self.key_of.get(("track", tid))
                if lid in self.lm.items:
                    self.lm.items[lid].confirmed = True
            for tid in res.deleted:
                lid = self.key_of.pop(("track", tid), None)
                if lid in self.lm.items and not self.lm.items[lid].confirmed:
                    self.lm.remove(lid)
            self._follow(pose)
        odo.take()

    def _follow(self, pose) -> None:
        """The trail grows by the frame's odometry position (TRAIL_STEP apart); a vantage
        within VANTAGE_REACHED is reached (the next one gets the next number)."""
        p = (float(pose[0]), float(pose[1]))
        if not self.trail or math.dist(p, self.trail[-1]) >= self.TRAIL_STEP:
            self.trail.append(p)
        if self.vantage is not None and math.dist(p, self.vantage) < self.VANTAGE_REACHED:
            self.vantage, self.vantage_no = None, self.vantage_no + 1

    def _choose_vantage(self) -> None:
        """Of a grid (VANTAGE_GRID apart) over the certain landmarks' bounding box, the
        points VANTAGE_CLEAR from every landmark, the one farthest from the trail, if that
        is VANTAGE_NEW or more (odometry frame)."""
        pos = np.array([lm.pos for lm in self.lm.items.values() if lm.certain]).reshape(-1, 2)
        if len(pos) < 2 or not self.trail:
            return
        lo, hi = pos.min(0), pos.max(0)
        g = self.VANTAGE_GRID
        xs, ys = np.arange(lo[0], hi[0] + g, g), np.arange(lo[1], hi[1] + g, g)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        every = [lm.pos for lm in self.lm.items.values() if lm.pos is not None]
        grid = grid[_nearest(grid, every) >= self.VANTAGE_CLEAR]
        if not len(grid):
            return
        score = _nearest(grid, self.trail)
        i = int(np.argmax(score))
        if score[i] >= self.VANTAGE_NEW:
            self.vantage = (float(grid[i, 0]), float(grid[i, 1]))

    def _merge(self) -> None:
        """Merged landmarks: the folded one's key (its track) now feeds the kept one; of two
        live tracks on one lamp the younger is dropped."""
        for kept, folded in self.lm.merge():
            if self.survey is not None and self.survey.pop(folded, None) is not None:
                self.survey[kept] = self.lm.items[kept]
            keys_f = [k for k, v in self.key_of.items() if v == folded]
            keys_k = [k for k, v in self.key_of.items() if v == kept]
            for k in keys_f:
                if keys_k and self.tracker is not None and k[0] == "track":
                    self.tracker.drop(k[1])
                    del self.key_of[k]
                else:
                    self.key_of[k] = kept

    # ------------------------------------------------------------------ for the planner
    def estimates(self, t: float, odo, planner, fresh: bool) -> Estimates:
        """Every confirmed landmark in the body frame now: mean (M, 2) m, cov (M, 2, 2),
        certain (M,), last_seen (M,) s; M may change from call to call."""
        if fresh or not self._view:
            self._view = [lm for lm in sorted(self.lm.items.values(), key=lambda x: x.id)
                          if lm.confirmed and lm.pos is not None]
        x, y, th = odo.pose
        c, s = math.cos(th), math.sin(th)
        Rt = np.array([[c, s], [-s, c]])
        M = len(self._view)
        if not M:
            z = np.zeros((0, 2))
            return Estimates(z, np.zeros(0, bool), np.zeros(0), missed=np.zeros(0, int),
                             cov=np.zeros((0, 2, 2)), certain=np.zeros(0, bool))
        pos = np.array([lm.pos for lm in self._view])
        cov = np.array([lm.cov for lm in self._view])
        mean = (pos - [x, y]) @ Rt.T
        if self.tracker is not None and fresh and self.vantage is None:
            self._choose_vantage()
        vantage = None if self.vantage is None else Rt @ (np.array(self.vantage) - [x, y])
        return Estimates(mean, np.ones(M, bool), np.array([lm.last_seen for lm in self._view]),
                         missed=np.zeros(M, int), cov=Rt @ cov @ Rt.T,
                         certain=np.array([lm.certain for lm in self._view]),
                         ids=np.array([lm.id for lm in self._view]), vantage=vantage,
                         vantage_no=self.vantage_no)

    def after_plan(self, planner, est) -> None:
        """Nothing to forget: landmarks stay for the whole run. Once the planner has
        surveyed the map (it would have called it done), its certain landmarks are the
        survey (`world_map`)."""
        if self.survey is None and self.tracker is not None and getattr(planner, "surveyed",
                                                                         False):
            self.survey = {lm.id: lm for lm in self.lm.certain()}

    # ------------------------------------------------------------------ at the end
    def report(self) -> dict:
        out = self.bank.report() if self.bank is not None else {"rejected": {},
                                                                 "reacquired": []}
        return out

    #: m: a landmark made certain after the survey this near a surveyed one is not added
    NEW_GAP = 0.5

    #: m: two landmarks of an anonymous map closer than this, never seen in one frame
    #: together (`LandmarkMap.two_lamps`: a lamp gives one bearing a frame), are one lamp
    #: mapped twice (the competition's lamps stand 0.6 m apart or more)
    DUP_GAP = 0.3

    def _final(self) -> list:
        """The landmarks of the map: the certain ones; after a survey, the surveyed ones
        still there, those made certain since that are NEW_GAP from every surveyed one (a
        lamp found on the way, not a second landmark of a lamp already mapped), and the
        surveyed ones refuted since (`check`) that are NEW_GAP from all of those (refuted
        beside another landmark: a ghost or duplicate of that lamp; alone: the lamp's
        landmark, off by more than the check allows, and still the only one it has).
        Anonymous: one landmark a lamp (`_one_each`)."""
        if self.survey is None:
            return self._one_each(self.lm.certain())
        alive = [lm for lm in self.survey.values() if lm.id in self.lm.items]
        gone = [lm for lm in self.survey.values() if lm.id not in self.lm.items]

        def apart(lm, others) -> bool:
            return not others or _nearest([lm.pos], [o.pos for o in others])[0] >= self.NEW_GAP
        new = [lm for lm in self.lm.certain() if lm.id not in self.survey
               and apart(lm, alive + gone)]
        return self._one_each(alive + new + [lm for lm in gone if apart(lm, alive + new)])

    def _one_each(self, lms: list) -> list:
        """Of the landmarks within DUP_GAP of each other and never seen together (one lamp
        that two tracks mapped before the back end could merge them: both fits too loose
        to), the best determined (smallest covariance trace) -- with anonymous bearings;
        with identities a landmark is its beacon's. Measured in docs/estimation.md."""
        if self.tracker is None:
            return lms
        keep: list = []
        for lm in sorted(lms, key=lambda x: (float(np.trace(x.cov)), x.id)):
            if all(math.hypot(*(lm.pos - k.pos)) >= self.DUP_GAP or self.lm.two_lamps(lm, k)
                   for k in keep):
                keep.append(lm)
        return keep

    def world_map(self, odo, start) -> list:
        """The certain landmarks in the world frame: rows (label, x, y, p11, p12, p22), m
        and m^2; the label is the beacon's identity where the camera gives one, else the
        landmark's number in the map (0, 1, ... by age)."""
        self.lm.fit(self.lm.items.values())
        x0, y0, h0 = start
        c, s = math.cos(h0), math.sin(h0)
        R = np.array([[c, -s], [s, c]])
        rows = []
        for k, lm in enumerate(sorted(self._final(), key=lambda x: x.id)):
            w = np.array([x0, y0]) + R @ lm.pos
            P = R @ self.lm.world_cov(lm) @ R.T
            label = lm.key[1] if lm.key is not None and lm.key[0] == "id" else k
            rows.append((int(label), float(w[0]), float(w[1]), float(P[0, 0]), float(P[0, 1]),
                         float(P[1, 1])))
        return sorted(rows)


__all__ = ["MapBuilder"]
