"""The anonymous-bearings tracker's components (beaconbot/onboard/tracking/): the
associators (the default global nearest neighbour and association by the truth), the
registry's entry point, and the tracker's parameters living on its components."""

import math

import numpy as np
import pytest

from beaconbot.config.names import ASSOCIATORS, resolve
from beaconbot.config.schema import CameraConfig
from beaconbot.geometry import CameraGeometry, world_to_body
from beaconbot.onboard.estimation.core import transition
from beaconbot.onboard.tracking.associator import (
    Association, GlobalNearestNeighbour, TruthAssociator)
from beaconbot.onboard.tracking.tracker import Tracker
from beaconbot.sensors.camera import BearingSensor

D, FOV = 0.1, 60.0
#: two posts nearly on one line of sight (0.6 deg apart from the start), two more, and
#: a robot driving straight along x at 0.15 m/s: parallax opens the pair up slowly
POSTS = np.array([(3.0, 0.30), (4.2, 0.44), (3.5, -0.8), (4.5, 1.2)])


def _drive(tracker, *, T=12.0, seed=0, truth=True):
    """Drive the scene at 5 Hz, feeding `tracker` each frame's anonymous bearings (with
    their true beacon indices when `truth`); return [(FrameResult, identities)]."""
    cfg = CameraConfig(rate_hz=5.0, noise_deg=0.5, fov_deg=FOV, identities=False,
                       detection_probability=0.9, clutter_rate=1.0, offset_d=D)
    sensor = BearingSensor(cfg, np.random.default_rng(seed))
    v, dt = 0.15, 0.2
    Phi, u = transition(v, 0.0, dt)
    out = []
    for k in range(int(round(T / dt)) + 1):
        if k:
            tracker.predict_transition(Phi, u)
        body = world_to_body(POSTS, np.array([v * dt * k, 0.0, 0.0]))
        meas = sensor.frame(k * dt, body, list(range(len(POSTS))))
        true_b = sensor.geometry.bearing(body)
        ids = [-1 if not np.isfinite(m.bearing_true)
               else int(np.argmin(np.abs(true_b - m.bearing_true))) for m in meas]
        res = tracker.update(k * dt, [m.bearing for m in meas], ids if truth else None)
        out.append((res, ids))
    return out


def _tracker(**kw):
    return Tracker(CameraGeometry(D, FOV), math.radians(0.5), **kw)


def test_registry_names_the_global_nearest_neighbour():
    assert resolve(ASSOCIATORS["gnn"]) is GlobalNearestNeighbour
    assert isinstance(_tracker().associator, GlobalNearestNeighbour)


def test_truth_associator_feeds_each_track_only_its_own_beacon():
    """Association by the truth: every bearing a track takes is its own beacon's, clutter
    starts no track, no two live tracks share a beacon, and every post ends up confirmed."""
    tr = _tracker(associator=TruthAssociator())
    frames = _drive(tr)
    n_clutter = sum(i < 0 for _, ids in frames for i in ids)
    assert n_clutter > 20                                  # there was clutter to drop
    source = {}
    for res, ids in frames:
        for tid in res.born:
            source[tid] = tr.track(tid).source
        for tid, j in res.assigned.items():
            assert ids[j] == source[tid] >= 0              # never another beacon's bearing
        live = [t.source for t in tr.tracks]
        assert len(live) == len(set(live))                 # one track per beacon at most
    assert all(s >= 0 for s in source.values())            # clutter started nothing
    assert tr._next_id == len(POSTS)       # here each post's first bearing, and no other
    assert sorted(t.source for t in tr.tracks if t.confirmed) == [0, 1, 2, 3]


def test_truth_associator_needs_identities():
    tr = _tracker(associator=TruthAssociator())
    with pytest.raises(ValueError, match="identities"):
        tr.update(0.0, [0.1])


def test_the_default_associator_ignores_identities():
    """The same scene with and without the bearings' identities: the same tracks, bit for
    bit (the identities are only kept as each track's `source`)."""
    a, b = _tracker(), _tracker()
    ra, rb = _drive(a, truth=True), _drive(b, truth=False)
    assert [vars(x) for x, _ in ra] == [vars(x) for x, _ in rb]
    assert [t.id for t in a.tracks] == [t.id for t in b.tracks]
    for ta, tb in zip(a.tracks, b.tracks):
        assert np.array_equal(ta.mean, tb.mean) and np.array_equal(ta.cov, tb.cov)
        assert tb.source is None and ta.source is not None


def test_a_plugged_associator_gets_the_screened_bearings_identities():
    """Screened-out bearings (NaN, outside the view) take their identities with them; the
    associator's columns map back to the frame's own bearing indices."""
    seen = []

    class FirstTrackTakesTheLast:
        def associate(self, hypotheses, tracks, identities=None):
            seen.append(identities)
            D = hypotheses.gated.shape[1]
            if tracks:
                return Association({0: D - 1}, list(range(D - 1)))
            return Association({}, list(range(D)))

    tr = _tracker(associator=FirstTrackTakesTheLast())
    tr.update(0.0, [0.1])
    res = tr.update(0.2, [0.2, math.nan, 2.0, 0.1], [7, 8, 9, 3])
    assert seen[-1] == [7, 3] and res.rejected == 2
    assert res.assigned == {0: 3} and res.born == [1]


def test_parameters_are_read_and_set_through_the_components():
    tr = _tracker(gate=5.0, confirm=(2, 3), jump_gate=0.0, init_exclusion=9.0)
    assert tr.hypothesiser.gate == 5.0 and tr.deleter.confirm == (2, 3)
    assert tr.jump_check.gate == 0.0 and tr.initiator.exclusion == 9.0
    tr.p_detect = 0.5
    assert tr.hypothesiser.p_detect == 0.5 and tr.p_detect == 0.5


def test_with_m_1_a_track_is_confirmed_at_birth():
    tr = _tracker(confirm=(1, 1))
    res = tr.update(0.0, [0.1])
    assert res.born == res.confirmed == [0] and tr.track(0).confirmed_at == 0.0
