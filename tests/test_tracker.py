"""Multi-beacon tracker from anonymous bearings (issue 7): kinematic runs in numpy, bearings
from `BearingSensor` with identities off, missed detections and clutter."""

import math

import numpy as np
import pytest

from beaconbot.config.schema import CameraConfig
from beaconbot.geometry import CameraGeometry, world_to_body
from beaconbot.onboard.estimation.core import transition
from beaconbot.onboard.tracking.tracker import Tracker
from beaconbot.sensors.camera import BearingSensor
from beaconbot.studies.track_metrics import gospa, score_tracks

D, FOV = 0.1, 60.0


def _run(beacons_world, vw, *, T, pd=1.0, clutter=0.0, seed=0, rate=5.0, sub=10, **kw):
    """Drive the robot with (v, omega)(t) from the origin; return the tracker, the per-frame
    (confirmed ids, means, truth ids, true body positions) and, per track id, the true
    origin of every bearing it was given (beacon index, -1 = clutter)."""
    cfg = CameraConfig(rate_hz=rate, noise_deg=0.5, fov_deg=FOV, identities=False,
                       detection_probability=pd, clutter_rate=clutter, offset_d=D)
    sensor = BearingSensor(cfg, np.random.default_rng(seed))
    tr = Tracker(CameraGeometry(D, FOV), cfg.sigma, **kw)
    B = np.asarray(beacons_world, float).reshape(-1, 2)
    pose, t, h = np.zeros(3), 0.0, 1.0 / rate / sub
    steps, origins = [], {}
    for k in range(int(round(T * rate)) + 1):
        if k:
            Phi, u = np.eye(2), np.zeros(2)
            for _ in range(sub):
                v, om = vw(t)
                P1, u1 = transition(v, om, h)
                Phi, u = P1 @ Phi, P1 @ u + u1
                th = om * h
                if abs(om) > 1e-12:
                    pose[0] += v / om * (math.sin(pose[2] + th) - math.sin(pose[2]))
                    pose[1] -= v / om * (math.cos(pose[2] + th) - math.cos(pose[2]))
                else:
                    pose[:2] += v * h * np.array([math.cos(pose[2]), math.sin(pose[2])])
                pose[2] += th
                t += h
            tr.predict_transition(Phi, u)
        body = world_to_body(B, pose)
        meas = sensor.frame(t, body, list(range(len(B))))
        assert all(m.beacon == -1 for m in meas)          # anonymous
        res = tr.update(t, [m.bearing for m in meas])
        true_b = sensor.geometry.bearing(body)
        for tid, j in res.assigned.items():
            bt = meas[j].bearing_true
            o = -1 if not np.isfinite(bt) else int(np.argmin(np.abs(true_b - bt)))
            origins.setdefault(tid, []).append(o)
        ct = tr.confirmed_tracks()
        steps.append(([c[0] for c in ct], np.array([c[1] for c in ct]).reshape(-1, 2),
                      list(range(len(B))), body))
    return tr, steps, origins


def test_gospa_by_hand():
    g = gospa([[0.0, 0.0], [5.0, 5.0]], [[0.3, 0.4], [1.0, 1.0], [9.0, 9.0]], c=1.0, p=2)
    # one pair at 0.5 m, one false estimate, two missed truths: 0.25 + 0.5 * 3
    assert g.distance == pytest.approx(math.sqrt(0.25 + 1.5))
    assert (g.missed, g.false, g.pairs) == (2, 1, [(0, 0)])
    assert gospa([], [], c=1.0).distance == 0.0


def test_score_counts_switches_breaks_and_false_tracks():
    y = np.array([[0.0, 0.0], [3.0, 0.0]])
    steps = [([1, 2], y, [0, 1], y), ([2, 1], y, [0, 1], y),      # two switches
             ([2], y[:1], [0, 1], y),                              # truth 1 lost: a break
             ([2, 7], np.array([[0.0, 0.0], [20.0, 0.0]]), [0, 1], y)]  # 7 never matches
    s = score_tracks(steps, c=1.0)
    assert s.switches == 2 and s.breaks == 1 and s.false_tracks == [7]


def test_two_beacons_at_nearly_the_same_bearing_give_two_tracks_without_swap():
    # 0.56 deg apart at the start (about one sigma), 2.5 m and 5 m away; a gentle arc
    # opens them up by parallax
    tr, steps, origins = _run([(2.5, 0.0), (5.0, 0.05)], lambda t: (0.15, 0.04), T=12,
                              pd=0.9, seed=3)
    ids, means, _, truth = steps[-1]
    assert len(ids) == 2
    late = len(steps) // 3
    seen = []
    for tid in ids:
        o = [x for x in origins[tid] if x >= 0][-(len(steps) - late) // 2:]
        assert len(set(o)) == 1, f"track {tid} took bearings of both beacons late: {o}"
        seen.append(o[0])
    assert sorted(seen) == [0, 1]
    # once the ranges have converged (last third), the GOSPA pairing never changes
    s = score_tracks(steps[2 * late:], c=1.0)
    assert s.switches == 0 and s.breaks == 0
    assert gospa(means, truth, c=1.0).missed == 0


def test_beacon_leaving_and_reentering_the_view_keeps_its_track():
    # heading swings +-2 rad: the beacon is out of the 60 deg view most of the time
    vw = lambda t: (0.05, 0.6 * math.cos(0.3 * t))
    tr, steps, origins = _run([(3.0, 0.2)], vw, T=30, pd=0.9, clutter=0.5, seed=1)
    in_view = [bool(CameraGeometry(D, FOV).in_fov(s[3][0])) for s in steps]
    # it really leaves and comes back (several times)
    changes = sum(a != b for a, b in zip(in_view, in_view[1:]))
    assert changes >= 4
    confirmed_ids = {i for s in steps for i in s[0]}
    assert len(confirmed_ids) == 1                       # one track, never a new one
    (tid,) = confirmed_ids
    first = next(k for k, s in enumerate(steps) if s[0])
    assert all(s[0] == [tid] for s in steps[first:])     # kept while out of view
    # and it was updated again after coming back into view
    back = [k for k in range(first + 1, len(steps)) if in_view[k] and not in_view[k - 1]]
    assert back
    assert tr.track(tid).last_seen >= back[-1] / 5.0 - 1e-9
    assert gospa(steps[-1][1], steps[-1][3], c=0.5).distance < 0.2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_clutter_only_gives_no_confirmed_track(seed):
    tr, steps, _ = _run([], lambda t: (0.15, 0.12 * math.cos(0.4 * t)), T=60, pd=0.9,
                        clutter=1.0, seed=seed)
    assert tr._next_id > 200                         # clutter did start tentative tracks
    assert all(not s[0] for s in steps)
    assert score_tracks(steps).false_tracks == []


@pytest.mark.parametrize("seed", [0, 3])
def test_five_beacons_with_misses_and_clutter_are_all_tracked(seed):
    B = [(3.5, 1.3), (4.5, 0.7), (5.5, 0.0), (4.5, -0.8), (3.5, -1.4)]
    tr, steps, origins = _run(B, lambda t: (0.15, 0.12 * math.cos(0.4 * t)), T=14, pd=0.9,
                              clutter=1.0, seed=seed)
    s = score_tracks(steps, c=1.0)
    # at the end: every beacon has exactly one confirmed track, no false one
    assert s.missed[-1] == 0 and s.false[-1] == 0
    assert len(steps[-1][0]) == 5
    # GOSPA (c = 1 m, p = 2) over five beacons: per-beacon RMS error under 0.35 m
    assert s.gospa[-1] < 0.35 * math.sqrt(5)
    # no track was fed by two different beacons
    for tid in steps[-1][0]:
        assert len({x for x in origins[tid] if x >= 0}) == 1


@pytest.mark.parametrize("jump_gate", [0.0, 40.0])
def test_a_track_dragged_off_its_beacon_is_put_back(jump_gate):
    # a confirmed track, then ten frames whose one bearing lies 2.4 sqrt(S) to the same
    # side of its prediction: inside the gate every frame, as another beacon's bearings
    # are while the two lines of sight cross. Static robot: nothing but that pull moves it
    tr, _, _ = _run([(2.0, 0.4)], lambda t: (0.3, 0.4 * math.sin(t)), T=4, jump_gate=jump_gate)
    (tid, m0, _), = tr.confirmed_tracks()
    track, t = tr.track(tid), tr.t
    for _ in range(10):
        t += 0.2
        ahat, S = tr._predicted(track)
        tr.update(t, [ahat + 2.4 * math.sqrt(S)])
    moved = float(np.hypot(*(track.mean - m0)))
    if jump_gate:
        assert moved < 0.05 and track.reverts >= 1       # put back to its snapshot
    else:
        assert moved > 0.5 and track.reverts == 0        # dragged away


def test_tracker_estimates_bind_tracks_to_card_slots_and_free_slots():
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    B = np.array([(3.5, 1.3), (4.5, 0.7), (5.5, 0.0), (4.5, -0.8), (3.5, -1.4)])
    tr, steps, origins = _run(B, lambda t: (0.15, 0.12 * math.cos(0.4 * t)), T=14, pd=0.9,
                              clutter=1.0, seed=0)
    # the robot's pose at the end, from the true body positions (odometry without drift)
    body = steps[-1][3]
    head = math.atan2(*(B[1] - B[0])[::-1]) - math.atan2(*(body[1] - body[0])[::-1])
    c, s = math.cos(head), math.sin(head)
    pos = B[0] - np.array([c * body[0, 0] - s * body[0, 1], s * body[0, 0] + c * body[0, 1]])
    card = B + np.random.default_rng(5).uniform(-0.2, 0.2, B.shape)   # a rough card
    ad = TrackerEstimates(5, mode="card", card_world=card, card_sigma=0.3)
    est = ad.estimates(tr, 14.0, odo=(pos[0], pos[1], head))
    assert est.known.all()
    for tid, slot in ad.slot_of.items():
        assert {x for x in origins[tid] if x >= 0} == {slot}
    assert np.all(np.linalg.norm(est.mean - body, axis=1) < 0.5)
    free = TrackerEstimates(5, mode="free")
    e2 = free.estimates(tr, 14.0)
    assert e2.known.all() and sorted(free.slot_of.values()) == [0, 1, 2, 3, 4]
    assert np.isfinite(e2.last_seen).all()


def test_missed_frames_are_counted_per_track():
    tr = Tracker(CameraGeometry(D, FOV), math.radians(0.5), confirm=(2, 2), delete_after=3)
    for k in range(3):
        tr.update(0.2 * k, [0.1])
    (tid, _, _), = tr.confirmed_tracks()
    tr.update(0.6, [])
    tr.update(0.8, [-0.4])           # far from the track: a new tentative, a miss for tid
    assert tr.track(tid).since_hit == 2 and tr.track(tid).misses == 2
    tr.update(1.0, [])
    assert tr.track(tid) is None     # deleted after 3 in-view misses


def test_a_track_predicted_out_of_view_takes_no_bearing():
    """A confirmed track beside the robot (predicted far outside the view, with a bearing
    spread of tens of degrees) must not capture a bearing inside the view: that bearing is
    another beacon's. It starts a track of its own."""
    cam = CameraGeometry(D, FOV)
    tr = Tracker(cam, math.radians(0.5), confirm=(2, 2))
    for k in range(3):
        tr.update(0.2 * k, [0.4])
    (tid, m, _), = tr.confirmed_tracks()
    # the robot turns left by 90 deg: the track is now at about -67 deg, far out of view
    c, s = math.cos(math.radians(90)), math.sin(math.radians(90))
    tr.predict_transition(np.array([[c, s], [-s, c]]), np.zeros(2))
    tr.tracks[0].filt.Q[:, 0, 0] = math.radians(40) ** 2      # a wide bearing spread
    res = tr.update(0.8, [math.radians(20)])       # NIS = (87 / 40)^2 = 4.7: inside the gate
    assert tid not in res.assigned and len(res.born) == 1


def test_a_stale_wide_track_does_not_stop_new_tracks():
    """init_exclusion applies only to well-predicted tracks in view: a confirmed track whose
    bearing spread has grown to tens of degrees does not keep new beacons from being tracked."""
    cam = CameraGeometry(D, FOV)
    tr = Tracker(cam, math.radians(0.5), confirm=(2, 2))
    for k in range(3):
        tr.update(0.2 * k, [0.0])
    c, s = math.cos(math.radians(60)), math.sin(math.radians(60))
    tr.predict_transition(np.array([[c, s], [-s, c]]), np.zeros(2))   # now at about -60 deg
    tr.tracks[0].filt.Q[:, 0, 0] = math.radians(25) ** 2
    res = tr.update(0.8, [math.radians(15)])       # NIS = (75 / 25)^2 = 9 < 15.1
    assert len(res.born) == 1


class _FakeTracker:
    """Confirmed tracks given directly: (id, mean (2,), cov (2, 2)) in the body frame."""

    def __init__(self, tracks, hits=100):
        self.tracks = tracks
        self.hits = hits            # bearings every track has had

    def confirmed_tracks(self):
        return [(i, np.asarray(m, float), np.asarray(P, float)) for i, m, P in self.tracks]

    def track(self, tid):
        class T:
            last_seen, since_hit, hits = 0.0, 0, self.hits
        return T()


def test_gates_mode_pairs_the_nearest_gate_and_retires_passed_posts():
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good, poor = 0.05 ** 2 * np.eye(2), np.diag([1.0, 0.01])
    # gate 1 at x = 1.5 (posts 0.8 apart), gate 2 at x = 3.0; a far post of gate 2 on
    # nearly the line of sight of a post of gate 1; a clutter track far away
    tracks = [(10, (1.5, -0.4), good), (11, (1.5, 0.4), good), (12, (3.0, -0.1), good),
              (13, (3.0, 0.7), good), (14, (9.0, 0.5), poor)]
    ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
    est = ad.estimates(_FakeTracker(tracks), 1.0, stage=0)
    assert ad.slot_of == {10: 0, 11: 1}
    assert est.known.tolist() == [True, True, False, False]
    assert est.course == 0.0 and est.look is None
    # the robot drove 2 m on: gate 1 is behind; stage 1 binds gate 2, never gate 1 again
    moved = [(i, (m[0] - 2.0, m[1]), P) for i, m, P in tracks]
    est = ad.estimates(_FakeTracker(moved), 5.0, stage=1, odo=(2.0, 0.0, 0.0))
    assert ad.slot_of == {12: 2, 13: 3} and {10, 11} <= ad.retired
    np.testing.assert_allclose(est.mean[2], (1.0, -0.1))


def test_gates_mode_looks_for_the_partner_of_a_lone_post_first():
    """A post nearer than any pair, known well enough for a pair but not for a half gate's
    anchor (HALF_SIGMA), has its partner out of sight: no farther gate is bound; `look`
    points to where the partner would be, and the planner turns there."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good, fair = 0.05 ** 2 * np.eye(2), 0.15 ** 2 * np.eye(2)
    tracks = [(1, (1.2, 0.5), fair), (2, (3.0, -0.4), good), (3, (3.0, 0.4), good)]
    ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                          fov_half=math.radians(30))
    est = ad.estimates(_FakeTracker(tracks), 1.0, stage=0)
    assert not est.known.any() and ad.slot_of == {}
    assert est.look is not None and abs(est.look[0] - 1.2) < 1e-9
    assert abs(abs(est.look[1] - 0.5) - 0.875) < 1e-9


def test_gates_mode_does_not_skip_to_the_gate_after_next():
    """After a gate is passed, a pair more than GATE_SPACING_MAX beyond it is the gate after
    next (the next one's posts are not yet located): it is not bound, and the robot
    explores on; a pair within that distance is."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    ad = TrackerEstimates(6, mode="gates", stages=[(0, 1), (2, 3), (4, 5)], camera_d=D)
    gate0 = [(1, (1.5, -0.4), good), (2, (1.5, 0.4), good)]
    ad.estimates(_FakeTracker(gate0), 1.0, stage=0)
    assert ad.slot_of == {1: 0, 2: 1}
    # passed gate 0 at x = 1.5; the robot is at x = 1.6. Gate 1 (at x = 3.0) is not yet
    # tracked; gate 2 at x = 4.5 is, 3.0 m beyond the passed gate
    far = [(5, (4.5 - 1.6, -0.4), good), (6, (4.5 - 1.6, 0.4), good)]
    est = ad.estimates(_FakeTracker([(i, (m[0] - 1.6, m[1]), P) for i, m, P in gate0] + far),
                       5.0, stage=1, odo=(1.6, 0.0, 0.0))
    assert ad.slot_of == {} and not est.known.any()
    # gate 1 comes into view, 1.5 m beyond the passed gate: it is bound
    near = [(3, (3.0 - 1.6, -0.4), good), (4, (3.0 - 1.6, 0.4), good)]
    est = ad.estimates(_FakeTracker(near + far), 5.2, stage=1, odo=(1.6, 0.0, 0.0))
    assert ad.slot_of == {3: 2, 4: 3}
    # switched off, the far gate is taken at once (the old behaviour)
    ad2 = TrackerEstimates(6, mode="gates", stages=[(0, 1), (2, 3), (4, 5)], camera_d=D)
    ad2.GATE_SPACING_MAX = 0.0
    ad2.estimates(_FakeTracker(gate0), 1.0, stage=0)
    ad2.estimates(_FakeTracker([(i, (m[0] - 1.6, m[1]), P) for i, m, P in gate0] + far),
                  5.0, stage=1, odo=(1.6, 0.0, 0.0))
    assert ad2.slot_of == {5: 2, 6: 3}


def _along_sight(m, sd_range, sd_across=0.01):
    """Covariance of a bearing-only track at body point m: sd_range along the line of sight
    from O', sd_across across it."""
    u = np.asarray(m, float) / np.hypot(*m)
    v = np.array([-u[1], u[0]])
    return sd_range ** 2 * np.outer(u, u) + sd_across ** 2 * np.outer(v, v)


def test_gates_mode_passes_a_half_gate_on_the_side_of_the_partners_sight_line():
    """A well-known post whose partner is known only in bearing (its range still poor) is a
    half gate: the partner slot is put GATE_NOMINAL along the gate line on the side where
    the poorly known track can be the partner, so the robot drives through the gate on
    that side instead of exploring past it. When the partner's range firms up, the real
    pair takes over."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    post, partner = (1.2, 0.5), (1.4, 1.5)        # the partner's estimate: 0.2 m too far
    tracks = [(1, post, good), (2, partner, _along_sight(partner, 0.5))]
    ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                          fov_half=math.radians(30))
    ad.HALF_SIDE = "witness"
    est = ad.estimates(_FakeTracker(tracks), 1.0, stage=0)
    assert est.look is None and est.known.tolist() == [True, True, False, False]
    assert ad.slot_of == {1: 0}                   # the post on the right takes slot a
    np.testing.assert_allclose(est.mean[0], post)
    np.testing.assert_allclose(est.mean[1], (1.2, 0.5 + TrackerEstimates.GATE_NOMINAL))
    # mirrored: the partner's sight line on the right of the post
    mirror = [(1, (1.2, -0.5), good), (2, (1.4, -1.5), _along_sight((1.4, -1.5), 0.5))]
    ad_m = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
    ad_m.HALF_SIDE = "witness"
    est = ad_m.estimates(_FakeTracker(mirror), 1.0, stage=0)
    assert ad_m.slot_of == {1: 1}
    np.testing.assert_allclose(est.mean[0], (1.2, -0.5 - TrackerEstimates.GATE_NOMINAL))
    # the partner's range firms up: the real pair is bound, no virtual post is left
    est = ad.estimates(_FakeTracker([(1, post, good), (2, (1.2, 1.35), good)]), 1.2, stage=0)
    assert ad.slot_of == {1: 0, 2: 1} and ad.virtual is None
    np.testing.assert_allclose(est.mean[1], (1.2, 1.35))
    # switched off: the lone post makes the robot look for its partner (the old behaviour)
    ad_off = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                              fov_half=math.radians(30))
    ad_off.HALF_GATES = False
    est = ad_off.estimates(_FakeTracker(tracks), 1.0, stage=0)
    assert not est.known.any() and est.look is not None


def test_gates_mode_puts_a_half_gates_partner_on_the_course_axis_side():
    """HALF_SIDE "axis": the virtual partner of a lone post goes to the side of the course
    axis (the start line), whatever other tracks suggest: a post left of the axis has its
    partner on its right, also after the robot has moved and turned; a post right of the
    axis has it on its left. Only a post within AXIS_MARGIN of the axis goes by the
    witness."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    nominal = TrackerEstimates.GATE_NOMINAL
    # a poorly known track on the far side would have been the witness for the left side
    witness = (2, (1.4, 1.5), _along_sight((1.4, 1.5), 0.5))
    ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
    assert ad.HALF_SIDE == "axis"
    est = ad.estimates(_FakeTracker([(1, (1.2, 0.5), good), witness]), 1.0, stage=0)
    assert ad.slot_of == {1: 1} and ad.virtual[0] == 0     # the post on the left: slot b
    np.testing.assert_allclose(est.mean[0], (1.2, 0.5 - nominal))
    # the robot at (0.3, 0.6) in the start frame, turned 0.3 rad left: the post at
    # start-frame (1.5, -0.1) is right of the axis, though left of the robot's heading
    th = 0.3
    c, s = math.cos(th), math.sin(th)
    d = np.array([1.5 - 0.3, -0.1 - 0.6])
    body = (c * d[0] + s * d[1], -s * d[0] + c * d[1])
    ad2 = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
    est = ad2.estimates(_FakeTracker([(1, body, good)]), 1.0, stage=0, odo=(0.3, 0.6, th))
    assert ad2.slot_of == {1: 0} and ad2.virtual == (1, 1, 1)
    # the partner lies GATE_NOMINAL along the gate line (square to the course), to the left
    from beaconbot.geometry import pose_compose
    start_frame = pose_compose((0.3, 0.6, th), (*est.mean[1], 0.0))[:2]
    np.testing.assert_allclose(start_frame, (1.5, -0.1 + nominal), atol=1e-9)
    # a post within AXIS_MARGIN of the axis: the witness decides (here: the left)
    ad3 = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
    near_axis = 0.5 * TrackerEstimates.AXIS_MARGIN
    witness = (2, (1.4, near_axis + 1.0), _along_sight((1.4, near_axis + 1.0), 0.5))
    ad3.estimates(_FakeTracker([(1, (1.2, near_axis), good), witness]), 1.0, stage=0)
    assert ad3.slot_of == {1: 0} and ad3.virtual == (1, 1, 1)


def test_gates_mode_alternates_a_half_gates_centre_across_the_axis():
    """ALTERNATE: a lone post within GATE_NOMINAL / 2 of the axis could have its gate's
    centre on either side of the axis; a slalom alternates, so the centre goes across the
    axis from the centre of the gate passed last. Here gate 0 was centred 0.3 m right of
    the axis and the next post is 0.1 m left of it: its partner goes to its left (the axis
    rule alone would have put it on its right, centring the gate right of the axis again).
    Switched off, the axis rule decides."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)

    def side_after(gate0_y, post_y, alternate=True, others=()):
        """The half-gate side of a post at start-frame (3.0, post_y), with the robot at
        (1.7, 0) just through gate 0 (posts at x = 1.5, y = gate0_y)."""
        ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
        ad.ALTERNATE = alternate
        gate0 = [(1, (1.5, gate0_y[0]), good), (2, (1.5, gate0_y[1]), good)]
        ad.estimates(_FakeTracker(gate0), 1.0, stage=0)
        behind = [(i, (m[0] - 1.7, m[1]), P) for i, m, P in gate0]
        ad.estimates(_FakeTracker(behind + [(3, (1.3, post_y), good), *others]), 5.0,
                     stage=1, odo=(1.7, 0.0, 0.0))
        assert ad.virtual is not None and ad.virtual[1] == 3
        return ad.virtual[2]

    assert side_after((-0.75, 0.15), 0.1) == 1
    assert side_after((-0.75, 0.15), 0.1, alternate=False) == -1
    # a gate centred on the axis is on neither side (ALTERNATE_MARGIN): after a gate
    # centred 0.4 m left of it, the post 0.4 m right of the axis keeps its partner on its
    # left (the other side would centre the gate 0.8 m right of the axis)
    assert side_after((0.0, 0.8), -0.4) == 1
    # a post on the axis (within AXIS_MARGIN), a witness on its right: after a gate
    # centred right of the axis the centre goes left of it, whatever the witness says
    witness = (4, (1.5, -1.0), _along_sight((1.5, -1.0), 0.5))
    assert side_after((-0.75, 0.15), 0.02, others=[witness]) == 1
    assert side_after((-0.75, 0.15), 0.02, alternate=False, others=[witness]) == -1


def test_gates_mode_keeps_the_start_heading_as_the_course_of_a_straight_slalom():
    """The course direction after a gate is the start heading (the slalom is straight), not
    the robot's own heading through the gate, which may be askew; switched off, it is."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    gate0 = [(1, (1.5, -0.4), good), (2, (1.5, 0.4), good)]
    for straight, want in ((True, -0.4), (False, 0.0)):
        ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
        ad.STRAIGHT_COURSE = straight
        ad.estimates(_FakeTracker(gate0), 1.0, stage=0)
        # through gate 0 at a heading of 0.4 rad: the robot's course reads -0.4 rad in its
        # own frame when the slalom is straight, 0 when it follows the robot's heading
        est = ad.estimates(_FakeTracker([]), 5.0, stage=1, odo=(1.7, 0.1, 0.4))
        assert est.course == pytest.approx(want)


def test_gates_mode_does_not_retire_the_next_gate_when_the_robot_faces_away():
    """Posts are "left behind" by their place along the course, not along the robot's
    heading: with the robot turned 150 deg off the course (looking for a partner), the next
    gate's posts lie behind its axle but ahead along the course. They stay candidates, and
    are bound once the robot faces the course again; measured along the heading (switched
    off) they are retired for good and never bound."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    gate = [(1, (1.5, -0.4), good), (2, (1.5, 0.4), good)]   # 1.5 m ahead on the course
    th = math.radians(150)                         # the robot's heading in the start frame
    c, s = math.cos(th), math.sin(th)
    turned = [(i, (c * x + s * y, -s * x + c * y), P) for i, (x, y), P in gate]
    assert all(m[0] < -TrackerEstimates.BEHIND for _, m, _ in turned)   # behind the axle
    for along, retired in ((True, set()), (False, {1, 2})):
        ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
        ad.BEHIND_ALONG_COURSE = along
        ad.estimates(_FakeTracker(turned), 1.0, stage=0, odo=(0.0, 0.0, th))
        assert ad.retired == retired
        ad.estimates(_FakeTracker(gate), 2.0, stage=0, odo=(0.0, 0.0, 0.0))
        assert (ad.slot_of == {1: 0, 2: 1}) is along


def test_gates_mode_goes_back_a_stage_when_a_half_gate_was_short_of_the_real_gate():
    """A half gate on a wrong anchor can be "passed" short of the real gate. When the gate
    found next lies much nearer beyond it than gates are spaced (REDO_SPACING), it is the
    same gate: `redo` asks the planner to go back a stage, and at that stage the gate is
    bound again; after a pass between real posts (a pair) nothing is redone."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    ad = TrackerEstimates(6, mode="gates", stages=[(0, 1), (2, 3), (4, 5)], camera_d=D)
    # stage 0: a lone post 0.8 m ahead (a wrong track): a half gate
    ad.estimates(_FakeTracker([(1, (0.8, 0.3), good)]), 1.0, stage=0)
    assert ad.virtual is not None
    # "passed" at x = 0.8; the real gate's posts show up at x = 1.4 in the start frame
    real = [(2, (1.4 - 0.9, -0.4), good), (3, (1.4 - 0.9, 0.45), good)]
    anchor = [(1, (0.8 - 0.9, 0.3), good)]
    est = ad.estimates(_FakeTracker(anchor + real), 2.0, stage=1, odo=(0.9, 0.0, 0.0))
    assert est.redo and ad.slot_of == {}
    est = ad.estimates(_FakeTracker(real), 2.1, stage=0, odo=(0.9, 0.0, 0.0))
    assert not est.redo and ad.slot_of == {2: 0, 3: 1}
    # through that pair: the next gate 1.5 m on is bound, no redo
    nxt = [(4, (2.9 - 1.5, -0.4), good), (5, (2.9 - 1.5, 0.45), good)]
    est = ad.estimates(_FakeTracker(nxt), 4.0, stage=1, odo=(1.5, 0.0, 0.0))
    assert not est.redo and ad.slot_of == {4: 2, 5: 3}
    # a pair just 0.6 m beyond a pair passed is not redone either
    close = [(6, (3.5 - 3.0, -0.4), good), (7, (3.5 - 3.0, 0.45), good)]
    est = ad.estimates(_FakeTracker(close), 6.0, stage=2, odo=(3.0, 0.0, 0.0))
    assert not est.redo and ad.slot_of == {6: 4, 7: 5}


def test_snake_explore_heads_back_to_the_course_axis():
    """Exploring with no gate resolved, the robot drives along the course turned towards
    the course axis (Estimates.axis_offset): right when it is left of the axis, left when
    right of it, straight on the axis or without an offset; AXIS_LOOKAHEAD 0 switches the
    pull off."""
    from beaconbot.config.load import load_scenario
    from beaconbot.geometry import Footprint
    from beaconbot.onboard.belief import Estimates
    from beaconbot.onboard.planning.snake import SnakePlanner as Planner
    sc = load_scenario("scenarios/snake-anonymous.toml")
    pl = Planner(sc, Footprint(-0.1, 0.1, 0.08), math.radians(30), camera_d=D)
    B = len(sc.beacons)

    def explore(offset):
        est = Estimates(np.zeros((B, 2)), np.zeros(B, bool), np.full(B, -np.inf),
                        course=0.0, obstacles=np.zeros((0, 2)), axis_offset=offset)
        return pl._explore(est)[0]

    want = -math.atan2(0.5, Planner.AXIS_LOOKAHEAD)
    assert explore(0.5) == pytest.approx(want) and explore(-0.5) == pytest.approx(-want)
    assert explore(0.0) == 0.0 and explore(None) == 0.0
    pl.AXIS_LOOKAHEAD = 0.0
    assert explore(0.5) == 0.0


def test_gates_mode_takes_no_half_gate_on_a_young_anchor():
    """A post known well but from fewer than HALF_MIN_HITS bearings anchors no half gate
    (a track confident after a few bearings is more often a wrong one): the robot looks for
    the partner instead; with enough bearings the half gate is taken."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    post = [(1, (1.2, 0.5), good)]
    young = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                             fov_half=math.radians(30))
    est = young.estimates(_FakeTracker(post, hits=TrackerEstimates.HALF_MIN_HITS - 1), 1.0)
    assert young.virtual is None and est.look is not None
    old = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                           fov_half=math.radians(30))
    est = old.estimates(_FakeTracker(post, hits=TrackerEstimates.HALF_MIN_HITS), 1.0)
    assert old.virtual is not None and est.look is None


def test_snake_with_anonymous_bearings_moves_at_most_anon_step_a_frame():
    """In the anonymous snake (est.course set) every speed the planner asks for is scaled
    so that the robot moves at most ANON_STEP per camera frame; with identities
    (est.course None) it is not."""
    from beaconbot.config.load import load_scenario
    from beaconbot.geometry import Footprint
    from beaconbot.onboard.belief import Estimates
    from beaconbot.onboard.planning.snake import SnakePlanner as Planner
    sc = load_scenario("scenarios/snake-anonymous.toml")
    B = len(sc.beacons)
    pl = Planner(sc, Footprint(-0.1, 0.1, 0.08), math.radians(30), camera_d=D, v_cruise=0.7)
    est = Estimates(np.zeros((B, 2)), np.zeros(B, bool), np.full(B, -np.inf),
                    course=0.0, obstacles=np.zeros((0, 2)))
    _, v = pl.step(0.0, est)
    per_frame = v * pl.v_cruise / sc.camera.rate_hz
    assert per_frame == pytest.approx(Planner.EXPLORE_SPEED * min(
        pl.v_cruise / sc.camera.rate_hz, Planner.ANON_STEP))
    assert per_frame <= Planner.ANON_STEP
    # a known gate straight ahead, identities on (no course): full speed far from it
    mean = np.zeros((B, 2))
    mean[0], mean[1] = (3.0, -0.4), (3.0, 0.4)
    known = np.zeros(B, bool)
    known[:2] = True
    assert pl.step(0.0, Estimates(mean, known, np.zeros(B)))[1] == 1.0


def _frames_along_x(posts, xs, *, seed=0, clutter=1.0, pd=0.9, d=D):
    """Camera frames (odometry pose, bearings) of a robot driving along the x axis through
    `xs` (m) and seeing `posts` (start frame) within +-30 deg, with 0.5 deg noise, misses
    and uniform clutter."""
    rng = np.random.default_rng(seed)
    frames = []
    for x in xs:
        b = [math.atan2(py, px - x + d) for px, py in posts]
        b = [a + rng.normal(0, math.radians(0.5)) for a in b
             if abs(a) < math.radians(30) and rng.random() < pd]
        b += rng.uniform(-math.radians(30), math.radians(30), rng.poisson(clutter)).tolist()
        frames.append(((float(x), 0.0, 0.0), np.array(b)))
    return frames


def test_partner_evidence_finds_the_side_and_width_of_a_posts_partner():
    """partner_evidence: the bearings of a drive towards a gate (posts 0.8 m apart, the
    partner on the right of the post, the next gate's posts beyond) support a partner on
    the right at about the right width and not one on the left; without the partner
    neither side has evidence, though a post of the next gate is nearly in line with a
    partner position on the left over part of the drive."""
    from beaconbot.onboard.tracking.binding import partner_evidence
    post, partner = (1.5, -0.02), (1.5, -0.82)
    others = [(3.0, 0.0), (3.0, 0.85)]

    def evidence(posts, seed):
        frames = _frames_along_x(posts, np.arange(-1.2, 0.3, 0.06), seed=seed)
        return partner_evidence(frames, post, (0.0, 1.0), camera_d=D,
                                half_fov=math.radians(30), tol=math.radians(1.0),
                                p_detect=0.9, p_other=0.15,
                                widths=np.arange(0.55, 1.2001, 0.025))

    for seed in range(3):
        ev = evidence([post, partner, *others], seed)
        assert ev[-1][0] > 10.0 and ev[-1][0] - ev[1][0] > 10.0
        assert abs(ev[-1][1] - 0.8) < 0.1
        ev = evidence([post, *others], seed)
        assert max(ev[1][0], ev[-1][0]) < 4.6


def test_gates_mode_takes_a_first_half_gates_side_from_the_bearings():
    """HALF_EVIDENCE: the first gate's post lies 0.02 m right of the axis, so the axis rule
    would put its partner on the left; the frames recorded on the way (`frame`) saw the
    partner on the right, and the half gate goes there. Switched off, the axis rule
    decides."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)
    post, partner = (1.5, -0.02), (1.5, -0.82)
    xs = np.arange(-1.2, 0.3, 0.06)
    sides = {}
    for on in (True, False):
        ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D,
                              fov_half=math.radians(30))
        ad.HALF_EVIDENCE = on
        ad.AXIS_MARGIN = 0.0
        for odo, b in _frames_along_x([post, partner], xs):
            ad.frame(odo, b)
        x = float(xs[-1])
        ad.estimates(_FakeTracker([(1, (post[0] - x, post[1]), good)]), 3.0, stage=0,
                     odo=(x, 0.0, 0.0))
        assert ad.virtual is not None and ad.virtual[1] == 1
        sides[on] = ad.virtual[2]
    assert sides == {True: -1, False: 1}


def test_gates_mode_takes_no_post_just_beyond_a_passed_pair_for_the_next_gate():
    """PASSED_MARGIN_PAIR: after a gate passed as a pair, a well-known lone post 0.6 m
    beyond its line (a post of that gate seen again, its range wrong) is not the next
    gate's half-gate anchor -- gates are farther apart; one 1.4 m beyond is. Switched off,
    the post 0.6 m beyond is taken."""
    from beaconbot.onboard.tracking.binding import TrackerEstimates
    good = 0.05 ** 2 * np.eye(2)

    def anchor_after_pair(post_x, margin):
        ad = TrackerEstimates(4, mode="gates", stages=[(0, 1), (2, 3)], camera_d=D)
        ad.PASSED_MARGIN_PAIR = margin
        gate0 = [(1, (1.5, -0.4), good), (2, (1.5, 0.4), good)]
        ad.estimates(_FakeTracker(gate0), 1.0, stage=0)
        assert ad.slot_of == {1: 0, 2: 1} and ad.virtual is None
        x = 1.7                                      # the robot just through gate 0
        tracks = [(i, (m[0] - x, m[1]), P) for i, m, P in gate0]
        tracks.append((3, (post_x - x, -0.3), good))
        ad.estimates(_FakeTracker(tracks), 5.0, stage=1, odo=(x, 0.0, 0.0))
        return None if ad.virtual is None else ad.virtual[1]

    assert anchor_after_pair(2.1, TrackerEstimates.PASSED_MARGIN_PAIR) is None
    assert anchor_after_pair(2.9, TrackerEstimates.PASSED_MARGIN_PAIR) == 3
    assert anchor_after_pair(2.1, 0.0) == 3
