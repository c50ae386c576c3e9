"""Multi-beacon tracking from anonymous bearings, in the body frame.

The camera reports bearings without beacon identities, with missed detections and clutter
(`camera.BearingSensor` with `identities = false`, `detection_probability`, `clutter_rate`).
`Tracker` keeps one single-beacon filter per track (default the modified-polar EKF,
`estimation.filters.MPEKFBatch`, N = 1) and, per camera frame, composes one component per
step (Stone Soup's layout: each role a small class with one documented method, each in
its own module; `Tracker.update` only calls them in turn):

1. **Predict** (`Tracker.predict_transition`) moves every track, in view or not, by the
   robot's own motion (the exact transition of (25), s <- Phi s + u). Beacons are static
   in the world, so an out-of-view track stays where ego-motion puts it and is picked up
   again when it comes back into view.
2. **Gate** (`hypothesiser.BearingHypothesiser`, after `hypothesiser.screen_bearings`).
   For track i and bearing j the innovation nu_ij = wrap(alpha_j - alpha_hat_i) has
   variance S_i (the filter's own); a pair is admissible when the normalised innovation
   squared NIS_ij = nu_ij^2 / S_i <= `gate` (chi^2_1 at 0.99 = 6.63) and the track's
   predicted bearing alpha_hat_i lies inside the field of view (within `assign_margin`).
3. **Assign** (`associator.GlobalNearestNeighbour`, global nearest neighbour; any object
   with its `associate` method can be given as `associator`). One
   `scipy.optimize.linear_sum_assignment` over the square matrix (rows: T tracks + D
   "new/clutter" dummies, columns: D bearings + T "miss" dummies), with costs that are
   -2 log of the likelihood of each hypothesis:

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
4. **Update** (`updater.BearingUpdater`) the assigned tracks with their bearing.
5. **Jump check** (`deleter.JumpCheck`). Beacons are static, so a consistent track's mean
   moves, over a few frames, by no more than its earlier covariance allows. A confirmed
   track whose mean moved farther than that since its snapshot (taken every
   `jump_window` frames and moved by ego-motion like the track) -- squared Mahalanobis
   distance under the snapshot's covariance above `jump_gate` -- has taken another
   beacon's bearings (two lines of sight that cross as the robot moves, or its own beacon
   leaving the view while another one's bearing is near): it is put back to its snapshot.
   40 (about 6 sigma) is far beyond what a consistent linear filter moves; lower gates
   (13.8 = chi^2_2 at 0.999, 25) also undo legitimate steps of the EKF, whose
   linearisation is poor at short range. Anonymous snake (layouts 0-99, with the
   planner's ANON_STEP): 86 of 100 without, 81 with 13.8, 89 with 25, 92 with 40, 90
   with 100 (100-199: 79 without, 82 with 40); heap: 93 -> 96. 0 switches it off.
6. **Confirm / delete** (`deleter.MOfNDeleter`). A new track is tentative. Scans count
   only when the track's predicted bearing lies inside the field of view (less an edge
   margin of 2 sqrt(S), at most `edge_margin`): a tentative track is confirmed once it
   has M hits in its first N such scans (`confirm=(M, N)`, the initiating bearing counts
   as the first hit) and is pruned as soon as M can no longer be reached, or when it
   leaves the field of view unconfirmed. A confirmed track is deleted after
   `delete_after` consecutive in-view misses; out of view it is never deleted (misses are
   not counted), only propagated.
7. **Initiate** (`initiator.BearingInitiator`) a tentative track from every bearing left
   unassigned (but those the init-exclusion rule gives to a confirmed track that missed).
   A single bearing carries no range, so the prior is range-parameterised along the line
   of sight: with the modified-polar filter it is Gaussian in inverse depth, q = (alpha,
   1/prior_range) with sigma_rho = prior_sigma_range / prior_range^2 and sigma_beta =
   prior_sigma_bearing (default: the bearing noise sigma), which is skewed in range, with
   a long far tail, as a bearing's ignorance is; with the Cartesian filters (ekf, ukf) it
   is `estimation.prior_from_bearing`.

Tracks (`track.Track`) have stable integer ids (0, 1, 2, ... in order of birth, never
reused). Units: m, rad, s; body frame O'X'Y' (X' forward, Y' left), camera at x' = -d;
bearings left positive.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.tracking.associator import GlobalNearestNeighbour
from beaconbot.onboard.tracking.deleter import JumpCheck, MOfNDeleter
from beaconbot.onboard.tracking.hypothesiser import BearingHypothesiser, screen_bearings
from beaconbot.onboard.tracking.initiator import BearingInitiator
from beaconbot.onboard.tracking.track import FrameResult, Track
from beaconbot.onboard.tracking.updater import BearingUpdater

#: chi^2 with one degree of freedom at 0.99
GATE_99 = 6.634896601021214


class _Param:
    """A `Tracker` parameter held by one of its components: reading or setting
    `tracker.<name>` reads or sets `tracker.<component>.<attr>`, so each value lives in one
    place and an experiment can still change it on the tracker."""

    def __init__(self, component: str, attr: str):
        self.component, self.attr = component, attr

    def __get__(self, obj, objtype=None):
        return self if obj is None else getattr(getattr(obj, self.component), self.attr)

    def __set__(self, obj, value) -> None:
        setattr(getattr(obj, self.component), self.attr, value)


def _params(component: str, *attrs: str) -> tuple[_Param, ...]:
    """One `_Param` per attribute of `component`, in order."""
    return tuple(_Param(component, a) for a in attrs)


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
    associator: the data associator (default `GlobalNearestNeighbour()`; any object with
    `associate(hypotheses, tracks, identities)`, `associator.Associator`).

    The components are attributes (hypothesiser, associator, updater, jump_check,
    deleter, initiator); the parameters above are read and set through them.
    """

    FILTERS = ("mpekf", "ekf", "ukf")

    # the parameters, each held by the component that uses it (tracker.gate is
    # tracker.hypothesiser.gate, and so on)
    gate, p_detect, clutter_density, cost, edge_margin, assign_margin = _params(
        "hypothesiser", "gate", "p_detect", "clutter_density", "cost", "edge_margin",
        "assign_margin")
    jump_gate, jump_window = _params("jump_check", "gate", "window")
    confirm, delete_after, max_range = _params("deleter", "confirm", "delete_after",
                                               "max_range")
    prior_range, prior_sigma_range, prior_sigma_bearing, init_exclusion, exclusion_max_sd = (
        _params("initiator", "prior_range", "prior_sigma_range", "prior_sigma_bearing",
                "exclusion", "exclusion_max_sd"))

    def __init__(self, camera: CameraGeometry, sigma: float, *, filter: str = "mpekf",
                 gate: float = GATE_99, confirm: tuple[int, int] = (5, 6),
                 delete_after: int = 5, prior_range: float = 2.0,
                 prior_sigma_range: float = 1.5, prior_sigma_bearing: float | None = None,
                 p_detect: float = 0.9, clutter_density: float | None = None,
                 cost: str = "loglik", edge_margin: float = math.radians(3.0),
                 max_range: float | None = None, init_exclusion: float = 15.1,
                 exclusion_max_sd: float = math.radians(3.0),
                 assign_margin: float = math.radians(20.0), jump_gate: float = 40.0,
                 jump_window: int = 5, associator=None):
        self._validate(filter, sigma, confirm, delete_after, p_detect, cost)
        self.camera = camera
        self.sigma = float(sigma)
        self.filter = filter
        fov = 2.0 * camera.half_fov
        self.hypothesiser = BearingHypothesiser(
            camera, self.sigma, gate=float(gate), p_detect=float(p_detect),
            clutter_density=float(1.0 / fov if clutter_density is None else clutter_density),
            cost=cost, edge_margin=float(edge_margin), assign_margin=float(assign_margin))
        self.associator = GlobalNearestNeighbour() if associator is None else associator
        self.updater = BearingUpdater(self.sigma)
        self.jump_check = JumpCheck(float(jump_gate), int(jump_window))
        m, n = confirm
        self.deleter = MOfNDeleter((int(m), int(n)), int(delete_after), max_range)
        self.initiator = BearingInitiator(
            camera, filter, prior_range=float(prior_range),
            prior_sigma_range=float(prior_sigma_range),
            prior_sigma_bearing=float(sigma if prior_sigma_bearing is None
                                      else prior_sigma_bearing),
            exclusion=float(init_exclusion), exclusion_max_sd=float(exclusion_max_sd))
        self.tracks: list[Track] = []
        self._next_id = 0
        self.frames = 0
        self.t = -math.inf

    @classmethod
    def _validate(cls, filter, sigma, confirm, delete_after, p_detect, cost) -> None:
        """Refuse parameters the tracker cannot work with (ValueError)."""
        if filter not in cls.FILTERS:
            raise ValueError(f"tracker filter must be one of {cls.FILTERS}, got {filter!r}")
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

    # ------------------------------------------------------------------ motion
    def predict_transition(self, Phi, u) -> None:
        """Ego-motion since the last call, s <- Phi s + u (Phi (2, 2), u (2,) m), for every
        track, whether it is in view or not (and for its jump-check snapshot)."""
        Phi = np.asarray(Phi, float)
        u = np.asarray(u, float)
        for tr in self.tracks:
            tr.filt.predict_transition(Phi, u)
            if tr.snap is not None:
                tr.snap.predict_transition(Phi, u)

    # ------------------------------------------------------------------ one frame
    def update(self, t: float, bearings, identities=None) -> FrameResult:
        """One camera frame taken at t (s): `bearings` (D,) rad, anonymous, possibly empty.

        Call it for every frame the camera took, also for frames with no bearing (that is
        how misses are counted); skip frames the camera dropped altogether. identities
        (D,): the bearings' true beacon indices (-1: clutter), for a privileged associator
        (`associator.TruthAssociator`) only; the default one ignores them.
        """
        res = FrameResult(float(t))
        a, index, res.rejected = screen_bearings(self.camera, bearings)
        ids = None if identities is None else [int(identities[k]) for k in index]
        self.frames += 1
        self.t = float(t)
        tracks = self.tracks           # this frame's rows, deleted ones included
        hyp = self.hypothesiser.hypothesise(tracks, a)
        assoc = self.associator.associate(hyp, tracks, ids)
        hit = self.updater.update(tracks, assoc.assigned, a, hyp.in_view, t)
        res.assigned = {tid: int(index[j]) for tid, j in hit.items()}
        self.jump_check.check(tracks)
        review = self.deleter.review(tracks, assoc.assigned, hyp.in_view, t)
        self.tracks, res.confirmed, res.deleted = review.kept, review.confirmed, review.deleted
        born = self.initiator.initiate(t, a, assoc, hyp, tracks, self._next_id, ids)
        self._next_id += len(born)
        for tr in born:
            if self.deleter.try_confirm(tr, t):     # M = 1: the initiating bearing does it
                res.confirmed.append(tr.id)
            self.tracks.append(tr)
            res.born.append(tr.id)
            res.born_from[tr.id] = int(index[tr.origin])
        return res

    def _predicted(self, tr: Track) -> tuple[float, float]:
        """(predicted bearing (rad), innovation variance S (rad^2)) of a track."""
        return self.hypothesiser.predicted(tr)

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
        """The live track with this id, or None."""
        for tr in self.tracks:
            if tr.id == track_id:
                return tr
        return None

    def tentative_tracks(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """[(id, mean (2,) m, cov (2, 2) m^2)] of the tentative tracks, body frame."""
        return [(tr.id, tr.mean.copy(), tr.cov.copy()) for tr in self.tracks if not tr.confirmed]


__all__ = ["Tracker", "Track", "FrameResult", "GATE_99"]
