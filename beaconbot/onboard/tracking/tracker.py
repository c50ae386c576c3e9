"""Multi-beacon tracking from anonymous bearings, in the body frame (issue 7, item 2).

The camera reports bearings without beacon identities, with missed detections and clutter
(`camera.BearingSensor` with `identities = false`, `detection_probability`, `clutter_rate`).
`Tracker` keeps one single-beacon filter per track (default the modified-polar EKF,
`estimation.batch.MPEKFBatch`, N = 1) and, per camera frame:

1. **Predict.** `predict_transition(Phi, u)` moves every track, in view or not, by the
   robot's own motion (the exact transition of (25), s <- Phi s + u). Beacons are static in
   the world, so an out-of-view track stays where ego-motion puts it and is picked up again
   when it comes back into view.
2. **Gate.** For track i and bearing j the innovation nu_ij = wrap(alpha_j - alpha_hat_i)
   has variance S_i (the filter's own); a pair is admissible when the normalised innovation
   squared NIS_ij = nu_ij^2 / S_i <= `gate` (chi^2_1 at 0.99 = 6.63) and the track's
   predicted bearing alpha_hat_i lies inside the field of view (within `assign_margin`).
3. **Assign (global nearest neighbour).** One `scipy.optimize.linear_sum_assignment` over
   the square matrix (rows: T tracks + D "new/clutter" dummies, columns: D bearings + T
   "miss" dummies), with costs that are -2 log of the likelihood of each hypothesis:

       track i <- bearing j : NIS_ij + log(2 pi S_i) - 2 log(P_D)      (gated pairs only)
       track i missed       : -2 log(1 - P_D)                          (its own miss column)
       bearing j unassigned : -2 log(lambda)                           (clutter or a new beacon)
       dummy x dummy        : 0

   lambda (1/rad) is the density of clutter-or-new bearings (`clutter_density`). The
   log(2 pi S) term is what "NIS + log det S" means in one dimension: between two tracks
   with the same NIS it prefers the better-known one, so a long-lived track wins its
   bearing over a fresh duplicate. With `cost="nis"` the costs are plain NIS for a pair and
   `gate` for a miss (then each bearing is matched to a track whenever it is gated).
   A track never gets more than one bearing per frame and a bearing never feeds two tracks.
4. **Update** the assigned tracks with their bearing.
5. **Jump check.** Beacons are static, so a consistent track's mean moves, over a few
   frames, by no more than its earlier covariance allows. A confirmed track whose mean
   moved farther than that since its snapshot (taken every `jump_window` frames and moved
   by ego-motion like the track) -- squared Mahalanobis distance under the snapshot's
   covariance above `jump_gate` -- has taken another beacon's bearings (two lines of
   sight that cross as the robot moves, or its own beacon leaving the view while another
   one's bearing is near): it is put back to its snapshot. 40 (about 6 sigma) is far
   beyond what a consistent linear filter moves; lower gates (13.8 = chi^2_2 at 0.999,
   25) also undo legitimate steps of the EKF, whose linearisation is poor at short
   range. Anonymous snake (layouts 0-99, with the planner's ANON_STEP): 86 of 100
   without, 81 with 13.8, 89 with 25, 92 with 40, 90 with 100 (100-199: 79 without, 82
   with 40); heap: 93 -> 96. 0 switches it off.
6. **Confirm / delete.** A new track is tentative. Scans count only when the track's
   predicted bearing lies inside the field of view (less an edge margin of 2 sqrt(S),
   at most `edge_margin`): a tentative track is confirmed once it has M hits in its first
   N such scans (`confirm=(M, N)`, the initiating bearing counts as the first hit) and is
   pruned as soon as M can no longer be reached, or when it leaves the field of view
   unconfirmed. A confirmed track is deleted after `delete_after` consecutive in-view
   misses; out of view it is never deleted (misses are not counted), only propagated.
7. **Initiate** a tentative track from every bearing left unassigned. A single bearing
   carries no range, so the prior is range-parameterised along the line of sight: with the
   modified-polar filter it is Gaussian in inverse depth, q = (alpha, 1/prior_range) with
   sigma_rho = prior_sigma_range / prior_range^2 and sigma_beta = prior_sigma_bearing
   (default: the bearing noise sigma), which is skewed in range, with a long far tail, as
   a bearing's ignorance is; with the Cartesian filters (ekf, ukf) it is
   `estimation.prior_from_bearing`.

Tracks have stable integer ids (0, 1, 2, ... in order of birth, never reused).
Units: m, rad, s; body frame O'X'Y' (X' forward, Y' left), camera at x' = -d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from beaconbot.geometry import CameraGeometry, wrap_angle
from beaconbot.onboard.estimation.core import prior_from_bearing
from beaconbot.onboard.estimation.filters import MPEKFBatch, make_batch_filter

#: chi^2 with one degree of freedom at 0.99
GATE_99 = 6.634896601021214
_BIG = 1e9          # cost of a forbidden cell (a finite number keeps the problem feasible)


@dataclass
class Track:
    """One track: its filter (N = 1) and its bookkeeping."""

    id: int
    filt: object
    born: float                 # s, time of the initiating bearing
    last_seen: float            # s, time of the last bearing assigned to it
    confirmed: bool = False
    hits: int = 1               # bearings assigned (the initiating one included)
    scans: int = 1              # in-view scans since birth (the initiating one included)
    misses: int = 0             # consecutive in-view misses
    confirmed_at: float | None = None
    in_view: bool = True        # predicted inside the field of view at the last frame
    since_hit: int = 0          # frames (any, in view or not) since its last bearing
    snap: object = None         # a copy of the filter from up to `jump_window` frames ago
    snap_age: int = 0           # frames since `snap` was taken
    reverts: int = 0            # times the track was put back to its snapshot (a jump)

    @property
    def mean(self) -> np.ndarray:
        return self.filt.mean[0]

    @property
    def cov(self) -> np.ndarray:
        return self.filt.cov[0]


@dataclass
class FrameResult:
    """What `Tracker.update` did with one frame."""

    t: float
    assigned: dict = field(default_factory=dict)   # track id -> bearing index
    born: list = field(default_factory=list)       # new (tentative) track ids
    confirmed: list = field(default_factory=list)  # ids confirmed in this frame
    deleted: list = field(default_factory=list)    # ids deleted or pruned in this frame
    rejected: int = 0                              # bearings screened out (NaN, outside fov)


class Tracker:
    """Multi-beacon tracker from anonymous bearings (see the module docstring).

    camera: `CameraGeometry` (offset d, fov); sigma: bearing noise (rad).
    filter: "mpekf" (default), "ekf" or "ukf" (the paper's pseudo-linear filter has no
    bearing residual to gate on and is refused).
    gate: NIS gate; confirm: (M, N); delete_after: K consecutive in-view misses.
    prior_range (m), prior_sigma_range (m), prior_sigma_bearing (rad, default sigma):
    the initiation prior. p_detect and clutter_density (1/rad) enter the assignment costs
    (default density: one clutter-or-new bearing per field of view per frame).
    cost: "loglik" (default, NIS + log(2 pi S) - 2 log P_D) or "nis" (plain NIS).
    edge_margin (rad): a track is "in view" when its predicted bearing is inside the fov by
    min(2 sqrt(S), edge_margin) -- near the edge a miss may be the beacon just outside.
    max_range (m): optional; confirmed tracks estimated farther than this are dropped.
    assign_margin (rad): a track takes bearings only while its predicted bearing lies
    within this of the field of view.
    jump_gate, jump_window (frames): the jump check (step 5); jump_gate 0 switches it off.
    init_exclusion: no new track starts from a bearing whose NIS with a confirmed track
    that got no bearing in this frame is below this (default 15.1 = chi^2_1 at 0.9999);
    0 switches it off. Only tracks predicted in view with a predicted bearing spread
    sqrt(S) below `exclusion_max_sd` (rad) exclude: a long-unseen track whose bearing spread
    has grown to tens of degrees (a post passed close by) would otherwise stop every new
    beacon in a wide sector from being tracked.
    """

    FILTERS = ("mpekf", "ekf", "ukf")

    def __init__(self, camera: CameraGeometry, sigma: float, *, filter: str = "mpekf",
                 gate: float = GATE_99, confirm: tuple[int, int] = (5, 6),
                 delete_after: int = 5, prior_range: float = 2.0,
                 prior_sigma_range: float = 1.5, prior_sigma_bearing: float | None = None,
                 p_detect: float = 0.9, clutter_density: float | None = None,
                 cost: str = "loglik", edge_margin: float = math.radians(3.0),
                 max_range: float | None = None, init_exclusion: float = 15.1,
                 exclusion_max_sd: float = math.radians(3.0),
                 assign_margin: float = math.radians(20.0), jump_gate: float = 40.0,
                 jump_window: int = 5):
        if filter not in self.FILTERS:
            raise ValueError(f"tracker filter must be one of {self.FILTERS}, got {filter!r}")
        if not sigma > 0:
            raise ValueError(f"sigma must be > 0, got {sigma!r}")
        m, n = confirm
        if not (1 <= m <= n):
            raise ValueError(f"confirm=(M, N) needs 1 <= M <= N, got {confirm!r}")
        if delete_after < 1:
            raise ValueError("delete_after must be >= 1")
        if not 0.0 < p_detect < 1.0:
            raise ValueError("p_detect must be in (0, 1)")
        if cost not in ("loglik", "nis"):
            raise ValueError(f"cost must be 'loglik' or 'nis', got {cost!r}")
        self.camera = camera
        self.sigma = float(sigma)
        self.filter = filter
        self.gate = float(gate)
        self.confirm = (int(m), int(n))
        self.delete_after = int(delete_after)
        self.prior_range = float(prior_range)
        self.prior_sigma_range = float(prior_sigma_range)
        self.prior_sigma_bearing = float(sigma if prior_sigma_bearing is None
                                         else prior_sigma_bearing)
        self.p_detect = float(p_detect)
        fov = 2.0 * camera.half_fov
        self.clutter_density = float(1.0 / fov if clutter_density is None else clutter_density)
        self.cost = cost
        self.edge_margin = float(edge_margin)
        self.max_range = max_range
        self.init_exclusion = float(init_exclusion)
        self.exclusion_max_sd = float(exclusion_max_sd)
        self.assign_margin = float(assign_margin)
        self.jump_gate = float(jump_gate)
        self.jump_window = int(jump_window)
        self._prev: list[Track] = []
        self.tracks: list[Track] = []
        self._next_id = 0
        self.frames = 0
        self.t = -math.inf

    # ------------------------------------------------------------------ motion
    def predict_transition(self, Phi, u) -> None:
        """Ego-motion since the last call, s <- Phi s + u (Phi (2, 2), u (2,) m), for every
        track, whether it is in view or not."""
        Phi = np.asarray(Phi, float)
        u = np.asarray(u, float)
        for tr in self.tracks:
            tr.filt.predict_transition(Phi, u)
            if tr.snap is not None:
                tr.snap.predict_transition(Phi, u)

    # ------------------------------------------------------------------ tracks
    def _new_filter(self, alpha: float):
        if self.filter == "mpekf":
            f = MPEKFBatch(*prior_from_bearing(alpha, self.camera, self.prior_range,
                                               self.prior_sigma_range,
                                               self.prior_sigma_bearing), self.camera)
            # inverse-depth prior set directly (exactly Gaussian in (beta, rho))
            rho0 = 1.0 / self.prior_range
            s_rho = self.prior_sigma_range / self.prior_range ** 2
            f.q = np.array([[wrap_angle(alpha), rho0]])
            f.Q = np.diag([self.prior_sigma_bearing ** 2, s_rho ** 2])[None]
            return f
        mean, cov = prior_from_bearing(alpha, self.camera, self.prior_range,
                                       self.prior_sigma_range, self.prior_sigma_bearing)
        return make_batch_filter(self.filter, mean, cov, self.camera)

    def _predicted(self, tr: Track) -> tuple[float, float]:
        """(predicted bearing alpha_hat (rad), innovation variance S (rad^2)) of a track."""
        nu0, S = tr.filt._innovation(np.zeros(1), self.sigma)
        return float(wrap_angle(-nu0[0])), float(S[0])

    def _in_view(self, tr: Track, ahat: float, S: float) -> bool:
        margin = min(2.0 * math.sqrt(S), self.edge_margin)
        if abs(ahat) > self.camera.half_fov - margin:
            return False
        if self.camera.pinhole and not bool(self.camera.in_front(tr.mean)):
            return False
        return True

    # ------------------------------------------------------------------ one frame
    def update(self, t: float, bearings) -> FrameResult:
        """One camera frame taken at t (s): `bearings` (D,) rad, anonymous, possibly empty.

        Call it for every frame the camera took, also for frames with no bearing (that is
        how misses are counted); skip frames the camera dropped altogether.
        """
        res = FrameResult(float(t))
        a = np.atleast_1d(np.asarray(bearings, float)).ravel()
        ok = np.isfinite(a) & (np.abs(a) <= self.camera.half_fov + 1e-12)
        if self.camera.pinhole:
            ok &= np.abs(a) < math.pi / 2
        res.rejected = int(np.count_nonzero(~ok))
        a = a[ok]
        D, T = len(a), len(self.tracks)
        self.frames += 1
        self.t = float(t)

        pred = [self._predicted(tr) for tr in self.tracks]
        ahat = np.array([p[0] for p in pred])
        S = np.array([p[1] for p in pred])
        inview = np.array([self._in_view(tr, *p) for tr, p in zip(self.tracks, pred)], bool)

        assign: dict[int, int] = {}
        if T and D:
            nu = wrap_angle(a[None, :] - ahat[:, None])           # (T, D)
            nis = nu * nu / S[:, None]
            # only a track predicted inside the view (within assign_margin) can take a
            # bearing: a long-unseen track beside the robot has a bearing spread of tens of
            # degrees, and its wide gate would let it capture another beacon's bearings
            gated = (nis <= self.gate) & (np.abs(ahat) <= self.camera.half_fov
                                          + self.assign_margin)[:, None]
            if gated.any():
                if self.cost == "loglik":
                    pair = nis + np.log(2 * np.pi * S)[:, None] - 2 * math.log(self.p_detect)
                    miss = -2 * math.log(1 - self.p_detect)
                    newc = -2 * math.log(self.clutter_density)
                else:
                    pair, miss, newc = nis, self.gate, 0.0
                C = np.full((T + D, D + T), _BIG)
                C[:T, :D] = np.where(gated, pair, _BIG)
                C[np.arange(T), D + np.arange(T)] = miss
                C[T + np.arange(D), np.arange(D)] = newc
                C[T:, D:] = 0.0
                rows, cols = linear_sum_assignment(C)
                for r, c in zip(rows, cols):
                    if r < T and c < D and gated[r, c]:
                        assign[r] = c

        # update, count hits and misses
        for i, tr in enumerate(self.tracks):
            tr.in_view = bool(inview[i])
            if i in assign:
                tr.filt.update(a[assign[i]], self.sigma)
                res.assigned[tr.id] = int(np.flatnonzero(ok)[assign[i]])
                tr.last_seen = float(t)
                tr.hits += 1
                tr.scans += 1
                tr.misses = 0
                tr.since_hit = 0
                continue
            tr.since_hit += 1
            if inview[i]:
                tr.scans += 1
                tr.misses += 1

        if self.jump_gate > 0:
            self._check_jumps()

        # confirmation, deletion, pruning
        self._prev = list(self.tracks)
        M, N = self.confirm
        keep = []
        for i, tr in enumerate(self.tracks):
            if not tr.confirmed:
                if tr.hits >= M and tr.scans <= N:
                    tr.confirmed, tr.confirmed_at = True, float(t)
                    res.confirmed.append(tr.id)
                elif tr.hits + max(N - tr.scans, 0) < M or not (inview[i] or i in assign):
                    res.deleted.append(tr.id)
                    continue
            elif tr.misses >= self.delete_after:
                res.deleted.append(tr.id)
                continue
            if self.max_range is not None and np.hypot(*tr.mean) > self.max_range:
                res.deleted.append(tr.id)
                continue
            keep.append(tr)
        self.tracks = keep

        # initiation from the bearings nobody took -- except those close to a confirmed
        # track that got no bearing this frame: that is most likely its own bearing just
        # outside the gate (1 % of them are), and a duplicate track would compete with it
        taken = set(assign.values())
        if T and D and self.init_exclusion > 0:
            lone = [i for i, tr in enumerate(self._prev) if tr.confirmed and i not in assign
                    and inview[i] and S[i] < self.exclusion_max_sd ** 2]
            if lone:
                nu = wrap_angle(a[None, :] - ahat[lone, None])
                near = (nu * nu / S[lone, None] <= self.init_exclusion).any(0)
                taken |= set(np.flatnonzero(near).tolist())
        for j in range(D):
            if j in taken:
                continue
            tr = Track(self._next_id, self._new_filter(float(a[j])), float(t), float(t))
            self._next_id += 1
            if M <= 1:
                tr.confirmed, tr.confirmed_at = True, float(t)
                res.confirmed.append(tr.id)
            self.tracks.append(tr)
            res.born.append(tr.id)
        return res

    def _check_jumps(self) -> None:
        """A beacon is static, so a consistent track's estimate moves, over a few frames,
        by no more than its earlier uncertainty allows (the shift of the mean has
        covariance P_before - P_now <= P_before). A confirmed track whose mean moved farther
        than `jump_gate` (squared Mahalanobis distance under the covariance of its
        snapshot) took another beacon's bearings: it is put back to its snapshot (moved
        by the ego-motion since), and the bearings since are lost to it."""
        for tr in self.tracks:
            if not tr.confirmed:
                continue
            if tr.snap is not None:
                e = tr.mean - tr.snap.mean[0]
                d2 = float(e @ np.linalg.solve(tr.snap.cov[0], e))
                if d2 > self.jump_gate:
                    tr.filt = tr.snap.copy()
                    tr.reverts += 1
                    tr.snap_age = 0
                    continue
            tr.snap_age += 1
            if tr.snap is None or tr.snap_age >= self.jump_window:
                tr.snap, tr.snap_age = tr.filt.copy(), 0

    # ------------------------------------------------------------------ output
    def drop(self, track_id: int) -> bool:
        """Forget a track (e.g. its beacon was touched and put out: a dead track close to
        the camera has a huge predicted bearing spread and would otherwise keep gating
        and absorbing other beacons' bearings). Returns whether it existed."""
        n = len(self.tracks)
        self.tracks = [tr for tr in self.tracks if tr.id != track_id]
        return len(self.tracks) < n

    def confirmed_tracks(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """[(id, mean (2,) m, cov (2, 2) m^2)] of the confirmed tracks, body frame."""
        return [(tr.id, tr.mean.copy(), tr.cov.copy()) for tr in self.tracks if tr.confirmed]

    def track(self, track_id: int) -> Track | None:
        for tr in self.tracks:
            if tr.id == track_id:
                return tr
        return None

    def tentative_tracks(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        return [(tr.id, tr.mean.copy(), tr.cov.copy()) for tr in self.tracks if not tr.confirmed]


__all__ = ["Tracker", "Track", "FrameResult", "GATE_99"]
