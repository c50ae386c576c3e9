"""Beacon position estimation in the body frame (robot side): the paper's filter
(31)-(33), an EKF, a UKF and a modified-polar EKF as one N-row family (`filters`), their
single-run adapters over filterpy (`single`), the transition (25) and priors (`core`),
the per-beacon bank of the closed loop (`bank`) and a constant-velocity EKF for moving
beacons (`moving`). Imports as `onboard`.
"""

from beaconbot.onboard.estimation.core import (
           REJECT_REASONS,
           polar_cov,
           prior_from_bearing,
           screen,
           transition,
)
from beaconbot.config.names import FILTERS
from beaconbot.onboard.estimation.filters import BatchFilter, make_batch_filter

#: the registry's filter names (config.names.FILTERS)
FILTER_NAMES = tuple(FILTERS)

#: imported on first use: `single` imports filterpy, which imports scipy.stats (1-2 s),
#: and the closed loop runs the N-row family only -- a run that never builds a
#: single-run adapter never pays for it
_LAZY = {"ADAPTERS", "BeaconFilter", "make_filter"}


def __getattr__(name: str):
    if name in _LAZY:
        from beaconbot.onboard.estimation import single
        return getattr(single, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["BatchFilter", "make_batch_filter", "REJECT_REASONS", "polar_cov",
           "prior_from_bearing", "screen", "transition", "ADAPTERS", "BeaconFilter",
           "make_filter", "FILTER_NAMES"]
