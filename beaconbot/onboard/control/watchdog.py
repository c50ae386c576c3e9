"""The robot watches its encoders: a wheel that does not turn under full drive is stuck.

`StuckWatch` declares a wheel stuck when its encoder shows less than STUCK_FRACTION of
the commanded speed (commanded at least STUCK_MIN_REF rad/s) for STUCK_AFTER s; the
robot then gives up (`Action.stop`), before the next physics step. `StuckWatchN` is its
twin for N episodes (the batch engine). It knows nothing of the fault that may have
caused it (`faults.drive.StuckWheel`): it sees only the encoders.
"""

from __future__ import annotations

import numpy as np

STUCK_FRACTION, STUCK_MIN_REF, STUCK_AFTER = 0.05, 2.0, 1.0
WHEEL_NAMES = ("left", "right")


def stuck_reason(wheel: int, since: float) -> str:
    return (f"{WHEEL_NAMES[wheel]} wheel stuck: its encoder shows no motion under drive "
            f"since t = {since:.2f} s")


class StuckWatch:
    def __init__(self):
        self.since = [None, None]      # since when each wheel shows no motion (s)

    def __call__(self, t: float, w_ref, w) -> str | None:
        """The stop reason, or None: t (s), w_ref the commanded and w the measured wheel
        speeds (rad/s, left and right)."""
        late = None
        for j in (0, 1):
            r = abs(w_ref[j])
            if r >= STUCK_MIN_REF and abs(w[j]) < STUCK_FRACTION * r:
                if self.since[j] is None:
                    self.since[j] = t
                if late is None and t - self.since[j] >= STUCK_AFTER:
                    late = j
            else:
                self.since[j] = None
        return None if late is None else stuck_reason(late, self.since[late])


class StuckWatchN:
    """`StuckWatch` for N episodes: since (N, 2), NaN while a wheel turns."""

    def __init__(self, n: int):
        self.since = np.full((n, 2), np.nan)

    def __call__(self, t: float, w_ref: np.ndarray, w: np.ndarray, rows: np.ndarray) -> dict:
        """{episode: stop reason} of the episodes among `rows` (bool mask) that give up."""
        quiet = (np.abs(w_ref) >= STUCK_MIN_REF) & (np.abs(w) < STUCK_FRACTION * np.abs(w_ref))
        self.since = np.where(quiet, np.where(np.isnan(self.since), t, self.since), np.nan)
        late = rows[:, None] & ~np.isnan(self.since) & (t - self.since >= STUCK_AFTER)
        out = {}
        for e in np.flatnonzero(late.any(1)).tolist():
            j = int(np.argmax(late[e]))
            out[e] = stuck_reason(j, float(self.since[e, j]))
        return out


__all__ = ["StuckWatch", "StuckWatchN", "STUCK_FRACTION", "STUCK_MIN_REF", "STUCK_AFTER"]
