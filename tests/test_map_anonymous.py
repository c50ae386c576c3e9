"""The map's back end with anonymous lamps (`onboard.tracking.mapper.MapBuilder` over the
tracker and `landmarks.LandmarkMap`), fed by a kinematic camera along set paths: two lamps
whose bearings cross are two landmarks, a lamp seen from one place only is not certain,
clutter alone makes no landmark; the map's scoring (`tasks.map.score_map`)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconbot.geometry import CameraGeometry
from beaconbot.onboard.tracking.landmarks import LandmarkMap, OdometryDrift
from beaconbot.onboard.tracking.mapper import MapBuilder
from beaconbot.onboard.tracking.tracker import Tracker
from beaconbot.sensors.observation import Bearing, Observation
from beaconbot.tasks.map import score_map

D, FOV, SIGMA, RATE = 0.2, 60.0, math.radians(0.5), 5.0


class PathOdometry:
    """Odometry along a known path (pose(t) -> (x, y, heading)), with the interface the
    map builder uses: pose, pose_at, pending (body frame at the last take -> now), take."""

    def __init__(self, path):
        self.path, self.t, self._taken = path, 0.0, path(0.0)

    @property
    def pose(self):
        return self.path(self.t)

    def pose_at(self, t):
        return self.path(t)

    def pending(self):
        x0, y0, h0 = self._taken
        x1, y1, h1 = self.pose
        c0, s0 = math.cos(h0), math.sin(h0)
        d = np.array([c0 * (x1 - x0) + s0 * (y1 - y0), -s0 * (x1 - x0) + c0 * (y1 - y0)])
        c, s = math.cos(h1 - h0), math.sin(h1 - h0)
        phi = np.array([[c, s], [-s, c]])
        return phi, -phi @ d

    def take(self):
        self._taken = self.pose


def builder():
    cam = CameraGeometry(D, FOV)
    tracker = Tracker(cam, SIGMA, prior_range=2.0, prior_sigma_range=1.5, p_detect=0.9,
                      clutter_density=1.0 / (2 * cam.half_fov))
    lm = LandmarkMap(cam, SIGMA, (2.0, 1.5, math.radians(3.0)), drift=OdometryDrift(0.3))
    return MapBuilder(lm, tracker=tracker), cam


def drive(path, beacons, duration, *, seed=0, p_detect=0.9, clutter=1.0):
    """The builder after `duration` s of frames at RATE along path: every lamp in view
    detected with p_detect (noise SIGMA), Poisson(clutter) false bearings a frame, in a
    shuffled order, all anonymous."""
    rng = np.random.default_rng(seed)
    mb, cam = builder()
    odo = PathOdometry(path)
    beacons = np.asarray(beacons, float).reshape(-1, 2)
    for k in range(int(duration * RATE) + 1):
        t = k / RATE
        odo.t = t
        x, y, h = path(t)
        c, s = math.cos(h), math.sin(h)
        out = []
        for bx, by in beacons:
            bx_, by_ = c * (bx - x) + s * (by - y), -s * (bx - x) + c * (by - y)
            a = math.atan2(by_, bx_ + D)
            if abs(a) < cam.half_fov and rng.random() < p_detect:
                out.append(a + rng.normal(0.0, SIGMA))
        out += list(rng.uniform(-cam.half_fov, cam.half_fov, rng.poisson(clutter)))
        rng.shuffle(out)
        obs = Observation(t, (0.0, 0.0), (0.0, 0.0),
                          tuple(Bearing(t, -1, float(a)) for a in out), 1)
        mb.update(obs, odo)
    return mb, odo


def world(mb, odo):
    return np.array([r[1:3] for r in mb.world_map(odo, (0.0, 0.0, 0.0))]).reshape(-1, 2)


def straight(v=0.3, h=0.0):
    return lambda t: (v * t * math.cos(h), v * t * math.sin(h), h)


def test_two_lamps_whose_bearings_cross_are_mapped_as_two():
    """Driving along x, two lamps line up (one behind the other along 20 deg at x = 1.5 m)
    and their bearings swap sides: both are in the map, each once, where it is."""
    u = np.array([math.cos(math.radians(20)), math.sin(math.radians(20))])
    truth = np.array([[1.5, 0.0] + 0.8 * u, [1.5, 0.0] + 1.6 * u])
    for seed in range(3):
        mb, odo = drive(straight(), truth, 10.0, seed=seed)
        q = score_map(truth, world(mb, odo), 0.3)
        assert q["mapped"] == 2 and q["duplicates"] == 0 and q["ghosts"] == 0, (seed, q)
        assert q["max_error"] < 0.15, (seed, q)


def test_a_lamp_seen_from_one_place_is_not_in_the_map_as_certain():
    """Standing still (one place: no parallax) a lamp is tracked, but its range is the
    prior's: it is a landmark the planner sees as not certain, and not in the map; a lamp
    seen once (one frame) is not even a confirmed landmark."""
    still = lambda t: (0.0, 0.0, 0.0)                       # noqa: E731
    mb, odo = drive(still, [[2.0, 0.3]], 10.0, clutter=0.0)
    est = mb.estimates(10.0, odo, None, True)
    assert len(est.known) == 1 and not est.certain.any()
    assert world(mb, odo).shape == (0, 2)
    mb, odo = drive(still, [[2.0, 0.3]], 0.0, clutter=0.0, p_detect=1.0)
    assert len(mb.estimates(0.0, odo, None, True).known) == 0
    assert world(mb, odo).shape == (0, 2)


def test_an_arena_of_clutter_only_maps_no_beacon():
    """No lamp, three false bearings a frame, the robot driving and turning for 60 s: the
    tracker may start tracks on clutter, but no landmark becomes certain."""
    arc = lambda t: (math.sin(0.2 * t) / 0.2 * 0.3, (1 - math.cos(0.2 * t)) / 0.2 * 0.3,  # noqa: E731
                     0.2 * t)
    for seed in range(2):
        mb, odo = drive(arc, np.zeros((0, 2)), 60.0, seed=seed, clutter=3.0)
        assert world(mb, odo).shape == (0, 2), seed


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=0, max_size=6),
       st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=0, max_size=8),
       st.floats(0.05, 1.0))
def test_map_scores_count_every_point_once(truth, est, c):
    """Every map point is a mapped beacon, a duplicate or a ghost; every beacon mapped at
    most once; GOSPA is zero only for a perfect map and is bounded by the cut-off."""
    T, E = np.array(truth).reshape(-1, 2), np.array(est).reshape(-1, 2)
    q = score_map(T, E, c)
    assert q["mapped"] + q["duplicates"] + q["ghosts"] == len(E)
    assert q["mapped"] <= min(len(T), len(E))
    assert 0.0 <= q["gospa"] <= c * math.sqrt(0.5 * (len(T) + len(E))) + 1e-6   # rounded
    if q["mapped"]:
        assert q["max_error"] < c


def test_map_scores_of_a_known_map():
    T = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    E = np.array([[0.01, 0.0], [1.0, 0.02], [0.02, 0.01], [3.0, 3.0]])
    q = score_map(T, E, 0.3)
    assert (q["mapped"], q["duplicates"], q["ghosts"]) == (2, 1, 1)
    assert q["gospa"] == pytest.approx(math.sqrt(0.01 ** 2 + 0.02 ** 2 + 0.5 * 0.09 * 3),
                                       abs=1e-6)
    assert score_map(T, T, 0.3)["gospa"] == 0.0


def test_the_maps_covariance_holds_the_odometrys_drift():
    """OdometryDrift: no motion, no drift; it grows with the path rolled; a landmark's map
    covariance is its fit's plus a positive semi-definite drift term."""
    dr = OdometryDrift(0.3)
    for _ in range(5):
        dr.step((0.0, 0.0, 0.0))
    assert np.allclose(dr.at(4), 0.0)
    for k in range(1, 41):
        dr.step((0.05 * k, 0.0, 0.0))
    assert 0 < np.trace(dr.at(24)) < np.trace(dr.at(44))
    truth = np.array([[3.0, 0.55]])
    mb, odo = drive(straight(), truth, 10.0, seed=1, clutter=0.0)
    (lm,) = mb.lm.certain()
    extra = mb.lm.world_cov(lm) - lm.cov
    assert np.all(np.linalg.eigvalsh(extra) >= -1e-15) and np.trace(extra) > 0


def bearings_of(lamps, pose, rng, p_detect=1.0):
    """The anonymous bearings (rad) of the lamps (K, 2) seen from pose, noise SIGMA."""
    cam = CameraGeometry(D, FOV)
    x, y, h = pose
    c, s = math.cos(h), math.sin(h)
    out = []
    for bx, by in np.asarray(lamps, float).reshape(-1, 2):
        a = math.atan2(-s * (bx - x) + c * (by - y), c * (bx - x) + s * (by - y) + D)
        if abs(a) < cam.half_fov and rng.random() < p_detect:
            out.append(a + rng.normal(0.0, SIGMA))
    return out


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.floats(0.8, 3.0), st.floats(-math.pi, math.pi), st.floats(-0.3, 0.3),
       st.integers(0, 99))
def test_a_landmark_where_no_lamp_is_seen_is_refuted_and_a_lamp_is_not(r, phi, off, seed):
    """Negative information (`LandmarkMap.check`): a lamp mapped from a drive (certain)
    keeps its landmark while it is seen from a new place (r m from it in direction phi,
    the camera off its line of sight by off rad; P_D 0.95, other lamps in view too); were
    the lamp not there (a ghost: the frames from the new place show other lamps, nothing
    where it is predicted), the landmark is removed within REFUTE_MISSES frames."""
    truth = np.array([[3.0, 0.55]])
    mb, odo = drive(straight(), truth, 10.0, seed=seed, clutter=0.0)
    (lm,) = mb.lm.certain()
    rng = np.random.default_rng(seed)
    x, y = truth[0] + r * np.array([math.cos(phi), math.sin(phi)])
    view = (x, y, phi + math.pi + off)                        # facing the lamp, nearly
    other = [np.array([x, y]) + r * np.array([math.cos(view[2] + u), math.sin(view[2] + u)])
             for u in (-0.25 - off, 0.25 - off)]              # 0.25 rad to either side
    for _ in range(40):
        mb.lm.frame(view)
        mb.lm.check(view, bearings_of(np.vstack([truth, other]), view, rng, 0.95))
    assert lm.id in mb.lm.items and not mb.lm.refuted, lm.checks
    for _ in range(LandmarkMap.REFUTE_MISSES):   # fewer where misses are in its window
        mb.lm.frame(view)
        mb.lm.check(view, bearings_of(other, view, rng))
    assert lm.id not in mb.lm.items and mb.lm.refuted == [lm.id]


def test_a_landmark_whose_fit_leaves_out_its_latest_bearings_is_dropped():
    """The fit kept a landmark where its older bearings point, and leaves out every one of
    the latest (the lamp its track follows is elsewhere): it is removed, as a refuted one
    is; a landmark whose left-out bearings are older stays, and so does a young one."""
    mb, cam = builder()
    lm = mb.lm
    pose = (0.0, 0.0, 0.0)
    ids = []
    for _ in range(3):
        one = lm.new(("track", len(ids)), pose, 0.1, 0.0)
        for k in range(lm.MIN_BEARINGS + 2):
            lm.frame(pose)
            lm.observe(one, pose, 0.1, 0.1 * k)
        ids.append(one.id)
    stale, early, young = (lm.items[i] for i in ids)
    n = stale.n
    stale.used = np.ones(n, bool)
    stale.used[-lm.STALE:] = False
    early.used = np.ones(n, bool)
    early.used[:lm.STALE] = False
    young.n = lm.MIN_BEARINGS - 1
    young.used = np.zeros(young.n, bool)
    assert lm.drop_stale() == ([stale.id], [])
    assert stale.id not in lm.items and {early.id, young.id} <= set(lm.items)
    assert stale.id in lm.refuted


def test_a_certain_landmark_whose_fit_leaves_out_its_latest_bearings_keeps_its_place():
    """A certain landmark whose latest STALE bearings the fit leaves out stays (its track
    went astray), without its key; the stale bearings and the key start a fresh one."""
    mb, _ = builder()
    lm = mb.lm
    pose = (0.0, 0.0, 0.0)
    one = lm.new(("track", 7), pose, 0.1, 0.0)
    for k in range(lm.MIN_BEARINGS + 4):
        lm.frame(pose)
        lm.observe(one, pose, 0.1 + 0.01 * k, 0.1 * k)
    n = one.n
    one.used = np.ones(n, bool)
    one.used[-lm.STALE:] = False
    one.certain = True
    stale_alpha = one.alpha[n - lm.STALE:n].copy()
    gone, (fresh,) = lm.drop_stale()
    assert gone == [] and one.id in lm.items and one.key is None and one.n == n - lm.STALE
    assert fresh.key == ("track", 7) and fresh.id in lm.items
    assert np.array_equal(fresh.alpha[:fresh.n], stale_alpha) and fresh.confirmed == one.confirmed


def _placed(mb, pos, certain=True):
    lm = mb.lm.new(("track", len(mb.lm.items)), (0.0, 0.0, 0.0), 0.0, 0.0)
    lm.confirmed, lm.certain, lm.pos, lm.cov = True, certain, np.array(pos, float), np.eye(2) * 1e-4
    return lm


def test_after_the_survey_the_map_only_grows_apart_and_loses_refuted_neighbours():
    """Once surveyed, the map keeps its landmarks; one made certain later joins only
    NEW_GAP from every surveyed one, refuted or not; a surveyed one refuted since goes
    when another landmark of the map stands within NEW_GAP of it, and stays when it is
    alone (the lamp's only landmark, off by more than the check allows)."""
    mb, _ = builder()
    a, b, c = _placed(mb, (1.0, 0.0)), _placed(mb, (3.0, 0.0)), _placed(mb, (0.0, 2.0))
    twin = _placed(mb, (1.0, 0.6 * mb.NEW_GAP))              # a's lamp mapped twice

    class Surveyed:
        surveyed = True
    mb.after_plan(Surveyed(), None)
    assert set(mb.survey) == {a.id, b.id, c.id, twin.id}
    near_a = _placed(mb, (1.0 - 0.8 * mb.NEW_GAP, 0.0))      # another landmark of a's lamp
    far = _placed(mb, (-2.0, -2.0))                          # a lamp found on the way
    near_b = _placed(mb, (3.0, 0.5 * mb.NEW_GAP))            # b's lamp, mapped again
    for lm in (twin, b, c):                                  # refuted by check
        mb.lm.remove(lm.id)
    assert {lm.id for lm in mb._final()} == {a.id, far.id, b.id, c.id}
    assert not {near_a.id, near_b.id, twin.id} & {lm.id for lm in mb._final()}


def test_one_lamp_mapped_twice_is_one_landmark_and_two_lamps_seen_together_stay_two():
    """Of two landmarks within DUP_GAP never seen in one frame together (one lamp, two
    tracks), the map keeps the better determined; two seen together in many frames are
    two lamps and both stay; with identities nothing is joined."""
    mb, cam = builder()
    a, twin = _placed(mb, (1.0, 0.0)), _placed(mb, (1.0, 0.5 * mb.DUP_GAP))
    twin.cov = np.eye(2) * 4e-4                           # the looser fit of a's lamp
    p, q = _placed(mb, (3.0, 0.0)), _placed(mb, (3.0, 0.8 * mb.DUP_GAP))
    for f in range(1, 12):                                # both lamps in every frame
        p.add((0.0, 0.0, 0.0), 0.0, f)
        q.add((0.0, 0.0, 0.0), 0.05, f)
    assert {lm.id for lm in mb._final()} == {a.id, p.id, q.id}
    with_ids = MapBuilder(mb.lm, tracker=None)
    assert {lm.id for lm in with_ids._final()} == {a.id, twin.id, p.id, q.id}


def test_the_vantage_is_inside_the_map_away_from_the_trail_and_numbered_when_reached():
    """The vantage point: a grid point inside the certain landmarks' box, VANTAGE_CLEAR
    from every landmark, farthest from the trail (and at least VANTAGE_NEW from it);
    reaching it gives the next number, and a new one is chosen from the longer trail."""
    mb, _ = builder()
    for p in [(0.0, 0.0), (4.0, 0.0), (0.0, 4.0), (4.0, 4.0)]:
        _placed(mb, p)
    for x in np.arange(0.0, 1.01, 0.1):
        mb._follow((x, 0.5, 0.0))
    mb._choose_vantage()
    v = np.array(mb.vantage)
    pos = np.array([lm.pos for lm in mb.lm.items.values()])
    trail = np.array(mb.trail)
    assert np.all((v >= -1e-9) & (v <= 4.0 + mb.VANTAGE_GRID))
    assert np.hypot(*(pos - v).T).min() >= mb.VANTAGE_CLEAR
    assert np.hypot(*(trail - v).T).min() >= 3.0              # the far corner's side
    no = mb.vantage_no
    mb._follow((v[0], v[1], 0.0))
    assert mb.vantage is None and mb.vantage_no == no + 1
    mb._choose_vantage()
    assert mb.vantage is not None and np.hypot(*(np.array(mb.vantage) - v)) >= mb.VANTAGE_NEW


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(0.3, 0.8), st.floats(0.55, 0.95), st.sampled_from([-1.0, 1.0]),
       st.floats(0.5, 2.5), st.integers(0, 99))
def test_a_lamp_behind_a_nearer_lamps_disc_is_not_refuted(rn, frac, side, gap, seed):
    """`check` skips a landmark hidden behind a nearer one: seen from rn m off the near
    lamp, the far lamp (gap m beyond it) lies frac of the near lamp's angular radius
    (asin(0.05 / rn): 4-10 deg, more than OCCLUDED's margin alone) off its line of sight,
    and the camera sees only the near one; the far lamp's landmark stays however long the
    robot looks."""
    mb, _ = builder()
    u = side * frac * math.asin(0.05 / rn)          # rad: the far lamp off the near one
    cam = np.zeros(2)
    near = np.array([rn, 0.0])
    far = (rn + gap) * np.array([math.cos(u), math.sin(u)])
    for p in (near, far):                         # two mapped lamps, known to 1 cm
        lm = mb.lm.new(("track", len(mb.lm.items)), (0.0, 0.0, 0.0), 0.0, 0.0)
        lm.confirmed, lm.pos, lm.cov = True, p, np.eye(2) * 1e-4
    view = (cam[0] + D, cam[1], 0.0)              # the camera at the origin, facing +x
    rng = np.random.default_rng(seed)
    for _ in range(3 * LandmarkMap.CHECK_WINDOW):
        mb.lm.frame(view)
        mb.lm.check(view, bearings_of([near], view, rng))
    assert len(mb.lm.items) == 2 and not mb.lm.refuted
