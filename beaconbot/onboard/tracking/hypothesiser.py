"""What one camera frame's bearings could be, track by track (steps 2-3 of `tracker`).

This module owns the screening of a frame's bearings and everything the association
needs to know about each (track, bearing) pair: the track's predicted bearing and
innovation variance, whether it is in view, the NIS gate and the -2 log-likelihood costs
(see the `tracker` module docstring for the formulas). It decides nothing: the
associator (`associator.py`) chooses among the hypotheses.

Units: bearings rad, left positive, measured at the camera (x' = -d) in the body frame
O'X'Y' (X' forward, Y' left); S rad^2; clutter density 1/rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from beaconbot.geometry import CameraGeometry, wrap_angle


def screen_bearings(camera: CameraGeometry, bearings) -> tuple[np.ndarray, np.ndarray, int]:
    """The bearings a frame may be tracked with: (kept (D,) rad, their indices (D,) into
    `bearings`, how many were screened out). Out go NaNs, bearings outside the field of
    view and, with a pinhole camera, any at or beyond 90 deg (they cannot be in front)."""
    a = np.atleast_1d(np.asarray(bearings, float)).ravel()
    ok = np.isfinite(a) & (np.abs(a) <= camera.half_fov + 1e-12)
    if camera.pinhole:
        ok &= np.abs(a) < math.pi / 2
    return a[ok], np.flatnonzero(ok), int(np.count_nonzero(~ok))


@dataclass
class Hypotheses:
    """The hypotheses of one frame: T tracks (rows, in the tracker's order) by D bearings
    (columns, the screened bearings' order).

    ahat (T,) rad: predicted bearings; S (T,) rad^2: innovation variances; in_view (T,)
    bool: predicted inside the field of view less an edge margin (the scans the M-of-N
    rule and the miss count use); nis (T, D): normalised innovations squared; gated (T, D)
    bool: admissible pairs; pair (T, D): the cost of track i taking bearing j (used only
    where gated); miss: the cost of a track getting no bearing; new: the cost of a bearing
    going to no track (clutter or a new beacon). The costs are -2 log-likelihoods (or NIS,
    `cost="nis"`), and are left at (nis, 0, 0) when no pair is gated.
    """

    ahat: np.ndarray
    S: np.ndarray
    in_view: np.ndarray
    nis: np.ndarray
    gated: np.ndarray
    pair: np.ndarray
    miss: float
    new: float


class Hypothesiser(Protocol):
    """The hypothesiser's role: one method."""

    def hypothesise(self, tracks: Sequence, bearings: np.ndarray) -> Hypotheses:
        """The hypotheses of `tracks` (T tracks, already moved by ego-motion) against the
        screened bearings (D,) rad of one frame."""
        ...


@dataclass
class BearingHypothesiser:
    """Predicted bearings, the in-view test, the NIS gate and the assignment costs.

    camera: `CameraGeometry`; sigma: bearing noise (rad). gate: NIS gate; p_detect;
    clutter_density (1/rad); cost: "loglik" (NIS + log(2 pi S) - 2 log P_D) or "nis";
    edge_margin (rad): a track is in view when its predicted bearing is inside the fov by
    min(2 sqrt(S), edge_margin); assign_margin (rad): a track takes bearings only while its
    predicted bearing lies within this of the field of view.
    """

    camera: CameraGeometry
    sigma: float
    gate: float
    p_detect: float
    clutter_density: float
    cost: str
    edge_margin: float
    assign_margin: float

    def predicted(self, tr) -> tuple[float, float]:
        """(predicted bearing alpha_hat (rad), innovation variance S (rad^2)) of a track."""
        nu0, S = tr.filt._innovation(np.zeros(1), self.sigma)
        return float(wrap_angle(-nu0[0])), float(S[0])

    def in_view(self, tr, ahat: float, S: float) -> bool:
        """The track's predicted bearing is inside the field of view less the edge margin
        (near the edge a miss may be the beacon just outside), and in front of a pinhole."""
        margin = min(2.0 * math.sqrt(S), self.edge_margin)
        if abs(ahat) > self.camera.half_fov - margin:
            return False
        if self.camera.pinhole and not bool(self.camera.in_front(tr.mean)):
            return False
        return True

    def hypothesise(self, tracks: Sequence, bearings: np.ndarray) -> Hypotheses:
        """See `Hypothesiser.hypothesise`."""
        a = bearings
        T, D = len(tracks), len(a)
        pred = [self.predicted(tr) for tr in tracks]
        ahat = np.array([p[0] for p in pred])
        S = np.array([p[1] for p in pred])
        inview = np.array([self.in_view(tr, *p) for tr, p in zip(tracks, pred)], bool)
        if not (T and D):
            nis = np.zeros((T, D))
            return Hypotheses(ahat, S, inview, nis, np.zeros((T, D), bool), nis, 0.0, 0.0)
        nu = wrap_angle(a[None, :] - ahat[:, None])           # (T, D)
        nis = nu * nu / S[:, None]
        # only a track predicted inside the view (within assign_margin) can take a
        # bearing: a long-unseen track beside the robot has a bearing spread of tens of
        # degrees, and its wide gate would let it capture another beacon's bearings
        gated = (nis <= self.gate) & (np.abs(ahat) <= self.camera.half_fov
                                      + self.assign_margin)[:, None]
        # no pair gated: no cost is used, nor computed (a log of a zero density would raise)
        costs = self._costs(nis, S) if gated.any() else (nis, 0.0, 0.0)
        return Hypotheses(ahat, S, inview, nis, gated, *costs)

    def _costs(self, nis: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, float, float]:
        """(pair (T, D), miss, new): -2 log of each hypothesis's likelihood ("loglik"), or
        plain NIS with the gate for a miss ("nis")."""
        if self.cost == "loglik":
            pair = nis + np.log(2 * np.pi * S)[:, None] - 2 * math.log(self.p_detect)
            miss = -2 * math.log(1 - self.p_detect)
            newc = -2 * math.log(self.clutter_density)
            return pair, miss, newc
        return nis, self.gate, 0.0
