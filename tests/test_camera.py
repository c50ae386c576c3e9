"""Camera geometry conventions and the stateful bearing sensor."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconbot.config.schema import CameraConfig
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry, world_to_body, wrap_angle
from beaconbot.sensors.camera import BearingSensor


def test_bearing_is_left_positive_from_a_camera_behind_the_axle():
    g = CameraGeometry(offset_d=0.2, fov_deg=90)
    assert g.bearing([1.0, 0.0]) == 0.0
    assert g.bearing([1.0, 0.5]) > 0 > g.bearing([1.0, -0.5])
    # (26): alpha = atan2(y', x' + d): the camera sits at x' = -d (errata 4)
    assert g.bearing([0.0, 1.0]) == pytest.approx(math.atan2(1.0, 0.2))
    assert g.camera_range([-0.2, 0.7]) == pytest.approx(0.7)


def test_jacobian_matches_finite_differences():
    g = CameraGeometry(0.15)
    p = np.array([1.3, -0.4])
    eps = 1e-6
    num = [(g.bearing(p + e) - g.bearing(p - e)) / (2 * eps) for e in np.eye(2) * eps]
    assert np.allclose(g.bearing_jacobian(p), num, atol=1e-8)


def test_fov_and_behind():
    g = CameraGeometry(0.2, fov_deg=90)
    assert g.in_fov([1.0, 0.9]) and not g.in_fov([1.0, 1.3])
    assert not g.in_fov([-1.0, 0.0])  # behind
    pano = CameraGeometry(0.0, fov_deg=360)
    assert pano.in_fov([-1.0, 0.01]) and not pano.pinhole


def test_world_to_body_inverts_the_pose():
    pose = (1.0, 2.0, math.pi / 2)  # facing +y
    assert np.allclose(world_to_body([1.0, 3.0], pose), [1.0, 0.0])
    assert np.allclose(world_to_body([0.0, 2.0], pose), [0.0, 1.0])  # -x world is to the left


def test_wrap_angle_range():
    a = wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi + 0.1, -0.1]))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    assert a[3] == pytest.approx(-0.1) and a[2] == pytest.approx(-math.pi + 0.1)


def _sensor(seed=0, **kw):
    cfg = replace(CameraConfig(), **{"noise_deg": 0.5, "offset_d": 0.2, **kw})
    return BearingSensor(cfg, np.random.default_rng(seed))


def test_step_reports_frames_at_the_rate_only_for_visible_beacons():
    s = _sensor(rate_hz=5.0)
    beacons = np.array([[2.0, 0.0], [-1.0, 0.0]])  # the second is behind the camera
    got = []
    for i in range(101):  # 1 s of 10 ms control steps
        got += s.step(i * 0.01, beacons)
    assert [m.t for m in got] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert {m.beacon for m in got} == {0}
    assert all(abs(m.bearing - m.bearing_true) < math.radians(3) for m in got)


def test_same_seed_same_measurements_and_noise_has_the_configured_sigma():
    a, b = _sensor(7), _sensor(7)
    pts = np.array([[2.0, 0.3]])
    fa = [m.bearing for _ in range(2000) for m in a.frame(0.0, pts)]
    fb = [m.bearing for _ in range(2000) for m in b.frame(0.0, pts)]
    assert fa == fb
    err = np.array(fa) - CameraGeometry(0.2).bearing(pts[0])
    assert np.std(err) == pytest.approx(math.radians(0.5), rel=0.1)
    assert abs(np.mean(err)) < 4 * math.radians(0.5) / math.sqrt(2000)


def test_latency_delays_arrival_and_keeps_capture_time():
    s = _sensor(latency_s=0.1)
    got = {}
    for i in range(40):
        t = i * 0.01
        for m in s.step(t, np.array([[2.0, 0.0]])):
            got[m.t] = t
    assert got[0.0] == pytest.approx(0.1) and got[0.2] == pytest.approx(0.3)


def test_dropouts_lose_whole_frames_at_the_configured_rate():
    s = _sensor(3, dropout_probability=0.3)
    pts = np.array([[2.0, 0.0], [2.0, 0.5]])
    counts = [len(s.frame(0.0, pts)) for _ in range(3000)]
    assert set(counts) <= {0, 2}
    assert s.dropped_frames == counts.count(0)
    assert counts.count(0) / 3000 == pytest.approx(0.3, abs=0.04)


def test_measure_sequence_draws_like_frames():
    truth = np.array([[[2.0, 0.1 * k], [1.0, -2.0]] for k in range(6)])  # beacon 1 out of view
    a, b = _sensor(11, dropout_probability=0.2, outlier_probability=0.1), \
        _sensor(11, dropout_probability=0.2, outlier_probability=0.1)
    seq, _ = a.measure_sequence(truth)
    for k in range(6):
        ms = b.frame(0.2 * k, truth[k])
        row = {m.beacon: m.bearing for m in ms}
        assert np.isnan(seq[k, 1]) and 1 not in row
        if 0 in row:
            assert seq[k, 0] == row[0]
        else:
            assert np.isnan(seq[k, 0])


def test_pixels_mode_needs_a_detector_and_identities_can_be_off():
    with pytest.raises(BeaconbotError, match="pixels"):
        _sensor(mode="pixels")
    s = _sensor(identities=False)
    assert [m.beacon for m in s.frame(0.0, np.array([[2.0, 0.0]]))] == [-1]


def test_occluder_hook_hides_beacons():
    class Wall:
        def visible(self, ids):
            return np.array([i != 0 for i in ids])

    cfg = replace(CameraConfig(), offset_d=0.2)
    s = BearingSensor(cfg, np.random.default_rng(0), occluder=Wall())
    assert [m.beacon for m in s.frame(0.0, np.array([[2.0, 0.0], [2.0, 0.3]]))] == [1]


@settings(max_examples=30, deadline=None, derandomize=True)
@given(rate=st.sampled_from([5.0, 10.0, 25.0, 30.0, 50.0]),
       latency=st.floats(0.0, 0.2), dropout=st.floats(0.0, 0.5), seed=st.integers(0, 999))
def test_next_due_is_when_due_turns_true(rate, latency, dropout, seed):
    """`next_due()` (the batch engine's test of many sensors at once) says exactly when
    `due` holds: at every control step of a run, due(t) == (t + eps >= next_due())."""
    cfg = CameraConfig(rate_hz=rate, latency_s=latency, dropout_probability=dropout,
                       noise_deg=0.5)
    s = BearingSensor(cfg, np.random.default_rng(seed))
    pts = np.array([[2.0, 0.3], [1.5, -0.4]])
    for k in range(300):
        t = k * 0.01
        eps = 1e-9 * max(1.0, abs(t))
        assert s.due(t) == (t + eps >= s.next_due()), (k, t)
        if s.due(t):
            s.step(t, pts, [0, 1])
