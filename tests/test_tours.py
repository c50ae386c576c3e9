"""The heap's tours (beaconbot/tours.py): a local search move's change of cost equals the
tour's cost recomputed, plan_order gives a permutation no worse than where it started
(the nearest-neighbour tour, or the earlier order it is given), on generated points."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from beaconbot.tours import _nearest_neighbour_order, _Tour, plan_order, tour_cost

points = st.integers(3, 14).flatmap(lambda n: st.lists(
    st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=n, max_size=n))
radii = st.sampled_from([0.0, 0.08, 0.5])


@settings(max_examples=300, deadline=None)
@given(points, radii, st.randoms(use_true_random=False))
def test_a_moves_change_of_cost_is_the_recomputed_cost(pts, r, rnd):
    """For points apart from each other and from the start (as beacons are: a zero-length
    edge has no heading, and reversing it would change the turns)."""
    pts = np.array(pts)
    n = len(pts)
    every = np.vstack([pts, [[0.0, 0.0]]])
    gaps = np.hypot(*(every[:, None, :] - every[None, :, :]).transpose(2, 0, 1))
    assume(np.min(gaps + np.eye(n + 1)) > 1e-3)
    order = list(range(n))
    rnd.shuffle(order)
    tour = _Tour(pts, order, r)
    base = tour_cost(pts, order, turn_radius=r)
    i, j = sorted(rnd.sample(range(1, n + 1), 2))
    rev = _Tour(pts, order, r)
    rev.reverse(i, j)
    assert abs(tour.delta_reverse(i, j) - (tour_cost(pts, rev.order, turn_radius=r) - base)) < 1e-9
    v, w = rnd.randrange(n), rnd.randrange(n + 1)      # n: the start
    if w != v and w != tour._before(v):
        moved = _Tour(pts, order, r)
        moved.move(v, w)
        assert moved.seq[moved.pos[w] + 1] == v and sorted(moved.order) == list(range(n))
        assert abs(tour.delta_move(v, w) - (tour_cost(pts, moved.order, turn_radius=r) - base)) < 1e-9


@settings(max_examples=60, deadline=None)
@given(st.integers(9, 120), st.integers(0, 2**31), radii)
def test_plan_order_improves_on_where_it_starts(n, seed, r):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-10, 10, (n, 2))
    order = plan_order(pts, turn_radius=r)
    assert sorted(order) == list(range(n))
    nn = _nearest_neighbour_order(pts)
    assert tour_cost(pts, order, turn_radius=r) <= tour_cost(pts, nn, turn_radius=r) + 1e-9
    # re-planning: points moved a little, a few new ones and an index out of range
    moved = pts + rng.normal(0, 0.05, pts.shape)
    start = [k for k in order if k < n - 3] + [n + 5]
    again = plan_order(moved, turn_radius=r, start=start)
    assert sorted(again) == list(range(n))
    kept = _Tour.from_start(moved, start, r)[0].order
    assert tour_cost(moved, again, turn_radius=r) <= tour_cost(moved, kept, turn_radius=r) + 1e-9


def test_a_thousand_points_are_ordered():
    """The local search is linear a sweep: a 1000-beacon heap gets an order (it took
    cubic time before)."""
    pts = np.random.default_rng(1).uniform(-20, 20, (1000, 2))
    order = plan_order(pts, turn_radius=0.08)
    assert sorted(order) == list(range(1000))
    nn = _nearest_neighbour_order(pts)
    assert tour_cost(pts, order, turn_radius=0.08) < 0.95 * tour_cost(pts, nn, turn_radius=0.08)
