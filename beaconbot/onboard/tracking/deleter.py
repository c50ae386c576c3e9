"""A track's life: the jump check, confirmation, deletion and pruning (steps 5-6 of
`tracker`).

This module owns the rules that decide whether a track is believed, kept or forgotten,
after the frame's update:

- `JumpCheck`: a confirmed track whose mean jumped farther than its snapshot's covariance
  allows took another beacon's bearings; it is put back to its snapshot.
- `MOfNDeleter`: a tentative track is confirmed with M hits in its first N in-view scans
  and pruned as soon as it cannot be, or when it leaves the view unconfirmed; a confirmed
  track is deleted after K consecutive in-view misses; any track estimated beyond an
  optional maximum range is dropped.

Positions m, body frame O'X'Y' (X' forward, Y' left); times s; counts in frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np


class JumpChecker(Protocol):
    """The jump check's role: one method."""

    def check(self, tracks: Sequence) -> None:
        """Put back, in place, every track that jumped (and keep the snapshots fresh)."""
        ...


class JumpCheck:
    """A beacon is static, so a consistent track's estimate moves, over a few frames, by no
    more than its earlier uncertainty allows (the shift of the mean has covariance
    P_before - P_now <= P_before). A confirmed track whose mean moved farther than `gate`
    (squared Mahalanobis distance under the covariance of its snapshot, taken every
    `window` frames and moved by ego-motion like the track, `Tracker.predict_transition`)
    took another beacon's bearings: it is put back to its snapshot, and the bearings since
    are lost to it. gate 0 switches the check off (see the `tracker` module docstring for
    the measured effect of its value)."""

    def __init__(self, gate: float, window: int):
        self.gate = gate
        self.window = window

    def check(self, tracks: Sequence) -> None:
        """See `JumpChecker.check`."""
        if not self.gate > 0:
            return
        for tr in tracks:
            if not tr.confirmed:
                continue
            if tr.snap is not None:
                e = tr.mean - tr.snap.mean[0]
                d2 = float(e @ np.linalg.solve(tr.snap.cov[0], e))
                if d2 > self.gate:
                    tr.filt = tr.snap.copy()
                    tr.reverts += 1
                    tr.snap_age = 0
                    continue
            tr.snap_age += 1
            if tr.snap is None or tr.snap_age >= self.window:
                tr.snap, tr.snap_age = tr.filt.copy(), 0


@dataclass
class Review:
    """What `Deleter.review` decided: the tracks kept (in order) and the ids confirmed and
    deleted (or pruned) in this frame."""

    kept: list = field(default_factory=list)
    confirmed: list = field(default_factory=list)
    deleted: list = field(default_factory=list)


class Deleter(Protocol):
    """The deleter's role: the review of every track after a frame, and the confirmation
    test it applies (also to a newborn track, whose initiating bearing is its first hit)."""

    def review(self, tracks: Sequence, assigned: dict[int, int], in_view: np.ndarray,
               t: float) -> Review:
        """Confirm, keep or delete each of `tracks` (rows of the frame at t s; assigned:
        row -> bearing column; in_view (T,) bool)."""
        ...

    def try_confirm(self, tr, t: float) -> bool:
        """Confirm tentative track `tr` at t (s) if the rule holds; returns whether it did."""
        ...


class MOfNDeleter:
    """M-of-N confirmation, deletion after K in-view misses, pruning by range.

    confirm: (M, N); delete_after: K; max_range (m): optional, tracks estimated farther
    than this are dropped. Scans count only in view (`updater.BearingUpdater`): out of
    view a confirmed track is never deleted, only propagated.
    """

    def __init__(self, confirm: tuple[int, int], delete_after: int, max_range: float | None):
        self.confirm = confirm
        self.delete_after = delete_after
        self.max_range = max_range

    def try_confirm(self, tr, t: float) -> bool:
        """See `Deleter.try_confirm`: M hits within the first N scans."""
        M, N = self.confirm
        if tr.hits >= M and tr.scans <= N:
            tr.confirmed, tr.confirmed_at = True, float(t)
            return True
        return False

    def review(self, tracks: Sequence, assigned: dict[int, int], in_view: np.ndarray,
               t: float) -> Review:
        """See `Deleter.review`. A tentative track is pruned as soon as M can no longer be
        reached in N scans, or when it got no bearing while predicted out of view."""
        M, N = self.confirm
        out = Review()
        for i, tr in enumerate(tracks):
            if not tr.confirmed:
                if self.try_confirm(tr, t):
                    out.confirmed.append(tr.id)
                elif tr.hits + max(N - tr.scans, 0) < M or not (in_view[i] or i in assigned):
                    out.deleted.append(tr.id)
                    continue
            elif tr.misses >= self.delete_after:
                out.deleted.append(tr.id)
                continue
            if self.max_range is not None and np.hypot(*tr.mean) > self.max_range:
                out.deleted.append(tr.id)
                continue
            out.kept.append(tr)
        return out


__all__ = ["JumpChecker", "JumpCheck", "Review", "Deleter", "MOfNDeleter"]
