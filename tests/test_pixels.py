"""The `pixels` camera mode: bearings from the rendered onboard image agree with the
geometric bearings (26) to within one pixel's angle; dark lamps, lamps outside the field of
view and identities off behave as the geometric sensor does."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from beaconbot.config.arena import LAMP_RADIUS
from beaconbot.config.schema import Beacon, CameraConfig, Scenario
from beaconbot.geometry import CameraGeometry, world_to_body
from beaconbot.sim.physics import RayOccluder
from beaconbot.sensors.camera import BearingSensor
from beaconbot.sim.pixels import PixelCamera, fovy_for_horizontal, red_mask
from beaconbot.sim.render import gl_available
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import build_world

pytestmark = pytest.mark.skipif(not gl_available(),
                                reason="no OpenGL context (MUJOCO_GL=egl needs libEGL + Mesa)")

W, H = 160, 120

#: world positions (m): near and far, left and right, one behind the start pose
BEACONS = [(2.0, 0.0), (1.5, 0.9), (1.2, -0.9), (3.5, 1.6), (4.5, -2.2), (0.9, 0.35),
           (-1.5, 0.2), (1.0, 2.5)]
#: robot poses (x m, y m, heading rad) the agreement is checked at
POSES = [(0.0, 0.0, 0.0), (0.3, -0.2, 0.35), (-0.4, 0.4, -0.3), (0.2, 0.1, 0.8),
         (0.0, 0.0, -0.6)]


def _scenario(beacons) -> Scenario:
    return Scenario(name="pixels", task="estimate", duration=1.0,
                    beacons=tuple(Beacon(tuple(map(float, b))) for b in beacons))


def _setup(beacons=BEACONS, fov_deg=90.0, **kw):
    world = build_world(_scenario(beacons))
    robot = Robot(world.model)
    robot.set_pose(0.0, 0.0, 0.0)
    cam = PixelCamera(world, robot, W, H, fov_deg=fov_deg, **kw)
    world.set_lit(np.ones(len(beacons), bool))
    return world, robot, cam


def _geometric(robot, beacons, fov_deg):
    """Geometric bearings (rad) and in-fov flags at the robot's pose (camera offset d from
    the model, as the episode computes it)."""
    g = CameraGeometry(robot.camera_offset(), fov_deg)
    body = world_to_body(np.asarray(beacons, float), robot.pose())
    return g.bearing(body), g.in_fov(body)


def _columns(cam, robot, ids):
    """(left, right) image columns (px) of each lamp's image: bearings of the lamp
    centre -+ asin(R / distance) (the sphere's horizontal silhouette, which perspective
    stretches off-axis), through the camera's intrinsics."""
    pos, R = robot.camera_pose()
    pc = (cam.lamp_positions(ids) - pos) @ R
    b = np.arctan2(-pc[:, 0], -pc[:, 2])
    half = np.arcsin(LAMP_RADIUS / np.linalg.norm(pc, axis=1))
    with np.errstate(invalid="ignore"):
        lo = np.where(pc[:, 2] < 0, cam.bearing_to_column(np.clip(b + half, -1.5, 1.5)), np.nan)
        hi = np.where(pc[:, 2] < 0, cam.bearing_to_column(np.clip(b - half, -1.5, 1.5)), np.nan)
    return lo, hi


@pytest.fixture(scope="module")
def rig():
    world, robot, cam = _setup()
    yield world, robot, cam
    cam.close()


def test_fovy_gives_the_horizontal_field_of_view(rig):
    _, _, cam = rig
    fovy = fovy_for_horizontal(90.0, W, H)
    assert fovy == pytest.approx(math.degrees(2 * math.atan(math.tan(math.pi / 4) * H / W)))
    assert cam.model.cam_fovy[cam.cam_id] == pytest.approx(fovy)
    # square pixels: the same focal length horizontally and vertically
    assert cam.f == pytest.approx((W / 2) / math.tan(math.radians(45.0)))
    assert cam.column_to_bearing(0.0) == pytest.approx(math.radians(45.0))
    assert cam.column_to_bearing(W) == pytest.approx(-math.radians(45.0))
    assert cam.bearing_to_column(cam.column_to_bearing(37.3)) == pytest.approx(37.3)


def test_pixel_bearings_agree_with_geometry_to_one_pixel(rig):
    world, robot, cam = rig
    occ = RayOccluder(world, robot)
    ids = list(range(len(BEACONS)))
    worst, checked = 0.0, 0
    for pose in POSES:
        robot.set_pose(*pose)
        true, infov = _geometric(robot, BEACONS, 90.0)
        visible = infov & occ.visible(ids)
        lo, hi = _columns(cam, robot, ids)
        # lamps whose images overlap another visible lamp's are merged blobs, and lamps cut
        # by the picture's left/right edge are dropped by the detector: not a fair test
        clear = np.array([all(hi[i] + 2 < lo[j] or hi[j] + 2 < lo[i]
                              for j in ids if j != i and visible[j]) for i in ids])
        inside = (lo > 1) & (hi < W - 1)
        expect = {i for i in ids if visible[i] and clear[i] and inside[i]}
        got = dict(cam.detect(ids))
        assert expect <= set(got), f"pose {pose}: missing {expect - set(got)}"
        assert set(got) <= {i for i in ids if infov[i]}, f"pose {pose}: {got}"
        for i in expect:
            diff = abs(got[i] - true[i])
            assert diff <= cam.pixel_angle, (pose, i, math.degrees(got[i]), math.degrees(true[i]))
            worst = max(worst, diff)
            checked += 1
    assert checked >= 4 * len(POSES)           # the layout really shows several lamps
    assert worst > 0.0                          # bearings come from pixels, not geometry


def test_association_uses_the_projected_lamp_not_the_order(rig):
    """Beacon ids are passed in a shuffled order; each must still get its own bearing."""
    _, robot, cam = rig
    robot.set_pose(0.0, 0.0, 0.0)
    true, infov = _geometric(robot, BEACONS, 90.0)
    got = cam.detect([5, 2, 0, 3, 1, 4])
    assert [b for b, _ in got] == sorted(b for b, _ in got)
    for b, a in got:
        assert abs(a - true[b]) <= cam.pixel_angle
    assert {b for b, _ in got} == {0, 1, 2, 3, 4, 5}


def test_dark_beacon_gives_no_detection():
    beacons = [(2.0, 0.0), (1.5, 0.8)]
    world, robot, cam = _setup(beacons)
    try:
        world.set_lit(np.array([True, False]))
        got = cam.detect([0])
        assert [b for b, _ in got] == [0]
        assert len(cam.last_blobs) == 1                       # no red where the dark lamp is
        uv, _ = cam.project(cam.lamp_positions([1]))
        u, v = np.round(uv[0]).astype(int)
        assert not red_mask(cam.last_image)[v - 2:v + 3, u - 2:u + 3].any()
        # the dark lamp is still drawn (grey), so the picture there is not empty sky
        world.set_lit(np.array([False, False]))
        assert cam.detect([]) == [] and cam.last_blobs == []
        assert cam.last_image.std() > 5.0
    finally:
        cam.close()


def test_beacon_outside_the_field_of_view_gives_none():
    # at 2 m: bearings 27 deg (inside a 60 deg camera) and 34 deg (outside); one behind
    beacons = [(2.0, 2.0 * math.tan(math.radians(27.0))),
               (2.0, -2.0 * math.tan(math.radians(34.0))), (-2.0, 0.0)]
    world, robot, cam = _setup(beacons, fov_deg=60.0)
    try:
        robot.set_pose(0.0, 0.0, 0.0)
        true, infov = _geometric(robot, beacons, 60.0)
        assert infov.tolist() == [True, False, False]
        got = cam.detect([0, 1, 2])
        assert [b for b, _ in got] == [0]
        assert abs(got[0][1] - true[0]) <= cam.pixel_angle
        assert len(cam.last_blobs) == 1
        # the same lamps with a 90 deg camera: the 34 deg one appears
        cam90 = PixelCamera(world, robot, W, H, fov_deg=90.0)
        try:
            assert [b for b, _ in cam90.detect([0, 1, 2])] == [0, 1]
        finally:
            cam90.close()
    finally:
        cam.close()


def test_identities_off_report_minus_one(rig):
    world, robot, _ = rig
    cam = PixelCamera(world, robot, W, H, fov_deg=90.0, identities=False)
    try:
        robot.set_pose(0.0, 0.0, 0.0)
        true, infov = _geometric(robot, BEACONS, 90.0)
        got = cam.detect(list(range(len(BEACONS))))
        assert got and all(b == -1 for b, _ in got)
        assert len(got) == int(infov.sum())
        # every reported bearing is one of the visible beacons' bearings
        for _, a in got:
            assert np.min(np.abs(true[infov] - a)) <= cam.pixel_angle
    finally:
        cam.close()


def test_last_image_is_the_onboard_frame(rig):
    _, robot, cam = rig
    robot.set_pose(0.0, 0.0, 0.0)
    cam.detect([0])
    img = cam.last_image
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    # beacon 0 is dead ahead at lamp height: red at the picture's centre
    assert red_mask(img)[H // 2 - 2:H // 2 + 2, W // 2 - 2:W // 2 + 2].any()
    # the floor (bottom rows) is darker than nothing: a real picture, not a flat colour
    assert img.std() > 10.0


def test_bearing_sensor_in_pixels_mode(rig):
    world, robot, cam = rig
    robot.set_pose(0.0, 0.0, 0.0)
    cfg = dataclasses.replace(CameraConfig(), mode="pixels", offset_d=robot.camera_offset())
    sensor = BearingSensor(cfg, np.random.default_rng(0), detector=cam)
    ids = list(range(len(BEACONS)))
    body = world_to_body(np.asarray(BEACONS, float), robot.pose())
    meas = sensor.frame(0.0, body, ids)
    assert {m.beacon for m in meas} == {0, 1, 2, 3, 4, 5}
    for m in meas:
        assert abs(m.bearing - m.bearing_true) <= cam.pixel_angle
