"""Rerun recordings of an episode (`episode.rrd`), written block by block with rerun's
columnar API.

`RecordingWriter(rs, scenario, ...)` sends an episode into a rerun stream: `block(...)`
takes the rows of the record that are new (a block of control steps, the bearings and
estimates that arrived, the judges' events so far) and `finish(rec, summary)` the end (the
CRLB, the faults, the result). `beaconbot run` streams a run through it while it runs
(`io.outputs.EpisodeWriter`; `--live` beside a viewer); `write_recording(rec, world,
path)` writes a finished record the same way, and the two give the same content.

What is drawn (the map's entities: `beaconbot.io.recording_map`; the layout:
`beaconbot.io.recording_blueprint`), on the timeline `sim_time` (simulated s):
- the map: arena, the path growing with time, the robot and its plan and target, the
  beacons labelled (index, lit/dark/touched), each frame's bearings, event pins, the
  estimates with their 95 % ellipses clipped to the arena ("unbounded" beyond);
- `world/robot/camera/view`: the onboard camera (its pinhole; the image in pixels mode);
- `events`: a text log of the episode -- lamps, touches, gates, laps, collisions
  (warnings), faults, the result (`beaconbot.io.story`);
- `errors/<filter>/beacon_<i>`: |estimate - truth| (m); `errors/crlb/beacon_<i>`: the
  posterior CRLB sqrt(trace) (m) of a static beacon at the noise the filters assume
  (`CameraConfig.filter_sigma`);
- `signals/psi` (rad), `signals/v` (m/s), `signals/omega` (rad/s),
  `signals/voltage|current|wheel|traction/{left,right}` (V, A, rad/s, friction use),
  every control step;
- anonymous detections: `tracker/detections/{beacon,clutter}` counts per frame.

rerun is imported when a recording is written, not when this module is imported. The
names of `recording_files` (reading a recording back, checking a file, the viewer
command) and of the validation recording are importable from here.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import NamedTuple

import numpy as np

from beaconbot.io import drawing
from beaconbot.io import recording_map as rmap
from beaconbot.io.drawing import (  # noqa: F401  (re-exported: the drawing helpers)
    CHI2_2_95,
    body_to_world,
    crlb_series,
    ellipse_polygon,
    estimation_errors,
    hull_polygon,
    plan_polyline,
    row_at,
)
from beaconbot.io.recording_files import (  # noqa: F401  (re-exported)
    RecordingFileError,
    check_recording,
    read_entities,
    viewer_command,
)
from beaconbot.io.recording_map import (  # noqa: F401  (re-exported)
    BEACON_DRAW_RADIUS,
    DARK_COLOR,
    LIT_COLOR,
    PLAN_COLOR,
    RAY_COLOR,
)
from beaconbot.io.rerun_stream import TIMELINE, log_series, recording_file, rr, send, times
from beaconbot.io.estimate_csv import record_tables
from beaconbot.io.story import event_line, fault_lines, lamp_lines, result_line
from beaconbot.io.validation_recording import (  # noqa: F401  (re-exported)
    MODEL_COLORS,
    write_validation_recording,
)

FILTER_COLORS = {"paper": (230, 160, 20), "ekf": (40, 120, 230), "ukf": (40, 180, 90),
                 "mpekf": (170, 60, 200)}
EXTRA_COLORS = [(200, 80, 80), (80, 200, 200), (150, 150, 40)]
CRLB_COLOR = (120, 120, 120)
LEVEL_COLORS = {"INFO": None, "WARN": (230, 150, 20), "ERROR": (230, 40, 40)}
#: Hz: poses of the robot drawn per simulated second (plus every frame and event time)
MAP_RATE_HZ = 20.0
#: control steps sent in one block when a finished record is written
BLOCK_ROWS = 4096
SIDES = (("left", (40, 120, 230)), ("right", (230, 60, 60)))


def filter_color(name: str, k: int = 0):
    """The RGB colour of a filter: its own, else the k-th of the extra colours."""
    return FILTER_COLORS.get(name, EXTRA_COLORS[k % len(EXTRA_COLORS)])


class Steps(NamedTuple):
    """Rows [k, k + len(traj)) of the record's step arrays (see EpisodeRecord): traj
    (n, 10), lit (n, B), psi (n,), plan (n, 5), wheels (n, 2), traction (n, 2), bw (n, B, 2)
    for moving beacons else (1, B, 2)."""

    k: int
    traj: np.ndarray
    lit: np.ndarray
    psi: np.ndarray
    plan: np.ndarray
    wheels: np.ndarray
    traction: np.ndarray
    bw: np.ndarray

    @classmethod
    def of(cls, rec) -> "Steps":
        """All the rows a record holds (from its `first_row`)."""
        n, B = len(rec.traj), rec.beacons_world.shape[1]
        lit = rec.lit if rec.lit is not None else np.zeros((n, B), bool)
        nan = np.full((n, 2), np.nan)
        return cls(int(getattr(rec, "first_row", 0)), rec.traj, lit,
                   rec.psi if rec.psi is not None else np.full(n, np.nan),
                   rec.plan if rec.plan is not None else np.full((n, 5), np.nan),
                   rec.wheels if rec.wheels is not None else nan,
                   rec.traction if rec.traction is not None else nan, rec.beacons_world)

    def rows(self, k0: int, k1: int) -> slice:
        return slice(k0 - self.k, k1 - self.k)

    def beacons(self, rows) -> np.ndarray:
        """(len(rows), B, 2) positions at absolute rows."""
        rows = np.asarray(rows, int)
        return self.bw[rows - self.k] if len(self.bw) > 1 else np.repeat(self.bw, len(rows), 0)


class TrackObserver:
    """Samples the robot's tracker for the recording at every camera frame: what a
    running `beaconbot run` can show that the record does not keep (anonymous detections'
    tracks and their binding to the course's slots). Reads the autopilot's public
    tracker views (`confirmed_tracks`, `tentative_tracks`, the binder's `slot_of`) and
    never changes them; None where the autopilot has no tracker."""

    def __init__(self, episode):
        est = getattr(getattr(episode, "autopilot", None), "estimator", None)
        self.tracker = getattr(est, "tracker", None)
        self.binder = getattr(est, "binder", None)
        self.task = episode.task
        self._frames = -1
        self.samples: list = []

    @classmethod
    def of(cls, episode) -> "TrackObserver | None":
        obs = cls(episode)
        return obs if hasattr(obs.tracker, "confirmed_tracks") else None

    def poll(self) -> None:
        frames = self.task.sensor.frames
        if frames == self._frames:
            return
        self._frames = frames
        slots = getattr(self.binder, "slot_of", {}) or {}
        rows = [(tid, True, m, c, slots.get(tid)) for tid, m, c in self.tracker.confirmed_tracks()]
        rows += [(tid, False, m, c, None) for tid, m, c in self.tracker.tentative_tracks()]
        self.samples.append((self.task.t_now, tuple(self.task.pose), rows))

    def take(self) -> list:
        out, self.samples = self.samples, []
        return out


class RecordingWriter:
    """An episode sent into a rerun stream `rs`, block by block (see the module docstring).

    scenario: the episode's; dt: control period (s); camera_d: camera offset (m); hull:
    the hull footprint (None draws none); camera_height (m); gates: the judged gates'
    posts ((2, 2) each, world frame)."""

    def __init__(self, rs, scenario, *, dt: float, camera_d: float = 0.0, hull=None,
                 camera_height: float = 0.15, gates=()):
        self.rs, self.sc, self.dt, self.camera_d = rs, scenario, float(dt), float(camera_d)
        B = len(scenario.beacons)
        self.box = drawing.arena_box([b.pos for b in scenario.beacons] or np.zeros((0, 2)),
                                     scenario.robot.start)
        self.stride = max(1, int(round(1.0 / (MAP_RATE_HZ * self.dt))))
        self.moving = any(b.velocity != (0.0, 0.0) for b in scenario.beacons)
        self.anonymous = not scenario.camera.identities
        self.period = 1.0 / max(scenario.camera.rate_hz, 1e-9)
        self.B = B
        rmap.log_static_map(rs, self.box, hull=hull, camera_d=self.camera_d,
                            camera_height=camera_height, fov_deg=scenario.camera.fov_deg,
                            gates=gates)
        self._styled: set[str] = set()
        self._filters: list[str] = []
        self._extra_rows: set[int] = set()       # pose rows drawn beyond the stride ones
        self._last_frame: float | None = None
        self._events = 0                         # judges' events sent
        self._touched = np.zeros(B, bool)
        self._crlb: dict[int, drawing.RunningCrlb] = {}     # beacon -> its bound so far
        self._images = 0
        self._k_end = 0                          # rows sent: [0, k_end)

    # ------------------------------------------------------------------ a block
    def block(self, w: Steps, k0: int, k1: int, meas=None, est=None, names=(), events=(),
              images=()) -> None:
        """Rows [k0, k1) of the steps (w holds them, and the rows back to the earliest
        capture time among meas/est); meas (m, 4) and est (e, 10) the new rows of the
        record's tables (names: the estimate table's filter names), events: the judges'
        events so far, images: pixels mode's (t, image) so far."""
        if k1 <= k0:
            return
        sl = w.rows(k0, k1)
        t, traj = w.traj[sl, 0], w.traj[sl]
        new_events = list(events[self._events:])
        rows_ev = drawing.rows_at(w.traj[:, 0], [e.t for e in new_events]) + w.k \
            if new_events else np.zeros(0, int)
        keep = rows_ev < k1
        new_events = [e for e, ok in zip(new_events, keep) if ok]
        rows_ev = rows_ev[keep]
        self._events += len(new_events)
        self._send_poses(w, k0, k1, meas, rows_ev)
        self._send_trail(w, k0, k1)
        self._send_beacons(w, k0, k1, new_events, rows_ev)
        self._send_signals(t, traj, w.psi[sl], w.wheels[sl], w.traction[sl])
        self._send_log(w, k0, k1, new_events, rows_ev)
        if meas is not None and len(meas):
            self._send_rays(w, np.asarray(meas, float))
        if est is not None and len(est):
            self._send_estimates(w, np.asarray(est, float), list(names))
        self._send_images(images, float(w.traj[k1 - 1 - w.k, 0]))
        self._k_end = k1

    def _send_poses(self, w, k0, k1, meas, rows_ev) -> None:
        ks = np.arange(-(-k0 // self.stride) * self.stride, k1, self.stride)
        extra = []
        if meas is not None and len(meas):
            extra.append(drawing.rows_at(w.traj[:, 0], np.unique(np.asarray(meas)[:, 0])) + w.k)
        extra.append(rows_ev)
        more = sorted({int(r) for r in np.concatenate(extra) if r % self.stride
                       and int(r) not in self._extra_rows})
        self._extra_rows.update(more)
        rows = np.concatenate([ks, np.asarray(more, int)])
        self._poses_at(w, rows)

    def _poses_at(self, w, rows) -> None:
        if not len(rows):
            return
        r = np.asarray(rows, int) - w.k
        t = w.traj[r, 0]
        rmap.send_poses(self.rs, t, w.traj[r, 1:4])
        rmap.send_plans(self.rs, t, w.plan[r])

    def _send_trail(self, w, k0, k1) -> None:
        s = self.stride
        ends = np.arange(max(s, -(-k0 // s) * s), k1, s)
        if len(ends):
            idx = ends[:, None] - w.k + np.arange(-s, 1)[None, :]
            rmap.send_trail(self.rs, w.traj[ends - w.k, 0], w.traj[idx, 1:3])

    def _send_beacons(self, w, k0, k1, new_events, rows_ev) -> None:
        if not self.B:
            return
        sl = w.rows(k0, k1)
        lit = w.lit[sl]
        prev = w.lit[k0 - 1 - w.k] if k0 > w.k else None
        change = np.flatnonzero(np.any(lit != np.vstack([lit[:1] if prev is None else prev[None],
                                                        lit[:-1]]), axis=1)) + k0
        rows = [change, rows_ev]
        if k0 == 0:
            rows.append([0])
        if self.moving:
            rows.append(np.arange(-(-k0 // self.stride) * self.stride, k1, self.stride))
        rows = np.unique(np.concatenate([np.asarray(r, int) for r in rows]))
        touched = np.repeat(self._touched[None], len(rows), 0)
        for re_, e in zip(rows_ev.tolist(), new_events):
            if e.kind == "touch":
                touched[np.ix_(rows >= re_, list(e.beacons))] = True
        if len(rows):
            self._touched = touched[-1].copy()
        r = rows - w.k
        rmap.send_beacons(self.rs, w.traj[r, 0], w.beacons(rows), w.lit[r], touched)

    def _series(self, path, t, values, color=None, name=None) -> None:
        log_series(self.rs, path, t, values, color=color, name=name,
                   style=path not in self._styled)
        self._styled.add(path)

    def _send_signals(self, t, traj, psi, wheels, traction) -> None:
        self._series("signals/psi", t, psi, name="psi")
        self._series("signals/v", t, traj[:, 4], (40, 120, 230), "v")
        self._series("signals/omega", t, traj[:, 5], (230, 120, 40), "omega")
        for j, (side, col) in enumerate(SIDES):
            self._series(f"signals/voltage/{side}", t, traj[:, 6 + j], col, f"u {side}")
            self._series(f"signals/current/{side}", t, traj[:, 8 + j], col, f"i {side}")
            self._series(f"signals/wheel/{side}", t, wheels[:, j], col, f"w {side}")
            ok = np.isfinite(traction[:, j])
            self._series(f"signals/traction/{side}", t[ok], traction[ok, j], col,
                         f"{side} tyre")

    def _send_log(self, w, k0, k1, new_events, rows_ev) -> None:
        sl = w.rows(k0, k1)
        prev = w.lit[k0 - 1 - w.k] if k0 > w.k else None
        lines = lamp_lines(w.traj[sl, 0], w.lit[sl], prev) if self.B else []
        lines += [event_line(e) for e in new_events]
        self._text(lines)
        if len(new_events):
            rmap.send_event_pins(self.rs, new_events, w.traj[rows_ev - w.k, 1:4])

    def _text(self, lines) -> None:
        if not lines:
            return
        lines = sorted(lines, key=lambda ln: ln.t)
        send(self.rs, "events", times([ln.t for ln in lines]), rr().TextLog.columns(
            text=[ln.text for ln in lines], level=[ln.level for ln in lines]))

    # ------------------------------------------------------------------ bearings
    def _send_rays(self, w, meas) -> None:
        """Rays of every frame among the new measurement rows (t, beacon, bearing, true)."""
        frames = np.unique(np.round(meas[:, 0], 9))
        key = np.round(meas[:, 0], 9)
        order = np.argsort(key, kind="stable")
        meas, key = meas[order], key[order]
        counts = np.searchsorted(key, frames, side="right") - np.searchsorted(key, frames)
        rows = drawing.rows_at(w.traj[:, 0], meas[:, 0])
        pose = w.traj[rows, 1:4]
        cam, _ = drawing.body_to_world_many(pose, np.tile([-self.camera_d, 0.0], (len(rows), 1)))
        bw = w.beacons(rows + w.k)                                    # (m, B, 2)
        source, clutter = self._sources(meas, pose, cam, bw)
        length = np.full(len(meas), rmap.CLUTTER_RAY)
        if self.B:
            known = source >= 0
            d = bw[np.arange(len(meas)), np.maximum(source, 0)] - cam
            length = np.where(known, np.hypot(d[:, 0], d[:, 1]), length)
        ends = length[:, None] * np.stack([np.cos(meas[:, 2]), np.sin(meas[:, 2])], -1)
        clears = []
        for tf in frames.tolist():
            if self._last_frame is not None and tf - self._last_frame > 1.5 * self.period:
                clears.append(self._last_frame + self.period)
            self._last_frame = tf
        rmap.send_rays(self.rs, frames, counts, np.zeros_like(ends), ends, clutter, clears)
        if self.anonymous:
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            fb = np.add.reduceat((~clutter).astype(int), starts)
            self._series("tracker/detections/beacon", frames, fb, rmap.RAY_COLOR, "from a beacon")
            self._series("tracker/detections/clutter", frames, counts - fb, rmap.CLUTTER_COLOR,
                         "clutter")

    def _sources(self, meas, pose, cam, bw):
        """(source beacon (m,) or -1, clutter (m,) bool): the identity a bearing carries,
        else the beacon whose true bearing is its true bearing (world side: the truth)."""
        source = meas[:, 1].astype(int)
        clutter = ~np.isfinite(meas[:, 3])
        anon = (source < 0) & ~clutter
        if anon.any() and self.B:
            d = bw[anon] - cam[anon][:, None, :]                        # (a, B, 2)
            ang = np.arctan2(d[..., 1], d[..., 0]) - pose[anon, 2][:, None]
            err = np.abs((ang - meas[anon, 3][:, None] + np.pi) % (2 * np.pi) - np.pi)
            best = np.argmin(err, axis=1)
            source[anon] = np.where(err[np.arange(len(best)), best] < 1e-6, best, -1)
        return source, clutter

    # ------------------------------------------------------------------ estimates
    def _send_estimates(self, w, est, names) -> None:
        rows = drawing.rows_at(w.traj[:, 0], est[:, 0])
        mean, cov = drawing.body_to_world_many(
            w.traj[rows, 1:4], est[:, 3:5], drawing.covariances(est[:, 5], est[:, 6], est[:, 7]))
        err = np.hypot(est[:, 3] - est[:, 8], est[:, 4] - est[:, 9])
        f_idx, b_idx = est[:, 2].astype(int), est[:, 1].astype(int)
        for fi in np.unique(f_idx):
            name = names[fi]
            if name not in self._filters:
                self._filters.append(name)
            color = filter_color(name, self._filters.index(name))
            for b in np.unique(b_idx[f_idx == fi]):
                sel = (f_idx == fi) & (b_idx == b)
                base = f"world/estimates/{name}/beacon_{b}"
                if base not in self._styled:
                    rmap.style_estimate(self.rs, base, color)
                    self._styled.add(base)
                rmap.send_estimates(self.rs, base, est[sel, 0], mean[sel], cov[sel], self.box)
                self._series(f"errors/{name}/beacon_{b}", est[sel, 0], err[sel], color,
                             f"{name} #{b}")
                if name == self._filters[0] and not self.moving:
                    self._add_crlb(int(b), est[sel], w.traj[rows[sel], 3])

    def _add_crlb(self, b: int, rows: np.ndarray, heading: np.ndarray) -> None:
        """Beacon b's CRLB carried over its next estimate rows (sent at the end; None
        once the bound failed: no series, as the rows would have given none)."""
        if b not in self._crlb:
            self._crlb[b] = drawing.RunningCrlb(self.sc.camera.filter_sigma, self.camera_d)
        run = self._crlb[b]
        if run is None:
            return
        try:
            run.add(rows, heading)
        except (np.linalg.LinAlgError, ValueError):
            self._crlb[b] = None

    def tracks(self, samples) -> None:
        """The robot's tracker, sampled at camera frames (`TrackObserver`): samples
        [(t, pose (3,), [(id, confirmed, mean (2,) body, cov (2, 2) body, slot or None)])]."""
        if not samples:
            return
        t = [s[0] for s in samples]
        counts = [len(s[2]) for s in samples]
        rows = [(s[1], tr) for s in samples for tr in s[2]]
        labels = [f"T{tr[0]} -> {tr[4]}" if tr[4] is not None else
                  (f"T{tr[0]}" if tr[1] else f"T{tr[0]} ?") for _, tr in rows]
        if rows:
            mean, cov = drawing.body_to_world_many([p for p, _ in rows], [tr[2] for _, tr in rows],
                                                   [tr[3] for _, tr in rows])
        else:
            mean, cov = np.zeros((0, 2)), np.zeros((0, 2, 2))
        rmap.send_tracks(self.rs, t, counts, mean, cov, labels, [tr[1] for _, tr in rows],
                         self.box)
        conf = [sum(1 for tr in s[2] if tr[1]) for s in samples]
        self._series("tracker/tracks/confirmed", t, conf, rmap.TRACK_COLORS[True], "confirmed")
        self._series("tracker/tracks/tentative", t, np.subtract(counts, conf),
                     rmap.TRACK_COLORS[False], "tentative")

    def _send_images(self, images, t_end: float) -> None:
        R = None
        while self._images < len(images) and images[self._images][0] <= t_end + 1e-9:
            R = R or rr()
            t, img = images[self._images]
            self.rs.set_time(TIMELINE, duration=float(t))
            self.rs.log("world/robot/camera/view", R.Image(img).compress(jpeg_quality=80))
            self._images += 1

    # ------------------------------------------------------------------ the end
    def finish(self, w: Steps, summary: dict, faults=()) -> None:
        """The end: the last pose and the path's last piece, the camera's last clear,
        the CRLB of each static beacon, the faults and the result in the event log."""
        k_last = w.k + len(w.traj) - 1
        if k_last % self.stride and k_last not in self._extra_rows:
            self._poses_at(w, [k_last])
        s = self.stride
        k_prev = (k_last // s) * s
        if k_last % s and k_prev >= w.k:
            rmap.send_trail(self.rs, [w.traj[-1, 0]], w.traj[None, k_prev - w.k:, 1:3])
        if self._last_frame is not None:
            rmap.send_rays(self.rs, [], [], np.zeros((0, 2)), np.zeros((0, 2)),
                           np.zeros(0, bool), [self._last_frame + self.period])
        for b, run in sorted(self._crlb.items()):
            if run is not None:
                tb, val = run.series()
                self._series(f"errors/crlb/beacon_{b}", tb, val, CRLB_COLOR, f"CRLB #{b}")
        self._text(fault_lines(faults) + [result_line(summary)])


def rid_of(scenario, seed) -> uuid.UUID:
    """A recording id derived from the scenario and seed: the same episode, the same id."""
    return uuid.uuid5(uuid.NAMESPACE_URL, f"beaconbot:{scenario.name}:{seed}")


def camera_height(world) -> float:
    """Height (m) of the onboard camera above the floor with the robot at rest."""
    if world is None:
        return 0.15
    import mujoco

    from beaconbot.sim.robot import Robot
    robot = Robot(world.model)
    robot.set_pose(0.0, 0.0, 0.0)
    mujoco.mj_kinematics(world.model, robot.data)
    return float(robot.data.cam_xpos[robot.ids.camera][2])


def gates_of(referee, beacons) -> list:
    """The posts (2, 2) of each gate the referee judges (none if it judges no gates)."""
    if referee is None or not getattr(referee, "has_gates", False):
        return []
    bw = np.asarray(beacons, float)
    return [bw[list(st.beacons)] for st in referee.sc.stages if len(st.beacons) == 2]


def writer_options(rec_or_task, world, scenario, dt: float, camera_d: float) -> dict:
    """`RecordingWriter`'s keywords for an episode (its referee gives the gates): plain
    numbers and arrays, which a recording worker process takes as they are."""
    return dict(dt=dt, camera_d=camera_d, hull=None if world is None else world.hull,
                camera_height=camera_height(world),
                gates=gates_of(getattr(rec_or_task, "referee", None),
                               [b.pos for b in scenario.beacons]))


def open_writer(rs, rec_or_task, world, scenario, dt: float, camera_d: float) -> RecordingWriter:
    """A RecordingWriter for an episode (its referee gives the gates)."""
    return RecordingWriter(rs, scenario, **writer_options(rec_or_task, world, scenario, dt,
                                                          camera_d))


def write_recording(rec, world=None, path="episode.rrd") -> Path:
    """Write the episode's rerun recording to `path` (no viewer is started).

    rec: `beaconbot.episode.record.EpisodeRecord`. world: the `beaconbot.sim.world.World`
    it ran in (for the hull and the camera's height; None draws no hull). The file is
    written under a temporary name and renamed into place. Returns the path."""
    from beaconbot.io.recording_blueprint import episode_blueprint

    path = Path(path)
    sc = rec.scenario
    w = Steps.of(rec)
    dt = float(rec.traj[1, 0] - rec.traj[0, 0]) if len(rec.traj) > 1 else 0.01
    box = drawing.arena_box([b.pos for b in sc.beacons] or np.zeros((0, 2)), sc.robot.start)
    bp = episode_blueprint(box, anonymous=not sc.camera.identities)
    with recording_file(path, "beaconbot", rid_of(sc, rec.seed), bp) as rs:
        rs.send_recording_name(f"{sc.name} seed {rec.seed}")
        writer = open_writer(rs, rec, world, sc, dt, rec.camera_d)
        meas, est, names = record_tables(rec)
        events = rec.referee.events if rec.referee is not None else []
        n = w.k + len(rec.traj)
        for k0 in range(w.k, n, BLOCK_ROWS):
            first = k0 == w.k
            writer.block(w, k0, min(k0 + BLOCK_ROWS, n), meas if first else None,
                         est if first else None, names, events, getattr(rec, "images", []))
        writer.finish(w, rec.summary(), rec.faults)
    return path


__all__ = ["RecordingWriter", "TrackObserver", "Steps", "write_recording", "open_writer",
           "writer_options",
           "filter_color", "camera_height", "rid_of", "TIMELINE", "read_entities",
           "check_recording", "viewer_command", "RecordingFileError",
           "write_validation_recording", "MODEL_COLORS"]

