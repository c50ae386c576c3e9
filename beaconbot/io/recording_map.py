"""The map of an episode's recording: what `RecordingWriter` (beaconbot.io.recording)
sends for the arena, the robot, the beacons, the camera's bearings and the estimates.

Every timed entity is sent as columns, one `send_columns` a block of rows, and each row
depends only on its own data and the trajectory around it, so a recording streamed block
by block while the episode runs equals one written from the finished record. Constant
styles (colours, radii) are static components beside the timed ones. A row with no
instances (an empty batch) clears what the previous row drew.

Entities (world frame: x, y on the floor, z up; m):
- `world/arena`: the arena box (`drawing.arena_box`) and a 0.5 m grid, static;
  `world/gates`: each gate's line AB (tasks with gates), static.
- `world/robot`: the body frame O'X'Y' (Transform3D) at every `stride`-th control step,
  every camera frame's capture time and every event; `world/robot/hull`, `/heading`,
  `/camera` (x' = -d, at the camera's height) and `/camera/view` (a pinhole with the
  camera's field of view, 160 x 120: the onboard view), static.
- `world/trajectory`: the true path of O' as strips of `stride` steps, each at the time
  it ends: drawn with its history up to the time cursor, it grows as the robot drives.
- `world/robot/plan`: the planned path in the body frame (the segment to the aim point or
  the arc of (38) into a gate); `world/robot/target`: where it leads (the current target).
- `world/beacons`: positions, colour (red lit, grey dark, green put out by a touch) and a
  label (index, lit/dark/touched), at the start and whenever a lamp or a touch changes
  them (every stride-th step for moving beacons), at the lamps' height.
- `world/robot/camera/rays`: each frame's bearings (true range when the beacon is known
  or the detection's source is found, 3 m otherwise; clutter in its own colour), cleared
  when the camera has been silent for 1.5 frame periods.
- `world/events`: a pin at the robot's position at each judges' event, with its text.
- `world/estimates/<filter>/beacon_<i>`: the estimate in the world frame and `/cov` its
  95 % ellipse, both clipped to the arena; `/unbounded` a marker while the ellipse (or
  the estimate) reaches beyond the arena.
- `world/tracks` (anonymous detections, `beaconbot run` only): the robot's tracker at
  each camera frame -- each track's mean in the world frame, labelled with its id and the
  course slot it is bound to ("T7 -> 3"; tentative tracks grey, "T9 ?"), `/cov` its 95 %
  ellipse.
"""

from __future__ import annotations

import math

import numpy as np

from beaconbot.config.arena import LAMP_HEIGHT
from beaconbot.io import drawing
from beaconbot.io.rerun_stream import rr, send, times
from beaconbot.io.story import event_line

LIT_COLOR = (255, 20, 10)
DARK_COLOR = (110, 110, 118)
DONE_COLOR = (40, 170, 80)
RAY_COLOR = (255, 200, 40)
CLUTTER_COLOR = (200, 60, 200)
PLAN_COLOR = (250, 200, 40)
TARGET_COLOR = (250, 120, 0)
EVENT_COLOR = (208, 32, 144)
UNBOUNDED_COLOR = (230, 40, 40)
BEACON_DRAW_RADIUS = 0.05     # m, the beacon's base radius (arena.BEACON_RADIUS)
CLUTTER_RAY = 3.0             # m, length of a ray with no known source
Z_PATH, Z_EST = 0.002, 0.03   # m, heights of the drawn path and estimates


def packed(rgb, n: int | None = None) -> np.ndarray:
    """Colour(s) as rerun's packed 0xRRGGBBAA uint32: one (r, g, b) -> (n,) or (m, 3)."""
    a = np.atleast_2d(np.asarray(rgb, np.uint32))
    v = (a[:, 0] << 24) | (a[:, 1] << 16) | (a[:, 2] << 8) | np.uint32(255)
    return np.repeat(v, n) if n is not None else v


def xyz(xy, z: float) -> np.ndarray:
    """(..., 2) points lifted to height z: (..., 3)."""
    xy = np.asarray(xy, float)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), z)], -1)


def log_static_map(rs, box, *, hull=None, camera_d=0.0, camera_height=0.15, fov_deg=90.0,
                   gates=()) -> None:
    """The static entities: arena and grid, gates, hull, heading, camera and its pinhole."""
    R = rr()
    (x0, y0), (x1, y1) = box
    rect = [[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]]
    grid = [[[x, y0, 0], [x, y1, 0]] for x in np.arange(math.ceil(x0 * 2) / 2, x1 + 1e-9, 0.5)]
    grid += [[[x0, y, 0], [x1, y, 0]] for y in np.arange(math.ceil(y0 * 2) / 2, y1 + 1e-9, 0.5)]
    rs.log("world", R.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rs.log("world/arena", R.LineStrips3D([rect] + grid, radii=[0.01] + [0.002] * len(grid),
                                         colors=[(60, 60, 60)] + [(200, 200, 200)] * len(grid)),
           static=True)
    if len(gates):
        rs.log("world/gates", R.LineStrips3D([xyz(g, 0.004) for g in gates], radii=[0.006],
                                             colors=[(120, 120, 200)]), static=True)
    if hull is not None:
        rs.log("world/robot/hull", R.LineStrips3D([xyz(drawing.hull_polygon(hull), 0.01)],
                                                  radii=[0.008], colors=[(20, 90, 200)]),
               static=True)
        rs.log("world/robot/heading", R.Arrows3D(vectors=[[hull.x_max, 0, 0]],
                                                 origins=[[0, 0, 0.01]], colors=[(20, 90, 200)],
                                                 radii=[0.006]), static=True)
    rs.log("world/robot/camera", R.Transform3D(translation=[-camera_d, 0.0, camera_height]),
           static=True)
    rs.log("world/robot/camera/lens", R.Points3D([[0, 0, 0]], radii=[0.015], colors=[RAY_COLOR]),
           static=True)
    w, h = 160, 120
    rs.log("world/robot/camera/view", R.Pinhole(
        focal_length=(w / 2) / math.tan(math.radians(fov_deg) / 2), width=w, height=h,
        camera_xyz=R.ViewCoordinates.FLU, image_plane_distance=0.3), static=True)
    # the styles of the timed entities
    rs.log("world/trajectory", R.LineStrips3D.from_fields(colors=packed((30, 30, 30)),
                                                          radii=[0.006]), static=True)
    rs.log("world/robot/plan", R.LineStrips3D.from_fields(colors=packed(PLAN_COLOR),
                                                          radii=[0.008]), static=True)
    rs.log("world/robot/target", R.Points3D.from_fields(colors=packed(TARGET_COLOR),
                                                        radii=[0.04], labels=["target"],
                                                        show_labels=True), static=True)
    rs.log("world/beacons", R.Points3D.from_fields(radii=[BEACON_DRAW_RADIUS], show_labels=True),
           static=True)
    rs.log("world/robot/camera/rays", R.LineStrips3D.from_fields(radii=[0.004]), static=True)
    rs.log("world/events", R.Points3D.from_fields(colors=packed(EVENT_COLOR), radii=[0.035],
                                                  show_labels=True), static=True)
    rs.log("world/tracks", R.Points3D.from_fields(radii=[0.03], show_labels=True), static=True)
    rs.log("world/tracks/cov", R.LineStrips3D.from_fields(radii=[0.003]), static=True)


def send_poses(rs, t, poses) -> None:
    """world/robot at times t (n,): poses (n, 3) of O'."""
    R = rr()
    poses = np.asarray(poses, float).reshape(-1, 3)
    send(rs, "world/robot", times(t), R.Transform3D.columns(
        translation=xyz(poses[:, :2], 0.0), quaternion=drawing.heading_quaternions(poses[:, 2])))


def send_plans(rs, t, plans) -> None:
    """world/robot/plan and /target at times t (n,): each step's guidance (n, 5)."""
    R = rr()
    pts, ok = drawing.plan_polylines(plans)
    lengths = ok.astype(np.int32)
    idx = times(t)
    send(rs, "world/robot/plan", idx, R.LineStrips3D.columns(
        strips=xyz(pts[ok], 0.01)).partition(lengths))
    tgt, _ = drawing.plan_targets(plans)
    send(rs, "world/robot/target", idx, R.Points3D.columns(
        positions=xyz(tgt[ok], 0.012)).partition(lengths))


def send_trail(rs, t, strips) -> None:
    """world/trajectory: strips (n, m, 2) of the path, each at the time it ends (n,)."""
    send(rs, "world/trajectory", times(t), rr().LineStrips3D.columns(strips=xyz(strips, Z_PATH)))


def beacon_labels(lit, touched) -> tuple[np.ndarray, list[str]]:
    """(packed colours (B,), labels (B,)) of the beacons: lit (B,), touched (B,) bool."""
    colors = np.where(lit, packed(LIT_COLOR)[0],
                      np.where(touched, packed(DONE_COLOR)[0], packed(DARK_COLOR)[0]))
    labels = [f"{i} " + ("lit" if a else "touched" if b else "dark")
              for i, (a, b) in enumerate(zip(lit.tolist(), touched.tolist()))]
    return colors.astype(np.uint32), labels


def send_beacons(rs, t, bw, lit, touched) -> None:
    """world/beacons at times t (n,): positions bw (n, B, 2), lit and touched (n, B)."""
    n, B = np.shape(lit)
    if n == 0 or B == 0:
        return
    cols, labs = [], []
    for j in range(n):
        c, lab = beacon_labels(np.asarray(lit[j], bool), np.asarray(touched[j], bool))
        cols.append(c)
        labs += lab
    send(rs, "world/beacons", times(t), rr().Points3D.columns(
        positions=xyz(np.asarray(bw, float).reshape(-1, 2), LAMP_HEIGHT),
        colors=np.concatenate(cols), labels=labs).partition(np.full(n, B, np.int32)))


def send_event_pins(rs, events, poses) -> None:
    """world/events: a labelled pin at the robot's position (poses (n, 3)) at each event."""
    if not len(events):
        return
    t = [float(e.t) for e in events]
    send(rs, "world/events", times(t), rr().Points3D.columns(
        positions=xyz(np.asarray(poses, float)[:, :2], 0.05),
        labels=[event_line(e).text for e in events]))


def send_rays(rs, frame_t, counts, origins_body, ends_body, clutter, clears) -> None:
    """world/robot/camera/rays: a row per camera frame (times frame_t, counts (n,) rays
    each; ends_body (sum counts, 2) in the camera frame; clutter (sum,) bool) and an empty
    row at each time in `clears`."""
    R = rr()
    t = np.concatenate([np.asarray(frame_t, float), np.asarray(clears, float)])
    lengths = np.concatenate([np.asarray(counts, np.int32), np.zeros(len(clears), np.int32)])
    strips = np.stack([xyz(origins_body, 0.0), xyz(ends_body, 0.0)], 1) if len(ends_body) else \
        np.zeros((0, 2, 3))
    colors = np.where(clutter, packed(CLUTTER_COLOR)[0], packed(RAY_COLOR)[0]).astype(np.uint32)
    send(rs, "world/robot/camera/rays", times(t), R.LineStrips3D.columns(
        strips=strips, colors=colors).partition(lengths))


def style_estimate(rs, base: str, color) -> None:
    """The static styles of one filter's estimate of one beacon."""
    R = rr()
    rs.log(base, R.Points3D.from_fields(colors=packed(color), radii=[0.025]), static=True)
    rs.log(f"{base}/cov", R.LineStrips3D.from_fields(colors=packed(color), radii=[0.004]),
           static=True)
    rs.log(f"{base}/unbounded", R.Points3D.from_fields(
        colors=packed(UNBOUNDED_COLOR), radii=[0.03], labels=["unbounded"], show_labels=True),
        static=True)


def send_estimates(rs, base: str, t, means, covs, box) -> None:
    """One filter's estimates of one beacon at times t (n,): means (n, 2) and covariances
    (n, 2, 2) in the world frame, drawn clipped to the arena box."""
    R = rr()
    polys = drawing.ellipse_polygons(means, covs)
    polys, beyond = drawing.clip_to_box(polys, box)
    pts, off = drawing.clip_to_box(np.asarray(means, float)[:, None, :], box)
    beyond |= off | ~np.isfinite(np.asarray(means, float)).all(axis=1)
    pts = np.nan_to_num(pts[:, 0], nan=0.0)
    idx = times(t)
    send(rs, base, idx, R.Points3D.columns(positions=xyz(pts, Z_EST)))
    send(rs, f"{base}/cov", idx, R.LineStrips3D.columns(strips=xyz(polys, Z_EST)))
    send(rs, f"{base}/unbounded", idx, R.Points3D.columns(
        positions=xyz(pts[beyond], Z_EST + 0.01)).partition(beyond.astype(np.int32)))


TRACK_COLORS = {True: (0, 170, 200), False: (150, 150, 150)}   # confirmed, tentative


def send_tracks(rs, t, counts, means, covs, labels, confirmed, box) -> None:
    """world/tracks (and /cov): the robot's tracker at times t (n,), counts (n,) tracks
    each; means (m, 2) and covs (m, 2, 2) in the world frame, labels (m,), confirmed (m,)."""
    R = rr()
    idx = times(t)
    lengths = np.asarray(counts, np.int32)
    means = np.asarray(means, float).reshape(-1, 2)
    colors = np.where(np.asarray(confirmed, bool), packed(TRACK_COLORS[True])[0],
                      packed(TRACK_COLORS[False])[0]).astype(np.uint32)
    pts, _ = drawing.clip_to_box(means[:, None, :], box)
    send(rs, "world/tracks", idx, R.Points3D.columns(
        positions=xyz(pts[:, 0], Z_EST + 0.02), colors=colors, labels=list(labels))
        .partition(lengths))
    polys = drawing.ellipse_polygons(means, np.asarray(covs, float).reshape(-1, 2, 2)) \
        if len(means) else np.zeros((0, 33, 2))
    polys, _ = drawing.clip_to_box(polys, box)
    send(rs, "world/tracks/cov", idx, R.LineStrips3D.columns(
        strips=xyz(polys, Z_EST + 0.02), colors=colors).partition(lengths))


__all__ = ["log_static_map", "send_tracks", "send_poses", "send_plans", "send_trail", "send_beacons",
           "send_event_pins", "send_rays", "style_estimate", "send_estimates", "packed",
           "beacon_labels", "LIT_COLOR", "DARK_COLOR", "DONE_COLOR", "RAY_COLOR",
           "CLUTTER_COLOR", "PLAN_COLOR", "BEACON_DRAW_RADIUS", "CLUTTER_RAY"]
