"""Track initiation from single bearings (step 7 of `tracker`).

This module owns which of a frame's leftover bearings start a track (the exclusion rule)
and the prior a new track starts from. A single bearing carries no range, so the prior is
range-parameterised along the line of sight: with the modified-polar filter it is Gaussian
in inverse depth, q = (alpha, 1/prior_range) with sigma_rho = prior_sigma_range /
prior_range^2 and sigma_beta = prior_sigma_bearing, which is skewed in range, with a long
far tail, as a bearing's ignorance is; with the Cartesian filters (ekf, ukf) it is
`estimation.prior_from_bearing`.

Bearings rad (left positive, at the camera x' = -d), body frame O'X'Y' (X' forward, Y'
left); ranges m; times s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from beaconbot.geometry import CameraGeometry, wrap_angle
from beaconbot.onboard.estimation.core import prior_from_bearing
from beaconbot.onboard.estimation.filters import MPEKFBatch, make_batch_filter
from beaconbot.onboard.tracking.associator import Association
from beaconbot.onboard.tracking.hypothesiser import Hypotheses
from beaconbot.onboard.tracking.track import Track


class Initiator(Protocol):
    """The initiator's role: one method."""

    def initiate(self, t: float, bearings: np.ndarray, association: Association,
                 hypotheses: Hypotheses, tracks: Sequence, first_id: int,
                 identities: Sequence[int] | None = None) -> list[Track]:
        """New tentative `Track`s (ids first_id, first_id + 1, ...) from the frame's
        bearings (D,) rad at t (s) that `association.unassigned` leaves over. tracks: the
        frame's tracks (the rows of `hypotheses` and `association`, deleted ones
        included). identities (D,): the bearings' true beacons, kept as `Track.source`."""
        ...


@dataclass
class BearingInitiator:
    """Inverse-depth (or Cartesian) priors and the init-exclusion rule.

    camera: `CameraGeometry`; filter: "mpekf", "ekf" or "ukf"; prior_range (m),
    prior_sigma_range (m), prior_sigma_bearing (rad): the prior. exclusion: no new track
    starts from a bearing whose NIS with a confirmed track that got no bearing in this
    frame is below this (0 switches it off); only tracks predicted in view with a predicted
    bearing spread sqrt(S) below `exclusion_max_sd` (rad) exclude: a long-unseen track
    whose bearing spread has grown to tens of degrees (a post passed close by) would
    otherwise stop every new beacon in a wide sector from being tracked.
    """

    camera: CameraGeometry
    filter: str
    prior_range: float
    prior_sigma_range: float
    prior_sigma_bearing: float
    exclusion: float
    exclusion_max_sd: float

    def initiate(self, t: float, bearings: np.ndarray, association: Association,
                 hypotheses: Hypotheses, tracks: Sequence, first_id: int,
                 identities: Sequence[int] | None = None) -> list[Track]:
        """See `Initiator.initiate`."""
        born = []
        for j in self.starts(bearings, association, hypotheses, tracks):
            tr = Track(first_id + len(born), self.prior(float(bearings[j])), float(t), float(t),
                       origin=int(j))
            if identities is not None:
                tr.source = int(identities[j])
            born.append(tr)
        return born

    def starts(self, bearings: np.ndarray, association: Association, hypotheses: Hypotheses,
               tracks: Sequence) -> list[int]:
        """The bearing columns that start a track: those nobody took -- except those close
        to a confirmed track that got no bearing this frame: that is most likely its own
        bearing just outside the gate (1 % of them are), and a duplicate track would
        compete with it."""
        a, hyp = bearings, hypotheses
        start = association.unassigned
        if association.new_known or not (len(tracks) and len(a) and self.exclusion > 0):
            return start
        lone = [i for i, tr in enumerate(tracks) if tr.confirmed
                and i not in association.assigned and hyp.in_view[i]
                and hyp.S[i] < self.exclusion_max_sd ** 2]
        if not lone:
            return start
        nu = wrap_angle(a[None, :] - hyp.ahat[lone, None])
        near = (nu * nu / hyp.S[lone, None] <= self.exclusion).any(0)
        return [j for j in start if not near[j]]

    def prior(self, alpha: float):
        """A new single-beacon filter (N = 1) from one bearing alpha (rad)."""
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


__all__ = ["Initiator", "BearingInitiator"]
