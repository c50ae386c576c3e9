"""A bank's filters as one stack of rows: one numpy pass for many beacons.

A filter bank holds one one-row filter per beacon (`bank.FilterBank`), which keeps each
beacon's filter its own object (started at its first bearing, restarted on its own), but
pays numpy's per-call cost once per beacon. Filters of one class, camera and gate whose
step touches only their per-row arrays (the class says which: PREDICT_STATE,
UPDATE_STATE, STATE) are joined into one filter of all their rows, stepped once and split
back; every row's arithmetic is then its own filter's, bit for bit (tests/test_estimation.py
checks each class), and a 1000-beacon arena's frame costs a few numpy passes instead of
a few per beacon. A class stacks only as many filters as pay for the stacking
(`STACK_FROM`): a few are stepped one at a time, with the same numbers.
"""

from __future__ import annotations

import copy

import numpy as np

from beaconbot.onboard.estimation.core import OK, REJECT_REASONS


def _stackable(filters: list, state: str = "PREDICT_STATE",
               op: str = "predict") -> tuple[list[int], list[list[int]]]:
    """Split `filters` into those taken one at a time (indices) and groups of one class
    (with `state`: PREDICT_STATE or UPDATE_STATE), one camera (a single offset) and one
    gate that can be stacked into one filter of all their rows (lists of indices) -- as
    many as the class's STACK_FROM[op] at least, below which one at a time is faster."""
    if len(filters) < 2:        # nothing to stack (a beacon seen alone in its frame)
        return list(range(len(filters))), []
    alone: list[int] = []
    groups: dict[tuple, list[int]] = {}
    single: dict[tuple, bool] = {}      # key -> may stack (a bank shares one camera)
    for k, f in enumerate(filters):
        key = (type(f), id(f.camera), f.gate_nis)
        fits = single.get(key)
        if fits is None:
            fits = single[key] = (getattr(f, state, None) is not None
                                  and np.ndim(f.camera.offset_d) == 0)
        if fits:
            groups.setdefault(key, []).append(k)
        else:
            alone.append(k)
    stacked = []
    for (cls, _, _), ks in groups.items():
        least = cls.STACK_FROM.get(op) if hasattr(cls, "STACK_FROM") else 2
        if least is None or len(ks) < max(2, least):
            alone += ks
        else:
            stacked.append(ks)
    return alone, stacked


def _stack(group: list, names: tuple[str, ...]):
    """One filter holding the rows of every filter in `group` (arrays `names` joined in
    order; everything else shared with the first), and each filter's first row in it."""
    stack = copy.copy(group[0])
    for n in names:
        setattr(stack, n, np.concatenate([getattr(f, n) for f in group]))
    starts = np.cumsum([0] + [getattr(f, names[0]).shape[0] for f in group])
    return stack, starts


def predict_together(filters: list, phi, u) -> None:
    """`predict_transition(phi, u)` of every filter in `filters` (a bank's filters, one
    per beacon): those of one class (with PREDICT_STATE) and one camera are stacked into
    one filter of all their rows, predicted in one numpy pass and split back -- the
    arithmetic of each row is that of its own filter, the cost is one pass instead of one
    per beacon. Shared (2, 2) phi and (2,) u only."""
    phi, u = np.asarray(phi, float), np.asarray(u, float)
    alone, groups = _stackable(filters)
    for k in alone:
        filters[k].predict_transition(phi, u)
    for ks in groups:
        group = [filters[k] for k in ks]
        names = group[0].PREDICT_STATE
        stack, starts = _stack(group, names)
        stack.predict_transition(phi, u)
        for f, a, b in zip(group, starts[:-1], starts[1:]):
            for n in names:
                setattr(f, n, getattr(stack, n)[a:b])


def update_together(filters: list, bearings, sigma: float) -> np.ndarray:
    """`update(bearing, sigma)` of each one-row filter in `filters` with its own bearing
    (rad; a bank's filters of the beacons seen in one frame): those of one class (with
    UPDATE_STATE), camera and gate are stacked into one filter of all their rows, updated
    in one numpy pass and split back -- each row's arithmetic is that of its own filter,
    each filter counts its own bearing, the cost is one pass instead of one per beacon.
    Returns the accepted mask (len(filters),)."""
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0, got {sigma!r}")
    ok = np.zeros(len(filters), bool)
    alone, groups = _stackable(filters, "UPDATE_STATE", "update")
    for k in alone:
        ok[k] = bool(filters[k].update(bearings[k], sigma)[0])
    for ks in groups:
        group = [filters[k] for k in ks]
        names = group[0].UPDATE_STATE
        stack, starts = _stack(group, names)
        if len(group) != stack.n:                   # only one-row filters take one bearing
            raise ValueError("update_together: every filter must hold one row")
        a, code = stack._admit(np.array([bearings[k] for k in ks], float), sigma)
        for f, c in zip(group, code.tolist()):
            if c == OK:
                f.accepted += 1
            elif c >= 0:
                f.rejected[REJECT_REASONS[c]] += 1
        m = code == OK
        if m.any():
            stack._apply(a, sigma, m)
        for f, lo, hi in zip(group, starts[:-1], starts[1:]):
            for n in names:
                setattr(f, n, getattr(stack, n)[lo:hi])
        ok[ks] = m
    return ok


def means_together(filters: list) -> np.ndarray:
    """The means of every filter in `filters`, rows one after the other ((sum of rows, 2),
    body frame, m): those of one class (with PREDICT_STATE) and one camera computed on
    one stack of their STATE rows, element by element the same numbers as each filter's
    own `mean`."""
    return _together(filters, "mean", (0, 2))


def covs_together(filters: list) -> np.ndarray:
    """The covariances of every filter in `filters` as `means_together` gives the means
    ((sum of rows, 2, 2), m^2), the same numbers as each filter's own `cov`."""
    return _together(filters, "cov", (0, 2, 2))


def _together(filters: list, prop: str, empty: tuple) -> np.ndarray:
    out: list = [None] * len(filters)
    alone, groups = _stackable(filters, op="read")
    for k in alone:
        out[k] = getattr(filters[k], prop)
    for ks in groups:
        group = [filters[k] for k in ks]
        stack, starts = _stack(group, group[0].STATE)
        m = getattr(stack, prop)
        for k, a, b in zip(ks, starts[:-1], starts[1:]):
            out[k] = m[a:b]
    return np.concatenate(out) if out else np.zeros(empty)


__all__ = ["predict_together", "update_together", "means_together", "covs_together"]
