"""Rerun recordings of an episode (`episode.rrd`).

`write_recording(rec, world, path)` turns an `EpisodeRecord` into a recording file, written
without a viewer, with a default blueprint (open it with `beaconbot view FILE.rrd`):

- **map** (3D view looked at from straight above; z up, so the map is not mirrored as it
  would be in rerun's image-style 2D view):
  - `world/arena`           static: bounding rectangle of the episode and a 0.5 m grid
  - `world/trajectory`      static: the true path of the axle midpoint O'
  - `world/beacons`         beacon positions, red = lit, grey = dark, over time
  - `world/robot`           Transform3D of the body frame O'X'Y' (pose from the physics)
  - `world/robot/hull`      static: the hull footprint rectangle (`World.hull`), body frame
  - `world/robot/camera`    static: the camera at x' = -d on the body's X' axis
  - `world/robot/camera/rays`  one ray per bearing measurement (true range if the
                               detection has an identity, else 3 m), camera frame = body
                               axes at the camera
  - `world/estimates/<filter>/beacon_<i>`  the filter's estimate converted to the world
    frame, with its 95 % covariance ellipse (sqrt(chi2_2(0.95)) = 2.448 sigma) as a closed
    polygon
- **time series** (timeline `sim_time`, simulated seconds):
  - `errors/<filter>/beacon_<i>`  |estimate - truth| (m); `errors/crlb/beacon_<i>` the
    posterior Cramer-Rao bound sqrt(trace) (m) for a static beacon from the same prior
  - `signals/psi` (rad), `signals/v` (m/s), `signals/omega` (rad/s),
    `signals/voltage/{left,right}` (V), `signals/current/{left,right}` (A)

Units SI; angles in rad; world frame x, y on the floor, z up. The map is subsampled
(`map_rate_hz`, plus every measurement time) to keep files small; time series keep every
control step.

rerun is imported by the recording modules of io/ only: this one (the episode),
`validation_recording` (the validation suite's recording), `rerun_stream` (the timeline,
the file written under a temporary name, time series) and `recording_files` (reading a
recording back, checking a file, the viewer command). Their public names are all
importable from here.
"""

from __future__ import annotations

import math
import uuid
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from beaconbot.crlb import crlb_rmse, posterior_crlb
from beaconbot.io.recording_files import (  # noqa: F401  (re-exported)
    RecordingFileError,
    check_recording,
    read_entities,
    viewer_command,
)
from beaconbot.io.rerun_stream import TIMELINE, log_series, recording_file
from beaconbot.io.validation_recording import (  # noqa: F401  (re-exported)
    MODEL_COLORS,
    write_validation_recording,
)

CHI2_2_95 = math.sqrt(5.991464547107979)     # 95 % ellipse of a 2-D Gaussian, in sigmas
LIT_COLOR = (255, 20, 10)
DARK_COLOR = (110, 110, 118)
FILTER_COLORS = {"paper": (230, 160, 20), "ekf": (40, 120, 230), "ukf": (40, 180, 90),
                 "mpekf": (170, 60, 200)}
EXTRA_COLORS = [(200, 80, 80), (80, 200, 200), (150, 150, 40)]
RAY_COLOR = (255, 200, 40)
TRUTH_COLOR = (30, 30, 30)
CRLB_COLOR = (120, 120, 120)
BEACON_DRAW_RADIUS = 0.05     # m, the beacon's base radius (scenario.BEACON_RADIUS)


# --------------------------------------------------------------------------- pure helpers
def filter_color(name: str, k: int = 0):
    """The RGB colour of a filter: its own, else the k-th of the extra colours."""
    return FILTER_COLORS.get(name, EXTRA_COLORS[k % len(EXTRA_COLORS)])


def map_sample_rows(t: np.ndarray, rate_hz: float, extra_times=(), lit=None) -> np.ndarray:
    """Row indices of the trajectory to draw on the map: about `rate_hz` per simulated
    second, every row whose time is in `extra_times` (s), every row where the lit mask
    changes, and the last row. Sorted, unique."""
    t = np.asarray(t, float)
    if len(t) == 0:
        return np.zeros(0, int)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    stride = max(1, int(round(1.0 / (rate_hz * dt))))
    rows = [np.arange(0, len(t), stride), [len(t) - 1]]
    if len(extra_times):
        rows.append(np.clip(np.searchsorted(t, np.asarray(extra_times, float) - 1e-9), 0,
                            len(t) - 1))
    if lit is not None and len(lit) > 1:
        rows.append(np.flatnonzero(np.any(lit[1:] != lit[:-1], axis=1)) + 1)
    return np.unique(np.concatenate([np.asarray(r, int) for r in rows]))


def row_at(t: np.ndarray, when: float) -> int:
    """Index of the trajectory row at time `when` (s): the first row with t >= when."""
    return int(min(np.searchsorted(t, when - 1e-9), len(t) - 1))


def body_to_world(pose, xy_body, cov_body=None):
    """Point (2,) and optional covariance (2, 2) from the body frame of pose (x, y, phi)
    to the world frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    p = np.asarray(pose[:2], float) + R @ np.asarray(xy_body, float)
    return p, (None if cov_body is None else R @ np.asarray(cov_body, float) @ R.T)


def ellipse_polygon(mean, cov, scale: float = CHI2_2_95, n: int = 32) -> np.ndarray:
    """Closed polygon (n + 1, 2) of the ellipse {x : (x-m)' cov^-1 (x-m) = scale^2}."""
    w, V = np.linalg.eigh(0.5 * (np.asarray(cov, float) + np.asarray(cov, float).T))
    w = np.sqrt(np.maximum(w, 0.0)) * scale
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    circle = np.stack([np.cos(a), np.sin(a)], -1)
    return np.asarray(mean, float) + (circle * w) @ V.T


def hull_polygon(hull) -> np.ndarray:
    """Closed rectangle (5, 2) of the hull footprint in the body frame (m)."""
    return np.array([[hull.x_min, -hull.half_width], [hull.x_max, -hull.half_width],
                     [hull.x_max, hull.half_width], [hull.x_min, hull.half_width],
                     [hull.x_min, -hull.half_width]])


def estimation_errors(estimates) -> dict:
    """{(filter, beacon): (t (n,), error (n,))}: distance (m) between estimate and truth."""
    out = defaultdict(list)
    for t, b, name, x, y, _p11, _p12, _p22, xt, yt in estimates:
        out[(name, int(b))].append((t, math.hypot(x - xt, y - yt)))
    return {k: (np.array([a for a, _ in v]), np.array([e for _, e in v])) for k, v in out.items()}


def crlb_series(estimates, traj: np.ndarray, sigma: float, d: float) -> dict:
    """{beacon: (t (n,), bound (n,))}: sqrt(trace) (m) of the posterior CRLB of a static
    beacon, from the prior recorded at its first measurement and one bearing of noise
    `sigma` (rad) at each later measurement time, at the true body-frame positions;
    transitions from the true heading change (camera offset d, m)."""
    first = None
    rows = defaultdict(list)
    for e in estimates:
        first = e[2] if first is None else first
        if e[2] == first:
            rows[int(e[1])].append(e)
    if not rows:
        return {}
    heading = np.unwrap(traj[:, 3])
    out = {}
    for b, es in rows.items():
        t = np.array([e[0] for e in es])
        states = np.array([[e[8], e[9]] for e in es])
        p0 = np.array([[es[0][5], es[0][6]], [es[0][6], es[0][7]]])
        dth = np.diff(np.interp(t, traj[:, 0], heading), prepend=np.interp(t[0], traj[:, 0],
                                                                             heading))
        c, s = np.cos(dth), np.sin(dth)
        phis = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)
        measured = np.ones(len(t), bool)
        measured[0] = False          # the prior was built from the first bearing
        bound = posterior_crlb(p0, phis, states, sigma, d, measured=measured)
        out[b] = (t, np.asarray(crlb_rmse(bound), float))
    return out


# --------------------------------------------------------------------------- blueprint
def default_blueprint(filters, map_centre, map_size, *, camera: bool = False) -> rrb.Blueprint:
    """Map on the left (top-down eye), time series stacked on the right; with camera=True
    (pixels mode) the onboard image above the map."""
    cx, cy = map_centre
    height = max(2.0, 1.1 * map_size)
    eye = rrb.EyeControls3D(position=[cx, cy - 1e-3, height], look_target=[cx, cy, 0.0],
                            eye_up=[0.0, 1.0, 0.0])
    map_view = rrb.Spatial3DView(origin="world", name="map (top-down)", eye_controls=eye,
                                 line_grid=False)
    left = (rrb.Vertical(rrb.Spatial2DView(origin="camera", name="onboard camera"), map_view,
                         row_shares=[1, 2]) if camera else map_view)
    return rrb.Blueprint(
        rrb.Horizontal(
            left,
            rrb.Vertical(
                rrb.TimeSeriesView(origin="errors", name="estimation error (m) vs CRLB"),
                rrb.TimeSeriesView(origin="signals/psi", name="heading error psi (rad)"),
                rrb.TimeSeriesView(contents=["signals/v", "signals/omega"],
                                   name="v (m/s), omega (rad/s)"),
                rrb.TimeSeriesView(origin="signals/voltage", name="motor voltage (V)"),
                rrb.TimeSeriesView(origin="signals/current", name="motor current (A)"),
                rrb.TimeSeriesView(origin="signals/wheel", name="wheel speed (rad/s)"),
                rrb.TimeSeriesView(origin="signals/traction",
                                   name="traction: friction use |F_t|/(mu F_n)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


# --------------------------------------------------------------------------- logging
def _log_static_map(rs, rec, world, bounds):
    """Static map entities: the arena and its 0.5 m grid, the true path, the hull, the camera."""
    (x0, y0), (x1, y1) = bounds
    rect = [[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]]
    grid = []
    for x in np.arange(math.ceil(x0 * 2) / 2, x1 + 1e-9, 0.5):
        grid.append([[x, y0, 0], [x, y1, 0]])
    for y in np.arange(math.ceil(y0 * 2) / 2, y1 + 1e-9, 0.5):
        grid.append([[x0, y, 0], [x1, y, 0]])
    rs.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rs.log("world/arena", rr.LineStrips3D([rect] + grid, radii=[0.01] + [0.002] * len(grid),
                                          colors=[(60, 60, 60)] + [(200, 200, 200)] * len(grid)),
           static=True)
    xy = rec.traj[:, 1:3]
    step = max(1, len(xy) // 4000)
    path = np.column_stack([xy[::step], np.full(len(xy[::step]), 0.002)])
    rs.log("world/trajectory", rr.LineStrips3D([path], radii=[0.006], colors=[TRUTH_COLOR]),
           static=True)
    if world is not None:
        hull = np.column_stack([hull_polygon(world.hull), np.full(5, 0.01)])
        rs.log("world/robot/hull", rr.LineStrips3D([hull], radii=[0.008],
                                                   colors=[(20, 90, 200)]), static=True)
        rs.log("world/robot/heading", rr.Arrows3D(vectors=[[world.hull.x_max, 0, 0]],
                                                  origins=[[0, 0, 0.01]],
                                                  colors=[(20, 90, 200)], radii=[0.006]),
               static=True)
    rs.log("world/robot/camera", rr.Transform3D(translation=[-rec.camera_d, 0.0, 0.0]),
           static=True)
    rs.log("world/robot/camera/lens", rr.Points3D([[0, 0, 0.01]], radii=[0.015],
                                                  colors=[RAY_COLOR]), static=True)


def _log_map_over_time(rs, rec, rows):
    """At each sampled row: the robot's pose, its plan, and the beacons when they move or
    their lamps change."""
    traj = rec.traj
    B = rec.lit.shape[1] if rec.lit is not None else 0
    moving = rec.beacons_world is not None and len(rec.beacons_world) > 1
    prev_lit = None
    for k in rows:
        rs.set_time(TIMELINE, duration=float(traj[k, 0]))
        x, y, phi = traj[k, 1:4]
        rs.log("world/robot", rr.Transform3D(translation=[x, y, 0.0],
                                             rotation=rr.RotationAxisAngle(axis=[0, 0, 1],
                                                                           radians=phi)))
        plan = getattr(rec, "plan", None)
        if plan is not None and len(plan) == len(traj):
            pts = plan_polyline(plan[k])
            if pts is None:
                rs.log("world/robot/plan", rr.Clear(recursive=False))
            else:
                rs.log("world/robot/plan", rr.LineStrips3D(
                    [np.column_stack([pts, np.full(len(pts), 0.01)])], colors=[PLAN_COLOR],
                    radii=[0.008]))
        if B:
            lit = tuple(bool(v) for v in rec.lit[k])
            if moving or lit != prev_lit:
                bw = rec.beacons_world[k if moving else 0]
                rs.log("world/beacons", rr.Points3D(
                    np.column_stack([bw, np.zeros(B)]), radii=[BEACON_DRAW_RADIUS] * B,
                    colors=[LIT_COLOR if v else DARK_COLOR for v in lit],
                    labels=[str(i) for i in range(B)], show_labels=True))
                prev_lit = lit


PLAN_COLOR = (250, 200, 40)


def plan_polyline(plan, n: int = 24):
    """Body-frame points (m) of the guidance geometry of one step (see Planner.step):
    the segment O' -> aim point, or the arc of (38) from O' round centre O to the gate
    midpoint C (the minor arc, the one the robot follows); None if there is no plan."""
    kind = plan[0]
    if not np.isfinite(kind):
        return None
    if int(kind) == 1:
        return np.array([[0.0, 0.0], [plan[1], plan[2]]])
    ox, oy, cx, cy = plan[1:5]
    r = math.hypot(ox, oy)
    a0 = math.atan2(-oy, -ox)
    da = (math.atan2(cy - oy, cx - ox) - a0 + math.pi) % (2 * math.pi) - math.pi
    a = a0 + np.linspace(0.0, da, n)
    return np.column_stack([ox + r * np.cos(a), oy + r * np.sin(a)])


def _log_rays(rs, rec):
    """Bearing rays from the camera, grouped per camera frame; cleared when the camera
    has been silent for more than 1.5 frame periods."""
    if not rec.measurements:
        return
    t_traj = rec.traj[:, 0]
    period = 1.0 / max(rec.scenario.camera.rate_hz, 1e-9)
    frames = defaultdict(list)
    for t, b, bearing, _true in rec.measurements:
        frames[round(float(t), 9)].append((int(b), float(bearing)))
    times = sorted(frames)
    bw_all = rec.beacons_world
    for j, t in enumerate(times):
        k = row_at(t_traj, t)
        pose = rec.traj[k, 1:4]
        cam, _ = body_to_world(pose, (-rec.camera_d, 0.0))
        strips = []
        for b, bearing in frames[t]:
            if b >= 0 and bw_all is not None:
                bw = bw_all[k if len(bw_all) > 1 else 0, b]
                length = float(np.hypot(*(bw - cam)))
            else:
                length = 3.0
            strips.append([[0, 0, 0.02], [length * math.cos(bearing),
                                          length * math.sin(bearing), 0.02]])
        rs.set_time(TIMELINE, duration=t)
        rs.log("world/robot/camera/rays", rr.LineStrips3D(strips, radii=[0.004],
                                                          colors=[RAY_COLOR] * len(strips)))
        nxt = times[j + 1] if j + 1 < len(times) else None
        if nxt is None or nxt - t > 1.5 * period:
            rs.set_time(TIMELINE, duration=t + period)
            rs.log("world/robot/camera/rays", rr.Clear(recursive=False))


def _log_estimates(rs, rec, filters):
    """Each estimate in the world frame with its 95 % covariance ellipse, at its time."""
    t_traj = rec.traj[:, 0]
    for t, b, name, x, y, p11, p12, p22, _xt, _yt in rec.estimates:
        k = row_at(t_traj, t)
        mean, cov = body_to_world(rec.traj[k, 1:4], (x, y), [[p11, p12], [p12, p22]])
        color = filter_color(name, filters.index(name))
        rs.set_time(TIMELINE, duration=float(t))
        base = f"world/estimates/{name}/beacon_{int(b)}"
        rs.log(base, rr.Points3D([[mean[0], mean[1], 0.03]], radii=[0.025], colors=[color]))
        poly = ellipse_polygon(mean, cov)
        rs.log(f"{base}/cov", rr.LineStrips3D([np.column_stack([poly, np.full(len(poly), 0.03)])],
                                              radii=[0.004], colors=[color]))


def _log_time_series(rs, rec, filters):
    """The plots' series: estimation errors and their CRLB (static beacons), psi, v, omega,
    the voltages, currents, wheel speeds and traction use."""
    traj = rec.traj
    t = traj[:, 0]
    for (name, b), (te, err) in sorted(estimation_errors(rec.estimates).items()):
        log_series(rs, f"errors/{name}/beacon_{b}", te, err,
                   color=filter_color(name, filters.index(name)), name=f"{name} #{b}")
    moving = rec.beacons_world is not None and len(rec.beacons_world) > 1
    if not moving:
        try:
            bounds = crlb_series(rec.estimates, traj, rec.scenario.camera.sigma, rec.camera_d)
        except (np.linalg.LinAlgError, ValueError):
            bounds = {}
        for b, (tb, val) in sorted(bounds.items()):
            log_series(rs, f"errors/crlb/beacon_{b}", tb, val, color=CRLB_COLOR, name=f"CRLB #{b}")
    if rec.psi is not None:
        log_series(rs, "signals/psi", t, rec.psi, name="psi")
    log_series(rs, "signals/v", t, traj[:, 4], color=(40, 120, 230), name="v")
    log_series(rs, "signals/omega", t, traj[:, 5], color=(230, 120, 40), name="omega")
    for side, cu, ci, col in (("left", 6, 8, (40, 120, 230)), ("right", 7, 9, (230, 60, 60))):
        log_series(rs, f"signals/voltage/{side}", t, traj[:, cu], color=col, name=f"u {side}")
        log_series(rs, f"signals/current/{side}", t, traj[:, ci], color=col, name=f"i {side}")
    wheels = getattr(rec, "wheels", None)
    if wheels is not None and len(wheels) == len(t):
        for j, (side, col) in enumerate((("left", (40, 120, 230)), ("right", (230, 60, 60)))):
            log_series(rs, f"signals/wheel/{side}", t, wheels[:, j], color=col, name=f"w {side}")
    _log_traction(rs, rec, t)


def _log_traction(rs, rec, t):
    """Each tyre's friction use |F_t|/(mu F_n) where it is finite (if recorded)."""
    tr = getattr(rec, "traction", None)
    if tr is None or len(tr) != len(t):
        return
    for j, (side, col) in enumerate((("left", (40, 120, 230)), ("right", (230, 60, 60)))):
        ok = np.isfinite(tr[:, j])
        log_series(rs, f"signals/traction/{side}", t[ok], tr[ok, j], color=col, name=f"{side} tyre")


def _log_camera_images(rs, rec):
    """Pixels mode: the onboard image of every camera frame (JPEG-compressed)."""
    for t, img in getattr(rec, "images", []):
        rs.set_time(TIMELINE, duration=float(t))
        rs.log("camera", rr.Image(img).compress(jpeg_quality=80))


def map_bounds(rec, margin: float = 0.5):
    """((x_min, y_min), (x_max, y_max)) of the trajectory and the beacons plus margin (m)."""
    pts = [rec.traj[:, 1:3]]
    if rec.beacons_world is not None and rec.beacons_world.size:
        pts.append(rec.beacons_world.reshape(-1, 2))
    p = np.concatenate(pts)
    lo, hi = p.min(0) - margin, p.max(0) + margin
    return (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))


def write_recording(rec, world=None, path="episode.rrd", *, map_rate_hz: float = 20.0) -> Path:
    """Write the episode's rerun recording to `path` (no viewer is started).

    rec: `beaconbot.episode.record.EpisodeRecord`. world: the `beaconbot.sim.world.World` it ran in
    (for the hull footprint; None draws no hull). map_rate_hz: poses drawn on the map per
    simulated second (measurement times are always included). The file is written under a
    temporary name and renamed into place. Returns the path.
    """
    path = Path(path)
    filters = list(dict.fromkeys(e[2] for e in rec.estimates))
    (x0, y0), (x1, y1) = bounds = map_bounds(rec)
    bp = default_blueprint(filters, ((x0 + x1) / 2, (y0 + y1) / 2), max(x1 - x0, y1 - y0),
                           camera=bool(getattr(rec, "images", None)))
    # a recording id derived from the scenario and seed: the same episode, the same id
    rid = uuid.uuid5(uuid.NAMESPACE_URL, f"beaconbot:{rec.scenario.name}:{rec.seed}")
    with recording_file(path, "beaconbot", rid, bp) as rs:
        rs.send_recording_name(f"{rec.scenario.name} seed {rec.seed}")
        _log_static_map(rs, rec, world, bounds)
        meas_times = sorted({float(m[0]) for m in rec.measurements})
        rows = map_sample_rows(rec.traj[:, 0], map_rate_hz, meas_times, rec.lit)
        _log_map_over_time(rs, rec, rows)
        _log_rays(rs, rec)
        _log_estimates(rs, rec, filters)
        _log_time_series(rs, rec, filters)
        _log_camera_images(rs, rec)
    return path
