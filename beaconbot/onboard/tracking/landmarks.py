"""The map's back end: landmarks in the odometry frame, each fitted by the batch estimator
over all of its bearings, merged when two are one, and certain or not.

A landmark is what the robot believes is one beacon. It keeps every bearing given to it
(by the camera's identity, or by the tracker's association) with the odometry pose of
the frame it was taken in, and is fitted by `estimation.mle.MLEBatch` in its anchor frame
(the body frame of its first bearing; a weak inverse-depth prior along that bearing)
over all of them at once -- the full smoother of a static point, relinearised at every
fit; its covariance the inverse Fisher information, linearised (the map's prior is the
first bearing's, not a measurement of the truth: no bias correction). The fit is robust: bearings more than OUTLIER sigma off the fit (another beacon's,
given to the wrong track; clutter) are left out and it is solved again.

Merging (a duplicate: one lamp that two tracks followed, e.g. before and after it was out
of view): two landmarks whose fits are both well determined (major standard deviation
below MERGE_SD), agree (squared Mahalanobis distance under the sum of their covariances
below MERGE_GATE) and took bearings in the same frame at most a few times (one lamp gives
one bearing a frame: two bearings at once are two lamps, but for clutter taken by a
coasting track; SHARED) are one landmark if the fit of their bearings
together is consistent; the younger is folded into the older. A landmark not yet certain whose
bearings all fit a certain landmark's position is that lamp seen again (a new track after
it was out of view): it is folded in as soon as it has ABSORB_MIN bearings.

Negative information (`check`, every frame with anonymous bearings): a well-determined
landmark predicted in view and not hidden behind a nearer one (within that lamp's disc,
in bearing, plus OCCLUDED) is a hit if a bearing lies near its prediction, a miss if none
does; REFUTE_MISSES misses among its last CHECK_WINDOW checks remove it. A lamp is
missed at 1 - P_D of frames; a ghost (a track that took bearings of two lamps, fitted
consistently where their rays cross) is missed from every place but those it was fitted
from.

A landmark whose robust fit leaves out its latest STALE bearings no longer explains the
lamp its track follows (`drop_stale`, with anonymous bearings): one not yet certain is
removed, as a refuted one; a certain one keeps its place and the stale bearings and its
track move to a fresh landmark.

Certain (what the map holds): at least MIN_BEARINGS bearings used, seen over at least
MIN_PARALLAX of parallax (the angle the cameras that saw it subtend at it: from one place
a bearing carries no range), a consistent fit (its chi^2 within the 0.999 quantile) and a
position known to CERTAIN_SD (sqrt of the covariance's trace).

The map's covariance adds the odometry's drift (`OdometryDrift`): the pose error of the
frame of the landmark's middle bearing, moved onto the landmark by the rigid-motion
Jacobian [I, J (w - t)] (its bearings all ride on that pose error).

Frames: odometry (start) frame, m, rad; poses (x, y, heading) are dead-reckoned.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.stats import chi2

from beaconbot.config.arena import BEACON_RADIUS
from beaconbot.geometry import CameraGeometry, world_to_body, wrap_angle
from beaconbot.onboard.estimation.mle import MLEBatch


@functools.lru_cache(maxsize=None)
def chi2_quantile(q: float, dof: int) -> float:
    """The chi^2(dof) quantile q (scipy's, remembered: the map asks for the same few every
    frame, and each of scipy's answers costs tens of microseconds)."""
    return float(chi2.ppf(q, dof))


def _rot(phi):
    """R(phi) (..., 2, 2): rotation by phi (counter-clockwise)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


class OdometryDrift:
    """Dead reckoning's pose covariance along the path (the robot's error model of its
    own odometry): each wheel's rolled distance ds has an error of variance
    encoder^2 |ds| + (radius ds)^2 (encoder quantisation and slip per metre rolled, and a
    relative wheel-radius error), propagated through the arc of each frame interval.
    encoder (m / sqrt(m)), radius (relative), track (m): the distance between the wheels."""

    def __init__(self, track: float, *, encoder: float = 0.003, radius: float = 0.002):
        self.l, self.k, self.eps = float(track), float(encoder), float(radius)
        self.cov = [np.zeros((3, 3))]
        self._last = None

    def step(self, pose) -> None:
        """The pose (x, y, heading) of the next frame."""
        pose = np.asarray(pose, float)
        if self._last is None:
            self._last = pose
            return
        x0, y0, h0 = self._last
        dth = float(pose[2] - h0)
        ds = math.hypot(pose[0] - x0, pose[1] - y0)
        fwd = math.cos(h0 + 0.5 * dth) * (pose[0] - x0) + math.sin(h0 + 0.5 * dth) * (pose[1] - y0)
        ds = math.copysign(ds, fwd)
        dl, dr = ds - 0.5 * dth * self.l, ds + 0.5 * dth * self.l
        c, s = math.cos(h0 + 0.5 * dth), math.sin(h0 + 0.5 * dth)
        F = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
        G = np.array([[0.5 * c + ds * s / (2 * self.l), 0.5 * c - ds * s / (2 * self.l)],
                      [0.5 * s - ds * c / (2 * self.l), 0.5 * s + ds * c / (2 * self.l)],
                      [-1.0 / self.l, 1.0 / self.l]])
        W = np.diag([self.k ** 2 * abs(dl) + (self.eps * dl) ** 2,
                     self.k ** 2 * abs(dr) + (self.eps * dr) ** 2])
        self.cov.append(F @ self.cov[-1] @ F.T + G @ W @ G.T)
        self._last = pose

    def at(self, frame: int) -> np.ndarray:
        return self.cov[min(max(frame, 0), len(self.cov) - 1)]


class Landmark:
    """One believed beacon: its bearings (rad) with their frames' poses and numbers, the
    track that feeds it (None: none now), and its fit (odometry frame)."""

    def __init__(self, lid: int, key, pose, alpha: float, frame: int, born: float):
        self.id, self.key, self.born = lid, key, born
        self.anchor = np.asarray(pose, float)
        self.poses = np.zeros((16, 3))
        self.alpha = np.zeros(16)
        self.frames = np.zeros(16, int)
        self.n = 0
        self.first_alpha = float(alpha)
        self.add(pose, alpha, frame)
        self.q = None                      # the fit's inverse-depth state (warm start)
        self.pos = self.cov = None
        self.used = np.zeros(0, bool)
        self.chi2 = math.inf
        self.parallax = 0.0
        self.certain = False
        self.confirmed = False
        self.last_seen = born
        self.checks: list[bool] = []       # the last in-view predictions: hit or miss

    def add(self, pose, alpha: float, frame: int) -> None:
        if self.n == len(self.alpha):
            self.poses = np.concatenate([self.poses, np.zeros_like(self.poses)])
            self.alpha = np.concatenate([self.alpha, np.zeros_like(self.alpha)])
            self.frames = np.concatenate([self.frames, np.zeros_like(self.frames)])
        self.poses[self.n], self.alpha[self.n], self.frames[self.n] = pose, alpha, frame
        self.n += 1
        self.dirty = True

    def take(self, other: "Landmark") -> None:
        """Fold other's bearings into this landmark (a merge)."""
        for k in range(other.n):
            self.add(other.poses[k], other.alpha[k], int(other.frames[k]))
        self.last_seen = max(self.last_seen, other.last_seen)
        self.confirmed = self.confirmed or other.confirmed


class LandmarkMap:
    """The landmarks (see the module docstring). camera: `CameraGeometry`; sigma: bearing
    noise (rad); prior: (range m, sigma_range m, sigma_bearing rad) of a first bearing,
    as inverse depth; drift: an `OdometryDrift` or None (no drift in the covariance)."""

    OUTLIER = 3.5             # sigma: a bearing this far off its landmark's fit is left out
    POSE_SD = 0.01            # m: the odometry's relative position error over one landmark
    MIN_BEARINGS = 10
    MIN_PARALLAX = math.radians(5.0)
    CERTAIN_SD = 0.05         # m, sqrt(trace P): a certain landmark's position
    MERGE_SD = 0.15           # m: both landmarks this well determined (major sd) to merge
    MERGE_GATE = 13.82        # chi^2_2 at 0.999
    ABSORB_MIN = 3            # bearings of a new landmark before it may join a certain one
    SHARED = 0.2              # of the shorter's frames two landmarks may share and be one
    CONSISTENT = 0.999        # chi^2 quantile of a consistent fit
    CHECK_SD = 0.15           # m (major sd): landmarks this well determined are checked
    CHECK_WINDOW = 10         # a landmark's last in-view predictions ...
    REFUTE_MISSES = 6         # ... with this many misses refute it (no lamp there)
    CHECK_GATE = 3.0          # sigma of the predicted bearing: a bearing this near is a hit
    #: rad: a nearer landmark hides one this close in bearing beyond its own disc's
    #: angular radius (a lamp 0.34 m away covers 8.5 deg either side of its centre)
    OCCLUDED = math.radians(3.0)
    STALE = 4                 # the fit leaves out a landmark's latest this many: drop_stale

    def __init__(self, camera: CameraGeometry, sigma: float, prior, drift=None):
        self.camera, self.sigma, self.prior, self.drift = camera, float(sigma), prior, drift
        self.items: dict[int, Landmark] = {}
        self._next = 0
        self.frame_no = -1
        self.merged: list[tuple[int, int]] = []     # (kept, folded) landmark ids
        self.refuted: list[int] = []                # landmark ids removed by `check`

    # ------------------------------------------------------------------ recording
    def frame(self, pose) -> int:
        """A new camera frame taken at the odometry pose (x, y, heading): its number."""
        self.frame_no += 1
        if self.drift is not None:
            self.drift.step(pose)
        return self.frame_no

    def new(self, key, pose, alpha: float, t: float, frame: int | None = None) -> Landmark:
        """A landmark of one bearing alpha (rad) taken at pose, at time t (s), in this frame
        (or in `frame`, an earlier one's number)."""
        lm = Landmark(self._next, key, pose, alpha, self.frame_no if frame is None else frame, t)
        self.items[lm.id] = lm
        self._next += 1
        return lm

    def observe(self, lm: Landmark, pose, alpha: float, t: float) -> None:
        lm.add(pose, alpha, self.frame_no)
        lm.last_seen = t

    def remove(self, lid: int) -> None:
        self.items.pop(lid, None)

    def check(self, pose, bearings) -> list[int]:
        """Negative information from one frame taken at the odometry pose: every
        confirmed landmark known to CHECK_SD, predicted inside the field of view (by three
        of its predicted bearing's sigmas) and not behind a nearer landmark, scores a hit
        if a bearing of the frame (rad) lies within CHECK_GATE sigma of its prediction, a
        miss if none does. A lamp is missed at 1 - P_D of frames; a ghost (the crossing of
        two lamps' bearings, fitted as one point) is missed from every place other than
        those it was fitted from. REFUTE_MISSES misses among a landmark's last
        CHECK_WINDOW checks remove it; returns the removed ids."""
        lms = self._determined(self.CHECK_SD)
        if not lms:
            return []
        pose = tuple(float(v) for v in pose)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        body = world_to_body(np.array([lm.pos for lm in lms]), pose)
        h = self.camera.bearing(body)
        xc, yb = body[:, 0] + self.camera.offset_d, body[:, 1]     # from the camera
        r2 = xc * xc + yb * yb
        g = np.stack([(-yb * c - xc * s) / r2, (-yb * s + xc * c) / r2], -1)   # dh/dw
        P = np.array([lm.cov for lm in lms])
        sd = np.sqrt(np.einsum("mi,mij,mj->m", g, P, g) + self.sigma ** 2
                     + (self.POSE_SD / np.maximum(np.sqrt(r2), 0.1)) ** 2)
        view = (np.abs(h) + 3 * sd <= self.camera.half_fov) & (xc > 0)
        a = np.asarray(bearings, float).reshape(-1)
        gone = []
        disc = np.arcsin(np.minimum(1.0, BEACON_RADIUS / np.sqrt(r2))) + self.OCCLUDED
        for i in np.flatnonzero(view):
            hidden = (np.abs(wrap_angle(h - h[i])) < disc) & (r2 < r2[i]) & view
            if hidden.any():
                continue
            lm = lms[i]
            hit = bool(a.size and np.min(np.abs(wrap_angle(a - h[i]))) <= self.CHECK_GATE * sd[i])
            lm.checks = (lm.checks + [hit])[-self.CHECK_WINDOW:]
            if lm.checks.count(False) >= self.REFUTE_MISSES:
                gone.append(lm.id)
        return self._refute(gone)

    def _refute(self, gone: list[int]) -> list[int]:
        """Remove the landmarks `gone` (refuted: their tracks start afresh); returns them."""
        for lid in gone:
            self.remove(lid)
        self.refuted += gone
        return gone

    def drop_stale(self) -> tuple[list[int], list["Landmark"]]:
        """Landmarks (of at least MIN_BEARINGS bearings) whose robust fit left out their
        latest STALE bearings, each beyond OUTLIER sigma: the fit no longer explains the
        lamp their track follows now. One not yet certain -- its fit pulled by another
        lamp's or clutter bearings, which as the robot closes in can be decimetres away
        from the lamp -- is removed, as a refuted landmark is (the track's next bearing
        starts a fresh one). A certain one keeps its place (its many bearings from many
        places fixed it; it is the track that went astray, to another lamp or to
        clutter): the stale bearings and the track's key move to a fresh landmark (and
        `check` still refutes the certain one if no lamp is there). Returns (the removed
        ids, the fresh landmarks)."""
        gone, fresh = [], []
        for lm in list(self.items.values()):
            n = lm.n
            if n < self.MIN_BEARINGS or len(lm.used) != n:
                continue
            latest = np.argsort(lm.frames[:n], kind="stable")[-self.STALE:]
            if lm.used[latest].any():
                continue
            if lm.certain:
                if lm.key is not None:           # None: fed by no track; a merge's stale rows
                    fresh.append(self._split(lm, latest))
            else:
                gone.append(lm.id)
        return self._refute(gone), fresh

    def _split(self, lm: "Landmark", rows) -> "Landmark":
        """A fresh landmark of lm's bearings `rows` and its key; lm keeps the rest and
        no key (no track feeds it now)."""
        keep = np.ones(lm.n, bool)
        keep[rows] = False
        order = [int(k) for k in sorted(rows, key=lambda k: lm.frames[k])]
        k0 = order[0]
        out = self.new(lm.key, lm.poses[k0], lm.alpha[k0], lm.last_seen, int(lm.frames[k0]))
        for k in order[1:]:
            out.add(lm.poses[k], lm.alpha[k], int(lm.frames[k]))
        out.confirmed, out.last_seen = lm.confirmed, lm.last_seen
        m = int(keep.sum())
        lm.poses[:m], lm.alpha[:m], lm.frames[:m] = (lm.poses[:lm.n][keep], lm.alpha[:lm.n][keep],
                                                     lm.frames[:lm.n][keep])
        lm.n, lm.key, lm.dirty = m, None, True
        return out

    # ------------------------------------------------------------------ fitting
    def _arrays(self, lms):
        """Padded (M, W) bearings, masks, anchor-to-frame transforms of landmarks lms."""
        M, W = len(lms), max(lm.n for lm in lms)
        al = np.zeros((M, W))
        ok = np.zeros((M, W), bool)
        A = np.broadcast_to(np.eye(2), (M, W, 2, 2)).copy()
        c = np.zeros((M, W, 2))
        for i, lm in enumerate(lms):
            n = lm.n
            P = lm.poses[:n]
            x0, y0, h0 = lm.anchor
            A[i, :n] = _rot(h0 - P[:, 2])
            d = np.array([x0, y0]) - P[:, :2]
            c[i, :n] = np.einsum("wij,wj->wi", _rot(-P[:, 2]), d)
            al[i, :n] = lm.alpha[:n]
            ok[i, :n] = True
        return al, ok, A, c

    def _filter(self, lms) -> MLEBatch:
        rng, sr, sb = self.prior
        f = MLEBatch.inverse_depth(np.array([lm.first_alpha for lm in lms]), 1.0 / rng,
                                   max(sb, self.sigma), sr / rng ** 2, self.camera,
                                   debias=False, unscented=False)
        q0 = np.array([f.q[i] if lm.q is None else lm.q for i, lm in enumerate(lms)])
        f.q = q0
        return f

    def fit(self, lms=None) -> None:
        """Fit the landmarks (default: those with new bearings), robustly: solve over all
        their bearings, leave out those beyond OUTLIER sigma and solve again."""
        lms = [lm for lm in self.items.values() if lm.dirty] if lms is None else list(lms)
        if not lms:
            return
        f = self._filter(lms)
        al, ok, A, c = self._arrays(lms)
        sig = self._sigmas(lms, al.shape)
        f.refit(al, ok, A, c, sig)
        bad = np.abs(f.residuals()) > self.OUTLIER
        if bad.any():
            f.refit(al, ok & ~bad, A, c, sig)
        self._store(lms, f)

    def _sigmas(self, lms, shape) -> np.ndarray:
        """(M, W) rad: each bearing's noise, the camera's and the pose's: the odometry's
        position error relative to the landmark's other bearings (POSE_SD) seen from the
        bearing's range to the landmark's last fit (none yet: the prior's range), so a
        bearing taken close by does not pull the fit by a few centimetres of drift."""
        out = np.full(shape, self.sigma)
        for i, lm in enumerate(lms):
            P = lm.poses[:lm.n]
            if lm.pos is None:
                r = np.full(lm.n, self.prior[0])
            else:
                r = np.hypot(lm.pos[0] - P[:, 0], lm.pos[1] - P[:, 1])
            out[i, :lm.n] = np.hypot(self.sigma, self.POSE_SD / np.maximum(r, 0.1))
        return out

    def _store(self, lms, f: MLEBatch) -> None:
        pos, cov = f.solution()
        r = f.residuals()
        for i, lm in enumerate(lms):
            h0 = lm.anchor[2]
            R0 = _rot(h0)
            lm.q = f.q[i].copy()
            lm.pos = lm.anchor[:2] + R0 @ pos[i]
            lm.cov = R0 @ cov[i] @ R0.T
            lm.used = f.ok[i, :lm.n].copy()
            lm.chi2 = float(np.sum(r[i] ** 2))
            lm.parallax = self._parallax(lm)
            lm.certain = self._certain(lm)
            lm.dirty = False

    def _parallax(self, lm: Landmark) -> float:
        """rad: the angle the cameras of its used bearings subtend at the landmark."""
        P = lm.poses[:lm.n][lm.used]
        if len(P) < 2:
            return 0.0
        d = self.camera.offset_d
        cam = P[:, :2] - d * np.stack([np.cos(P[:, 2]), np.sin(P[:, 2])], -1)
        ang = np.arctan2(cam[:, 1] - lm.pos[1], cam[:, 0] - lm.pos[0])
        rel = wrap_angle(ang - ang[0])
        return float(rel.max() - rel.min())

    def consistent(self, lm: Landmark) -> bool:
        dof = int(np.count_nonzero(lm.used)) - 2
        return dof >= 1 and lm.chi2 <= chi2_quantile(self.CONSISTENT, dof)

    def _certain(self, lm: Landmark) -> bool:
        return bool(np.count_nonzero(lm.used) >= self.MIN_BEARINGS
                    and lm.parallax >= self.MIN_PARALLAX and self.consistent(lm)
                    and math.sqrt(max(np.trace(lm.cov), 0.0)) <= self.CERTAIN_SD)

    # ------------------------------------------------------------------ merging
    @staticmethod
    def _major_sd(cov) -> float:
        return math.sqrt(max(float(np.linalg.eigvalsh(cov)[-1]), 0.0))

    def _determined(self, sd: float) -> list[Landmark]:
        """The confirmed, fitted landmarks whose major standard deviation is within sd (m)."""
        return [lm for lm in self.items.values() if lm.confirmed and lm.pos is not None
                and self._major_sd(lm.cov) <= sd]

    def merge(self) -> list[tuple[int, int]]:
        """Fold duplicates together (see the module docstring): returns the (kept,
        folded) landmark ids of this call."""
        out = []
        ready = self._determined(self.MERGE_SD)
        ready.sort(key=lambda lm: lm.id)
        gone: set[int] = set()
        for i, a in enumerate(ready):
            for b in ready[i + 1:]:
                if a.id in gone or b.id in gone:
                    continue
                e = a.pos - b.pos
                if e @ np.linalg.solve(a.cov + b.cov, e) > self.MERGE_GATE:
                    continue
                if self.two_lamps(a, b):
                    continue
                if self._merge_pair(a, b):
                    out.append((a.id, b.id))
                    gone.add(b.id)
        out += self._absorb(gone)
        self.merged += out
        return out

    def _absorb(self, gone: set) -> list[tuple[int, int]]:
        """Re-observations of the map: a landmark not yet certain whose bearings (at least
        ABSORB_MIN) all fit a certain landmark's position (chi^2 within the CONSISTENT
        quantile, no frame shared) is that lamp seen again by a new track: folded in."""
        out = []
        certain = sorted((lm for lm in self.items.values() if lm.certain and lm.id not in gone),
                         key=lambda lm: lm.id)
        for b in sorted(self.items.values(), key=lambda lm: lm.id):
            if b.certain or b.id in gone or b.n < self.ABSORB_MIN:
                continue
            limit = chi2_quantile(self.CONSISTENT, b.n)
            for a in certain:
                # the chi^2 first: it rules out most pairs, and costs less than two_lamps
                if (a.id == b.id or not self._chi2_at(b, a.pos) <= limit
                        or self.two_lamps(a, b)):
                    continue
                if self._merge_pair(a, b):
                    out.append((a.id, b.id))
                    gone.add(b.id)
                    break
        return out

    def _chi2_at(self, lm: Landmark, w) -> float:
        """Sum of lm's squared normalised bearing residuals were its lamp at w (odometry
        frame, m)."""
        P = lm.poses[:lm.n]
        dx, dy = w[0] - P[:, 0], w[1] - P[:, 1]
        c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
        x, y = c * dx + s * dy, -s * dx + c * dy
        h = np.arctan2(y, x + self.camera.offset_d)
        r = np.hypot(x, y)
        sig = np.hypot(self.sigma, self.POSE_SD / np.maximum(r, 0.1))
        return float(np.sum((wrap_angle(lm.alpha[:lm.n] - h) / sig) ** 2))

    def two_lamps(self, a: Landmark, b: Landmark) -> bool:
        """Seen in one frame, both: two lamps (a lamp gives one bearing a frame) -- unless
        the frames they share are few (two, or SHARED of the shorter's), where one of the two
        bearings was clutter taken by a coasting track (the merged fit leaves it out)."""
        shared = np.intersect1d(a.frames[:a.n], b.frames[:b.n]).size
        return shared > max(2, self.SHARED * min(a.n, b.n))

    def _merge_pair(self, a: Landmark, b: Landmark) -> bool:
        """a takes b's bearings if the fit of both is consistent and keeps the outliers
        few; b is removed."""
        trial = Landmark(a.id, a.key, a.anchor, a.first_alpha, int(a.frames[0]), a.born)
        trial.poses, trial.alpha, trial.frames, trial.n = (a.poses.copy(), a.alpha.copy(),
                                                           a.frames.copy(), a.n)
        trial.take(b)
        trial.q = a.q
        self.fit([trial])
        if not (self.consistent(trial) and np.mean(trial.used) >= 0.8):
            return False
        a.take(b)
        a.q, a.pos, a.cov, a.used, a.chi2 = trial.q, trial.pos, trial.cov, trial.used, trial.chi2
        a.parallax, a.certain, a.dirty = trial.parallax, trial.certain, False
        self.remove(b.id)
        return True

    # ------------------------------------------------------------------ output
    def world_cov(self, lm: Landmark) -> np.ndarray:
        """The landmark's covariance (odometry frame) with the odometry drift at its
        middle bearing's frame (no drift model: the fit's alone)."""
        if self.drift is None:
            return lm.cov
        idx = np.flatnonzero(lm.used)
        k = int(idx[len(idx) // 2]) if len(idx) else 0
        w = lm.pos - lm.poses[k, :2]
        J = np.array([[1.0, 0.0, -w[1]], [0.0, 1.0, w[0]]])
        return lm.cov + J @ self.drift.at(int(lm.frames[k])) @ J.T

    def certain(self) -> list[Landmark]:
        return [lm for lm in self.items.values() if lm.certain]


__all__ = ["LandmarkMap", "Landmark", "OdometryDrift"]
