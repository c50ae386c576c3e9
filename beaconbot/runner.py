"""The closed loop: the one place where the parts are composed.

Every control step (rate `ControlConfig.rate_hz`; physics at the MJCF timestep):

    encoders -> odometry increment (exact transition of (25) for the step)
    camera   -> bearings of lit, visible beacons (rate `[camera] rate_hz`)
    filters  -> predicted by the accumulated odometry, updated with the bearings
    planner  -> heading error psi from the estimates (guidance (36)-(40))
    steering -> wheel-speed references -> wheel-speed PI -> motor voltages (ctrl)
    physics  -> mj_step x (control period / timestep)
    referee  -> events from ground truth; record appended

The robot acts only on its sensors (bearings and wheel encoders). Ground truth is read
only by the referee and for the record. The record (`EpisodeRecord`) is what every output
(CSV, JSON, rerun, video) consumes.

Faults (`[faults]`, docs/robustness.md) are injected here: camera blackouts, lamps that die,
low-friction floor patches (the tyre's friction while its wheel is over a patch), a lower
motor voltage limit, a seized wheel (a huge damping on its joint). Their random
parts draw from their own generator, so adding a fault never shifts the camera's noise.
With outliers or clutter in the camera, the driving filter gates bearings on their NIS
(chi2(1) 0.999 = 10.83) and re-acquires a track that rejects GATE_REACQUIRE bearings in a
row. Memory: the trajectory and the measurement/estimate tables are preallocated (and
written to once up front), so a long run's memory stays flat.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from beaconbot.config.load import ScenarioError
from beaconbot.config.schema import ControlConfig, Scenario
from beaconbot.errors import BeaconbotError
from beaconbot.geometry import CameraGeometry, world_to_body, wrap_angle_float
from beaconbot.onboard.control.steering import Steering
from beaconbot.onboard.control.wheels import WheelSpeedController
from beaconbot.onboard.estimation.core import (
    compose_step,
    encoder_step,
    prior_from_bearing,
)
from beaconbot.onboard.estimation.filters import make_batch_filter
from beaconbot.onboard.estimation.moving import MovingBeaconEKF
from beaconbot.sensors.camera import BearingSensor
from beaconbot.sim.extract import extract_params
from beaconbot.sim.robot import Robot
from beaconbot.sim.world import World, build_world
from beaconbot.tasks import Estimates, Planner, Referee, lower_bound_time

TRAJECTORY_COLUMNS = ("t", "x", "y", "heading", "v", "omega", "u_left", "u_right",
                      "i_left", "i_right")
#: steps of trajectory rows gathered before they are written into the record's arrays
ROWS_BLOCK = 256


#: chi2(1) quantile 0.999: a bearing whose innovation^2/S exceeds it is an outlier.
GATE_NIS = 10.83
#: this many gated bearings of one beacon in a row: the track is wrong, restart it
#: (GATE_REACQUIRE_YOUNG while the track has fewer than TRACK_MATURE accepted bearings: a
#: track started from an outlier is caught fast).
GATE_REACQUIRE, GATE_REACQUIRE_YOUNG, TRACK_MATURE = 5, 2, 5
#: the robot declares a wheel stuck when its encoder shows < STUCK_FRACTION of the
#: commanded speed (commanded >= STUCK_MIN_REF rad/s) for STUCK_AFTER s.
STUCK_FRACTION, STUCK_MIN_REF, STUCK_AFTER = 0.05, 2.0, 1.0
#: viscous damping (N m s/rad) on a seized wheel's joint: the motor's 1.1 N m stall torque
#: turns it at ~0.05 rad/s (implicitfast integrates joint damping implicitly: stable)
STUCK_DAMPING = 20.0


class SimulationError(RuntimeError):
    """The physics went unstable (NaN state or a MuJoCo warning)."""


class RowTable:
    """Rows of a fixed width, preallocated in chunks of `chunk` rows (touched up front, so
    the memory is committed at once), read back as tuples. Column `str_col` (optional)
    holds an index into `names` and reads back as the name; column `int_col` as an int."""

    def __init__(self, width: int, chunk: int, *, int_col: int = 1, str_col: int | None = None,
                 names: tuple[str, ...] = ()):
        self.width, self.chunk = width, max(16, int(chunk))
        self.int_col, self.str_col, self.names = int_col, str_col, tuple(names)
        self._index = {n: i for i, n in enumerate(self.names)}
        self._chunks = [np.full((self.chunk, width), np.nan)]
        self._n = 0

    def append(self, row) -> None:
        k, j = divmod(self._n, self.chunk)
        if k == len(self._chunks):
            self._chunks.append(np.full((self.chunk, self.width), np.nan))
        r = list(row)
        if self.str_col is not None:
            r[self.str_col] = self._index[r[self.str_col]]
        self._chunks[k][j] = r
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def _row(self, a: np.ndarray) -> tuple:
        out = [float(v) for v in a]
        out[self.int_col] = int(a[self.int_col])
        if self.str_col is not None:
            out[self.str_col] = self.names[int(a[self.str_col])]
        return tuple(out)

    def __iter__(self):
        n = self._n
        for k, c in enumerate(self._chunks):
            for j in range(min(self.chunk, n - k * self.chunk)):
                yield self._row(c[j])

    def __getitem__(self, i: int) -> tuple:
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(i)
        k, j = divmod(i, self.chunk)
        return self._row(self._chunks[k][j])


@dataclass
class EpisodeRecord:
    scenario: Scenario
    seed: int
    control: ControlConfig
    traj: np.ndarray                              # (K, len(TRAJECTORY_COLUMNS))
    measurements: list = field(default_factory=list)   # (t, beacon, bearing, bearing_true)
    estimates: list = field(default_factory=list)      # (t, beacon, filter, x, y, p11, p12, p22, xt, yt)
    lit: np.ndarray | None = None                 # (K, B) bool
    beacons_world: np.ndarray | None = None       # (K, B, 2) for moving beacons, else (1, B, 2)
    referee: Referee | None = None
    psi: np.ndarray | None = None                 # (K,) heading error used (NaN = stop)
    stop_reason: str = "completed"
    wall_time: float = 0.0
    camera_d: float = 0.0
    rejected: dict = field(default_factory=dict)
    lower_bound: float | None = None              # s, see tasks.lower_bound_time
    faults: list = field(default_factory=list)    # what was injected and what it did
    reacquired: int = 0                           # driving-filter tracks restarted
    active: dict | None = None                    # [control] active: what the planner drove
    wheels: np.ndarray | None = None              # (K, 2) wheel joint speeds (rad/s), left/right
    images: list = field(default_factory=list)    # pixels mode: (t, (H, W, 3) uint8) per frame
    plan: np.ndarray | None = None                # (K, 5) guidance geometry, see Planner.step
    map_rows: list | None = None                  # task map: (beacon, x, y, p11, p12, p22) world
    map_time: float | None = None                 # task map: when the robot called it mapped
    traction: np.ndarray | None = None            # (K, 2) tyre friction use (NaN: not sampled)

    MAP_TOLERANCE = 0.10      # m: task map succeeds when the median error is within this

    def map_quality(self) -> dict | None:
        """Task map, scored against the truth: how many beacons are in the map, their
        median and largest world-position error (m); complete = all mapped and the median
        error within MAP_TOLERANCE."""
        if self.scenario.task != "map" or self.map_rows is None:
            return None
        truth = np.array([b.pos for b in self.scenario.beacons], float)
        err = [float(np.hypot(x - truth[i, 0], y - truth[i, 1]))
               for i, x, y, *_ in self.map_rows]
        med = float(np.median(err)) if err else None
        return {"beacons": len(truth), "mapped": len(err),
                "median_error": None if med is None else round(med, 6),
                "max_error": round(max(err), 6) if err else None,
                "complete": bool(len(err) == len(truth) and med is not None
                                 and med <= self.MAP_TOLERANCE)}

    def failure(self) -> str | None:
        """Why the task was not finished (None if it was)."""
        r, sc = self.referee, self.scenario
        if self.stop_reason not in ("completed", "duration"):
            return self.stop_reason
        if r is None:
            return None
        if r.collisions:
            return f"{r.collisions} collision(s) with beacons it was not meant to touch"
        if r.done or sc.task == "estimate":
            return None
        mq = self.map_quality()
        if mq is not None:
            if mq["complete"]:
                return None
            return (f"map incomplete: {mq['mapped']} of {mq['beacons']} beacons mapped, median "
                    f"error {mq['median_error']} m (tolerance {self.MAP_TOLERANCE} m)")
        why = "time limit reached"
        if sc.task in ("beacon", "gates", "snake") and r.stage < len(sc.stages):
            why += (f" at stage {r.stage} of {len(sc.stages)} "
                    f"(beacons {list(sc.stages[r.stage].beacons)})")
        elif sc.task == "heap":
            why += f" with {int(r.lit.sum())} beacon(s) not touched"
        elif sc.task == "figure_eight":
            why += f" after {r.laps} of {sc.laps} laps"
        dead = [f for f in self.faults if f["kind"] == "beacon_off" and f["happened"]]
        if dead:
            why += "; switched off: " + ", ".join(f"beacon {f['beacon']} at t = {f['t']:g} s"
                                                   for f in dead)
        return why

    def summary(self) -> dict:
        r = self.referee
        mapped = self.map_quality()
        success = bool(r is not None and (r.done or self.scenario.task == "estimate"
                                          or (mapped is not None and mapped["complete"]))
                       and r.collisions == 0 and self.stop_reason in ("completed", "duration"))
        t_end = float(self.traj[-1, 0]) if len(self.traj) else 0.0
        time = r.finished_at if (r is not None and r.done) else (
            t_end if self.scenario.task == "estimate" else None)
        if mapped is not None:
            time = self.map_time if (success and self.map_time is not None) else (
                t_end if success else None)
        extra = {} if mapped is None else {"map": mapped}
        return extra | {
            "scenario": self.scenario.name, "task": self.scenario.task, "seed": self.seed,
            "success": success, "time": None if time is None else round(float(time), 6),
            "events": [e.as_dict() for e in (r.events if r else [])],
            "min_clearance": (None if r is None or not math.isfinite(r.min_clearance)
                              else round(r.min_clearance, 6)),
            "collisions": r.collisions if r else 0,
            "stop_reason": self.stop_reason,
            "failure": None if success else self.failure(),
            "faults": self.faults,
            "tracks_reacquired": self.reacquired,
            "simulated_time": round(t_end, 6),
            "measurements": len(self.measurements),
            "rejected_measurements": self.rejected,
            "camera_offset_d": self.camera_d,
            "lower_bound_time": None if self.lower_bound is None else round(self.lower_bound, 6),
            "time_over_lower_bound": (None if (time is None or not self.lower_bound)
                                      or self.scenario.task == "estimate"
                                      else round(float(time) / self.lower_bound, 4)),
        }


class _RayOccluder:
    """Line of sight from the camera to each beacon's lamp with mj_ray (the robot's own
    body excluded): visible if the first thing the ray hits is that lamp."""

    def __init__(self, world: World, robot: Robot):
        self.w, self.r = world, robot
        self._geomid = np.zeros(1, np.int32)
        self._groups = np.array([1, 1, 0, 0, 0, 0], np.uint8)   # beacons are in group 1

    def visible(self, ids):
        m, d = self.w.model, self.r.data
        cam = d.cam_xpos[self.r.ids.camera]
        out = []
        for i in ids:
            g = self.w.lamp_geoms[i]
            vec = d.geom_xpos[g] - cam
            dist = mujoco.mj_ray(m, d, cam, vec, self._groups, 1, self.r.ids.chassis,
                                 self._geomid)
            out.append(dist < 0 or self._geomid[0] == g or dist >= 1.0 - 1e-6)
        return np.array(out, bool)


def _world_map(filters, acc_th, acc_u, odo, start) -> list:
    """Task map: each beacon's estimate (the driving filter, body frame, moved by the
    pending odometry) placed in the world with the robot's dead-reckoned pose (start pose
    composed with wheel odometry; its drift is not in the covariance)."""
    from beaconbot.geometry import pose_compose
    px, py, ph = pose_compose(start, odo)
    c, s = math.cos(acc_th), math.sin(acc_th)
    Phi = np.array([[c, s], [-s, c]])
    R = np.array([[math.cos(ph), -math.sin(ph)], [math.sin(ph), math.cos(ph)]])
    rows = []
    for i, f in enumerate(filters):
        if f is None:
            continue
        mb = Phi @ f.mean[0] + np.asarray(acc_u, float)
        Pb = Phi @ f.cov[0] @ Phi.T
        mw = np.array([px, py]) + R @ mb
        Pw = R @ Pb @ R.T
        rows.append((i, float(mw[0]), float(mw[1]), float(Pw[0, 0]), float(Pw[0, 1]),
                     float(Pw[1, 1])))
    return rows


def camera_offset(robot: Robot) -> float:
    """d (m): the camera's distance behind the axle midpoint along X' (errata 4), from the
    compiled model at the robot's current pose."""
    o, ex, _ = robot.axle()
    pos, _ = robot.camera_pose()
    return float(-(pos - o) @ ex)


def control_substeps(scenario: Scenario, cfg: ControlConfig, model) -> tuple[int, float]:
    """(physics steps per control step, control period dt in s) for `cfg.rate_hz` on the
    model's timestep; a rate whose period is not a whole number of timesteps is refused."""
    dt_phys = float(model.opt.timestep)
    nsub = max(1, int(round(1.0 / (cfg.rate_hz * dt_phys))))
    if abs(nsub * dt_phys * cfg.rate_hz - 1.0) > 1e-9:
        raise ScenarioError(scenario.path, "control.rate_hz",
                            f"the control period 1/{cfg.rate_hz:g} s must be a whole multiple "
                            f"of the physics timestep {dt_phys:g} s (e.g. 50, 100, 200, 250 Hz)")
    return nsub, nsub * dt_phys


def run_episode(scenario: Scenario, *, seed: int | None = None, control: ControlConfig | None = None,
                scene=None, filters: tuple[str, ...] | None = None, progress=None,
                stop_flag=None) -> EpisodeRecord:
    """Run one closed-loop episode on MuJoCo and return its record.

    filters: estimators to run and record (the driving one, `control.filter`, always runs).
    progress: optional callable(t_sim) called about once per simulated second.
    stop_flag: optional callable() -> bool; True stops the run early ("interrupted").
    """
    import time as _time
    wall0 = _time.perf_counter()
    cfg = control or ControlConfig(**scenario.control)
    seed = scenario.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    world = build_world(scenario, scene, render=scenario.camera.mode == "pixels")
    model = world.model
    robot = Robot(model)
    p = extract_params(model, source=world.source)
    robot.set_pose(*scenario.robot.start)
    d = camera_offset(robot)
    cam_cfg = dataclasses.replace(scenario.camera, offset_d=d)
    geom = CameraGeometry(d, cam_cfg.fov_deg)
    detector = None
    if cam_cfg.mode == "pixels":
        from beaconbot.sim.pixels import PixelCamera  # needs an OpenGL context (EGL)
        detector = PixelCamera(world, robot, fov_deg=cam_cfg.fov_deg,
                               identities=cam_cfg.identities)
    sensor = BearingSensor(cam_cfg, rng, occluder=_RayOccluder(world, robot), detector=detector)

    nsub, dt = control_substeps(scenario, cfg, model)
    n_steps = int(math.floor(scenario.duration / dt + 1e-9))

    open_loop = scenario.motion if scenario.task == "estimate" else None
    if open_loop is not None and open_loop.mode not in ("spin", "active"):
        raise BeaconbotError(f"{scenario.path}: motion.mode: {open_loop.mode!r} is not "
                             "available in closed-loop runs yet; use \"spin\" or \"active\"")
    wheel_ctl = WheelSpeedController(p, cfg.bandwidth, dt)
    steer = Steering(p, cfg, dt)
    referee = Referee(scenario, world.hull)
    planner = Planner(scenario, world.hull, geom.half_fov, v_cruise=cfg.v_max, camera_d=d)
    active = None
    # information-seeking motion (issue 10): in the closed loop with [control] active, or
    # as the whole motion of an `estimate` run with [motion] mode = "active"
    active_motion = open_loop is not None and open_loop.mode == "active"
    if active_motion or (cfg.active != "off" and open_loop is None):
        from beaconbot.onboard.active.driver import ActiveDriver
        from beaconbot.onboard.active.planner import Limits
        active = ActiveDriver("look" if active_motion else cfg.active, cfg.active_weight,
                              geom=geom, sigma=cam_cfg.sigma,
                              camera_rate=cam_cfg.rate_hz, dt=dt, wheel_l=p.l, rho=p.rho,
                              limits=Limits(cfg.v_max, cfg.omega_max, cfg.accel_max,
                                            cfg.alpha_max), task=scenario.task)

    B = len(scenario.beacons)
    fl_cfg = scenario.faults
    frng = np.random.default_rng([seed, 0xFA17])   # faults' own stream
    blind = list(fl_cfg.drop_bursts)
    if fl_cfg.drop_burst_rate > 0:
        tb = 0.0
        while True:
            tb += float(frng.exponential(1.0 / fl_cfg.drop_burst_rate))
            if tb >= scenario.duration:
                break
            blind.append((round(tb, 6), fl_cfg.drop_burst_s))
    blind_arr = np.array(sorted(blind), float).reshape(-1, 2)
    blind_lost = np.zeros(len(blind_arr), int)
    off_at = np.full(B, np.inf)
    for i, tt in fl_cfg.beacon_off:
        off_at[i] = tt
    from beaconbot.sim.model import WHEEL_BODIES, wheel_geom
    tyres = [wheel_geom(model, b, n, world.source)
             for n, b in zip(WHEEL_BODIES, robot.ids.wheel_bodies)]
    tyre_mu = [float(model.geom_friction[g, 0]) for g in tyres]
    patch_time = np.zeros((len(fl_cfg.slip_patches), 2))
    patch_first = [None] * len(fl_cfg.slip_patches)
    saturated = 0
    stuck_dof = (robot.ids.wheel_dofadr[("left", "right").index(fl_cfg.stuck_wheel)]
                 if fl_cfg.stuck_wheel else None)
    stuck_applied = False
    stuck_since = [None, None]      # robot-side: since when each wheel shows no motion
    robust = scenario.camera.outlier_probability > 0 or scenario.camera.clutter_rate > 0
    gate_cfg = scenario.estimate.gate_nis if scenario.estimate else None
    gated_run = np.zeros(B, int)
    missed = np.zeros(B, int)      # frames arrived since each beacon's last accepted bearing
    # latency: a bearing arrives after the robot moved on; it is applied in the frame the
    # robot had when the frame was captured (filters moved back, updated, moved forward by
    # the odometry in between -- exact for the affine, noise-free motion model)
    odo_hist = np.full((n_steps + 1, 3), 0.0) if scenario.camera.latency_s > 0 else None

    def capture_to_now(t_cap: float, odo):
        """(Phi, u): body frame at capture time t_cap -> body frame now (odometry pose
        odo), from odometry."""
        j = min(max(int(round(t_cap / dt)), 0), n_steps)
        xc, yc, thc = odo_hist[j]
        xn, yn, thn = odo
        a = thn - thc
        c_, s_ = math.cos(a), math.sin(a)
        Phi = np.array([[c_, s_], [-s_, c_]])
        cn, sn = math.cos(thn), math.sin(thn)
        dx, dy = xc - xn, yc - yn
        return Phi, np.array([cn * dx + sn * dy, -sn * dx + cn * dy])
    reacquired: list[tuple[int, float]] = []
    n_large = 0
    base = np.array([b.pos for b in scenario.beacons], float).reshape(B, 2)
    vel = np.array([b.velocity for b in scenario.beacons], float).reshape(B, 2)
    moving = bool(np.any(vel != 0))

    names = tuple(dict.fromkeys((cfg.filter,) + tuple(filters or ())))
    est_cfg = scenario.estimate
    prior_range = est_cfg.prior_range if est_cfg else 2.0
    prior_sr = est_cfg.prior_sigma_range if est_cfg else 1.5
    prior_sb = est_cfg.prior_sigma_bearing if est_cfg else math.radians(3.0)
    bank: dict[str, list] = {n: [None] * B for n in names}   # filter name -> per beacon
    last_seen = np.full(B, -np.inf)
    # identities off (heap only for now): a multi-beacon tracker on anonymous bearings
    # feeds the planner through track -> beacon-slot binding (beaconbot.tracker_estimates)
    tracker = slots = None
    if not cam_cfg.identities:
        if scenario.task not in ("heap", "snake"):
            raise ScenarioError(scenario.path, "camera.identities",
                                "identities = false is available for tasks heap and snake only")
        from beaconbot.onboard.tracking.binding import TrackerEstimates
        from beaconbot.onboard.tracking.tracker import Tracker
        tracker = Tracker(geom, cam_cfg.sigma,
                          filter=cfg.filter if cfg.filter in Tracker.FILTERS else "mpekf",
                          prior_range=prior_range, prior_sigma_range=prior_sr,
                          p_detect=min(max(cam_cfg.detection_probability, 0.05), 0.99),
                          clutter_density=max(cam_cfg.clutter_rate, 0.1) / (2 * geom.half_fov))
        slots = TrackerEstimates.for_scenario(scenario, camera_d=d, fov_half=geom.half_fov,
                                              p_detect=tracker.p_detect)
        # search slowly enough that a beacon stays in view for the M-of-N confirmation
        # (about N frames, twice over): omega = fov * rate / (2 (N + 2))
        search_omega = 2 * geom.half_fov * cam_cfg.rate_hz / (2 * (tracker.confirm[1] + 2))
        planner.SEARCH_PSI = min(planner.SEARCH_PSI, search_omega / cfg.k_psi)
    # odometry accumulated since the filters were last propagated: s <- R(-th) s + u
    # (acc_th, u = (au0, au1); plain floats, arrays made only where a consumer needs one)
    acc_th, au0, au1 = 0.0, 0.0, 0.0
    # the robot's own dead-reckoned pose (odometry frame = start pose), for moving beacons
    ox, oy, oth = 0.0, 0.0, 0.0
    track_moving = scenario.task == "moving_beacon"
    moving_filters: dict[int, MovingBeaconEKF] = {}

    traj = np.full((n_steps + 1, len(TRAJECTORY_COLUMNS)), 0.0)   # touched: committed now
    lit_hist = np.zeros((n_steps + 1, B), bool)
    psi_hist = np.full(n_steps + 1, np.nan)
    wheel_hist = np.zeros((n_steps + 1, 2))
    plan_hist = np.full((n_steps + 1, 5), np.nan)   # planner.plan per step (body frame)
    traction_hist = np.full((n_steps + 1, 2), np.nan)  # tyre friction use, every 5th step
    bw_hist = np.zeros((n_steps + 1 if moving else 1, B, 2))
    rec = EpisodeRecord(scenario, seed, cfg, traj, referee=referee, camera_d=d,
                        lower_bound=lower_bound_time(scenario, reach=planner.reach,
                                                     v_max=cfg.v_max, omega_max=cfg.omega_max))
    rejected: dict[str, int] = {}
    frames = int(scenario.duration * scenario.camera.rate_hz) + 2
    per_frame = B + int(math.ceil(3 * scenario.camera.clutter_rate)) + 1
    rec.measurements = RowTable(4, frames * per_frame)
    rec.estimates = RowTable(10, frames * B * len(names), str_col=2, names=names)

    # the state after the last step (Robot.sample): pose, drive, wheel speeds and angles.
    # Nothing writes qpos/qvel between two steps, so the next step's encoders and wheel
    # speeds are read from it too.
    state = robot.sample()
    q_prev = state[11:13]
    pose = prev_pose = state[:3]      # (x, y, heading) of O', plain floats
    k_last = 0
    stop_reason = "duration"
    next_progress = 1.0
    lit_from = 0              # lit_hist[lit_from:] is still to be filled with `shown`
    # a step's row of traj | wheel_hist | psi_hist | plan_hist, gathered in `rows` and
    # written in blocks of ROWS_BLOCK (one numpy conversion a block, not four assignments
    # a step); rows[0] is step `rows_from`
    rows: list[tuple] = []
    rows_from = 0
    no_plan = (math.nan,) * 5

    def flush_rows():
        nonlocal rows_from
        if rows:
            a = np.array(rows)
            k0, k1 = rows_from, rows_from + len(rows)
            traj[k0:k1], wheel_hist[k0:k1] = a[:, :10], a[:, 10:12]
            psi_hist[k0:k1], plan_hist[k0:k1] = a[:, 12], a[:, 13:18]
            rows_from = k1
            rows.clear()

    def record(k, t, state, psi_plan=(math.nan,) + no_plan):
        rows.append((t,) + state[:11] + psi_plan)
        if len(rows) == ROWS_BLOCK:
            flush_rows()
        if k % 5 == 0:
            traction_hist[k] = robot.tyre_friction_use()
        if moving:
            bw_hist[k] = bw

    drv_means = None          # the driving filter's means at its last update (cache)
    known = np.zeros(B, bool)
    bw = base.copy()
    if not moving:
        bw_hist[0] = bw
    shown = referee.lit & (off_at > 0.0)        # what the lamps show: the judges' lit, less dead lamps
    n_events, next_off = 0, float(off_at.min()) if B else math.inf
    world.set_lit(shown)
    record(0, 0.0, state)
    rho, track = p.rho, p.l
    data = robot.data
    slip_patches, u_max = fl_cfg.slip_patches, fl_cfg.u_max
    for k in range(1, n_steps + 1):
        t_now = (k - 1) * dt      # time of the state the robot senses and acts on
        t = k * dt                # time after this control step's physics
        # --- sense: encoders -> odometry over the last step (exact arc for the step)
        q = state[11:13]
        th, ds, ux, uy = encoder_step(rho * (q[0] - q_prev[0]), rho * (q[1] - q_prev[1]), track)
        q_prev = q
        # body-frame point transition accumulated since the filters were propagated
        au0, au1 = compose_step(au0, au1, th, ux, uy)
        acc_th += th
        ox, oy, oth = (ox + ds * math.cos(oth + 0.5 * th), oy + ds * math.sin(oth + 0.5 * th),
                       oth + th)
        if odo_hist is not None:
            odo_hist[k - 1] = (ox, oy, oth)
        # --- camera
        if sensor.due(t_now):
            lit_ids = np.flatnonzero(shown)
            f0, d0 = sensor.frames, sensor.dropped_frames
            meas = sensor.step(t_now, world_to_body(bw[lit_ids], pose), lit_ids.tolist())
            arrived = (sensor.frames - f0) - (sensor.dropped_frames - d0)
            if detector is not None and sensor.frames > f0:     # keep the onboard picture
                rec.images.append((t_now, detector.last_image.copy()))
        else:
            meas, arrived = [], 0
        if arrived and len(blind_arr) and np.any((blind_arr[:, 0] <= t_now)
                                                 & (t_now < blind_arr[:, 0] + blind_arr[:, 1])):
            arrived = 0                      # blacked out: the robot gets no image
        if arrived:
            missed += arrived
        if meas and len(blind_arr):          # camera blackouts: frames captured inside are lost
            keep = []
            for m in meas:
                inside = (blind_arr[:, 0] <= m.t) & (m.t < blind_arr[:, 0] + blind_arr[:, 1])
                if inside.any():
                    blind_lost[np.argmax(inside)] += 1
                else:
                    keep.append(m)
            meas = keep
        if meas or (tracker is not None and arrived):
            c, s = math.cos(acc_th), math.sin(acc_th)
            Phi = np.array([[c, s], [-s, c]])
            u_acc = np.array([au0, au1])     # read, never kept, by predict_transition
            for fl in bank.values():
                for f in fl:
                    if f is not None:
                        f.predict_transition(Phi, u_acc)
            if tracker is not None:
                tracker.predict_transition(Phi, u_acc)
                by_t: dict[float, list] = {}
                for m in meas:
                    by_t.setdefault(m.t, []).append(m.bearing)
                for tf in sorted(by_t) or [t_now]:
                    tracker.update(tf, by_t.get(tf, []))
                    # the same frame, with the pose it was taken from, for the bearings'
                    # evidence on a half gate's side (TrackerEstimates.HALF_EVIDENCE)
                    slots.frame((ox, oy, oth), by_t.get(tf, []))
            acc_th, au0, au1 = 0.0, 0.0, 0.0
            truth = world_to_body(bw, pose)
            for m in meas:
                rec.measurements.append((m.t, m.beacon, m.bearing, m.bearing_true))
                if m.beacon >= 0 and abs(wrap_angle_float(m.bearing - m.bearing_true)) > \
                        6 * cam_cfg.sigma + 1e-3:
                    n_large += 1
                i = m.beacon
                if i < 0:
                    continue
                if track_moving:
                    if i not in moving_filters:
                        moving_filters[i] = MovingBeaconEKF(m.bearing, np.array([ox, oy, oth]), d,
                                                            range0=prior_range,
                                                            sigma_range=prior_sr,
                                                            sigma_bearing=prior_sb)
                        moving_filters[i].t = t_now
                    else:
                        moving_filters[i].update(t_now, m.bearing, cam_cfg.sigma,
                                                 np.array([ox, oy, oth]))
                T = Tb = None
                if odo_hist is not None and t_now - m.t > 1e-9:
                    T = capture_to_now(m.t, (ox, oy, oth))
                    Tb = (T[0].T, -T[0].T @ T[1])
                for name, fl in bank.items():
                    f = fl[i]
                    driving = name == cfg.filter
                    gate = gate_cfg if gate_cfg is not None else (
                        GATE_NIS if robust and driving else None)
                    if f is None:
                        mean, cov = prior_from_bearing(m.bearing, geom, prior_range, prior_sr,
                                                       prior_sb)
                        fl[i] = make_batch_filter(name, mean, cov, geom, gate_nis=gate)
                        if T is not None:
                            fl[i].predict_transition(*T)
                        ok = True
                    else:
                        g0 = f.rejected["gated"]
                        if Tb is not None:
                            f.predict_transition(*Tb)
                        ok = bool(f.update(m.bearing, cam_cfg.sigma)[0])
                        if T is not None:
                            f.predict_transition(*T)
                        if driving and gate is not None:
                            gated_run[i] = gated_run[i] + 1 if f.rejected["gated"] > g0 else 0
                            young = fl[i].accepted < TRACK_MATURE
                            if gated_run[i] >= (GATE_REACQUIRE_YOUNG if young else GATE_REACQUIRE):
                                mean, cov = prior_from_bearing(m.bearing, geom, prior_range,
                                                               prior_sr, prior_sb)
                                old = f.rejected
                                fl[i] = make_batch_filter(name, mean, cov, geom, gate_nis=gate)
                                fl[i].rejected = dict(old)
                                if T is not None:
                                    fl[i].predict_transition(*T)
                                gated_run[i] = 0
                                reacquired.append((i, t_now))
                                ok = True
                    if driving and ok:
                        last_seen[i] = t_now
                        missed[i] = 0
                for name, fl in bank.items():
                    f = fl[i]
                    mu, P = f.mean[0], f.cov[0]
                    rec.estimates.append((t_now, i, name, mu[0], mu[1], P[0, 0], P[0, 1], P[1, 1],
                                          truth[i, 0], truth[i, 1]))
        # --- plan: current estimates = filters' means moved by the pending odometry
        # (the means themselves change only at measurements: cached until then)
        if meas or drv_means is None:
            drv = bank[cfg.filter]
            known = np.array([f is not None for f in drv], bool)
            drv_means = [(i, *drv[i].mean[0].tolist()) for i in range(B) if drv[i] is not None]
        c, s = math.cos(acc_th), math.sin(acc_th)
        rows_m = [(0.0, 0.0)] * B        # unknown beacons: 0
        for i, mx, my in drv_means:
            rows_m[i] = (c * mx + s * my + au0, -s * mx + c * my + au1)
        means = np.array(rows_m) if B else np.zeros((0, 2))
        velocity = None
        if track_moving:
            velocity = np.zeros((B, 2))
            for i, mf in moving_filters.items():
                means[i], velocity[i] = mf.body_state(t_now, np.array([ox, oy, oth]))
        if tracker is not None:
            est = slots.estimates(tracker, t_now, acc_th=acc_th, acc_u=np.array([au0, au1]),
                                  odo=np.array([ox, oy, oth]), stage=planner.stage)
        else:
            covs = None
            if scenario.task == "map":      # the explorer needs the uncertainties too
                Phi_p = np.array([[c, s], [-s, c]])
                covs = np.zeros((B, 2, 2))
                for i in np.flatnonzero(known):
                    covs[i] = Phi_p @ drv[i].cov[0] @ Phi_p.T
            est = Estimates(means, known, last_seen, velocity, missed=missed, cov=covs)
        psi, v_scale = planner.step(t_now, est)
        if tracker is not None and planner.touched:
            # a beacon believed put out: drop its track (see Tracker.drop)
            for tid, slot in list(slots.slot_of.items()):
                if slot in planner.touched and planner._touched_at.get(slot, -1.0) >= \
                        est.last_seen[slot]:
                    tracker.drop(tid)
        psi_plan = ((math.nan if psi is None else psi,)
                    + (no_plan if planner.plan is None else tuple(planner.plan)))
        # --- control
        if open_loop is not None and not active_motion:   # task "estimate": its own motion
            v_c, om_c = open_loop.v, float(open_loop.omega(t_now))
            w_ref = ((v_c - 0.5 * om_c * p.l) / p.rho, (v_c + 0.5 * om_c * p.l) / p.rho)
        else:
            w_ref = None if active is None else active(t_now, planner, drv, means, known,
                                                       acc_th, bool(meas), steer)
            if w_ref is None:
                w_ref = steer(psi, v_scale)
        w = state[9:11]
        u = wheel_ctl(w_ref, w)
        if u_max is not None and t_now >= fl_cfg.u_max_t:   # sagging supply
            uc = np.clip(u, -u_max, u_max)
            saturated += int(np.any(uc != np.asarray(u)))
            u = uc
        robot.set_voltage(*u)
        # --- the robot watches its encoders: a wheel that does not turn under full drive
        if open_loop is None:
            late = None
            for j in (0, 1):
                r = abs(w_ref[j])
                if r >= STUCK_MIN_REF and abs(w[j]) < STUCK_FRACTION * r:
                    if stuck_since[j] is None:
                        stuck_since[j] = t_now
                    if late is None and t_now - stuck_since[j] >= STUCK_AFTER:
                        late = j
                else:
                    stuck_since[j] = None
            if late is not None:
                j = late
                stop_reason = (f"{('left', 'right')[j]} wheel stuck: its encoder shows no motion "
                               f"under drive since t = {stuck_since[j]:.2f} s")
                break
        # --- faults acting on the physics
        if stuck_dof is not None and not stuck_applied and t_now >= fl_cfg.stuck_t:
            model.dof_damping[stuck_dof] = STUCK_DAMPING
            stuck_applied = True
        if slip_patches:
            for j, g in enumerate(tyres):
                x, y = robot.data.geom_xpos[g][:2]
                mu = tyre_mu[j]
                for kp, patch in enumerate(slip_patches):
                    if patch.contains(x, y):
                        mu = patch.friction
                        patch_time[kp, j] += dt
                        if patch_first[kp] is None:
                            patch_first[kp] = t_now
                        break
                model.geom_friction[g, 0] = mu
        # --- physics
        mujoco.mj_step(model, data, nsub)
        prev_pose = pose
        state = robot.sample()
        pose = state[:3]
        what = robot.instability()
        if what is not None:
            # the state after this step is garbage: keep the record up to the last good one
            stop_reason = (f"unstable: the physics failed between t = {t_now:.3f} s and "
                           f"{t:.3f} s ({what}); the record stops at the last good state")
            break
        # --- beacons move (mocap), referee judges the new state
        if moving:
            bw = base + vel * t
            robot.data.mocap_pos[world.beacon_mocap, :2] = bw
        referee.update(t, bw, pose, prev_pose)
        # the lamps change only with a referee event or a dead lamp's time
        if len(referee.events) != n_events or t >= next_off:
            n_events = len(referee.events)
            next_off = float(off_at[off_at > t].min()) if np.any(off_at > t) else math.inf
            new_shown = referee.lit & (off_at > t)
            if not np.array_equal(new_shown, shown):
                world.set_lit(new_shown)
                lit_hist[lit_from:k] = shown
                lit_from = k
            shown = new_shown
        record(k, t, state, psi_plan)
        k_last = k
        if referee.done and scenario.task != "estimate":
            stop_reason = "completed"
            break
        if planner.map_done:
            stop_reason = "completed"
            rec.map_time = t
            break
        if progress is not None and t >= next_progress:
            progress(t)
            next_progress += 1.0
        if stop_flag is not None and stop_flag():
            stop_reason = "interrupted"
            break
    for fl in bank.values():
        for f in fl:
            if f is not None:
                for r, n in f.rejected.items():
                    rejected[r] = rejected.get(r, 0) + n
    flush_rows()
    rec.traj = traj[:k_last + 1]
    lit_hist[lit_from:k_last + 1] = shown
    rec.lit = lit_hist[:k_last + 1]
    rec.psi = psi_hist[:k_last + 1]
    rec.wheels = wheel_hist[:k_last + 1]
    rec.plan = plan_hist[:k_last + 1]
    if scenario.task == "map":
        rec.map_rows = _world_map(bank[cfg.filter], acc_th, np.array([au0, au1]),
                                  np.array([ox, oy, oth]), scenario.robot.start)
    rec.traction = traction_hist[:k_last + 1]
    rec.beacons_world = bw_hist[:k_last + 1] if moving else bw_hist
    rec.stop_reason = stop_reason
    rec.rejected = rejected
    t_end = float(rec.traj[-1, 0])
    fx: list[dict] = []
    if scenario.camera.dropout_probability > 0:
        fx.append({"kind": "dropped_frames", "probability": scenario.camera.dropout_probability,
                   "frames_lost": int(sensor.dropped_frames), "frames": int(sensor.frames)})
    for (tb, db), n in zip(blind_arr, blind_lost):
        fx.append({"kind": "drop_burst", "t": round(float(tb), 6), "duration": float(db),
                   "happened": bool(tb <= t_end), "bearings_lost": int(n)})
    if robust:
        fx.append({"kind": "bearing_outliers",
                   "probability": scenario.camera.outlier_probability,
                   "clutter_rate": scenario.camera.clutter_rate,
                   "large_errors_seen": n_large,
                   "gated_by_driving_filter": int(rejected.get("gated", 0))})
    if scenario.camera.latency_s > 0:
        fx.append({"kind": "latency", "latency_s": scenario.camera.latency_s})
    for i, tt in fl_cfg.beacon_off:
        fx.append({"kind": "beacon_off", "beacon": int(i), "t": float(tt),
                   "happened": bool(tt <= t_end)})
    for kp, patch in enumerate(fl_cfg.slip_patches):
        fx.append({"kind": "slip_patch", "patch": kp, "friction": patch.friction,
                   "first_entered": None if patch_first[kp] is None else round(patch_first[kp], 6),
                   "wheel_time_s": [round(float(v), 6) for v in patch_time[kp]]})
    if fl_cfg.u_max is not None:
        fx.append({"kind": "saturation", "u_max": fl_cfg.u_max, "t": fl_cfg.u_max_t,
                   "clamped_steps": saturated})
    if fl_cfg.stuck_wheel:
        fx.append({"kind": "stuck_wheel", "wheel": fl_cfg.stuck_wheel, "t": fl_cfg.stuck_t,
                   "happened": stuck_applied,
                   "detected": stop_reason.startswith(f"{fl_cfg.stuck_wheel} wheel stuck")})
    for i, tt in reacquired:
        fx.append({"kind": "track_reacquired", "beacon": int(i), "t": round(tt, 6)})
    if stop_reason.startswith("unstable"):
        fx.append({"kind": "instability", "t": round(t_end, 6), "detail": stop_reason})
    rec.faults = fx
    rec.reacquired = len(reacquired)
    rec.active = None if active is None else active.stats()
    rec.wall_time = _time.perf_counter() - wall0
    if detector is not None:
        detector.close()
    return rec
